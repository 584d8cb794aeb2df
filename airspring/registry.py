"""The registry: every named quantity of the models, in one place.

Each model parameter, state, input, output, design parameter, constant and
coefficient is one :class:`Quantity`: its name (the Python name, the CasADi
symbol's name, the TOML key and the exported I/O name are all this one word),
its SI unit, what it means, the article's symbol, its default and its allowed
range. The models take their names from here, the TOML schemas build their
fields from here (:func:`field`), the exports' manifest and the docs read units
and meanings from here. Adding a parameter or a model is one edit here plus
its equations.

The name tuples at the end say which quantities the cars have, in the order of
their symbol vectors; an air-spring element names its own states and parameters
(:mod:`airspring.physics.springs`) and may add its quantities
(:func:`register_quantity`).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Mapping
from types import MappingProxyType
from typing import Any, Final

from airspring.fields import Field

__all__ = [
    "Quantity",
    "QUANTITIES",
    "quantity",
    "register_quantity",
    "copy_for",
    "unit",
    "meaning",
    "symbol",
    "units",
    "field",
    "INPUTS",
    "PASSIVE_STATES",
    "PASSIVE_PARAMETERS",
    "PASSIVE_OUTPUTS",
    "TYRE_PARAMETERS",
    "VEHICLE_PARAMETERS",
    "DESIGN_PARAMETERS",
    "CONSTANTS",
    "RESPONSE_COEFFICIENTS",
    "COEFFICIENTS",
    "TABLE1_BOX",
    "FULL_CAR_CORNERS",
    "FULL_CAR_AXLES",
    "FULL_CAR_STATES",
    "FULL_CAR_INPUTS",
    "FULL_CAR_BODY_PARAMETERS",
    "FULL_CAR_NONLINEARITIES",
    "FULL_CAR_CORNER_PARAMETERS",
    "FULL_CAR_PASSIVE_PARAMETERS",
    "FULL_CAR_BODY_OUTPUTS",
    "FULL_CAR_CORNER_OUTPUTS",
    "GRAVITY",
]

#: Standard gravity (m/s^2), for the static load of an air spring.
GRAVITY: Final = 9.80665


#: A quantity is a :class:`~airspring.fields.Field` (the one description of a named value): its
#: name, unit, meaning (``description``), the article's symbol, default (:data:`REQUIRED` where
#: the project has none), allowed range, kind and, for a design parameter, its search box.
Quantity = Field


_POSITIVE = dict(minimum=0.0, exclusive_minimum=True)
_STIFFNESS = dict(minimum=0.0, exclusive_minimum=True, maximum=1e9)
_DAMPING = dict(minimum=0.0, maximum=1e7)
_MASS = dict(minimum=0.0, exclusive_minimum=True, maximum=1e5)
_INERTIA = dict(minimum=0.0, exclusive_minimum=True, maximum=1e7)
_LENGTH = dict(minimum=0.0, exclusive_minimum=True, maximum=100.0)
_NONLINEARITY = dict(minimum=0.0, maximum=100.0)
_LOSS = dict(minimum=0.0, maximum=100.0)


def _q(name: str, unit: str, meaning: str, symbol: str = "", **extra: Any) -> Quantity:
    return Field(name, unit, meaning, symbol=symbol, **extra)


_ALL: tuple[Quantity, ...] = (
    # -- states, inputs and outputs of the quarter cars (model.md sections 1, 2)
    _q("body_displacement", "m", "Body (sprung mass) displacement from static equilibrium, upward positive", "z_s"),
    _q("wheel_displacement", "m", "Wheel (unsprung mass) displacement from static equilibrium, upward positive", "z_u"),
    _q("internal_displacement", "m", "Internal coordinate of the GENSYS series branch (pipe-air displacement divided by k)", "w"),
    _q("body_velocity", "m/s", "Body velocity", "z_s'"),
    _q("wheel_velocity", "m/s", "Wheel velocity", "z_u'"),
    _q("internal_velocity", "m/s", "Rate of the internal coordinate of the GENSYS series branch", "w'"),
    _q("road_displacement", "m", "Road displacement, upward positive", "z_r"),
    _q("road_rate", "m/s", "Road rate dz_r/dt (no Dirac part at a jump: the jump map applies there)", "v_r"),
    _q("body_acceleration", "m/s^2", "Body acceleration", "z_s''"),
    _q("suspension_deflection", "m", "Suspension deflection z_s - z_u, extension positive", "d"),
    _q("tyre_force", "N", "Tyre force, dynamic part, positive when the tyre is stretched", "F_t"),
    _q("air_spring_force", "N", "Air-spring force C_z1 d + C_z2 (d - w), dynamic part", "F_a"),
    # -- the ISO 2631-1 weighting as filter states (airspring.physics.comfort_filter)
    _q("weighted_body_acceleration", "m/s^2", "Body acceleration weighted by ISO 2631-1 W_k (the filter's output)", "a_w"),
    *(_q(f"comfort_filter_{section}_{i}", "m/s^2", f"State {i} of the comfort weighting's {section.replace('_', ' ')} "
         "section (of the size of its input acceleration)") for section in ("high_pass", "upward_step", "transition",
                                                                           "low_pass") for i in (1, 2)
      if (section, i) != ("low_pass", 1)),
    # -- the polytropic two-volume air spring (model.md section 8)
    _q("pipe_air_displacement", "m", "Displacement of the surge pipe's air column from bag to reservoir "
       "(A_s x_p is the air volume, at the static density, moved out of the bag)", "x_p"),
    _q("pipe_air_velocity", "m/s", "Velocity of the surge pipe's air column, from bag to reservoir", "x_p'"),
    _q("pipe_air_acceleration", "m/s^2", "Acceleration of the surge pipe's air column, from bag to reservoir", "x_p''"),
    _q("suspension_travel", "m", "Suspension travel z_s - z_u from static equilibrium (the deflection d), extension positive",
       "d"),
    _q("bag_volume_ratio", "1", "Bag volume over its rest value, (V_b + A_e d) / V_b; the model needs it > 0", "V_b(d) / V_b"),
    _q("bag_mass_ratio", "1", "Air mass in the bag over its rest value, (V_b - A_s x_p) / V_b; the model needs it > 0",
       "(V_b - A_s x_p) / V_b"),
    _q("reservoir_mass_ratio", "1", "Air mass in the reservoir over its rest value, (V_r + A_s x_p) / V_r; the model "
       "needs it > 0", "(V_r + A_s x_p) / V_r"),
    _q("bag_pressure", "Pa", "Absolute pressure in the bag, p_i ((V_b - A_s x_p) / (V_b + A_e d))^n", "p_b"),
    _q("reservoir_pressure", "Pa", "Absolute pressure in the reservoir, p_i ((V_r + A_s x_p) / V_r)^n", "p_r"),
    # -- the passive quarter car (model.md section 1; Table 2)
    _q("sprung_mass", "kg", "Sprung (body) mass of the quarter car", "m_s", **_MASS),
    _q("unsprung_mass", "kg", "Unsprung (wheel) mass", "m_u", **_MASS),
    _q("spring_stiffness", "N/m", "Suspension spring stiffness", "k_s", **_STIFFNESS),
    _q("damping_coefficient", "N s/m", "Suspension damping coefficient", "c_s", **_DAMPING),
    _q("tyre_stiffness", "N/m", "Tyre stiffness", "k_t", **_STIFFNESS),
    _q("tyre_damping_coefficient", "N s/m", "Tyre damping coefficient", "c_t", **_DAMPING),
    _q("spring_nonlinearity", "1/m^2", "Nonlinearity coefficient of the spring term k_s zeta d^3", "zeta", **_NONLINEARITY),
    _q("damper_nonlinearity", "s/m", "Nonlinearity coefficient of the damper term c_s zeta d'|d'|", "zeta", **_NONLINEARITY),
    _q("tyre_spring_nonlinearity", "1/m^2", "Nonlinearity coefficient of the tyre spring term k_t zeta e^3", "zeta",
       **_NONLINEARITY),
    _q("tyre_damper_nonlinearity", "s/m", "Nonlinearity coefficient of the tyre damper term c_t zeta e'|e'|", "zeta",
       **_NONLINEARITY),
    # -- the full car (Table 2)
    _q("roll_inertia", "kg m^2", "Roll moment of inertia of the sprung mass", "J_x", **_INERTIA),
    _q("pitch_inertia", "kg m^2", "Pitch moment of inertia of the sprung mass", "J_y", **_INERTIA),
    _q("yaw_inertia", "kg m^2", "Yaw moment of inertia of the sprung mass (only the exact body kinematics uses it; "
       "not in Table 2: default J_x + J_y, an ASSUMPTION)", "J_z", **_INERTIA),
    _q("front_axle_distance", "m", "Distance from the centre of gravity to the front axle", "l_1", **_LENGTH),
    _q("rear_axle_distance", "m", "Distance from the centre of gravity to the rear axle", "l_2", **_LENGTH),
    _q("track_width", "m", "Track width", "b", **_LENGTH),
    # states and outputs of the body of the full car (model.md section 9)
    _q("body_heave", "m", "Heave of the body's centre of gravity from static equilibrium, upward positive", "z"),
    _q("body_pitch", "rad", "Pitch of the body from static equilibrium, nose down positive", "theta"),
    _q("body_roll", "rad", "Roll of the body from static equilibrium, left side up positive", "phi"),
    _q("body_heave_velocity", "m/s", "Heave velocity of the body's centre of gravity", "z'"),
    _q("body_pitch_rate", "rad/s", "Pitch rate of the body", "theta'"),
    _q("body_roll_rate", "rad/s", "Roll rate of the body", "phi'"),
    _q("body_heave_acceleration", "m/s^2", "Heave acceleration of the body's centre of gravity", "z''"),
    _q("body_pitch_acceleration", "rad/s^2", "Pitch acceleration of the body", "theta''"),
    _q("body_roll_acceleration", "rad/s^2", "Roll acceleration of the body", "phi''"),
    _q("suspension_force", "N", "Suspension force of a corner, dynamic part, positive in tension (pulls the body down)",
       "F_s"),
    # -- the air-spring design (Table 1; pressure absolute)
    _q("initial_pressure", "Pa", "Initial (static) pressure in bag and reservoir, absolute", "p_i",
       minimum=0.0, exclusive_minimum=True, maximum=1e8, box=(1e5, 7e5)),
    _q("bag_diameter", "m", "Effective diameter of the air bag", "D_b", **_LENGTH, box=(0.05, 0.2)),
    _q("bag_height", "m", "Height of the air bag", "h_b", **_LENGTH, box=(0.1, 0.75)),
    _q("reservoir_volume", "m^3", "Volume of the auxiliary reservoir", "V_r", minimum=0.0, exclusive_minimum=True,
       maximum=1e3, box=(0.01, 0.3)),
    _q("pipe_length", "m", "Length of the surge pipe joining bag and reservoir", "l_s", **_LENGTH, box=(1.0, 5.0)),
    _q("pipe_diameter", "m", "Inner diameter of the surge pipe", "d_s", **_LENGTH, box=(0.003, 0.025)),
    # -- shaped bags (the Nishimura form with an auxiliary spring, the thermodynamic spring; docs/model.md)
    _q("effective_area_slope", "m", "Fall of the bag's effective area with extension, -dA_e/dd (m^2 per m)", "a",
       minimum=0.0, maximum=10.0, box=(1e-3, 0.1)),
    # -- air-spring constants (model.md section 2: assumptions of the project)
    _q("polytropic_index", "1", "Polytropic index of the air (1 isothermal, 1.4 adiabatic)", "n", default=1.4,
       minimum=1.0, maximum=1.67),
    _q("gas_constant", "J/(kg K)", "Specific gas constant of air", "R", default=287.05,
       minimum=0.0, exclusive_minimum=True, maximum=1e5),
    _q("temperature", "K", "Absolute air temperature", "T", default=293.15, minimum=0.0, exclusive_minimum=True,
       maximum=2000.0),
    _q("atmospheric_pressure", "Pa", "Absolute atmospheric pressure", "p_atm", default=101325.0,
       minimum=0.0, exclusive_minimum=True, maximum=1e7),
    _q("flow_exponent", "1", "Exponent of the pipe flow law (1 gives a linear damper, 2 turbulent flow)", "beta",
       default=2.0, minimum=1.0, maximum=3.0),
    _q("friction_factor", "1", "Darcy friction factor of the pipe", "f", default=0.02, minimum=0.0, maximum=10.0),
    _q("contraction_loss", "1", "Loss coefficient of the pipe entry (contraction)", "K_c", default=0.5, **_LOSS),
    _q("enlargement_loss", "1", "Loss coefficient of the pipe exit (enlargement)", "K_en", default=1.0, **_LOSS),
    _q("bend_count", "1", "Number of bends in the pipe", "n_b", default=0, minimum=0, maximum=1000, kind=int),
    _q("bend_loss", "1", "Loss coefficient of one bend", "K_b", default=0.3, **_LOSS),
    # -- GENSYS coefficients (eq. 2, 5, 6)
    _q("C_z1", "N/m", "Low-frequency stiffness n p_i A_e^2 / (V_b + V_r) (eq. 2)", "C_z1", **_POSITIVE),
    _q("C_z2", "N/m", "Series stiffness of the pipe branch C_z1 V_r / V_b (eq. 2)", "C_z2", **_POSITIVE),
    _q("M", "kg", "Equivalent mass of the pipe air rho l_s A_s k^2 (eq. 2)", "M", **_POSITIVE),
    _q("b_z", "N (s/m)^beta", "Pipe-branch damping b_s k^(1 + beta) (eq. 5-6)", "b_z", **_POSITIVE),
    _q("k", "1", "Lever from pipe-air displacement to deflection (A_e / A_s) V_r / (V_b + V_r)", "k"),
    _q("rho", "kg/m^3", "Air density at the working pressure p_i / (R T)", "rho"),
    _q("K_tot", "1", "Total loss coefficient of the pipe f l_s / d_s + K_c + K_en + n_b K_b (eq. 6)", "K_tot"),
    # -- the polytropic spring's invariants (model.md section 8): what its response sees of the design
    _q("reservoir_height", "m", "Reservoir volume over the bag area V_r / A_e", "V_r / A_e", **_POSITIVE),
    _q("bag_force", "N", "Initial pressure times the bag area p_i A_e", "p_i A_e", **_POSITIVE),
    _q("pipe_inertance", "m", "Pipe length times the area ratio l_s A_e / A_s", "l_s A_e / A_s", **_POSITIVE),
    _q("scaled_pipe_loss", "1", "Pipe loss scaled to the bag K_tot (A_e / A_s)^beta", "K_tot (A_e / A_s)^beta", **_POSITIVE),
    # -- other names of the functions and files
    _q("eps", "m/s", "Smoothing width of the stand-ins for v|v| and |v|^beta sign(v) (model.md section 3)", "eps"),
    _q("jump_size", "m", "Road jump z_r(t+) - z_r(t-); the tyre damper kicks the wheel velocity by c_t jump / m_u"),
    _q("time", "s", "Time"),
    _q("amplitude", "m", "Road amplitude"),
    _q("frequency", "Hz", "Road frequency"),
    _q("phase", "rad", "Road phase"),
    _q("offset", "m", "Road offset (height of the road's centre line)"),
)

#: The corners of the full car (as ``airspring.problem.parameter_sets.CORNER_NAMES``) and its axles.
FULL_CAR_CORNERS: Final = ("front_left", "front_right", "rear_left", "rear_right")
FULL_CAR_AXLES: Final = ("front", "rear")
#: Quantities the full car has once per corner, named ``<name>_<corner>``.
_PER_CORNER: Final = (
    "wheel_displacement", "wheel_velocity", "internal_displacement", "internal_velocity", "pipe_air_displacement",
    "pipe_air_velocity", "road_displacement", "road_rate", "unsprung_mass", "spring_stiffness", "damping_coefficient",
    "tyre_stiffness", "tyre_damping_coefficient", "body_displacement", "suspension_travel", "suspension_force",
    "tyre_force", "bag_volume_ratio",
)


def _copy(base: Quantity, suffix: str, where: str) -> Quantity:
    return dataclasses.replace(base, name=f"{base.name}_{suffix}", description=f"{base.description.rstrip('.')}, {where}",
                               symbol=f"{base.symbol}_{suffix}" if base.symbol else "")


_BY_NAME = {q.name: q for q in _ALL}
_ALL = (
    *_ALL,
    *(_copy(_BY_NAME[n], c, f"{c.replace('_', '-')} corner of the full car") for c in FULL_CAR_CORNERS for n in _PER_CORNER),
    *(_copy(_BY_NAME[n], a, f"{a} axle of the full car") for a in FULL_CAR_AXLES for n in (
        "initial_pressure", "bag_diameter", "bag_height", "reservoir_volume", "pipe_length", "pipe_diameter")),
)

_QUANTITIES: dict[str, Quantity] = {q.name: q for q in _ALL}
QUANTITIES: Final[Mapping[str, Quantity]] = MappingProxyType(_QUANTITIES)
"""Every quantity by name (read-only; :func:`register_quantity` adds one)."""


def register_quantity(item: Quantity) -> Quantity:
    """Add a quantity (a new air-spring element's parameter or state, say).

    A name already registered is refused unless it is the same quantity, so that an
    element cannot change the unit or range of another's quantity.
    """
    if not isinstance(item, Quantity):
        raise TypeError(f"register_quantity takes a Quantity; got {type(item).__name__}")
    known = _QUANTITIES.get(item.name)
    if known is not None and known != item:
        raise ValueError(f"quantity {item.name!r} is registered already as {known}; got {item}")
    _QUANTITIES[item.name] = item
    return item


def copy_for(name: str, where: str) -> Quantity:
    """The quantity ``<name>_<where>`` of a full car's corner or axle (``where`` one of
    :data:`FULL_CAR_CORNERS` or :data:`FULL_CAR_AXLES`), registered on first use: a new
    element's states, parameters and outputs get their per-corner copies so."""
    full = f"{name}_{where}"
    if full not in _QUANTITIES:
        if where not in (*FULL_CAR_CORNERS, *FULL_CAR_AXLES):
            raise KeyError(f"{where!r} is not a corner or an axle of the full car")
        kind = "corner" if where in FULL_CAR_CORNERS else "axle"
        _QUANTITIES[full] = _copy(quantity(name), where, f"{where.replace('_', '-')} {kind} of the full car")
    return _QUANTITIES[full]


def quantity(name: str) -> Quantity:
    """The quantity called ``name``; a KeyError that lists close names otherwise."""
    try:
        return QUANTITIES[name]
    except KeyError:
        close = difflib.get_close_matches(name, QUANTITIES, n=3)
        raise KeyError(f"no quantity {name!r} in airspring.registry" + (f"; close: {', '.join(close)}" if close else "")) from None


def unit(name: str) -> str:
    """SI unit of a quantity."""
    return quantity(name).unit


def meaning(name: str) -> str:
    """One-sentence meaning of a quantity."""
    return quantity(name).description


def symbol(name: str) -> str:
    """The article's symbol of a quantity (``""`` if none)."""
    return quantity(name).symbol


def units(names: Iterable[str]) -> dict[str, str]:
    """Units of several quantities, by name."""
    return {n: unit(n) for n in names}


def field(name: str, description: str | None = None, *, key: str | None = None, **overrides: Any) -> Field:
    """A quantity as the field of a TOML schema: the quantity itself, named ``key`` when the TOML
    key is not its name, its description followed by the article's symbol (or ``description``),
    ``overrides`` replacing any of the rest (e.g. ``default=None`` to make a key optional)."""
    item = quantity(name)
    text = (description or item.description).rstrip(".")
    if description is None and item.symbol:
        text += f" ({item.symbol})"
    return dataclasses.replace(item, name=key or name, description=text + ".", **overrides)


# -- which quantities each model has, in the order of its symbol vectors ------

INPUTS: Final = ("road_displacement", "road_rate")

PASSIVE_STATES: Final = ("body_displacement", "wheel_displacement", "body_velocity", "wheel_velocity")
TYRE_PARAMETERS: Final = (
    "unsprung_mass",
    "tyre_stiffness",
    "tyre_damping_coefficient",
    "tyre_spring_nonlinearity",
    "tyre_damper_nonlinearity",
)
PASSIVE_PARAMETERS: Final = (
    "sprung_mass",
    "unsprung_mass",
    "spring_stiffness",
    "damping_coefficient",
    "tyre_stiffness",
    "tyre_damping_coefficient",
    "spring_nonlinearity",
    "damper_nonlinearity",
    "tyre_spring_nonlinearity",
    "tyre_damper_nonlinearity",
)
PASSIVE_OUTPUTS: Final = ("body_displacement", "body_acceleration", "suspension_deflection", "tyre_force")
#: The air car's share of the passive car: the body mass, the wheel and the tyre.
VEHICLE_PARAMETERS: Final = ("sprung_mass", *TYRE_PARAMETERS)

DESIGN_PARAMETERS: Final = (
    "initial_pressure",
    "bag_diameter",
    "bag_height",
    "reservoir_volume",
    "pipe_length",
    "pipe_diameter",
)
CONSTANTS: Final = (
    "polytropic_index",
    "gas_constant",
    "temperature",
    "atmospheric_pressure",
    "flow_exponent",
    "friction_factor",
    "contraction_loss",
    "enlargement_loss",
    "bend_count",
    "bend_loss",
)
#: The four coefficients through which the design acts on the response.
RESPONSE_COEFFICIENTS: Final = ("C_z1", "C_z2", "M", "b_z")
COEFFICIENTS: Final = (*RESPONSE_COEFFICIENTS, "k", "rho", "K_tot")
#: The full car (model.md section 9): body, then wheels (front-left, front-right, rear-left, rear-right);
#: an air corner adds its two internal states after these (see :mod:`airspring.physics.full_car`).
FULL_CAR_BODY_STATES: Final = ("body_heave", "body_pitch", "body_roll")
FULL_CAR_BODY_RATES: Final = ("body_heave_velocity", "body_pitch_rate", "body_roll_rate")
FULL_CAR_STATES: Final = (
    *FULL_CAR_BODY_STATES,
    *(f"wheel_displacement_{c}" for c in FULL_CAR_CORNERS),
    *FULL_CAR_BODY_RATES,
    *(f"wheel_velocity_{c}" for c in FULL_CAR_CORNERS),
)
FULL_CAR_INPUTS: Final = tuple(f"{n}_{c}" for c in FULL_CAR_CORNERS for n in INPUTS)
#: The vehicle's body parameters (Table 2), then each corner's wheel and tyre, then the common nonlinearity terms.
FULL_CAR_BODY_PARAMETERS: Final = (
    "sprung_mass", "roll_inertia", "pitch_inertia", "front_axle_distance", "rear_axle_distance", "track_width",
)
FULL_CAR_NONLINEARITIES: Final = (
    "spring_nonlinearity", "damper_nonlinearity", "tyre_spring_nonlinearity", "tyre_damper_nonlinearity",
)
FULL_CAR_CORNER_PARAMETERS: Final = ("unsprung_mass", "tyre_stiffness", "tyre_damping_coefficient")
FULL_CAR_PASSIVE_PARAMETERS: Final = ("spring_stiffness", "damping_coefficient")
FULL_CAR_BODY_OUTPUTS: Final = (
    *FULL_CAR_BODY_STATES, "body_heave_acceleration", "body_pitch_acceleration", "body_roll_acceleration",
)
FULL_CAR_CORNER_OUTPUTS: Final = ("body_displacement", "suspension_travel", "suspension_force", "tyre_force")

#: The article's Table 1 box, the default search box of the design (pressure absolute, Pa).
TABLE1_BOX: Final[Mapping[str, tuple[float, float]]] = MappingProxyType({
    n: _QUANTITIES[n].box for n in ("initial_pressure", "bag_diameter", "bag_height", "reservoir_volume", "pipe_length",
                                    "pipe_diameter")})


def _check() -> None:
    groups = (INPUTS, PASSIVE_STATES, PASSIVE_PARAMETERS, PASSIVE_OUTPUTS, DESIGN_PARAMETERS, CONSTANTS, COEFFICIENTS,
              tuple(TABLE1_BOX),
              FULL_CAR_STATES, FULL_CAR_INPUTS, FULL_CAR_BODY_PARAMETERS, FULL_CAR_BODY_OUTPUTS)
    missing = sorted({n for group in groups for n in group} - set(QUANTITIES))
    if missing:  # pragma: no cover - a programming error caught at import
        raise RuntimeError(f"airspring.registry: names without a quantity: {', '.join(missing)}")


_check()

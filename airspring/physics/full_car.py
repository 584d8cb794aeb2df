"""The full car of the article's Table 2: seven degrees of freedom (model.md section 9).

The body (mass ``M``, pitch inertia ``J_y``, roll inertia ``J_x``) heaves ``z``,
pitches ``theta`` (nose down positive) and rolls ``phi`` (left side up positive);
four wheels ``z_ui`` carry it. Corner ``i`` sits at ``(x_i, y_i)``: front
``x = l_1``, rear ``x = -l_2``, left ``y = +b/2``, right ``y = -b/2``, and the
body point above it moves (small angles)::

    z_bi = z - x_i theta + y_i phi

Each corner has a suspension force ``F_i`` (tension positive, as the quarter
cars' ``F_s``/``F_a``: it pulls the body down when the corner is extended) of
its deflection ``d_i = z_bi - z_ui``, and a tyre force ``F_ti`` of the tyre
deflection ``e_i = z_ui - z_ri`` (:func:`airspring.physics.quarter_car.tyre_force`)::

    M z''         = -sum F_i
    J_y theta''   =  sum x_i F_i
    J_x phi''     = -sum y_i F_i
    m_ui z_ui''   =  F_i - F_ti

Body kinematics (``kinematics``): ``"small_angle"`` (the default, as above) or
``"exact"`` (model.md section 9). The exact body is rotated by
``R = R_pitch(theta) R_roll(phi)`` (roll about the body's x axis, then pitch
about y), so the body point ``(x_i, y_i, 0)`` above corner ``i`` is at height::

    z_bi = z - x_i sin(theta) + y_i sin(phi) cos(theta)

The struts stay vertical and the wheels move vertically: every force is
vertical and acts at the corner's body point, whose horizontal motion (of order
angle^2) is not followed. The body's angular velocity in its own axes is
``(phi', theta' cos(phi), -theta' sin(phi))``, so its kinetic energy is::

    T = M z'^2 / 2 + (J_x phi'^2 + J(phi) theta'^2) / 2,   J(phi) = J_y cos^2(phi) + J_z sin^2(phi)

with the yaw inertia ``J_z`` (parameter ``yaw_inertia``, exact model only).
Lagrange's equations with the generalized forces of virtual work
``Q_q = sum_i (-F_i) dz_bi/dq`` (q = z, theta, phi) give::

    M z''                                = Q_z
    J(phi) theta'' + J'(phi) phi' theta' = Q_theta
    J_x phi'' - J'(phi) theta'^2 / 2     = Q_phi

derived by CasADi from ``T`` and ``z_bi`` (:func:`_lagrange_accelerations`).
The forces stay deviations from the static ones: with the static spring forces
``F0_i`` (tension positive) balancing gravity at rest, ``sum F0_i = -M g``,
``sum x_i F0_i = 0`` and ``sum y_i F0_i = 0``; their potential ``sum F0_i z_bi``
is then ``-M g z`` for every pitch and roll (the ``sin`` terms carry the
vanishing sums), which cancels gravity's ``M g z`` exactly. At rest the exact and
the small-angle model have the same linearisation (the same passive modes) and
the same jump map; the small-angle heights err by about
``|x_i| theta^3 / 6 + |y_i| (phi^3 / 6 + phi theta^2 / 2)`` (:func:`small_angle_error`).

The suspension of an axle (both its corners) is chosen when building:

* ``"passive"``: the Table 2 spring and damper with their nonlinear terms, as the
  passive quarter car, ``F = k_s (d + zeta_s d^3) + c_s (d' + zeta_c sgnsq(d'))``;
* an air-spring element (:mod:`airspring.physics.springs`, by name or as an
  instance): ``F_i`` and the internal states' rates from the element, its states
  per corner named ``<state>_<corner>`` (GENSYS: ``internal_displacement_<corner>``,
  ``internal_velocity_<corner>``).

States: ``z, theta, phi``, the four wheel displacements, ``z', theta', phi'``, the
four wheel velocities (14, :data:`~airspring.registry.FULL_CAR_STATES`), then
each air corner's internal states in corner order. Inputs: each corner's road
displacement and rate, ``road_displacement_front_left, road_rate_front_left,
..., road_rate_rear_right``. Parameters: the body's (``sprung_mass`` = M,
``roll_inertia``, ``pitch_inertia``, ``front_axle_distance``,
``rear_axle_distance``, ``track_width``), each corner's wheel and tyre
(``unsprung_mass_<corner>``, ``tyre_stiffness_<corner>``,
``tyre_damping_coefficient_<corner>``), the four common nonlinearity
coefficients, then each passive corner's ``spring_stiffness_<corner>`` and
``damping_coefficient_<corner>`` and each air axle's design parameters
``<design>_<axle>`` (left equals right). Corners are ``front_left, front_right,
rear_left, rear_right``.

The jump map takes a vector of four road jumps (one per corner, in corner
order) and kicks each wheel's velocity by ``c_ti jump_i / m_ui`` (model.md
section 4). :func:`airspring.simulate` drives one road input pair and a scalar
jump, so it does not take this model: :func:`airspring.car.simulate.simulate_full_car`
integrates it with CVODES over a :class:`~airspring.car.roads.CarRoad` (the four
corners' roads, the rear ones delayed by the wheelbase over the speed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError
from airspring.physics.model import Model, check_smoothing, symbols
from airspring.physics.quarter_car import tyre_force
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.passive import SpringDamper
from airspring.physics.springs.registry import element, element_class
from airspring.problem.parameter_sets import yaw_inertia_of
from airspring.registry import (
    FULL_CAR_AXLES,
    FULL_CAR_BODY_OUTPUTS,
    FULL_CAR_BODY_PARAMETERS,
    FULL_CAR_CORNER_OUTPUTS,
    FULL_CAR_CORNER_PARAMETERS,
    FULL_CAR_CORNERS,
    FULL_CAR_INPUTS,
    FULL_CAR_NONLINEARITIES,
    FULL_CAR_PASSIVE_PARAMETERS,
    FULL_CAR_STATES,
    QUANTITIES,
    copy_for,
    unit,
)

__all__ = [
    "CORNERS",
    "PASSIVE",
    "axle_springs",
    "PARAMETRISATIONS",
    "MOTIONS",
    "FullCarModel",
    "build_full_car",
    "corner_geometry",
    "axle_of",
    "design_position",
    "design_positions",
    "full_car_parameters",
    "KINEMATICS",
    "corner_height",
    "small_angle_error",
    "linearise_full_car",
    "full_car_modes",
    "passive_modes",
]

CORNERS = FULL_CAR_CORNERS
#: An axle without an air spring: the passive spring and damper of Table 2.
PASSIVE = "passive"
#: How an air axle takes its spring: its design parameters, or its (fewer) parameters.
PARAMETRISATIONS = ("design", "coefficients")
#: The force element of a passive corner.
_PASSIVE = SpringDamper()
#: The motions a mode can be dominated by, from the eigenvector's kinetic-energy shares.
MOTIONS = ("heave", "pitch", "roll", "wheel_hop")
#: The body kinematics: small pitch and roll angles (linear corner heights), or exact rotations.
KINEMATICS = ("small_angle", "exact")


def axle_of(position: str) -> str:
    """The axle of a corner or of a design position (``rear_left`` -> ``rear``, ``front`` -> ``front``)."""
    return position.split("_")[0]


def design_position(corner: str, symmetric: bool = True) -> str:
    """Where a corner's design comes from: its axle (left equals right) or, with ``symmetric``
    False, the corner itself (four independent corner designs)."""
    return axle_of(corner) if symmetric else corner


def design_positions(springs: Mapping[str, AirSpring | None], symmetric: bool = True) -> tuple[str, ...]:
    """The air positions whose designs a car carries, in order: the air axles (``front``, ``rear``)
    or, with ``symmetric`` False, the air corners (``front_left``, ..., ``rear_right``)."""
    if symmetric:
        return tuple(a for a in FULL_CAR_AXLES if springs[a] is not None)
    return tuple(c for c in CORNERS if springs[axle_of(c)] is not None)


@dataclass(frozen=True, eq=False)
class FullCarModel(Model):
    """A :class:`~airspring.physics.model.Model` of the full car.

    As the quarter cars' model, except that ``jump_size`` is a column of four
    jumps (one per corner's road), :meth:`initial_state` sets the body's heave
    and the wheels, and ``springs`` holds each air axle's element.
    """

    springs: Mapping[str, AirSpring] = field(default_factory=dict, repr=False)
    #: The internal states at rest at the corners' deflections: each air corner's
    #: :meth:`~airspring.physics.springs.base.AirSpring.rest_state`, an SX column in the order of the
    #: internal states, in ``x`` (the body's and wheels' positions) and ``p``.
    internal_rest: Any = field(default=None, repr=False)

    def initial_state(self, road_displacement: float = 0.0) -> np.ndarray:
        """At rest on a flat road of height ``road_displacement`` on all four corners.

        Heave and wheels equal it, pitch, roll and internal states are zero: no
        spring is deflected, an equilibrium for a constant road.
        """
        state = np.zeros(self.n_states)
        state[self.state_index("body_heave")] = road_displacement
        for corner in CORNERS:
            state[self.state_index(f"wheel_displacement_{corner}")] = road_displacement
        return state


def corner_geometry(values: Mapping[str, Any], corner: str) -> tuple[Any, Any]:
    """``(x_i, y_i)`` of a corner: front ``l_1``, rear ``-l_2``; left ``b/2``, right ``-b/2``."""
    x = values["front_axle_distance"] if corner.startswith("front") else -values["rear_axle_distance"]
    y = values["track_width"] / 2 if corner.endswith("left") else -values["track_width"] / 2
    return x, y


def _check_kinematics(kinematics: str) -> None:
    if kinematics not in KINEMATICS:
        raise ParameterError(f"kinematics must be one of {', '.join(KINEMATICS)}; got {kinematics!r}")


def _kinematic_parameters(kinematics: str) -> tuple[str, ...]:
    """The parameters only the exact kinematics has, after all others: the yaw inertia ``J_z``."""
    return ("yaw_inertia",) if kinematics == "exact" else ()


def corner_height(heave: Any, pitch: Any, roll: Any, x: Any, y: Any, kinematics: str = "small_angle") -> Any:
    """Height ``z_bi`` of the body point ``(x, y)`` (module notes), CasADi symbols or numpy arrays.

    Small angles: ``z - x theta + y phi``; exact: ``z - x sin(theta) + y sin(phi) cos(theta)``.
    """
    _check_kinematics(kinematics)
    if kinematics == "small_angle":
        return heave - x * pitch + y * roll
    math_of = ca if isinstance(pitch, (ca.SX, ca.MX, ca.DM)) or isinstance(roll, (ca.SX, ca.MX, ca.DM)) else np
    return heave - x * math_of.sin(pitch) + y * math_of.sin(roll) * math_of.cos(pitch)


def small_angle_error(pitch: float, roll: float, x: float, y: float) -> float:
    """The small-angle model's error in the height of the body point ``(x, y)`` at pitch and roll (m).

    ``|x| |theta|^3 / 6 + |y| (|phi|^3 / 6 + |phi| theta^2 / 2)``: the leading terms of
    ``-x (sin(theta) - theta) + y (sin(phi) cos(theta) - phi)``, a bound on the exact
    difference for angles below about 0.5 rad (the series alternate).
    """
    pitch, roll = abs(float(pitch)), abs(float(roll))
    return abs(x) * pitch**3 / 6 + abs(y) * (roll**3 / 6 + roll * pitch**2 / 2)


def _lagrange_accelerations(model_symbols: Mapping[str, Any], points: list[Any], forces: list[Any]) -> list[Any]:
    """``z'', theta'', phi''`` of the exact body (module notes) from Lagrange's equations, by CasADi:
    ``T`` of the body, the generalized forces by virtual work of the vertical forces ``F_i`` at ``z_bi``."""
    ps, xs = model_symbols["parameters"], model_symbols["states"]
    q = ca.vertcat(xs["body_heave"], xs["body_pitch"], xs["body_roll"])
    rates = ca.vertcat(xs["body_heave_velocity"], xs["body_pitch_rate"], xs["body_roll_rate"])
    roll, pitch_rate, roll_rate = xs["body_roll"], xs["body_pitch_rate"], xs["body_roll_rate"]
    pitch_axis = ps["pitch_inertia"] * ca.cos(roll) ** 2 + ps["yaw_inertia"] * ca.sin(roll) ** 2  # J(phi)
    kinetic = (ps["sprung_mass"] * xs["body_heave_velocity"] ** 2 + ps["roll_inertia"] * roll_rate**2
               + pitch_axis * pitch_rate**2) / 2
    generalized = -ca.mtimes(ca.jacobian(ca.vertcat(*points), q).T, ca.vertcat(*forces))  # Q_q
    momentum = ca.gradient(kinetic, rates)  # dT/dq'
    mass = ca.jacobian(momentum, rates)  # diagonal: diag(M, J(phi), J_x)
    # d/dt dT/dq' - dT/dq = Q, with d/dt dT/dq' = mass q'' + (d momentum / dq) q'
    right = generalized - ca.jtimes(momentum, q, rates) + ca.gradient(kinetic, q)
    return [right[k] / mass[k, k] for k in range(3)]


def axle_springs(front: Any = PASSIVE, rear: Any = PASSIVE,
                 constants: Mapping[str, float] | None = None) -> dict[str, AirSpring | None]:
    """Each axle's element, or None for a passive axle: ``"passive"``, an element's name
    (:func:`airspring.physics.springs.registry.element`) or an element."""
    result = {}
    for axle, kind in (("front", front), ("rear", rear)):
        if kind is None or kind == PASSIVE:
            result[axle] = None
        elif isinstance(kind, AirSpring):
            result[axle] = kind
        else:
            result[axle] = element(element_class(kind, what=f"{axle} suspension (or {PASSIVE!r})").name, constants)
    return result


def _check_parametrisation(parametrisation: str) -> None:
    if parametrisation not in PARAMETRISATIONS:
        raise ParameterError(f"parametrisation must be one of {', '.join(PARAMETRISATIONS)}; got {parametrisation!r}")


def _own_parameters(spring: AirSpring, parametrisation: str) -> tuple[str, ...]:
    """An air axle's own parameters: the element's parameters in the coefficient
    parametrisation (GENSYS's four response coefficients), its design parameters otherwise."""
    return spring.parameters if parametrisation == "coefficients" else spring.design_parameters


def _parameter_names(springs: Mapping[str, AirSpring | None], parametrisation: str = "design",
                     symmetric: bool = True) -> tuple[str, ...]:
    names = [*FULL_CAR_BODY_PARAMETERS]
    names += [f"{n}_{c}" for c in CORNERS for n in FULL_CAR_CORNER_PARAMETERS]
    names += list(FULL_CAR_NONLINEARITIES)
    names += [f"{n}_{c}" for c in CORNERS if springs[axle_of(c)] is None for n in FULL_CAR_PASSIVE_PARAMETERS]
    names += [f"{n}_{position}" for position in design_positions(springs, symmetric)
              for n in _own_parameters(springs[axle_of(position)], parametrisation)]
    return tuple(names)


def _units(names: tuple[str, ...]) -> dict[str, str]:
    """Units by name; a corner's or an axle's copy ``<quantity>_<where>`` takes its quantity's
    (registered on first use: :func:`airspring.registry.copy_for`)."""
    places = (*CORNERS, *FULL_CAR_AXLES)
    result = {}
    for name in names:
        if name in QUANTITIES:
            result[name] = unit(name)
            continue
        where = next((w for w in places if name.endswith(f"_{w}") and name[: -len(w) - 1] in QUANTITIES), None)
        if where is None:
            raise ParameterError(f"full car: no unit for {name!r}")
        result[name] = copy_for(name[: -len(where) - 1], where).unit
    return result


def _suspension_name(spring: AirSpring | None) -> str:
    return PASSIVE if spring is None else spring.name


def build_full_car(
    vehicle: Any = None,
    *,
    front: Any = PASSIVE,
    rear: Any = PASSIVE,
    constants: Mapping[str, float] | None = None,
    smoothing: str = "exact",
    eps: float = 1e-3,
    parametrisation: str = "design",
    symmetric: bool = True,
    kinematics: str = "small_angle",
) -> FullCarModel:
    """Build the seven-degree-of-freedom full car as CasADi symbols (module notes).

    Parameters
    ----------
    vehicle : Vehicle, optional
        The parameter set (:func:`airspring.problem.parameter_sets.load_vehicle`);
        the model holds symbols only, so it is used for ``settings["vehicle"]``
        (its source) alone. Numbers come from :func:`full_car_parameters`.
    front, rear : "passive", an element's name or an element
        The suspension of each axle (:func:`axle_springs`).
    constants : mapping, optional
        The air-spring constants of model.md section 2 for an axle given by name
        (built-in when omitted).
    smoothing : {"exact", "smooth"}
        The ``v |v|`` and ``|v|^beta sign(v)`` terms exact, or their stand-ins of width ``eps``.
    eps : float
        Smoothing width (m/s).
    parametrisation : {"design", "coefficients"}
        An air axle's parameters: its element's design parameters ``<design>_<axle>``,
        or its element's parameters (GENSYS: the four response coefficients
        ``C_z1_<axle>, C_z2_<axle>, M_<axle>, b_z_<axle>``; :func:`full_car_parameters`
        computes them); for an element whose parameters are its design, the two agree.
    symmetric : bool
        An air axle's two corners share one design (``<design>_<axle>``, left equals right),
        or each corner has its own (``<design>_<corner>``, :func:`design_positions`).
    kinematics : {"small_angle", "exact"}
        The body's pitch and roll: small angles (linear corner heights), or exact
        rotations (module notes), which add the parameter ``yaw_inertia`` last.

    Examples
    --------
    >>> model = build_full_car(front="gensys")
    >>> model.n_states, model.states[-1]
    (18, 'internal_velocity_front_right')
    """
    springs = axle_springs(front, rear, constants)
    check_smoothing(smoothing, eps)
    _check_parametrisation(parametrisation)
    _check_kinematics(kinematics)

    internal = tuple(f"{n}_{c}" for c in CORNERS if springs[axle_of(c)] is not None for n in springs[axle_of(c)].states)
    state_names = (*FULL_CAR_STATES, *internal)
    parameter_names = _parameter_names(springs, parametrisation, symmetric) + _kinematic_parameters(kinematics)
    x, xs = symbols(state_names)
    u, us = symbols(FULL_CAR_INPUTS)
    p, ps = symbols(parameter_names)
    width = ca.SX.sym("eps")
    used_width = width if smoothing == "smooth" else None

    heave, pitch, roll = xs["body_heave"], xs["body_pitch"], xs["body_roll"]
    heave_rate, pitch_rate, roll_rate = xs["body_heave_velocity"], xs["body_pitch_rate"], xs["body_roll_rate"]
    heave_force, pitch_moment, roll_moment = ca.SX(0), ca.SX(0), ca.SX(0)
    wheel_accelerations, internal_rates, corner_outputs, extra_outputs, rests = [], {}, {}, {}, {}
    body_points, body_forces = [], []
    positions = ca.vertcat(heave, pitch, roll)
    rates = ca.vertcat(heave_rate, pitch_rate, roll_rate)
    for corner in CORNERS:
        spring = springs[axle_of(corner)]
        x_i, y_i = corner_geometry(ps, corner)
        body_point = corner_height(heave, pitch, roll, x_i, y_i, kinematics)  # z_bi
        if kinematics == "exact":
            body_point_rate = ca.jtimes(body_point, positions, rates)
        else:
            body_point_rate = heave_rate - x_i * pitch_rate + y_i * roll_rate
        wheel, wheel_rate = xs[f"wheel_displacement_{corner}"], xs[f"wheel_velocity_{corner}"]
        deflection, deflection_rate = body_point - wheel, body_point_rate - wheel_rate  # d_i, d_i'
        if spring is None:  # the Table 2 spring and damper, the nonlinearities common to the corners
            own = {"spring_stiffness": ps[f"spring_stiffness_{corner}"],
                   "damping_coefficient": ps[f"damping_coefficient_{corner}"],
                   "spring_nonlinearity": ps["spring_nonlinearity"], "damper_nonlinearity": ps["damper_nonlinearity"]}
            force = _PASSIVE.equations(deflection, deflection_rate, {}, own, used_width).force
        else:
            position = design_position(corner, symmetric)
            own = {n: ps[f"{n}_{position}"] for n in _own_parameters(spring, parametrisation)}
            parameters = own if parametrisation == "coefficients" else spring.parameters_of(own)
            state = {n: xs[f"{n}_{corner}"] for n in spring.states}
            equations = spring.equations(deflection, deflection_rate, state, parameters, used_width)
            force = equations.force
            for name, rate, rest in zip(spring.states, equations.rates, spring.rest_state(deflection, parameters)):
                internal_rates[f"{name}_{corner}"] = rate
                rests[f"{name}_{corner}"] = rest
            for name in spring.domain:
                extra_outputs[f"{name}_{corner}"] = equations.outputs[name]
        tyre_values = {
            "tyre_stiffness": ps[f"tyre_stiffness_{corner}"],
            "tyre_damping_coefficient": ps[f"tyre_damping_coefficient_{corner}"],
            "tyre_spring_nonlinearity": ps["tyre_spring_nonlinearity"],
            "tyre_damper_nonlinearity": ps["tyre_damper_nonlinearity"],
        }
        f_tyre = tyre_force(
            wheel - us[f"road_displacement_{corner}"], wheel_rate - us[f"road_rate_{corner}"], tyre_values, used_width
        )
        body_points.append(body_point)
        body_forces.append(force)
        heave_force -= force
        pitch_moment += x_i * force
        roll_moment -= y_i * force
        wheel_accelerations.append((force - f_tyre) / ps[f"unsprung_mass_{corner}"])
        corner_outputs[corner] = {
            "body_displacement": body_point,
            "suspension_travel": deflection,
            "suspension_force": force,
            "tyre_force": f_tyre,
        }
    if kinematics == "exact":
        heave_acceleration, pitch_acceleration, roll_acceleration = _lagrange_accelerations(
            {"parameters": ps, "states": xs}, body_points, body_forces)
    else:
        heave_acceleration = heave_force / ps["sprung_mass"]
        pitch_acceleration = pitch_moment / ps["pitch_inertia"]
        roll_acceleration = roll_moment / ps["roll_inertia"]
    xdot = ca.vertcat(
        heave_rate,
        pitch_rate,
        roll_rate,
        *(xs[f"wheel_velocity_{c}"] for c in CORNERS),
        heave_acceleration,
        pitch_acceleration,
        roll_acceleration,
        *wheel_accelerations,
        *(internal_rates[n] for n in internal),
    )

    jump = ca.SX.sym("jump_size", len(CORNERS))
    kick = ca.SX.zeros(x.numel())
    for k, corner in enumerate(CORNERS):
        kick[state_names.index(f"wheel_velocity_{corner}")] = (
            ps[f"tyre_damping_coefficient_{corner}"] * jump[k] / ps[f"unsprung_mass_{corner}"]
        )

    outputs: dict[str, Any] = dict(
        zip(FULL_CAR_BODY_OUTPUTS, (heave, pitch, roll, heave_acceleration, pitch_acceleration, roll_acceleration))
    )
    for corner in CORNERS:
        for name in FULL_CAR_CORNER_OUTPUTS:
            outputs[f"{name}_{corner}"] = corner_outputs[corner][name]
    outputs.update(extra_outputs)
    kinds = {a: _suspension_name(springs[a]) for a in FULL_CAR_AXLES}
    air = [s for s in springs.values() if s is not None]
    name = (f"full_car_{kinds['front']}_{kinds['rear']}" + ("_coefficients" if parametrisation == "coefficients" else "")
            + ("" if symmetric else "_corners"))
    name += "_exact_kinematics" if kinematics == "exact" else ""
    names = (*state_names, *FULL_CAR_INPUTS, *parameter_names, *outputs)
    return FullCarModel(
        name=name,
        states=state_names,
        inputs=FULL_CAR_INPUTS,
        parameters=parameter_names,
        outputs=tuple(outputs),
        x=x,
        u=u,
        p=p,
        eps=width,
        xdot=xdot,
        output_expressions=outputs,
        jump_size=jump,
        x_after_jump=x + kick,
        settings={
            "smoothing": smoothing,
            "eps": float(eps),
            "front": kinds["front"],
            "rear": kinds["rear"],
            "parametrisation": parametrisation,
            "symmetric": bool(symmetric),
            "kinematics": kinematics,
            "beta": air[0].beta if air else None,
            "constants": dict(air[0].constants) if air else None,
            "vehicle": getattr(vehicle, "source", None),
        },
        units=_units(names),
        springs={a: s for a, s in springs.items() if s is not None},
        internal_rest=ca.vertcat(*(ca.SX(rests[n]) for n in internal)) if internal else ca.SX(0, 1),
    )


def full_car_parameters(
    vehicle: Any,
    *,
    front: Any = PASSIVE,
    rear: Any = PASSIVE,
    designs: Mapping[str, Mapping[str, float]] | None = None,
    parametrisation: str = "design",
    constants: Mapping[str, float] | None = None,
    symmetric: bool = True,
    kinematics: str = "small_angle",
) -> dict[str, float]:
    """The parameters of :func:`build_full_car` from a vehicle (and an air design per air position).

    Parameters
    ----------
    vehicle : Vehicle
        The full-car parameter set (Table 2: ``models/article_vehicle.toml``).
    front, rear : "passive", an element's name or an element
        As for :func:`build_full_car`.
    designs : mapping, optional
        A design per air position, each its element's design parameters by name:
        ``{"front": design, "rear": design}``, or with ``symmetric`` False one per air
        corner (``front_left``, ...; a corner not given takes its axle's design).
    parametrisation : {"design", "coefficients"}
        As for :func:`build_full_car`: with "coefficients" an axle's element
        parameters of its design (GENSYS: the four response coefficients).
    constants : mapping, optional
        The air-spring constants of an axle given by name (built-in when omitted).
    symmetric : bool
        As for :func:`build_full_car`.
    kinematics : {"small_angle", "exact"}
        As for :func:`build_full_car`: "exact" adds ``yaw_inertia``
        (:func:`airspring.problem.parameter_sets.yaw_inertia_of`).

    Returns
    -------
    dict
        Exactly the model's parameter names, in its order.
    """
    springs = axle_springs(front, rear, constants)
    _check_parametrisation(parametrisation)
    _check_kinematics(kinematics)
    designs = dict(designs or {})
    values: dict[str, float] = {n: float(getattr(vehicle, n)) for n in FULL_CAR_BODY_PARAMETERS}
    for corner in CORNERS:
        chosen = vehicle.corners[corner]
        for n in (*FULL_CAR_CORNER_PARAMETERS, *FULL_CAR_PASSIVE_PARAMETERS):
            values[f"{n}_{corner}"] = float(getattr(chosen, n))
    for n in FULL_CAR_NONLINEARITIES:
        values[n] = float(vehicle.nonlinearity[n.replace("_nonlinearity", "")])
    for position in design_positions(springs, symmetric):
        spring = springs[axle_of(position)]
        given = designs.get(position, designs.get(axle_of(position)))
        if given is None:
            raise ParameterError(f"the {position.replace('_', ' ')} {'axle' if symmetric else 'corner'} is "
                                 f"{spring.name}: designs must give its design parameters "
                                 f"({', '.join(spring.design_parameters)})")
        design = spring.check_design(given, f"design of the {position.replace('_', ' ')} position")
        values.update({f"{n}_{position}": v for n, v in design.items()})
        if parametrisation == "coefficients":
            own = spring.parameters_of(design)
            values.update({f"{n}_{position}": float(own[n]) for n in spring.parameters})
    if kinematics == "exact":
        values["yaw_inertia"] = yaw_inertia_of(vehicle)
    names = _parameter_names(springs, parametrisation, symmetric) + _kinematic_parameters(kinematics)
    return {n: values[n] for n in names}


def linearise_full_car(
    model: Model, parameters: Mapping[str, float], *, state: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``A = df/dx`` and ``B = df/du`` at a state (at rest on a flat road by default)."""
    p = model.parameter_vector(parameters)
    x = model.initial_state() if state is None else np.asarray(state, dtype=float).ravel()
    u = np.zeros(model.u.numel())
    xdot = model._fixed_eps(model.xdot)
    jacobians = ca.Function("full_car_jacobians", [model.x, model.u, model.p],
                            [ca.jacobian(xdot, model.x), ca.jacobian(xdot, model.u)])
    a, b = jacobians(x, u, p)
    return np.array(a, dtype=float), np.array(b, dtype=float)


def _energy_shares(model: Model, parameters: Mapping[str, float], vector: np.ndarray) -> dict[str, float]:
    """Kinetic-energy shares of heave, pitch, roll and the wheels in an eigenvector's velocities."""
    velocity = {n: vector[model.states.index(n)] for n in model.states}
    energy = {
        "heave": parameters["sprung_mass"] * abs(velocity["body_heave_velocity"]) ** 2,
        "pitch": parameters["pitch_inertia"] * abs(velocity["body_pitch_rate"]) ** 2,
        "roll": parameters["roll_inertia"] * abs(velocity["body_roll_rate"]) ** 2,
        "wheel_hop": sum(
            parameters[f"unsprung_mass_{c}"] * abs(velocity[f"wheel_velocity_{c}"]) ** 2 for c in CORNERS
        ),
    }
    total = sum(energy.values())
    return {k: float(v / total) if total > 0 else math.nan for k, v in energy.items()}


def full_car_modes(model: Model, parameters: Mapping[str, float]) -> list[dict[str, Any]]:
    """The modes of the full car linearised at rest, sorted by frequency.

    Each complex pair ``lambda`` (reported once, ``Im > 0``) and each real
    eigenvalue gives ``frequency_hz = |lambda| / (2 pi)``, ``damping_ratio =
    -Re(lambda) / |lambda|`` (1 for a real one), ``eigenvalue``,
    ``energy_shares`` (the kinetic energy of heave, pitch, roll and the four
    wheels in the eigenvector, over their sum; an air corner's internal states
    are not counted) and ``motion``, the largest share.
    """
    a, _ = linearise_full_car(model, parameters)
    eigenvalues, vectors = np.linalg.eig(a)
    result = []
    for k, value in enumerate(eigenvalues):
        magnitude = abs(value)
        if value.imag < -1e-9 * magnitude:
            continue  # the conjugate of a reported mode
        shares = _energy_shares(model, parameters, vectors[:, k])
        result.append(
            {
                "frequency_hz": float(magnitude / (2 * math.pi)),
                "damping_ratio": float(-value.real / magnitude) if magnitude > 0 else math.nan,
                "motion": max(shares, key=shares.get),
                "eigenvalue": complex(value),
                "energy_shares": shares,
            }
        )
    return sorted(result, key=lambda mode: mode["frequency_hz"])


def passive_modes(vehicle: Any) -> list[dict[str, Any]]:
    """The passive full car's modes: a list of ``{frequency_hz, damping_ratio, motion}``.

    From the 14 x 14 state matrix of :func:`build_full_car` with both axles
    passive at rest (the ``zeta`` terms have zero slope there), sorted by frequency;
    ``motion`` is the one of :data:`MOTIONS` with the largest kinetic-energy share.
    """
    model = build_full_car(vehicle)
    modes = full_car_modes(model, full_car_parameters(vehicle))
    return [{k: mode[k] for k in ("frequency_hz", "damping_ratio", "motion")} for mode in modes]

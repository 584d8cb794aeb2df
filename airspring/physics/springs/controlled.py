"""The controlled air spring: the polytropic bag and reservoir fed and vented through a proportional valve.

The bag of the polytropic two-volume spring (:mod:`airspring.physics.springs.polytropic`,
model.md section 8: bag, surge pipe, reservoir, the article's six design parameters) is
connected by a proportional valve to a supply at the absolute pressure ``p_s``
(``supply_pressure``) and to the atmosphere ``p_atm``. The valve command ``u`` in
``[-1, 1]`` (``valve_command``, the element's input, :attr:`AirSpring.inputs`) opens the
supply side by ``u C`` for ``u > 0`` and the exhaust side by ``-u C`` for ``u < 0``, ``C`` the
valve's full sonic conductance; ``u = 0`` shuts it.

Valve flow, ISO 6358-1:2013 (*Pneumatic fluid power -- Determination of flow-rate
characteristics of components using compressible fluids*): through a conductance ``C``
(m^3/(s Pa)) with the critical pressure ratio ``b``, from ``p_up`` to ``p_dn``,
``r = p_dn / p_up``::

    q_m = C p_up rho_0 sqrt(T_0 / T_up)                                    r <= b (choked)
    q_m = C p_up rho_0 sqrt(T_0 / T_up) sqrt(1 - ((r - b) / (1 - b))^2)    b < r <= 1 (subsonic)

``rho_0 = 1.185 kg/m^3`` and ``T_0 = 293.15 K`` are the standard reference atmosphere of
ISO 8778 (:data:`REFERENCE_DENSITY`, :data:`REFERENCE_TEMPERATURE`); ``T_up = T``, the one gas
temperature of the constants (the polytropic spring's, see "Gas" below). Written, as the
thermodynamic spring's orifice (:mod:`airspring.physics.springs.thermodynamic`), in the
signed difference ``D = p_a - p_b`` across the valve, the drop ``x = 1 - r = |D| / p_up``,
``x_c = 1 - b`` and ``x_e = min(x, x_c)``::

    1 - ((r - b) / (1 - b))^2 = x_e (2 x_c - x_e) / x_c^2
    q_m = C rho_0 sqrt(T_0 / T) sqrt(p_up) sign(D) sqrt(|D|) sqrt(min(x, x_c) / x) sqrt(2 x_c - x_e) / x_c

positive from ``a`` to ``b``, without a cancellation at ``r = 1`` (:func:`valve_mass_flow`).
Its two non-smooth terms are the orifice's: ``sign(D) sqrt(|D|)`` (infinite slope at
``D = 0``, where the direction changes) and the choke's minimum (a jump of curvature at
``r = b``). Their stand-ins are the orifice's (:func:`~airspring.physics.springs.thermodynamic.signed_root`,
:func:`~airspring.physics.springs.thermodynamic.choke_factor`), with the element's ``eps`` a
fraction of ``p_i``: a laminar region ``|D| < eps p_i``, and the choke's smooth minimum of
sharpness 32 (error measured in ``tests/test_controlled_spring.py``; docs/control.md).

Gas. One more state, ``nu`` (``valve_air_mass_ratio``): the air the valve let in, over the
bag's air at rest ``m_b0 = rho_i V_b``, ``nu' = q / m_b0`` with the net valve flow into the
bag ``q = u+ q_m(p_s -> p_b) - u- q_m(p_b -> p_atm)`` (``u+ = max(u, 0)``, ``u- = max(-u, 0)``).
The bag's air takes ``V_b (1 + nu) - A_s x_p`` at the static density, so::

    p_b = p_i ((V_b (1 + nu) - A_s x_p) / (V_b + A_e d))^n

and everything else is the polytropic spring's. Polytropic, not an energy balance, because:
(1) with the valve shut (``nu' = 0``, ``nu = 0``) the element is the polytropic spring
exactly, the design the article identifies; (2) for ``n = gamma`` the law is the adiabatic
energy balance of an open volume, ``p' = gamma (R T_in q - p V') / V``, exactly on venting
(the outflow leaves at the bag's temperature) and on filling when the supply air enters at
the bag's temperature, which holds at rest and so in the linearisation; (3) it needs no
temperature state and no heat-transfer coefficient no source gives for a design. Filling
far from rest it errs by the ratio of the supply's to the bag's temperature in the inflow's
enthalpy (docs/control.md).

Levelling mode (:class:`Levelling`, ``levelling``): the mechanical levelling valve of
railway and truck practice, a lever on the axle that opens the valve in proportion to the
ride-height error, with a dead band. No input: the command is ``u = -tanh(g(e) / B)`` of the
error ``e = d - d_ref`` (``ride_height``, m from rest), with the smooth dead band
``g(e) = e - delta tanh(e / delta)`` (``levelling_dead_band`` ``delta``; ``g ~ e^3 / (3 delta^2)``
inside, ``e - delta sign(e)`` outside) and ``B`` (``levelling_band``) the error beyond the
dead band at which the valve is ``tanh(1) = 76 %`` open: a compressed spring (``e < 0``)
fills, an extended one vents.

Sizing defaults (docs/model.md, the element library; docs/control.md): ``p_s = 10 bar``
absolute (a truck's or coach's air-suspension reservoir, 8-10 bar gauge after its pressure
protection valve), ``C = 1e-8 m^3/(s Pa)`` (1 dm^3/(s bar): a 1/8-inch proportional spool
valve of about 250 l/min ANR nominal flow at 6 bar with a 1 bar drop) and ``b = 0.4`` (the
middle of the 0.3-0.5 that ISO 6358 tests of spool valves give), ``B = 10 mm``,
``delta = 0.5 mm`` (smaller than a mechanical valve's few millimetres so that it levels to
within 1 mm).

The element with its input goes into the quarter car (:func:`airspring.physics.quarter_car.build_quarter_car`
appends ``valve_command`` to the road's inputs); the rig, the full car and the FMUs pass no
inputs yet, and the element refuses to be built there without its command (the levelling
mode, which has none, goes everywhere an element does).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca

from airspring.errors import ParameterError
from airspring.fields import Field
from airspring.physics.springs.base import SpringEquations
from airspring.physics.springs.polytropic import Polytropic, air_spring_expressions
from airspring.physics.springs.thermodynamic import choke_factor, signed_root
from airspring.registry import register_quantity

__all__ = ["Controlled", "Levelling", "FIELDS", "OPTIONS", "REFERENCE_DENSITY", "REFERENCE_TEMPERATURE",
           "valve_mass_flow", "iso6358_mass_flow", "levelling_command"]

#: ISO 8778's standard reference atmosphere (20 degC, 100 kPa, 65 % humidity), ISO 6358's rho_0 (kg/m^3).
REFERENCE_DENSITY = 1.185
#: ISO 8778's reference temperature, ISO 6358's T_0 (K).
REFERENCE_TEMPERATURE = 293.15

#: The element's options: default and allowed open-closed range (low, high, whether low is exclusive).
OPTIONS = {
    "supply_pressure": (1.0e6, (0.0, math.inf, True)),
    "sonic_conductance": (1.0e-8, (0.0, math.inf, True)),
    "critical_pressure_ratio": (0.4, (0.0, 1.0, False)),
    "levelling_band": (0.01, (0.0, math.inf, True)),
    "levelling_dead_band": (5e-4, (0.0, math.inf, True)),
    "ride_height": (0.0, (-math.inf, math.inf, False)),
}

FIELDS = (
    Field("valve_command", "1", "Proportional valve command: > 0 opens the supply side, < 0 the exhaust side",
          symbol="u", minimum=-1.0, maximum=1.0),
    Field("valve_air_mass_ratio", "1", "Air the valve let into the bag, over the bag's air mass at rest",
          symbol="nu"),
    Field("valve_mass_flow", "kg/s", "Net air mass flow of the valve into the bag", symbol="q"),
    Field("supply_pressure", "Pa", "Absolute pressure of the air supply of the valve", symbol="p_s",
          minimum=0.0, exclusive_minimum=True),
    Field("sonic_conductance", "m^3/(s Pa)", "ISO 6358 sonic conductance of the valve fully open", symbol="C",
          minimum=0.0, exclusive_minimum=True),
    Field("critical_pressure_ratio", "1", "ISO 6358 critical pressure ratio of the valve", symbol="b",
          minimum=0.0, maximum=1.0),
)
for _field in FIELDS:
    register_quantity(_field)


def valve_mass_flow(pressure_a: Any, pressure_b: Any, conductance: Any, critical_ratio: float,
                    constants: Mapping[str, Any], eps: Any | None = None, reference_pressure: Any = None) -> Any:
    """ISO 6358 mass flow ``q_m`` (kg/s) through a conductance ``C`` from ``a`` to ``b`` (negative
    the other way; module notes), SX; ``eps`` None for the exact law, else the laminar width
    as a fraction of ``reference_pressure``."""
    difference = pressure_a - pressure_b  # D
    root, size = signed_root(difference, eps, reference_pressure)  # sign(D) sqrt(|D|), |D|
    upstream = (pressure_a + pressure_b + size) / 2  # p_up
    drop = size / upstream  # x = 1 - r
    critical_drop = 1.0 - critical_ratio  # x_c = 1 - b
    factor = choke_factor(drop, critical_drop, eps)  # min(x, x_c) / x
    subsonic = ca.sqrt(ca.fmax(2 * critical_drop - drop * factor, 0)) / critical_drop  # sqrt(2 x_c - x_e) / x_c
    temperature = math.sqrt(REFERENCE_TEMPERATURE / constants["temperature"])  # sqrt(T_0 / T_up)
    return conductance * REFERENCE_DENSITY * temperature * ca.sqrt(upstream) * root * ca.sqrt(factor) * subsonic


def iso6358_mass_flow(upstream: float, downstream: float, conductance: float, critical_ratio: float,
                      temperature: float = REFERENCE_TEMPERATURE) -> float:
    """ISO 6358's law as printed, in floats (for checks): ``q_m`` (kg/s) from ``upstream`` to
    ``downstream`` (Pa absolute, ``upstream >= downstream``)."""
    r = downstream / upstream
    choked = conductance * upstream * REFERENCE_DENSITY * math.sqrt(REFERENCE_TEMPERATURE / temperature)
    return choked if r <= critical_ratio else choked * math.sqrt(1 - ((r - critical_ratio) / (1 - critical_ratio)) ** 2)


def levelling_command(deflection: Any, ride_height: float, band: float, dead_band: float) -> Any:
    """``u = -tanh(g(e) / B)``, ``g(e) = e - delta tanh(e / delta)``, ``e = d - d_ref`` (module notes)."""
    error = deflection - ride_height
    return -ca.tanh((error - dead_band * ca.tanh(error / dead_band)) / band)


class Controlled(Polytropic):
    """The polytropic spring with a proportional supply and exhaust valve (module notes).

    Options (keywords, the defaults of :data:`OPTIONS`): ``supply_pressure`` (Pa absolute),
    ``sonic_conductance`` (m^3/(s Pa)), ``critical_pressure_ratio``; for the levelling mode
    also ``levelling_band``, ``levelling_dead_band`` and ``ride_height`` (m).
    """

    name = "controlled"
    title = "controlled: the polytropic bag and reservoir fed from a supply and vented by a proportional valve"
    source = ("docs/model.md section 8 (the polytropic spring) and ISO 6358-1:2013 (the valve's flow); "
              "docs/control.md")
    states = ("pipe_air_displacement", "pipe_air_velocity", "valve_air_mass_ratio")
    inputs = ("valve_command",)
    outputs = (*Polytropic.outputs, "valve_mass_flow", "valve_command")
    #: Whether the command is the levelling valve's (no input).
    levelling = False

    def __init__(self, constants: Mapping[str, Any] | None = None, *, outside: str = "nan", **options: Any) -> None:
        unknown = sorted(set(options) - set(OPTIONS))
        if unknown:
            raise ParameterError(f"the {self.name} air spring has no option {', '.join(unknown)}; its options are "
                                 f"{', '.join(OPTIONS)}")
        self.options: dict[str, float] = {}
        for key, (default, (low, high, open_low)) in OPTIONS.items():
            value = options.get(key, default)
            number = float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan
            inside = math.isfinite(number) and (number > low if open_low else number >= low) and number < high
            if key == "critical_pressure_ratio":
                inside = math.isfinite(number) and 0.0 <= number < 1.0
            if not inside:
                bracket = "(" if open_low else "["
                raise ParameterError(f"{self.name} air spring: {key} must be within {bracket}{low:g}, {high:g}); "
                                     f"got {value!r}")
            self.options[key] = number
        super().__init__(constants, outside=outside)

    def relaxed(self) -> Controlled:
        return type(self)(self.constants, outside="rest", **self.options)

    def _options(self) -> tuple:
        return (self.outside, tuple(sorted(self.options.items())))

    def command(self, deflection: Any, inputs: Mapping[str, Any] | None) -> Any:
        """The valve command ``u``: the input (clipped to [-1, 1]), or the levelling valve's."""
        if self.levelling:
            o = self.options
            return levelling_command(deflection, o["ride_height"], o["levelling_band"], o["levelling_dead_band"])
        if inputs is None or "valve_command" not in inputs:
            raise ParameterError(f"the {self.name} air spring needs its input valve_command; only the quarter car "
                                 "passes element inputs (the levelling element needs none)")
        return ca.fmin(ca.fmax(inputs["valve_command"], -1.0), 1.0)

    def equations(self, deflection: Any, deflection_rate: Any, state: Mapping[str, Any],
                  parameters: Mapping[str, Any], eps: Any | None, inputs: Mapping[str, Any] | None = None
                  ) -> SpringEquations:
        added = state["valve_air_mass_ratio"]  # nu
        spring = air_spring_expressions(deflection, state["pipe_air_displacement"], state["pipe_air_velocity"],
                                        parameters, self.constants, eps, outside=self.outside, added_air=added)
        command = self.command(deflection, inputs)
        o = self.options
        bag, p_i = spring["bag_pressure"], parameters["initial_pressure"]
        full = o["sonic_conductance"]  # C
        b = o["critical_pressure_ratio"]
        fill = valve_mass_flow(o["supply_pressure"], bag, full, b, self.constants, eps, p_i)  # p_s -> p_b
        vent = valve_mass_flow(bag, self.constants["atmospheric_pressure"], full, b, self.constants, eps, p_i)
        flow = ca.fmax(command, 0) * fill - ca.fmax(-command, 0) * vent  # q = u+ q_fill - u- q_vent
        rest_mass = p_i / (self.constants["gas_constant"] * self.constants["temperature"]) * spring["V_b"]  # m_b0
        outputs = {**spring, "valve_mass_flow": flow, "valve_command": command}
        return SpringEquations(spring["air_spring_force"],
                               (state["pipe_air_velocity"], spring["pipe_air_acceleration"], flow / rest_mass),
                               {n: outputs[n] for n in self.outputs})

    def rest_state(self, deflection: Any, parameters: Mapping[str, Any]) -> list[Any]:
        """The polytropic spring's rest, no air let in: ``nu = 0``."""
        return [*super().rest_state(deflection, parameters), 0.0 * deflection]

    def __repr__(self) -> str:
        return f"{type(self).__name__}({', '.join(f'{k}={v:g}' for k, v in self.options.items())})"


class Levelling(Controlled):
    """The controlled spring under a mechanical levelling valve (module notes): no input."""

    name = "levelling"
    title = "levelling: the controlled spring under a mechanical levelling valve with a dead band"
    inputs = ()
    levelling = True

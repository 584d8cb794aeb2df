"""A thermodynamic air spring: a shaped bag, a reservoir and a compressible orifice flow.

After Docquier, Fisette and Jeanmart, "Multiphysic modelling of railway vehicles
equipped with pneumatic suspensions" (Vehicle System Dynamics 45:6, 2007) and
Quaglia and Sorli, "Air suspension dimensionless analysis and design procedure"
(Vehicle System Dynamics 35:6, 2001). The polytropic spring
(:mod:`airspring.physics.springs.polytropic`) moves the air through a pipe whose
air column has inertia; here the two gas volumes are joined by an orifice whose
mass flow follows the compressible nozzle law, and the bag's effective area
changes with the stroke.

Geometry. With the deflection ``d`` (m, extension positive), the effective area
at rest ``A_e = pi D_b^2 / 4`` and its fall with extension ``a = -dA_e/dd``
(``effective_area_slope``)::

    A_e(d) = A_e - a d                     effective area
    V_b(d) = V_b + A_e d - a d^2 / 2       bag volume, the integral of A_e(d) (V_b = A_e h_b at rest)

Gas. Each volume holds a mass of air, polytropic in its density (the same
temperature ``T`` in the gas law of both, as the article's density
``rho_i = p_i / (R T)``)::

    p = p_i (rho / rho_i)^n,   rho = m / V

One state, the air mass moved from the bag to the reservoir as a fraction of the
bag's air at rest, ``mu = m_moved / m_b0`` (``transferred_air_mass_ratio``,
dimensionless, of order 1e-2); ``m_b0 = rho_i V_b``. The reservoir gains what
the bag loses, so the total mass is conserved by construction::

    m_b = m_b0 (1 - mu),  m_r = rho_i V_r + m_b0 mu
    p_b = p_i (V_b (1 - mu) / V_b(d))^n,   p_r = p_i (1 + V_b mu / V_r)^n
    mu' = q / m_b0

Orifice. ``q`` (kg/s, positive from bag to reservoir) through an orifice of
diameter ``d_o`` (``orifice_diameter``), ``A_o = pi d_o^2 / 4``, by the
isentropic nozzle law of an ideal gas, from the larger pressure ``p_up`` to the
smaller ``p_dn``, ``r = p_dn / p_up``::

    q = C_d A_o p_up sqrt(2 gamma / ((gamma - 1) R T)) psi(max(r, r_c))
    psi(r) = sqrt(r^(2 / gamma) - r^((gamma + 1) / gamma))
    r_c = (2 / (gamma + 1))^(gamma / (gamma - 1))                critical ratio, 0.5283

below ``r_c`` the flow is choked (sonic in the throat) and no longer depends on
the downstream pressure. ``gamma = 1.4`` (:data:`GAMMA`, air) and the discharge
coefficient ``C_d = 0.7`` (:data:`DISCHARGE_COEFFICIENT`, a sharp-edged orifice;
neither source fixes one for a general design) are constants of the model.

Written for the smooth stand-ins. For ``gamma = 7/5`` and ``s = r^(1/7)``,
``psi^2 = s^10 - s^12 = s^10 (1 - s^2)`` and ``1 - r = 1 - s^7``, so with
``x = 1 - r = |p_b - p_r| / p_up`` (the relative pressure drop)::

    psi(r) = s^5 sqrt((1 + s) / (1 + s + ... + s^6)) sqrt(x)
    q      = C_d A_o sqrt(2 gamma / ((gamma - 1) R T)) sqrt(p_up) s^5 sqrt((1 + s) / (1 + ... + s^6))
             * sign(p_b - p_r) sqrt(|p_b - p_r|)

without a cancellation at ``r = 1``, where it is Bernoulli's ``C_d A_o sqrt(2 rho_up |p_b - p_r|)``.
The choke replaces ``x`` by ``min(x, x_c)``, ``x_c = 1 - r_c``. Two terms are not
smooth: ``sign(D) sqrt(|D|)`` of the difference ``D = p_b - p_r`` (infinite slope
at ``D = 0``) and the choke's minimum (``psi`` has its maximum at ``r_c``, so the
flow has a continuous slope there and a jump in its curvature). Their stand-ins,
with the element's ``eps`` as a fraction of the initial pressure,
``delta = eps p_i`` (Pa)::

    sign(D) sqrt(|D|)  ~  D (D^2 + delta^2)^(-1/4)       a laminar region |D| < delta: q ~ D
    |D|                ~  sqrt(D^2 + delta^2) - delta     in p_up = (p_b + p_r + |D|) / 2 and x = |D| / p_up
    min(x, x_c)        ~  x x_c / (x^m + x_c^m)^(1/m)     m = 32 (:data:`CHOKE_SHARPNESS`)

all infinitely differentiable; the last never exceeds ``min(x, x_c)`` and is
exact to 1e-13 relative below ``x = 0.2``. ``eps = None`` (``smoothing =
"exact"``) takes the exact law. Its slope is infinite at ``D = 0``, and
``sign(D) sqrt(|D|)`` differentiated there is NaN (``0 * inf``); so that CVODES's
Newton matrix stays finite it is written ``sign(D) |D| / sqrt(max(|D|, 1e-300 Pa))``
(:data:`_EXACT_FLOOR`): the same numbers above 1e-300 Pa, a derivative ``0`` at
``D = 0`` exactly and ``1 / (2 sqrt(|D|))`` elsewhere. Measured by
``tests/test_thermodynamic.py``: see ``docs/model.md, the element library``.

Force, dynamic part (positive when extended; the static ``(p_i - p_atm) A_e`` is
carried at rest, :meth:`Thermodynamic.static_force`)::

    F_a = -[(p_b - p_atm) A_e(d) - (p_i - p_atm) A_e]

Stiffness limits at rest (small strokes, ``dV_b/dd = A_e`` and ``dA_e(d)/dd = -a``)::

    dF_a/dd = -A_e dp_b/dd + (p_i - p_atm) a
    slow (one pressure in V_b + V_r):  dp_b/dd = -n p_i A_e / (V_b + V_r)  ->  K_0 = n p_i A_e^2 / (V_b + V_r) + (p_i - p_atm) a
    fast (reservoir cut off):          dp_b/dd = -n p_i A_e / V_b          ->  K_inf = n p_i A_e^2 / V_b + (p_i - p_atm) a

Where it is defined: a positive bag volume and a positive effective area; the
outputs ``bag_volume_ratio = V_b(d) / V_b`` and ``effective_area_ratio =
A_e(d) / A_e`` are the :attr:`~Thermodynamic.domain` (pressures NaN outside,
``p_i`` in the relaxed copy). The masses cannot run out: the orifice's flow
stops when the pressures meet.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import casadi as ca

from airspring.fields import Field
from airspring.physics.springs.bag import BagAndReservoir
from airspring.physics.springs.base import OUTSIDE, GasSpring, SpringEquations
from airspring.registry import register_quantity

__all__ = ["Thermodynamic", "FIELDS", "GAMMA", "DISCHARGE_COEFFICIENT", "CRITICAL_RATIO", "CHOKE_SHARPNESS",
           "orifice_mass_flow", "spring_expressions", "signed_root", "choke_factor"]

#: Ratio of the specific heats of air (the factorisation of the module notes is for 7/5).
GAMMA = 1.4
#: Discharge coefficient of the orifice (a sharp-edged orifice; an assumption, stated).
DISCHARGE_COEFFICIENT = 0.7
#: The critical pressure ratio ``(2 / (gamma + 1))^(gamma / (gamma - 1))``: choked below.
CRITICAL_RATIO = (2 / (GAMMA + 1)) ** (GAMMA / (GAMMA - 1))
#: Exponent ``m`` of the smooth minimum at the choke, ``x x_c / (x^m + x_c^m)^(1/m)`` (even).
CHOKE_SHARPNESS = 32
#: The exact law's derivative is taken at ``|p_b - p_r|`` at least this (Pa): finite, no value changed.
_EXACT_FLOOR = 1e-300

#: The element's new quantities (registered at import; the lead moves them into airspring/registry.py).
FIELDS = (
    Field("orifice_diameter", "m", "Diameter of the orifice joining the bag to the reservoir", symbol="d_o",
          minimum=0.0, exclusive_minimum=True, maximum=1.0, box=(1e-3, 0.03)),
    Field("transferred_air_mass_ratio", "1",
          "Air mass moved through the orifice from the bag to the reservoir, over the bag's air mass at rest",
          symbol="mu"),
    Field("orifice_mass_flow", "kg/s", "Mass flow of air through the orifice, positive from the bag to the reservoir",
          symbol="q"),
    Field("effective_area_ratio", "1",
          "Effective area of the bag over its rest value, (A_e - a d) / A_e; the model needs it > 0",
          symbol="A_e(d) / A_e"),
)
for _field in FIELDS:
    register_quantity(_field)

#: The outputs that must stay positive for the model to be defined, with what each one is.
DOMAIN = MappingProxyType({
    "bag_volume_ratio": "bag volume (V_b + A_e d - a d^2 / 2) / V_b",
    "effective_area_ratio": "effective area (A_e - a d) / A_e",
})
_X_CRITICAL = 1 - CRITICAL_RATIO


def _flow_constant(constants: Mapping[str, Any]) -> Any:
    """``sqrt(2 gamma / ((gamma - 1) R T))`` (s/m)."""
    return ca.sqrt(2 * GAMMA / ((GAMMA - 1) * constants["gas_constant"] * constants["temperature"]))


def signed_root(difference: Any, eps: Any | None, reference_pressure: Any) -> tuple[Any, Any]:
    """``sign(D) sqrt(|D|)`` and ``|D|`` of a pressure difference ``D`` (Pa), exact (``eps`` None) or
    their smooth stand-ins of the module notes, ``D (D^2 + delta^2)^(-1/4)`` and
    ``sqrt(D^2 + delta^2) - delta`` with ``delta = eps * reference_pressure`` (SX). Shared by
    every compressible flow law of the elements (this orifice, the controlled spring's valve)."""
    if eps is None:
        size = ca.fabs(difference)
        # sign(D) sqrt(|D|), written |D| / sqrt(|D|) so that its derivative is finite (module notes)
        return ca.sign(difference) * size / ca.sqrt(ca.fmax(size, _EXACT_FLOOR)), size
    width = eps * reference_pressure  # delta (Pa)
    return difference * (difference**2 + width**2) ** (-0.25), ca.sqrt(difference**2 + width**2) - width


def choke_factor(drop: Any, critical_drop: Any, eps: Any | None) -> Any:
    """``min(x, x_c) / x`` of the relative pressure drop ``x = 1 - r`` and the drop ``x_c`` at which the
    flow chokes, exact (``eps`` None) or the smooth minimum ``x_c / (x^m + x_c^m)^(1/m)``,
    ``m`` = :data:`CHOKE_SHARPNESS` (SX; module notes)."""
    if eps is None:
        return critical_drop / ca.fmax(drop, critical_drop)
    m = CHOKE_SHARPNESS
    return critical_drop / (drop**m + critical_drop**m) ** (1.0 / m)


def orifice_mass_flow(bag_pressure: Any, reservoir_pressure: Any, area: Any, constants: Mapping[str, Any],
                      eps: Any | None = None, reference_pressure: Any = None) -> Any:
    """The orifice's mass flow ``q`` (kg/s, positive from bag to reservoir; module notes), SX.

    ``area`` ``A_o`` (m^2); ``eps`` None for the exact law, else the width of the laminar
    region as a fraction of ``reference_pressure`` (the element's ``p_i``).
    """
    difference = bag_pressure - reservoir_pressure  # D = p_b - p_r
    root, size = signed_root(difference, eps, reference_pressure)
    upstream = (bag_pressure + reservoir_pressure + size) / 2  # p_up
    drop = size / upstream  # x = 1 - r
    factor = choke_factor(drop, _X_CRITICAL, eps)  # min(x, x_c) / x
    s = (1 - drop * factor) ** (1.0 / 7)  # s = r_e^(1/7)
    series = 1 + s * (1 + s * (1 + s * (1 + s * (1 + s * (1 + s)))))  # 1 + s + ... + s^6
    shape = s**5 * ca.sqrt((1 + s) / series)
    return (DISCHARGE_COEFFICIENT * area * _flow_constant(constants) * ca.sqrt(upstream) * shape * ca.sqrt(factor)
            * root)


def spring_expressions(deflection: Any, transferred: Any, design: Mapping[str, Any], constants: Mapping[str, Any],
                       eps: Any | None = None, *, outside: str = "nan") -> dict[str, Any]:
    """Geometry, pressures, flow, rate and force of the module notes as SX.

    ``transferred`` is ``mu``; ``outside`` the pressure ratios outside the domain,
    ``"nan"`` or ``"rest"`` (1: the relaxed copy).
    """
    p_i = design["initial_pressure"]
    n = constants["polytropic_index"]
    p_atm = constants["atmospheric_pressure"]
    rest_area = math.pi * design["bag_diameter"] ** 2 / 4  # A_e
    rest_volume = rest_area * design["bag_height"]  # V_b
    reservoir = design["reservoir_volume"]  # V_r
    slope = design["effective_area_slope"]  # a
    area = rest_area - slope * deflection  # A_e(d)
    volume = rest_volume + rest_area * deflection - slope * deflection**2 / 2  # V_b(d)
    defined = ca.logic_and(volume > 0, area > 0)
    fallback = ca.SX(OUTSIDE[outside])
    bag_density = rest_volume * (1 - transferred) / volume  # rho_b / rho_i
    reservoir_density = 1 + rest_volume * transferred / reservoir  # rho_r / rho_i
    bag_pressure = p_i * ca.if_else(defined, ca.fmax(bag_density, 0) ** n, fallback)
    reservoir_pressure = p_i * ca.if_else(defined, ca.fmax(reservoir_density, 0) ** n, fallback)
    flow = orifice_mass_flow(bag_pressure, reservoir_pressure, math.pi * design["orifice_diameter"] ** 2 / 4,
                             constants, eps, p_i)
    rest_mass = p_i / (constants["gas_constant"] * constants["temperature"]) * rest_volume  # m_b0
    return {
        "air_spring_force": -((bag_pressure - p_atm) * area - (p_i - p_atm) * rest_area),
        "transferred_air_mass_rate": flow / rest_mass,
        "bag_pressure": bag_pressure,
        "reservoir_pressure": reservoir_pressure,
        "bag_volume_ratio": volume / rest_volume,
        "effective_area_ratio": area / rest_area,
        "orifice_mass_flow": flow,
        "bag_volume": volume,
        "effective_area": area,
    }


class Thermodynamic(GasSpring):
    """The thermodynamic air spring (module notes): shaped bag, reservoir, compressible orifice flow.

    ``outside="rest"`` builds the relaxed copy (:meth:`relaxed`).
    """

    name = "thermodynamic"
    # the article's initial guesses (problems/paper.toml) with a 5 mm orifice and a slight area slope: the
    # box's middle (2.6 bar in a 0.1 m bag) is so soft that a 10 cm road empties the bag
    start_design = MappingProxyType({"initial_pressure": 5e5, "bag_diameter": 0.15, "bag_height": 0.3,
                                     "reservoir_volume": 0.05, "orifice_diameter": 5e-3, "effective_area_slope": 0.02})
    title = "thermodynamic: shaped bag and reservoir, polytropic gas, compressible (choking) orifice flow"
    source = ("Docquier, Fisette and Jeanmart, Vehicle System Dynamics 45:6 (2007); Quaglia and Sorli, "
              "Vehicle System Dynamics 35:6 (2001)")
    design_parameters = ("initial_pressure", "bag_diameter", "bag_height", "reservoir_volume", "orifice_diameter",
                         "effective_area_slope")
    parameters = design_parameters
    states = ("transferred_air_mass_ratio",)
    outputs = ("bag_pressure", "reservoir_pressure", "bag_volume_ratio", "effective_area_ratio", "orifice_mass_flow")
    domain = DOMAIN
    static_force_text = "(p_i - p_atm) A_e"


    def equations(self, deflection: Any, deflection_rate: Any, state: Mapping[str, Any],
                  parameters: Mapping[str, Any], eps: Any | None) -> SpringEquations:
        spring = spring_expressions(deflection, state["transferred_air_mass_ratio"], parameters, self.constants, eps,
                                    outside=self.outside)
        return SpringEquations(spring["air_spring_force"], (spring["transferred_air_mass_rate"],),
                               {n: spring[n] for n in self.outputs})

    def rest_state(self, deflection: Any, parameters: Mapping[str, Any]) -> list[Any]:
        """Both densities equal at ``d_0``: the bag keeps ``m V_b(d_0) / (V_b(d_0) + V_r)`` of the
        total ``m``, so ``mu = 1 - (V_b + V_r) V_b(d_0) / (V_b (V_b(d_0) + V_r))``."""
        rest_area = math.pi * parameters["bag_diameter"] ** 2 / 4
        rest_volume = rest_area * parameters["bag_height"]
        reservoir = parameters["reservoir_volume"]
        volume = rest_volume + rest_area * deflection - parameters["effective_area_slope"] * deflection**2 / 2
        return [1 - (rest_volume + reservoir) * volume / (rest_volume * (volume + reservoir))]

    def static_force(self, design: Mapping[str, Any]) -> Any:
        """``(p_i - p_atm) A_e`` (N): what the bag carries at rest (numbers or symbols)."""
        bag_area = math.pi * design["bag_diameter"] ** 2 / 4
        return (design["initial_pressure"] - self.constants["atmospheric_pressure"]) * bag_area

    def carrying_design(self, design: Mapping[str, float], sprung_mass: float, lower: Mapping[str, float],
                        upper: Mapping[str, float]) -> dict[str, float]:
        """The pressure set from the bag area, or where it leaves the box the bag diameter from the
        bounding pressure (the same static force as the article's bag:
        :meth:`airspring.physics.springs.bag.BagAndReservoir.carrying_design`)."""
        return BagAndReservoir.carrying_design(self, design, sprung_mass, lower, upper)

    def static_stiffness_limits(self, design: Mapping[str, Any]) -> dict[str, Any]:
        """``K_0`` and ``K_inf`` of the module notes (N/m): slow strokes and the reservoir cut off."""
        n, p_atm = self.constants["polytropic_index"], self.constants["atmospheric_pressure"]
        p_i, a = design["initial_pressure"], design["effective_area_slope"]
        area = math.pi * design["bag_diameter"] ** 2 / 4
        volume = area * design["bag_height"]
        shape = (p_i - p_atm) * a
        return {"slow": n * p_i * area**2 / (volume + design["reservoir_volume"]) + shape,
                "fast": n * p_i * area**2 / volume + shape}






"""The polytropic two-volume air spring (model.md section 8).

GENSYS (:mod:`airspring.physics.springs.gensys`) is the small-stroke
linearisation of this model: the bag and the reservoir are two gas volumes,
each following a polytropic law, joined by the surge pipe, whose air column has
inertia and a turbulent loss. With the deflection ``d`` (extension positive)
and ``x_p`` the displacement of the pipe's air column from bag to reservoir (so
``A_s x_p`` is the volume of air, at the static density ``rho = p_i / (R T)``,
moved out of the bag)::

    V_b(d) = V_b + A_e d                                  bag volume (V_b = A_e h_b at rest)
    p_b = p_i ((V_b - A_s x_p) / (V_b + A_e d))^n         bag pressure, absolute
    p_r = p_i ((V_r + A_s x_p) / V_r)^n                   reservoir pressure, absolute
    rho l_s x_p'' = (p_b - p_r) - (rho K_tot / 2) |x_p'|^beta sign(x_p')
    F_a = -(p_b - p_i) A_e                                force, dynamic part

``A_e, V_b, A_s, rho, K_tot`` and the lever ``k`` are those of
:mod:`airspring.physics.springs.bag`. States ``x_p, x_p'``
(``pipe_air_displacement``, ``pipe_air_velocity``); the parameters are the
design itself (the model sees more of it than the four GENSYS coefficients).
The static force ``(p_i - p_atm) A_e`` is taken as balanced (a levelling valve
sets the ride height): displacements are from equilibrium.

Relation to GENSYS. With ``w = -x_p / k`` the linearisation about rest is the
GENSYS spring exactly: ``F_a ~ n p_i A_e (A_e d + A_s x_p) / V_b = (C_z1 + C_z2) d - C_z2 w``
and ``M w'' = C_z2 (d - w) - b_z |w'|^beta sign(w')``; the loss maps exactly at any
speed, since ``sgnpow(-k w') = -k^beta sgnpow(w')``. The smooth stand-in of the
loss (:mod:`airspring.physics.smooth`) has the width ``k eps`` on the pipe-air
velocity, i.e. ``eps`` on the deflection-equivalent velocity ``w'``, so that
``eps`` (m/s) means what it means in the GENSYS spring and both smooth springs
also linearise alike (``sgnpow_smooth(k u, beta, k eps) = k^beta sgnpow_smooth(u, beta, eps)``).

Where it is defined. The model needs three positive volumes: the bag's
``V_b + A_e d`` (the bag bottoms out at ``d = -h_b``), and the volumes the bag's
and the reservoir's air would take at the static density, ``V_b - A_s x_p`` and
``V_r + A_s x_p`` (the pipe's air column cannot carry out more air than there is).
Outside, the pressures are NaN (not a power of a negative number, which would be
a number for ``n = 1``), so an integrator fails instead of returning numbers;
the outputs ``bag_volume_ratio = (V_b + A_e d) / V_b``, ``bag_mass_ratio =
(V_b - A_s x_p) / V_b`` and ``reservoir_mass_ratio = (V_r + A_s x_p) / V_r``
are the element's :attr:`~Polytropic.domain`, which the simulation checks
(:mod:`airspring.analysis.domain`).

Identifiability. This model, divided through by ``p_i`` and with the bag-side
coordinate ``y = A_s x_p / A_e``, reads::

    F_a = -(p_i A_e) [((h_b - y) / (h_b + d))^n - 1]
    (l_s A_e / A_s) y'' / (R T) = ((h_b - y) / (h_b + d))^n - (1 + y / (V_r / A_e))^n
                                  - (K_tot (A_e / A_s)^beta / (2 R T)) sgnpow(y', beta)

so it depends on the design through the five invariants ``h_b``, ``V_r / A_e``,
``p_i A_e``, ``l_s A_e / A_s`` and ``K_tot (A_e / A_s)^beta``: one more than
GENSYS, because the bag height ``h_b`` (the stroke scale of the nonlinearity
``d / h_b``) now shows on its own. The one free direction left scales the bag
area, the reservoir volume and ``1 / p_i`` together (with the pipe adjusted to
keep the last two invariants). Measured (``tests/test_polytropic.py``): the
sensitivity of the body displacement to the six scaled design coordinates on 4 s
of the 100 mm square road, at the article's identified design, has rank 5 at a
singular-value threshold of 1e-6 of the largest (singular values over the
largest 1, 0.26, 0.21, 0.045, 4.8e-3 and 1e-11, the last at the integrator's
noise), against rank 4 for GENSYS on the same road. The fifth direction is weak:
an identification with this model can in principle tell the bag height apart,
but only from large strokes.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import casadi as ca

from airspring.physics.quarter_car import build_quarter_car
from airspring.physics.smooth import sgnpow
from airspring.physics.springs.bag import BagAndReservoir, coefficient_expressions
from airspring.physics.springs.base import OUTSIDE, GasSpring, SpringEquations

__all__ = ["Polytropic", "VOLUME_RATIOS", "air_spring_expressions", "build_polytropic_quarter_car"]

#: The outputs that must stay positive for the model to be defined, with what each one is.
VOLUME_RATIOS = MappingProxyType({
    "bag_volume_ratio": "bag volume (V_b + A_e d) / V_b",
    "bag_mass_ratio": "bag air (V_b - A_s x_p) / V_b",
    "reservoir_mass_ratio": "reservoir air (V_r + A_s x_p) / V_r",
})


def _defined_power(ratio: Any, exponent: float, defined: Any, outside: float) -> Any:
    """``ratio^exponent`` where ``defined``, ``outside`` elsewhere (SX)."""
    return ca.if_else(defined, ca.fmax(ratio, 0) ** exponent, ca.SX(outside))


def air_spring_expressions(deflection: Any, pipe_air_displacement: Any, pipe_air_velocity: Any,
                           design: Mapping[str, Any], constants: Mapping[str, float], eps: Any | None = None, *,
                           outside: str = "nan", added_air: Any = None) -> dict[str, Any]:
    """The polytropic spring's pressures, force and pipe equation (module notes) as SX.

    ``deflection`` ``d`` (m), ``pipe_air_displacement`` ``x_p`` (m) and
    ``pipe_air_velocity`` ``x_p'`` (m/s); ``design`` the six design parameters;
    ``eps`` the smoothing width (m/s of the deflection-equivalent velocity
    ``w' = -x_p' / k``), None for the exact loss; ``outside`` the pressures outside
    the domain: ``"nan"``, or ``"rest"`` (``p_i``: no force, only for locating where
    a trajectory leaves the domain); ``added_air`` the air a valve has let into the bag, as a
    fraction ``nu`` of the bag's air at rest (the controlled spring,
    :mod:`airspring.physics.springs.controlled`): the bag's air then takes ``V_b (1 + nu) - A_s x_p``
    at the static density. None (the passive spring) adds no term.

    Returns ``bag_volume`` ``V_b + A_e d``, ``bag_air_volume`` ``V_b - A_s x_p``,
    ``reservoir_air_volume`` ``V_r + A_s x_p`` (m^3), the three ratios of
    :data:`VOLUME_RATIOS`, ``defined``, ``bag_pressure`` ``p_b`` and
    ``reservoir_pressure`` ``p_r`` (Pa absolute), ``air_spring_force`` (N),
    ``pipe_loss`` (Pa), ``pipe_air_acceleration`` ``x_p''`` (m/s^2),
    ``internal_displacement`` ``w = -x_p / k`` (m) and the geometry ``A_e, V_b,
    A_s, V_r, rho, K_tot, k``.
    """
    geometry = coefficient_expressions(design, constants)
    p_i = design["initial_pressure"]
    n = constants["polytropic_index"]
    beta = constants["flow_exponent"]
    bag_area, rest_bag_volume, pipe_area = geometry["A_e"], geometry["V_b"], geometry["A_s"]  # A_e, V_b, A_s
    reservoir_volume = design["reservoir_volume"]  # V_r
    density, loss, lever = geometry["rho"], geometry["K_tot"], geometry["k"]  # rho, K_tot, k
    bag_volume = rest_bag_volume + bag_area * deflection  # V_b(d) = V_b + A_e d
    bag_air_volume = rest_bag_volume - pipe_area * pipe_air_displacement  # V_b - A_s x_p
    if added_air is not None:
        bag_air_volume = bag_air_volume + rest_bag_volume * added_air  # V_b (1 + nu) - A_s x_p
    reservoir_air_volume = reservoir_volume + pipe_area * pipe_air_displacement  # V_r + A_s x_p
    defined = ca.logic_and(ca.logic_and(bag_volume > 0, bag_air_volume > 0), reservoir_air_volume > 0)
    fallback = OUTSIDE[outside]
    bag_pressure = p_i * _defined_power(bag_air_volume / bag_volume, n, defined, fallback)  # p_b
    reservoir_pressure = p_i * _defined_power(reservoir_air_volume / reservoir_volume, n, defined, fallback)  # p_r
    width = None if eps is None else lever * eps  # k eps on x_p' is eps on w'
    pipe_loss = density * loss / 2 * sgnpow(pipe_air_velocity, beta, width)  # (rho K_tot / 2) sgnpow(x_p', beta)
    pipe_air_acceleration = (bag_pressure - reservoir_pressure - pipe_loss) / (density * design["pipe_length"])
    return {
        "bag_volume": bag_volume,
        "bag_air_volume": bag_air_volume,
        "reservoir_air_volume": reservoir_air_volume,
        "bag_volume_ratio": bag_volume / rest_bag_volume,
        "bag_mass_ratio": bag_air_volume / rest_bag_volume,
        "reservoir_mass_ratio": reservoir_air_volume / reservoir_volume,
        "defined": defined,
        "bag_pressure": bag_pressure,
        "reservoir_pressure": reservoir_pressure,
        "air_spring_force": -(bag_pressure - p_i) * bag_area,
        "pipe_loss": pipe_loss,
        "pipe_air_acceleration": pipe_air_acceleration,
        "internal_displacement": -pipe_air_displacement / lever,
        "A_e": bag_area,
        "V_b": rest_bag_volume,
        "A_s": pipe_area,
        "V_r": reservoir_volume,
        "rho": density,
        "K_tot": loss,
        "k": lever,
    }


class Polytropic(GasSpring, BagAndReservoir):
    """The polytropic two-volume air spring (module notes).

    ``outside="rest"`` builds the relaxed copy (:meth:`relaxed`): pressures ``p_i``
    outside the domain instead of NaN.
    """

    name = "polytropic"
    title = "polytropic two-volume: bag and reservoir gas, surge pipe with the air column's inertia and loss"
    source = "docs/model.md section 8 (the GENSYS spring's physical model, exact at large strokes)"
    states = ("pipe_air_displacement", "pipe_air_velocity")
    outputs = ("internal_displacement", "bag_volume_ratio", "bag_mass_ratio", "reservoir_mass_ratio", "bag_pressure",
               "reservoir_pressure")
    domain = VOLUME_RATIOS
    invariant_formulas = ("h_b", "V_r / A_e", "p_i A_e", "l_s A_e / A_s", "K_tot (A_e / A_s)^beta")
    response_note = (
        "Identified with the polytropic model: its response sees the design through five combinations "
        "(h_b, V_r / A_e, p_i A_e, l_s A_e / A_s, K_tot (A_e / A_s)^beta), one more than GENSYS's four "
        "coefficients, so one design direction is left free (docs/model.md, section 8; the bag height shows "
        "only at large strokes). The GENSYS coefficients above are those of the design, for comparison."
    )


    def equations(self, deflection: Any, deflection_rate: Any, state: Mapping[str, Any],
                  parameters: Mapping[str, Any], eps: Any | None) -> SpringEquations:
        spring = air_spring_expressions(deflection, state["pipe_air_displacement"], state["pipe_air_velocity"],
                                        parameters, self.constants, eps, outside=self.outside)
        return SpringEquations(spring["air_spring_force"], (state["pipe_air_velocity"], spring["pipe_air_acceleration"]),
                               {n: spring[n] for n in self.outputs})

    def loss_velocity(self, state: Mapping[str, Any], parameters: Mapping[str, Any]) -> Any:
        """``w' = -x_p' / k``: the width ``eps`` applies to the deflection-equivalent velocity (module notes)."""
        return -state["pipe_air_velocity"] / self.geometry(parameters)["k"]

    def rest_state(self, deflection: Any, parameters: Mapping[str, Any]) -> list[Any]:
        """Bag and reservoir at one pressure, ``p_b = p_r``:
        ``x_p = -V_r A_e d_0 / (A_s (V_r + V_b + A_e d_0))``, ``x_p' = 0``."""
        geometry = self.geometry(parameters)
        area, volume, pipe, reservoir = geometry["A_e"], geometry["V_b"], geometry["A_s"], geometry["V_r"]
        return [-reservoir * area * deflection / (pipe * (reservoir + volume + area * deflection)), 0.0 * deflection]

    def invariants(self, design: Mapping[str, Any]) -> dict[str, Any]:
        """The five combinations of the module notes: ``h_b``, ``V_r / A_e``, ``p_i A_e``,
        ``l_s A_e / A_s`` and ``K_tot (A_e / A_s)^beta``."""
        geometry = self.geometry(design)
        area, pipe = geometry["A_e"], geometry["A_s"]
        return {"bag_height": design["bag_height"], "reservoir_height": design["reservoir_volume"] / area,
                "bag_force": design["initial_pressure"] * area, "pipe_inertance": design["pipe_length"] * area / pipe,
                "scaled_pipe_loss": geometry["K_tot"] * (area / pipe) ** self.beta}






def build_polytropic_quarter_car(constants: Mapping[str, float] | None = None, *, smoothing: str = "exact",
                                 eps: float = 1e-3) -> Any:
    """The quarter car on the polytropic spring (:func:`airspring.physics.quarter_car.build_quarter_car`).

    Examples
    --------
    >>> build_polytropic_quarter_car().states[-2:]
    ('pipe_air_displacement', 'pipe_air_velocity')
    """
    return build_quarter_car(Polytropic(constants), smoothing=smoothing, eps=eps)

"""The polytropic two-volume air spring and its quarter car (model.md section 8).

GENSYS (:mod:`airspring.physics.gensys`) is the small-stroke linearisation of this
model: the bag and the reservoir are two gas volumes, each following a polytropic
law, joined by the surge pipe, whose air column has inertia and a turbulent loss.
With the deflection ``d = z_s - z_u`` (extension positive) and ``x_p`` the
displacement of the pipe's air column from bag to reservoir (so ``A_s x_p`` is the
volume of air, at the static density ``rho = p_i / (R T)``, moved out of the bag)::

    V_b(d) = V_b + A_e d                                  bag volume (V_b = A_e h_b at rest)
    p_b = p_i ((V_b - A_s x_p) / (V_b + A_e d))^n         bag pressure, absolute
    p_r = p_i ((V_r + A_s x_p) / V_r)^n                   reservoir pressure, absolute
    rho l_s x_p'' = (p_b - p_r) - (rho K_tot / 2) |x_p'|^beta sign(x_p')
    F_a = -(p_b - p_i) A_e                                air-spring force, dynamic part
    m_s z_s'' = -F_a
    m_u z_u'' =  F_a - F_t                                (F_t as in the passive car)

``A_e, V_b, A_s, rho, K_tot`` and the lever ``k = (A_e / A_s) V_r / (V_b + V_r)``
are those of model.md section 2 (:func:`airspring.physics.gensys.coefficient_expressions`).
States ``x = [z_s, z_u, x_p, v_s, v_u, v_p]`` (``v_p = x_p'``), named
``body_displacement, wheel_displacement, pipe_air_displacement, body_velocity,
wheel_velocity, pipe_air_velocity``; inputs and parameters as the GENSYS car's
*design* parametrisation (road displacement and rate; the six design parameters,
then the vehicle's). The static force ``(p_i - p_atm) A_e`` is taken as balanced
(a levelling valve sets the ride height): displacements are from equilibrium.

Relation to GENSYS. With ``w = -x_p / k`` the linearisation about rest is the
GENSYS car exactly: ``F_a ~ n p_i A_e (A_e d + A_s x_p) / V_b = (C_z1 + C_z2) d - C_z2 w``
and ``M w'' = C_z2 (d - w) - b_z |w'|^beta sign(w')``; the loss maps exactly at any
speed, since ``sgnpow(-k w') = -k^beta sgnpow(w')``. The smooth stand-in of the
loss (:mod:`airspring.physics.smooth`) has the width ``k eps`` on the pipe-air
velocity, i.e. ``eps`` on the deflection-equivalent velocity ``w'``, so that
``eps`` (m/s) means what it means in the GENSYS car and both smooth cars also
linearise alike (``sgnpow_smooth(k u, beta, k eps) = k^beta sgnpow_smooth(u, beta, eps)``).

Where it is defined. The model needs three positive volumes: the bag's
``V_b + A_e d`` (the bag bottoms out at ``d = -h_b``), and the volumes the bag's
and the reservoir's air would take at the static density, ``V_b - A_s x_p`` and
``V_r + A_s x_p`` (the pipe's air column cannot carry out more air than there is).
Outside, the pressures are NaN (not a power of a negative number, which would be
a number for ``n = 1``), so an integrator fails instead of returning numbers;
:func:`simulate_polytropic` checks the initial state, the trajectory and a failed
integration, and raises an error that names the road, the time and the volume.
The outputs ``bag_volume_ratio = (V_b + A_e d) / V_b``, ``bag_mass_ratio =
(V_b - A_s x_p) / V_b`` and ``reservoir_mass_ratio = (V_r + A_s x_p) / V_r`` say
how close a trajectory comes (:func:`smallest_bag_volume_ratio`).

Identifiability. GENSYS depends on the design only through four coefficients
``(C_z1, C_z2, M, b_z)``. This model, divided through by ``p_i`` and with the
bag-side coordinate ``y = A_s x_p / A_e``, reads::

    F_a = -(p_i A_e) [((h_b - y) / (h_b + d))^n - 1]
    (l_s A_e / A_s) y'' / (R T) = ((h_b - y) / (h_b + d))^n - (1 + y / (V_r / A_e))^n
                                  - (K_tot (A_e / A_s)^beta / (2 R T)) sgnpow(y', beta)

so it depends on the design through the five invariants ``h_b``, ``V_r / A_e``,
``p_i A_e``, ``l_s A_e / A_s`` and ``K_tot (A_e / A_s)^beta``: one more than
GENSYS, because the bag height ``h_b`` (the stroke scale of the nonlinearity
``d / h_b``) now shows on its own, where GENSYS sees ``V_b``, ``V_r`` and ``A_e``
only through ``C_z1`` and ``C_z2``. The one free direction left scales the bag
area, the reservoir volume and ``1 / p_i`` together (with the pipe adjusted to
keep the last two invariants). Measured (``tests/test_polytropic.py``): the
sensitivity of the body displacement to the six scaled design coordinates on 4 s
of the 100 mm square road, at the article's identified design, has rank 5 at a
singular-value threshold of 1e-6 of the largest (singular values over the
largest 1, 0.26, 0.21, 0.045, 4.8e-3 and 1e-11, the last at the integrator's
noise), against rank 4 for GENSYS on the same road (1, 0.29, 0.087, 6.2e-3,
1e-15, 7e-16). The measured null direction is the derived one to 1.5e-8 rad.
The fifth direction is weak (4.8e-3 of the first, on a 100 mm road, where the
bag's volume changes by about a fifth): an identification with this model can
in principle tell the bag height apart, but only from large strokes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError, SolveError
from airspring.memo import number_key, remembered
from airspring.numerics import evaluate
from airspring.physics.gensys import _resolve_constants, coefficient_expressions
from airspring.physics.model import OUTPUT_BLOCK, Model, check_smoothing, make_model, symbols
from airspring.physics.quarter_car import tyre_force, tyre_kick
from airspring.physics.smooth import sgnpow
from airspring.registry import (
    DESIGN_PARAMETERS,
    INPUTS,
    POLYTROPIC_OUTPUTS,
    POLYTROPIC_STATES,
    VEHICLE_PARAMETERS,
    units,
)

__all__ = [
    "POLYTROPIC_STATES",
    "POLYTROPIC_OUTPUTS",
    "VOLUME_RATIOS",
    "air_spring_expressions",
    "force_element",
    "build_polytropic_quarter_car",
    "smallest_bag_volume_ratio",
    "check_volumes",
    "simulate_polytropic",
]

#: The outputs that must stay positive for the model to be defined, with what each one is.
VOLUME_RATIOS = {
    "bag_volume_ratio": "bag volume (V_b + A_e d) / V_b",
    "bag_mass_ratio": "bag air (V_b - A_s x_p) / V_b",
    "reservoir_mass_ratio": "reservoir air (V_r + A_s x_p) / V_r",
}
#: Units of every state, input, parameter and output of the car (from the registry).
UNITS = units((*POLYTROPIC_STATES, *INPUTS, *DESIGN_PARAMETERS, *VEHICLE_PARAMETERS, *POLYTROPIC_OUTPUTS))
#: Outputs of :func:`force_element`.
ELEMENT_OUTPUTS = ("air_spring_force", "pipe_air_acceleration", *VOLUME_RATIOS, "bag_pressure", "reservoir_pressure")
ELEMENT_INPUTS = ("suspension_deflection", "suspension_deflection_rate", "pipe_air_displacement", "pipe_air_velocity")

#: What the pressure ratios ``p / p_i`` are outside the domain: NaN (the model), or 1 (the
#: internal copy with which :func:`simulate_polytropic` finds where a trajectory leaves it).
_OUTSIDE = {"nan": math.nan, "rest": 1.0}


def _defined_power(ratio: Any, exponent: float, defined: Any, outside: float) -> Any:
    """``ratio^exponent`` where ``defined``, ``outside`` elsewhere (SX)."""
    return ca.if_else(defined, ca.fmax(ratio, 0) ** exponent, ca.SX(outside))


def air_spring_expressions(
    deflection: Any,
    pipe_air_displacement: Any,
    pipe_air_velocity: Any,
    design: Mapping[str, Any],
    constants: Mapping[str, float],
    eps: Any | None = None,
    *,
    outside: str = "nan",
) -> dict[str, Any]:
    """The polytropic spring's pressures, force and pipe equation (model.md section 8) as SX.

    Parameters
    ----------
    deflection, pipe_air_displacement, pipe_air_velocity : casadi.SX
        ``d = z_s - z_u`` (m, extension positive), ``x_p`` (m) and ``x_p'`` (m/s).
    design : mapping
        The six design parameters (SX or numbers).
    constants : mapping
        The ten constants of model.md section 2.
    eps : casadi.SX, optional
        Smoothing width (m/s of the deflection-equivalent velocity ``w' = -x_p' / k``);
        ``None`` for the exact ``|x_p'|^beta sign(x_p')``.
    outside : {"nan", "rest"}
        The pressures outside the domain (module notes): NaN, or ``p_i`` (no
        force; only for locating where a trajectory leaves the domain).

    Returns
    -------
    dict
        ``bag_volume`` ``V_b + A_e d``, ``bag_air_volume`` ``V_b - A_s x_p``,
        ``reservoir_air_volume`` ``V_r + A_s x_p`` (m^3), the three ratios of
        :data:`VOLUME_RATIOS`, ``defined`` (1 where all three are positive),
        ``bag_pressure`` ``p_b`` and ``reservoir_pressure`` ``p_r`` (Pa absolute,
        NaN where undefined), ``air_spring_force`` ``F_a = -(p_b - p_i) A_e`` (N),
        ``pipe_loss`` (Pa), ``pipe_air_acceleration`` ``x_p''`` (m/s^2),
        ``internal_displacement`` ``w = -x_p / k`` (m) and the section 2
        quantities ``A_e, V_b, A_s, V_r, rho, K_tot, k``.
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
    reservoir_air_volume = reservoir_volume + pipe_area * pipe_air_displacement  # V_r + A_s x_p
    defined = ca.logic_and(ca.logic_and(bag_volume > 0, bag_air_volume > 0), reservoir_air_volume > 0)
    fallback = _OUTSIDE[outside]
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


def _checked_constants(constants: Mapping[str, float] | None) -> dict[str, float]:
    values = _resolve_constants(constants)
    beta = values["flow_exponent"]
    if not 1 <= beta <= 3:
        raise ParameterError(f"flow_exponent (beta) must be within [1, 3]; got {beta}")
    if not values["polytropic_index"] >= 1:
        raise ParameterError(f"polytropic_index (n) must be >= 1; got {values['polytropic_index']}")
    return values


def force_element(
    constants: Mapping[str, float] | None = None, *, smoothing: str = "exact", eps: float = 1e-3
) -> ca.Function:
    """The polytropic air spring alone, as a force element with its pipe ODE.

    ``(d, d', x_p, x_p', design...) -> (F_a, x_p'', bag_volume_ratio, bag_mass_ratio,
    reservoir_mass_ratio, p_b, p_r)``, inputs named ``suspension_deflection,
    suspension_deflection_rate, pipe_air_displacement, pipe_air_velocity`` and the
    six design parameters. The force does not depend on the deflection rate (the
    gas is quasi-static, the bag has no damping of its own): the input is there so
    that the element has a spring-damper's interface. Driving ``x_p'' `` with a
    prescribed ``d(t)`` gives the spring's dynamic stiffness.

    Examples
    --------
    >>> element = force_element()
    >>> element.name_out()[:2]
    ['air_spring_force', 'pipe_air_acceleration']
    """
    check_smoothing(smoothing, eps)
    values = _checked_constants(constants)
    d, d_rate, x_p, v_p = (ca.SX.sym(n) for n in ELEMENT_INPUTS)
    design = {n: ca.SX.sym(n) for n in DESIGN_PARAMETERS}
    parts = air_spring_expressions(d, x_p, v_p, design, values, ca.SX(float(eps)) if smoothing == "smooth" else None)
    return ca.Function(
        "polytropic_air_spring",
        [d, d_rate, x_p, v_p, *design.values()],
        [parts[n] for n in ELEMENT_OUTPUTS],
        [*ELEMENT_INPUTS, *DESIGN_PARAMETERS],
        list(ELEMENT_OUTPUTS),
    )


def build_polytropic_quarter_car(
    constants: Mapping[str, float] | None = None,
    *,
    smoothing: str = "exact",
    eps: float = 1e-3,
) -> Model:
    """Build the polytropic two-volume air-spring quarter car as CasADi symbols.

    Mirrors :func:`airspring.physics.gensys.build_air_quarter_car` in its design
    parametrisation: the same inputs and parameters (the six design parameters,
    then the vehicle's), the GENSYS car's outputs and more
    (:data:`~airspring.registry.POLYTROPIC_OUTPUTS`), and the same jump map.

    Parameters
    ----------
    constants : mapping, optional
        The constants of model.md section 2; the built-in
        ``models/air_spring_constants.toml`` when omitted.
    smoothing : {"exact", "smooth"}
        ``|x_p'|^beta sign(x_p')`` and the tyre's ``sgnsq`` exact, or their smooth
        stand-ins (width ``k eps`` on the pipe-air velocity, ``eps`` on the tyre's).
    eps : float
        Smoothing width in m/s of the deflection-equivalent velocity.

    Examples
    --------
    >>> model = build_polytropic_quarter_car()
    >>> model.states[2], model.outputs[-1]
    ('pipe_air_displacement', 'reservoir_pressure')
    """
    return _build(constants, smoothing, eps, "nan")


def _build(constants: Mapping[str, float] | None, smoothing: str, eps: float, outside: str) -> Model:
    check_smoothing(smoothing, eps)
    values = _checked_constants(constants)
    names = (*DESIGN_PARAMETERS, *VEHICLE_PARAMETERS)
    x, xs = symbols(POLYTROPIC_STATES)
    u, us = symbols(INPUTS)
    p, ps = symbols(names)
    width = ca.SX.sym("eps")
    used_width = width if smoothing == "smooth" else None

    deflection = xs["body_displacement"] - xs["wheel_displacement"]  # d = z_s - z_u
    spring = air_spring_expressions(
        deflection, xs["pipe_air_displacement"], xs["pipe_air_velocity"], ps, values, used_width, outside=outside
    )
    air_force = spring["air_spring_force"]  # F_a = -(p_b - p_i) A_e
    f_tyre = tyre_force(
        xs["wheel_displacement"] - us["road_displacement"],
        xs["wheel_velocity"] - us["road_rate"],
        ps,
        used_width,
    )
    body_acceleration = -air_force / ps["sprung_mass"]  # m_s z_s'' = -F_a
    wheel_acceleration = (air_force - f_tyre) / ps["unsprung_mass"]  # m_u z_u'' = F_a - F_t
    xdot = ca.vertcat(
        xs["body_velocity"],
        xs["wheel_velocity"],
        xs["pipe_air_velocity"],
        body_acceleration,
        wheel_acceleration,
        spring["pipe_air_acceleration"],
    )
    jump, x_after_jump = tyre_kick(x, POLYTROPIC_STATES, ps)
    outputs = {
        "body_displacement": xs["body_displacement"],
        "body_acceleration": body_acceleration,
        "suspension_deflection": deflection,
        "tyre_force": f_tyre,
        "internal_displacement": spring["internal_displacement"],
        "air_spring_force": air_force,
        "suspension_travel": deflection,
        **{name: spring[name] for name in VOLUME_RATIOS},
        "bag_pressure": spring["bag_pressure"],
        "reservoir_pressure": spring["reservoir_pressure"],
    }
    if tuple(outputs) != POLYTROPIC_OUTPUTS:  # the registry and the equations must agree
        raise ParameterError(f"polytropic outputs {tuple(outputs)} differ from the registry's {POLYTROPIC_OUTPUTS}")
    return make_model(
        "polytropic_quarter_car",
        states=POLYTROPIC_STATES,
        inputs=INPUTS,
        parameters=names,
        x=x,
        u=u,
        p=p,
        eps=width,
        xdot=xdot,
        outputs=outputs,
        jump_size=jump,
        x_after_jump=x_after_jump,
        settings={
            "smoothing": smoothing,
            "eps": float(eps),
            "beta": values["flow_exponent"],
            "parametrisation": "design",
            "air_spring": "polytropic",
            "outside": outside,
            "constants": values,
        },
    )



# -- where the model is defined ---------------------------------------------------


def smallest_bag_volume_ratio(trajectory: Any) -> float:
    """The smallest ``(V_b + A_e d) / V_b`` along a trajectory of the polytropic car.

    ``trajectory`` is a :class:`~airspring.analysis.simulation.Trajectory` (or any
    mapping with a ``bag_volume_ratio`` array); NaN if the ratio is NaN anywhere.
    """
    ratio = np.asarray(trajectory["bag_volume_ratio"], dtype=float)
    return float(np.min(ratio)) if np.all(np.isfinite(ratio)) else math.nan


#: The volume-ratio Functions mapped over a number of columns, by the ratios' serialised
#: expressions and that number (a simulation checks its volumes twice).
_RATIO_MAPS: dict[tuple[str, int], ca.Function] = {}


def _ratios(model: Model, states: np.ndarray, p: np.ndarray) -> dict[str, np.ndarray]:
    """The three volume ratios at the columns of ``states`` (n_states x N), in blocks of
    :data:`~airspring.physics.model.OUTPUT_BLOCK` columns (:meth:`Model.outputs_over` says why)."""
    columns = states.shape[1]
    function = ca.Function("volume_ratios", [model.x, model.p], [model.output_expressions[n] for n in VOLUME_RATIOS])
    key = function.serialize()
    blocks: list[list[np.ndarray]] = [[] for _ in VOLUME_RATIOS]
    for start in range(0, columns, OUTPUT_BLOCK):
        width = min(OUTPUT_BLOCK, columns - start)
        mapped = remembered(_RATIO_MAPS, (key, width),  # p shared by every column
                            lambda width=width: function.map("volume_ratios_map", "serial", width, [1], []), 8)
        for block, value in zip(blocks, evaluate(mapped, [states[:, start:start + width], p])):
            block.append(np.asarray(value, dtype=float).ravel())
    return {name: np.concatenate(block) for name, block in zip(VOLUME_RATIOS, blocks)}


def _outside_text(ratios: Mapping[str, np.ndarray], index: int) -> str:
    parts = []
    for name, value in ratios.items():
        if not value[index] > 0:
            shown = f"{value[index]:.6g}" if math.isfinite(value[index]) else "NaN"
            parts.append(f"{VOLUME_RATIOS[name]} = {shown}")
    return " and ".join(parts) + " (each must be > 0)"


def check_volumes(model: Model, parameters: Mapping[str, float], trajectory: Any, *, road: str = "road",
                  ratios: Mapping[str, np.ndarray] | None = None) -> float:
    """The smallest bag-volume ratio of a trajectory; :class:`SolveError` if it leaves the model's domain.

    The domain is ``V_b + A_e d > 0``, ``V_b - A_s x_p > 0`` and ``V_r + A_s x_p > 0``
    (module notes), checked at the trajectory's times; a non-finite state counts
    as outside. The message names the road, the first time outside and the volume.
    ``ratios``: the three ratios at the trajectory's states, if already computed.
    """
    p = model.parameter_vector(parameters)
    states = np.vstack([np.asarray(trajectory.states[n], dtype=float) for n in model.states])
    ratios = _ratios(model, states, p) if ratios is None else ratios
    outside = ~np.all(np.isfinite(states), axis=0)
    for value in ratios.values():
        outside |= ~(value > 0)
    if outside.any():
        index = int(np.argmax(outside))
        before = f", after t = {trajectory.time[index - 1]:.6g} s inside it" if index else ""
        raise SolveError(
            f"{model.name} on road {road!r}: the air spring leaves its domain at t = {trajectory.time[index]:.6g} s "
            f"(the first output time outside{before}): {_outside_text(ratios, index)}; the polytropic model is "
            "undefined there (the bag bottoms out, or the bag's or the reservoir's air runs out)"
        )
    return smallest_bag_volume_ratio(trajectory)


#: Smallest volume ratio (bag, bag air, reservoir air) at every output time above which the
#: domain-locating integration is taken as the model's own: an excursion out of the domain
#: and back between two output times would need the volume to fall by this much within one.
DOMAIN_MARGIN = 0.05


def prepare_polytropic(model: Model, road: Any, *, times: Sequence[float] | np.ndarray | None = None,
                       duration: float | None = None, eps: float | None = None,
                       tolerances: Mapping[str, float] | None = None) -> None:
    """Build ahead (:func:`airspring.analysis.simulation.prepare_simulation`) what
    :func:`simulate_polytropic` integrates first: the domain-locating copy of ``model``."""
    from airspring.analysis.simulation import prepare_simulation

    if model.settings.get("air_spring") != "polytropic":
        raise ParameterError(f"prepare_polytropic needs the polytropic car; got {model.name}")
    prepare_simulation(_locator(model), road, times=times, duration=duration, eps=eps, tolerances=tolerances)


#: The domain-locating copies of the last few polytropic cars, by constants, smoothing and width:
#: one copy serves every road (and keeps what its simulators share, ``Model.output_map``).
_LOCATORS: dict[tuple, Model] = {}


def _locator(model: Model) -> Model:
    """The domain-locating copy of a polytropic ``model`` (:func:`simulate_polytropic`)."""
    settings = model.settings
    key = (number_key(settings["constants"]), settings["smoothing"], float(settings["eps"]))
    return remembered(_LOCATORS, key, lambda: _build(settings["constants"], settings["smoothing"], settings["eps"],
                                                     "rest"), 4)


def simulate_polytropic(
    model: Model,
    parameters: Mapping[str, float],
    road: Any,
    *,
    times: Sequence[float] | np.ndarray | None = None,
    duration: float | None = None,
    initial_state: Sequence[float] | np.ndarray | None = None,
    eps: float | None = None,
    tolerances: Mapping[str, float] | None = None,
) -> Any:
    """:func:`airspring.simulate` for the polytropic car, with the model's domain checked.

    Same arguments and result. Raises :class:`ParameterError` if the initial state
    is outside the domain, and :class:`SolveError` naming the road, the first
    output time outside and the volume if the trajectory leaves it: no numbers
    are returned from outside the domain.

    How. The model itself is NaN outside its domain, so CVODES fails there, but
    it may take long to give up (the step size shrinks towards zero at the
    boundary). So a copy of the model whose pressures are ``p_i`` outside the
    domain (finite, no force) is integrated first; if it leaves the domain at an
    output time, that is the error. If not, the model itself is integrated (its
    right-hand side is the same inside the domain) and its trajectory returned.
        Where the located trajectory stays well inside the domain (every volume
    ratio above :data:`DOMAIN_MARGIN` at every output time) it is returned as
    the model's own, without the second integration.
    """
    from airspring.analysis.simulation import simulate

    if model.settings.get("air_spring") != "polytropic":
        raise ParameterError(f"simulate_polytropic needs the polytropic car; got {model.name}")
    p = model.parameter_vector(parameters)
    name = getattr(road, "name", "road")
    arguments = dict(times=times, duration=duration, eps=eps, tolerances=tolerances)
    if initial_state is not None:
        start = np.asarray(initial_state, dtype=float).ravel()
        if start.size == model.n_states and np.all(np.isfinite(start)):
            ratios = _ratios(model, start[:, None], p)
            if not all(value[0] > 0 for value in ratios.values()):
                raise ParameterError(
                    f"{model.name}: the initial state is outside the air spring's domain: {_outside_text(ratios, 0)}"
                )
        arguments["initial_state"] = start
    located = simulate(_locator(model), parameters, road, **arguments)
    states = np.vstack([np.asarray(located.states[n], dtype=float) for n in model.states])
    ratios = _ratios(model, states, p)  # once, for the domain and for the margin
    check_volumes(model, parameters, located, road=name, ratios=ratios)
    if min(float(np.min(v)) for v in ratios.values()) > DOMAIN_MARGIN:
        # Well inside the domain at every output time: the two right-hand sides are the
        # same there, so the locator's trajectory is the model's (one integration, not two).
        return replace(located, model=model.name, settings=model.settings)
    trajectory = simulate(model, parameters, road, **arguments)
    check_volumes(model, parameters, trajectory, road=name)
    return trajectory

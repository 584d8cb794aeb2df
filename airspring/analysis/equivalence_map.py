"""Where the equivalence holds: first-harmonic body transmissibility over strokes and frequencies.

:func:`equivalence_map` drives three cars with the sine road
``z_r = a sin(2 pi f t)`` over a grid of strokes ``a`` and frequencies ``f`` and
finds each car's periodic steady state: the passive car
(:func:`~airspring.physics.quarter_car.build_passive_quarter_car`), the GENSYS air
car (:func:`~airspring.physics.gensys.build_air_quarter_car`) and the polytropic
air car (:func:`~airspring.physics.polytropic.build_polytropic_quarter_car`), all
exact (``v |v|`` and ``|v|^beta sign v`` as written, no smoothing), the air cars
at the same design and with the passive car's masses and tyre. From the
periodic body displacement it takes the first harmonic, over the road's::

    H = (b_1 + j a_1) / a,   a_1 = 2 f int_0^T z_s cos(w t) dt,   b_1 = 2 f int_0^T z_s sin(w t) dt

(``w = 2 pi f``; ``H = 1`` when the body follows the road), reports the gain
``|H|`` and the phase ``arg H`` (degrees, in ``(-180, 180]``, positive when the
body leads), and the gain error of each air car against the passive car in dB,
``20 log10(|H_air| / |H_passive|)``.

The method: shooting on one period. In the time ``tau = t f`` (one period is
``tau`` in [0, 1]) and the scaled state ``xi = x / s`` (``s``: each state's
amplitude in the first-harmonic estimate below, plus a floor), CVODES
(``casadi.integrator``, BDF, ``reltol = abstol = 1e-10`` in ``xi``) integrates
one period, ``xi(1; xi_0)``. Newton's method solves the periodicity condition
``xi(1; xi_0) = xi_0`` with steps ``(Phi - I) delta = -(xi(1) - xi_0)``, where the
monodromy matrix ``Phi = d xi(1) / d xi_0`` comes from the variational equations
``Phi' = (df/dxi) Phi`` integrated beside the state (at the looser
:data:`MONODROMY_TOLERANCES`: the Newton matrix sets the speed, not the
answer). ``Phi`` is kept while the residual falls fourfold per step (chord
steps, one plain integration each) and recomputed otherwise; a step is halved
while the residual does not fall or the integrator fails. Newton stops at
``max_i |xi_i(1) - xi_i(0)| <= 1e-8`` (:data:`PERIODICITY_TOLERANCE`: each state's
mismatch after one period, relative to its amplitude); where a nearly neutral
mode (Floquet multiplier near 1) amplifies the integrator's noise so that no
step reduces the residual, a residual up to :data:`STALL_TOLERANCE` (1e-6) is
kept, and reported. The harmonic integrals are CVODES quadratures over the
same period. The exact terms ``v |v|`` are once continuously differentiable,
so ``Phi`` exists and is continuous (``|v|^beta sign v`` for the flow exponent
``beta`` in ``[1, 3]`` likewise): the map uses the exact models. Their smooth
stand-ins at the fit's final width ``eps = 1e-3`` m/s change the gain by at
most 5e-4 dB (measured at 1, 10 and 100 mm and 0.5 to 20 Hz for all three cars).

The first guess is the describing-function (one-harmonic) balance of the car:
the smooth model of width ``eps`` (:mod:`airspring.physics.smooth`) linearises to
a damping slope ``eps^(beta - 1)`` on its main nonlinear damper (the passive
car's ``c_s zeta_c v |v|``, the air cars' pipe loss), and the first harmonic of
``|v|^beta sign v`` for ``v = V sin`` is ``gamma(beta) |V|^(beta - 1) v`` with
``gamma(beta) = (2 / pi) int_0^pi sin^(beta + 1)`` (``8 / (3 pi)`` for ``beta =
2``). So ``eps = gamma^(1 / (beta - 1)) |V|`` is iterated to its fixed point
with ``|V|`` from the linear response at ``eps``. This matters for the air cars:
linearised at rest they are undamped but for the tyre (model.md section 6), so
their linear response is useless as a guess near a mode. Newton is tried from
this guess (for the polytropic car only if it stays inside the model's domain),
then from the periodic state of the next smaller stroke at the same frequency
(the strokes are swept upwards), then from the state reached by integrating
from rest for 40, 80, ... up to 400 periods. The first *stable* periodic state
found is kept (largest Floquet multiplier ``max |eig(Phi)|`` below 1, reported
per point); where several stable states coexist (the wheel-hop resonance at
large strokes stiffens, so the response can jump), the map shows one of them.

The check, :func:`settled_response`: integrate from rest, one period at a time,
until the state at the period's end equals the state at its start to
:data:`SETTLE_TOLERANCE` (``1e-6``, the largest change over one period of each
scaled state, relative to the largest scaled state) and take the harmonic of
the last period. It is independent of the shooting, but slow where the damping
is light (the air cars at small strokes ring for thousands of periods), so it
is the test's check (``tests/test_equivalence_map.py``), not the method. Measured
agreement with the shooting where it settles: the complex transmissibility
to 4e-6 relative or better (the criterion 1e-6 per period leaves an error of
about ``1e-6 / (1 - rho)`` with ``rho`` the largest Floquet multiplier).

Points excluded. The polytropic model is defined only while the bag's volume
and the air on each side of the pipe stay positive (module notes of
:mod:`airspring.physics.polytropic`); outside it is NaN and CVODES fails. A
grid point whose periodic state cannot be found is kept in the map as NaN with
a reason (:attr:`PeriodicResponse.reason`), never raised; for the polytropic
car the reason says that the air spring leaves its domain when the integration
from rest meets the NaN, and names the first-harmonic estimate's smallest
volume ratio. For the polytropic car the smallest of the three volume ratios
over the period (sampled at 128 times) is reported at every point.

The work is one task per frequency (all strokes, all three cars), spread over a
process pool (``workers``; 2 by default).
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError, ProblemError
from airspring.registry import DESIGN_PARAMETERS, TABLE1_BOX, unit

__all__ = [
    "ARTICLE_DESIGN",
    "CARS",
    "AIR_CARS",
    "DEFAULT_STROKES",
    "DEFAULT_FREQUENCIES",
    "PERIODICITY_TOLERANCE",
    "SETTLE_TOLERANCE",
    "ERROR_LIMIT_DB",
    "PeriodicResponse",
    "EquivalenceMap",
    "equivalence_map",
    "periodic_response",
    "settled_response",
    "linear_response",
    "car_parameters",
    "check_design",
    "read_design",
    "write_equivalence_map",
    "map_figure",
    "JSON_NAME",
    "PNG_NAME",
]

#: The design the article's case finds (``problems/paper.toml``; SI, pressure absolute).
ARTICLE_DESIGN: Mapping[str, float] = {
    "initial_pressure": 632890.0,
    "bag_diameter": 0.2,
    "bag_height": 0.75,
    "reservoir_volume": 0.027223,
    "pipe_length": 5.0,
    "pipe_diameter": 0.018846,
}
#: The three cars of the map, and what each is.
CARS: Mapping[str, str] = {
    "passive": "passive quarter car (article eq. 7-8, exact)",
    "gensys": "GENSYS air-spring quarter car (article eq. 1-6, exact)",
    "polytropic": "polytropic two-volume air-spring quarter car (model.md section 8, exact)",
}
AIR_CARS = ("gensys", "polytropic")
#: Default grid: 8 strokes log-spaced from 1 to 100 mm, 16 frequencies log-spaced from 0.5 to 20 Hz.
DEFAULT_STROKES: tuple[float, ...] = tuple(float(v) for v in np.geomspace(1e-3, 0.1, 8))
DEFAULT_FREQUENCIES: tuple[float, ...] = tuple(float(v) for v in np.geomspace(0.5, 20.0, 16))
#: Newton stops when every scaled state repeats after one period to this (relative to its amplitude).
PERIODICITY_TOLERANCE = 1e-8
#: Where Newton stalls at the integrators' noise (a nearly neutral mode amplifies it), a residual up to this is kept.
STALL_TOLERANCE = 1e-6
#: The integration check stops when one period changes the scaled state by less than this (relative).
SETTLE_TOLERANCE = 1e-6
#: The gain error the summary calls "equivalent" (dB).
ERROR_LIMIT_DB = 1.0
#: Relative slack on the Table 1 box for a design read from a file (Ipopt may end a hair outside a bound).
BOX_SLACK = 1e-6
#: CVODES settings of the period integrations (on the scaled state).
INTEGRATOR_OPTIONS = {"reltol": 1e-10, "abstol": 1e-10, "max_num_steps": 50_000}
#: The Newton matrix needs less accuracy than the residual: the variational equations are integrated looser.
MONODROMY_TOLERANCES = {"reltol": 1e-6, "abstol": 1e-8}
#: Sample times per period for the polytropic car's volume ratios.
VOLUME_SAMPLES = 128
MAX_NEWTON_ITERATIONS = 40
#: The last resort of a point: integrate this many periods at a time, at most the second number, then shoot.
FALLBACK_CHUNK, FALLBACK_PERIODS = 40, 400
#: CasADi's and CVODES' own warnings are not printed (a failed point says why in its reason).
_QUIET = {"show_eval_warnings": False, "disable_internal_warnings": True}
JSON_NAME = "equivalence_map.json"
PNG_NAME = "equivalence_map.png"

_VOLUME_RATIOS = ("bag_volume_ratio", "bag_mass_ratio", "reservoir_mass_ratio")


# -- inputs ------------------------------------------------------------------------


def check_design(design: Mapping[str, Any], *, source: str = "design") -> dict[str, float]:
    """The six design parameters of ``design`` as floats, each within the Table 1 box.

    Raises :class:`~airspring.errors.ProblemError` naming ``source``, the key, the
    box and the value: for a missing key, a value that is not a finite number,
    or one outside the box by more than :data:`BOX_SLACK` (relative).
    """
    if not isinstance(design, Mapping):
        raise ProblemError(f"{source}: the design must be a table of {', '.join(DESIGN_PARAMETERS)}; got {type(design).__name__}")
    missing = [n for n in DESIGN_PARAMETERS if n not in design]
    if missing:
        raise ProblemError(f"{source}: design is missing {', '.join(missing)}; expected {', '.join(DESIGN_PARAMETERS)}")
    values = {}
    for name in DESIGN_PARAMETERS:
        value = design[name]
        low, high = TABLE1_BOX[name]
        box = f"the Table 1 box [{low:g}, {high:g}] {unit(name)}"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ProblemError(f"{source}: design.{name} must be a finite number within {box}; got {value!r}")
        if not low * (1 - BOX_SLACK) <= value <= high * (1 + BOX_SLACK):
            raise ProblemError(f"{source}: design.{name} = {value:g} {unit(name)} is outside {box}")
        values[name] = float(value)
    return values


def read_design(path: str | os.PathLike) -> dict[str, float]:
    """The ``"design"`` of a ``result.json`` (or any JSON file with that key), checked by :func:`check_design`.

    Raises :class:`~airspring.errors.ProblemError` with one line that names the
    file and what is wrong: missing or unreadable, not (strict) JSON, no
    ``design`` key, or a value missing, not a number or outside the Table 1 box.
    """
    from airspring.storage import loads_strict

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError(f"--design {path}: no such file") from None
    except IsADirectoryError:
        raise ProblemError(f"--design {path}: is a folder, not a result.json") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ProblemError(f"--design {path}: cannot be read ({type(error).__name__}: {error})") from None
    try:
        document = loads_strict(text)
    except ValueError as error:
        raise ProblemError(f"--design {path}: not JSON ({' '.join(str(error).split())})") from None
    if not isinstance(document, dict) or "design" not in document:
        keys = ", ".join(list(document)[:8]) if isinstance(document, dict) else type(document).__name__
        raise ProblemError(f"--design {path}: no key 'design' (a result.json has one); found: {keys or 'nothing'}")
    if document["design"] is None:
        raise ProblemError(f"--design {path}: 'design' is null (the run found no design)")
    return check_design(document["design"], source=f"--design {path}")


def car_parameters(problem: Any, design: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """Each car's parameters: the passive car's from the problem, the air cars' the design plus its vehicle."""
    air = {**{n: float(design[n]) for n in DESIGN_PARAMETERS}, **problem.vehicle_parameters}
    return {"passive": {n: float(v) for n, v in problem.passive_parameters.items()}, "gensys": air, "polytropic": dict(air)}


# -- one car, one point ------------------------------------------------------------


@dataclass
class PeriodicResponse:
    """The periodic steady state of one car at one stroke and frequency.

    ``response`` is the complex first-harmonic transmissibility ``H`` (NaN when
    ``reason`` says why there is none); ``residual`` the periodicity mismatch
    after one period (each state relative to its amplitude); ``state`` the state
    at ``t = 0`` (SI). ``floquet`` is the largest ``|eig(Phi)|`` of the last Newton
    matrix (shooting only), ``periods`` the periods integrated (by the check, or
    by the shooting's last resort), ``min_volume_ratio`` the polytropic car's
    smallest volume ratios over the period, by name.
    """

    car: str
    stroke: float
    frequency: float
    response: complex = complex(math.nan, math.nan)
    residual: float = math.nan
    iterations: int = 0
    state: np.ndarray | None = None
    floquet: float = math.nan
    periods: int = 0
    method: str = "shooting"
    min_volume_ratio: dict[str, float] = field(default_factory=dict)
    reason: str | None = None
    seconds: float = 0.0

    @property
    def gain(self) -> float:
        return abs(self.response)

    @property
    def phase(self) -> float:
        """Degrees in (-180, 180]."""
        if not np.isfinite(self.response):
            return math.nan
        angle = math.degrees(math.atan2(self.response.imag, self.response.real))
        return 180.0 if angle == -180.0 else angle

    @property
    def ok(self) -> bool:
        return self.reason is None


def _gamma(beta: float) -> float:
    """``(2 / pi) int_0^pi sin^(beta + 1)``: first-harmonic gain of ``|v|^beta sign v`` per ``|V|^(beta - 1)``."""
    n = beta + 1
    return 2 / math.pi * math.sqrt(math.pi) * math.exp(math.lgamma((n + 1) / 2) - math.lgamma(n / 2 + 1))


def _builders() -> dict[str, Callable[..., Any]]:
    from airspring.physics.gensys import build_air_quarter_car
    from airspring.physics.polytropic import build_polytropic_quarter_car
    from airspring.physics.quarter_car import build_passive_quarter_car

    return {
        "passive": lambda constants, **kw: build_passive_quarter_car(**kw),
        "gensys": lambda constants, **kw: build_air_quarter_car(constants, **kw),
        "polytropic": lambda constants, **kw: build_polytropic_quarter_car(constants, **kw),
    }


class _Car:
    """One car's integrators, built once per process and reused for every point."""

    def __init__(self, name: str, constants: Mapping[str, float], smoothing: str = "exact", eps: float = 1e-3) -> None:
        if name not in CARS:
            raise ParameterError(f"car must be one of {', '.join(CARS)}; got {name!r}")
        build = _builders()[name]
        self.name = name
        self.constants = dict(constants)
        self.model = build(self.constants, smoothing=smoothing, eps=eps)
        self.smooth = build(self.constants, smoothing="smooth")
        self.beta = 2.0 if name == "passive" else float(self.constants["flow_exponent"])
        model = self.model
        n = model.n_states
        self.n = n
        self.body = model.state_index("body_displacement")
        self.velocity = np.array([s.endswith("velocity") for s in model.states])
        # The integrator's parameters: the model's, the stroke, the frequency and the state scales.
        xi, tau = ca.SX.sym("xi", n), ca.SX.sym("tau")
        p, stroke, frequency, scale = ca.SX.sym("p", model.p.numel()), ca.SX.sym("a"), ca.SX.sym("f"), ca.SX.sym("s", n)
        angle = 2 * math.pi * tau
        road = ca.vertcat(stroke * ca.sin(angle), stroke * 2 * math.pi * frequency * ca.cos(angle))
        ode = model.rhs(scale * xi, road, p) / (frequency * scale)
        dae = {"x": xi, "p": ca.vertcat(p, stroke, frequency, scale), "t": tau, "ode": ode,
               "quad": ca.vertcat(xi[self.body] * ca.sin(angle), xi[self.body] * ca.cos(angle))}
        self.period = ca.integrator(f"{model.name}_period", "cvodes", dae, 0.0, 1.0, {**INTEGRATOR_OPTIONS, **_QUIET})
        # The variational equations integrated beside the state: Phi' = (d ode / d xi) Phi, Phi(0) = I.
        phi = ca.SX.sym("phi", n, n)
        augmented = {**dae, "x": ca.vertcat(xi, ca.vec(phi)), "ode": ca.vertcat(ode, ca.vec(ca.jacobian(ode, xi) @ phi))}
        self.variational = ca.integrator(f"{model.name}_variational", "cvodes", augmented, 0.0, 1.0,
                                         {**INTEGRATOR_OPTIONS, **MONODROMY_TOLERANCES, **_QUIET})
        self.identity = np.eye(n).ravel(order="F")
        grid = list(np.arange(1, VOLUME_SAMPLES + 1) / VOLUME_SAMPLES)
        self.sampled = None
        if name == "polytropic":
            self.sampled = ca.integrator(f"{model.name}_samples", "cvodes", dae, 0.0, grid, {**INTEGRATOR_OPTIONS, **_QUIET})
            ratios = [model.output_expressions[r] for r in _VOLUME_RATIOS]
            self.ratios = ca.Function("ratios", [model.x, model.p], ratios).map(VOLUME_SAMPLES)
        # Jacobians at rest of the smooth model, the width as an input (the first guess).
        x, u, w = ca.SX.sym("x", n), ca.SX.sym("u", 2), ca.SX.sym("eps")
        xdot = self.smooth.rhs_eps(x, u, p, w)
        jac = ca.Function(f"{model.name}_rest_jacobians", [x, u, p, w], [ca.jacobian(xdot, x), ca.jacobian(xdot, u)])
        self.jacobians = lambda pv, eps: [np.array(m) for m in jac(np.zeros(n), np.zeros(2), pv, eps)]

    def one_period(self, xi: np.ndarray, parameters: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``xi(1)`` and the harmonic quadratures of one period from ``xi``."""
        out = self.period(x0=xi, p=parameters)
        return np.array(out["xf"]).ravel(), np.array(out["qf"]).ravel()

    def monodromy(self, xi: np.ndarray, parameters: np.ndarray) -> np.ndarray:
        """``Phi = d xi(1) / d xi(0)`` from the variational equations (at :data:`MONODROMY_TOLERANCES`)."""
        out = self.variational(x0=np.concatenate([xi, self.identity]), p=parameters)
        return np.array(out["xf"]).ravel()[self.n :].reshape((self.n, self.n), order="F")

    # the velocity of the car's main nonlinear damper, from the state's complex amplitude
    def _damper_velocity(self, amplitude: np.ndarray, pv: np.ndarray) -> complex:
        s = self.model.states
        if self.name == "passive":
            return amplitude[s.index("body_velocity")] - amplitude[s.index("wheel_velocity")]
        if self.name == "gensys":
            return amplitude[s.index("internal_velocity")]
        return -amplitude[s.index("pipe_air_velocity")] / self._lever(pv)

    def _lever(self, pv: np.ndarray) -> float:
        from airspring.physics.gensys import coefficients

        design = dict(zip(self.model.parameters, pv))
        return coefficients({n: design[n] for n in DESIGN_PARAMETERS}, self.constants)["k"]

    def harmonic_guess(self, pv: np.ndarray, stroke: float, frequency: float) -> np.ndarray:
        """The complex state amplitude of the describing-function balance (module notes), per road ``a e^(j w t)``."""
        omega = 2 * math.pi * frequency
        eye = np.eye(self.n)
        eps = max(1e-12, 0.1 * stroke * omega)
        factor = _gamma(self.beta) ** (1 / (self.beta - 1)) if self.beta > 1 else 0.0
        amplitude = None
        for _ in range(100):
            a_matrix, b_matrix = self.jacobians(pv, eps)
            amplitude = np.linalg.solve(1j * omega * eye - a_matrix, b_matrix[:, 0] + 1j * omega * b_matrix[:, 1]) * stroke
            if factor == 0.0:
                break
            new = max(1e-12, factor * abs(self._damper_velocity(amplitude, pv)))
            if abs(math.log(new / eps)) < 1e-6:
                break
            eps = math.sqrt(eps * new)
        return amplitude

    def scales(self, amplitude: np.ndarray, stroke: float, frequency: float) -> np.ndarray:
        floor = 1e-3 * stroke * np.where(self.velocity, 2 * math.pi * frequency, 1.0)
        return np.abs(amplitude) + floor

    def parameters(self, pv: np.ndarray, stroke: float, frequency: float, scale: np.ndarray) -> np.ndarray:
        return np.concatenate([pv, [stroke, frequency], scale])

    def finish(self, result: PeriodicResponse, xi0: np.ndarray, quad: np.ndarray, scale: np.ndarray,
               parameters: np.ndarray, pv: np.ndarray) -> None:
        """Fill the harmonic, the state and (polytropic car) the volume ratios of a periodic state."""
        result.response = complex(2 * quad[0], 2 * quad[1]) * scale[self.body] / result.stroke
        result.state = xi0 * scale
        if self.sampled is not None:
            states = np.array(self.sampled(x0=xi0, p=parameters)["xf"]) * scale[:, None]
            ratios = self.ratios(states, np.repeat(pv[:, None], VOLUME_SAMPLES, axis=1))
            result.min_volume_ratio = {n: float(np.min(np.array(r))) for n, r in zip(_VOLUME_RATIOS, ratios)}

    def guess_volume_ratios(self, amplitude: np.ndarray, pv: np.ndarray) -> dict[str, float]:
        """The smallest volume ratios along the first-harmonic estimate (polytropic car)."""
        from airspring.physics.gensys import coefficient_expressions

        design = dict(zip(self.model.parameters, pv))
        geometry = coefficient_expressions({n: design[n] for n in DESIGN_PARAMETERS}, self.constants)
        s = self.model.states
        deflection = abs(amplitude[s.index("body_displacement")] - amplitude[s.index("wheel_displacement")])
        pipe = abs(amplitude[s.index("pipe_air_displacement")])
        return {
            "bag_volume_ratio": 1 - geometry["A_e"] * deflection / geometry["V_b"],
            "bag_mass_ratio": 1 - geometry["A_s"] * pipe / geometry["V_b"],
            "reservoir_mass_ratio": 1 - geometry["A_s"] * pipe / design["reservoir_volume"],
        }


_CACHE: dict[tuple, _Car] = {}


def _car(name: str, constants: Mapping[str, float], smoothing: str = "exact", eps: float = 1e-3) -> _Car:
    key = (name, tuple(sorted((k, float(v)) for k, v in constants.items())), smoothing, float(eps))
    if key not in _CACHE:
        _CACHE[key] = _Car(name, constants, smoothing, eps)
    return _CACHE[key]


def _constants(constants: Mapping[str, float] | None) -> dict[str, float]:
    if constants is None:
        from airspring.problem.parameter_sets import load_air_spring_constants

        constants = load_air_spring_constants()
    return {k: float(v) for k, v in constants.items()}


def _check_point(stroke: float, frequency: float) -> None:
    for label, value, what in (("stroke", stroke, "m"), ("frequency", frequency, "Hz")):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ParameterError(f"{label} must be a finite number > 0 {what}; got {value!r}")


def _newton(car: _Car, parameters: np.ndarray, xi: np.ndarray, tolerance: float) -> tuple:
    """Damped Newton on ``xi(1; xi0) = xi0``: ``(xi0, quad, monodromy, residual, iterations)``; raises on failure.

    The Newton matrix ``Phi - I`` comes from the variational equations; it is kept
    (chord steps, each one plain integration) while the residual falls at least
    fourfold per step, and recomputed at the current iterate otherwise.
    """
    xf, quad = car.one_period(xi, parameters)
    phi = car.monodromy(xi, parameters)
    vector = xf - xi
    residual = float(np.max(np.abs(vector)))
    iterations, fresh = 0, True
    while residual > tolerance:
        if iterations >= MAX_NEWTON_ITERATIONS:
            raise RuntimeError(f"Newton did not converge in {MAX_NEWTON_ITERATIONS} iterations (residual {residual:.3g})")
        iterations += 1
        step = np.linalg.solve(phi - np.eye(car.n), -vector)
        alpha = 1.0
        while True:
            trial = xi + alpha * step
            try:
                xf_t, quad_t = car.one_period(trial, parameters)
                vector_t = xf_t - trial
                residual_t = float(np.max(np.abs(vector_t)))
                accepted = np.isfinite(residual_t) and residual_t < residual * (1 - 1e-4 * alpha)
            except RuntimeError:
                accepted = False
            if accepted:
                break
            if not fresh:  # a stale Newton matrix: renew it here before shortening the step
                phi = car.monodromy(xi, parameters)
                step, alpha, fresh = np.linalg.solve(phi - np.eye(car.n), -vector), 1.0, True
                continue
            alpha /= 2
            if alpha < 1e-3:
                if residual <= STALL_TOLERANCE:  # at the integrator's noise: no step can do better
                    return xi, quad, phi, residual, iterations
                raise RuntimeError(f"Newton's step does not reduce the residual {residual:.3g} (line search failed)")
        slow = residual_t > 0.25 * residual
        xi, quad, vector, residual = trial, quad_t, vector_t, residual_t
        fresh = False
        if slow and residual > tolerance:
            phi, fresh = car.monodromy(xi, parameters), True
    return xi, quad, phi, residual, iterations


def _periodic(car: _Car, pv: np.ndarray, stroke: float, frequency: float, tolerance: float,
              previous: PeriodicResponse | None = None) -> PeriodicResponse:
    """Shooting from each first guess in turn (module notes); the first stable periodic state found."""
    start = time.perf_counter()
    result = PeriodicResponse(car.name, float(stroke), float(frequency))
    amplitude = car.harmonic_guess(pv, stroke, frequency)
    scale = car.scales(amplitude, stroke, frequency)
    parameters = car.parameters(pv, stroke, frequency, scale)
    failures: list[str] = []
    starts = []
    ratios = car.guess_volume_ratios(amplitude, pv) if car.name == "polytropic" else {}
    worst = min(ratios, key=ratios.get) if ratios else None
    if worst is not None and ratios[worst] <= 0:
        failures.append(f"the first-harmonic estimate is outside the domain ({worst} {ratios[worst]:.3g})")
    else:
        starts.append(("first-harmonic estimate", amplitude.imag / scale))
    if previous is not None and previous.ok and previous.state is not None:
        starts.append(("previous stroke", previous.state * (stroke / previous.stroke) / scale))
    starts.append(("integration from rest", None))
    found = None
    for label, xi0 in starts:
        try:
            if xi0 is None:  # towards the attracting state, trying Newton on the way
                found = _settle_then_shoot(car, parameters, np.zeros(car.n), tolerance)
            else:
                found = (*_newton(car, parameters, xi0, tolerance), 0)
        except RuntimeError as error:
            failures.append(f"{label}: {_short(error)}")
            found = None
            continue
        floquet = float(np.max(np.abs(np.linalg.eigvals(found[2]))))
        if floquet < 1 or xi0 is None:
            break
        failures.append(f"{label}: an unstable periodic state (largest Floquet multiplier {floquet:.4g})")
        found = None
    if found is not None:
        xi, quad, phi, residual, iterations, periods = found
        result.residual, result.iterations, result.periods = residual, iterations, periods
        result.floquet = float(np.max(np.abs(np.linalg.eigvals(phi))))
        car.finish(result, xi, quad, scale, parameters, pv)
    elif car.name == "polytropic" and "RHSFUNC" in failures[-1]:
        result.reason = ("the polytropic air spring leaves its domain (the bag bottoms out or the air on one side of the "
                         "pipe runs out): integrated from rest, CVODES meets the model's NaN pressures outside it; "
                         + "; ".join(failures))
    else:
        result.reason = "no periodic steady state found (" + "; ".join(failures) + ")"
    result.seconds = time.perf_counter() - start
    return result


def _settle_then_shoot(car: _Car, parameters: np.ndarray, xi: np.ndarray, tolerance: float) -> tuple:
    """Integrate :data:`FALLBACK_CHUNK` periods at a time (at most :data:`FALLBACK_PERIODS`), then try Newton."""
    periods = 0
    error: RuntimeError | None = None
    while periods < FALLBACK_PERIODS:
        for _ in range(FALLBACK_CHUNK):
            xi = car.one_period(xi, parameters)[0]
        periods += FALLBACK_CHUNK
        try:
            return (*_newton(car, parameters, xi, tolerance), periods)
        except RuntimeError as failure:
            error = failure
    raise RuntimeError(f"{periods} periods integrated, then Newton: {_short(error)}")


def _short(error: BaseException) -> str:
    text = " ".join(str(error).split())
    if "CVODES" in text or "cvodes" in text or "Integrator" in text or "integrator" in text:
        flag = re.search(r"CV_[A-Z_]+", text)
        return f"CVODES failed ({flag.group(0)})" if flag else "CVODES failed"
    return text[:200]


def periodic_response(
    car: str,
    parameters: Mapping[str, float],
    stroke: float,
    frequency: float,
    *,
    constants: Mapping[str, float] | None = None,
    tolerance: float = PERIODICITY_TOLERANCE,
    smoothing: str = "exact",
    eps: float = 1e-3,
) -> PeriodicResponse:
    """The periodic steady state of one car on ``z_r = stroke sin(2 pi frequency t)``, by shooting (module notes).

    ``car`` is ``"passive"``, ``"gensys"`` or ``"polytropic"``; ``parameters`` a value
    for each of its model's parameters (:func:`car_parameters`); ``constants`` the
    air spring's (default: the built-in set). A point without a periodic state
    comes back with ``reason`` set, not raised. ``smoothing="smooth"`` (width
    ``eps``, m/s) swaps the exact terms for their smooth stand-ins, to measure
    what the smoothing of the fit changes; the map itself is exact.
    """
    _check_point(stroke, frequency)
    model = _car(car, _constants(constants), smoothing, eps)
    return _periodic(model, model.model.parameter_vector(parameters), stroke, frequency, tolerance)


def settled_response(
    car: str,
    parameters: Mapping[str, float],
    stroke: float,
    frequency: float,
    *,
    constants: Mapping[str, float] | None = None,
    tolerance: float = SETTLE_TOLERANCE,
    max_periods: int = 5000,
    initial_state: Sequence[float] | np.ndarray | None = None,
) -> PeriodicResponse:
    """The check: integrate from rest (or ``initial_state``, SI) period by period until the cycle repeats.

    Stops when ``max_i |xi_i(end) - xi_i(start)| <= tolerance * max(1, max_i |xi_i|)``
    over one period (``xi`` the state scaled as in the shooting, module notes),
    and returns the last period's harmonic (``method = "integration"``,
    ``periods`` integrated, ``residual`` the last period's change). ``reason`` is
    set if it does not settle within ``max_periods`` or CVODES fails.
    """
    _check_point(stroke, frequency)
    model = _car(car, _constants(constants))
    pv = model.model.parameter_vector(parameters)
    start = time.perf_counter()
    result = PeriodicResponse(car, float(stroke), float(frequency), method="integration")
    scale = model.scales(model.harmonic_guess(pv, stroke, frequency), stroke, frequency)
    values = model.parameters(pv, stroke, frequency, scale)
    xi = np.zeros(model.n) if initial_state is None else np.asarray(initial_state, dtype=float).ravel() / scale
    change = math.nan
    try:
        for period in range(1, max_periods + 1):
            out = model.period(x0=xi, p=values)
            xf = np.array(out["xf"]).ravel()
            change = float(np.max(np.abs(xf - xi)) / max(1.0, float(np.max(np.abs(xf)))))
            if change <= tolerance:
                result.periods, result.residual = period, change
                model.finish(result, xi, np.array(out["qf"]).ravel(), scale, values, pv)
                break
            xi = xf
        else:
            result.periods, result.residual = max_periods, change
            result.reason = f"not settled after {max_periods} periods (last change {change:.3g})"
    except RuntimeError as error:
        result.reason = f"integration failed: {_short(error)}"
    result.seconds = time.perf_counter() - start
    return result


def linear_response(
    car: str,
    parameters: Mapping[str, float],
    frequencies: float | Sequence[float] | np.ndarray,
    *,
    constants: Mapping[str, float] | None = None,
) -> np.ndarray:
    """The complex body transmissibility of the car linearised at rest (:func:`airspring.physics.linear.frequency_response`)."""
    from airspring.physics.linear import frequency_response

    model = _car(car, _constants(constants)).model
    return frequency_response(model, parameters, frequencies)


# -- the map -----------------------------------------------------------------------


@dataclass
class EquivalenceMap:
    """The map: per car, the complex transmissibility on the grid (strokes x frequencies), and what went with it.

    ``points[car][i][j]`` is the :class:`PeriodicResponse` at ``strokes[i]``,
    ``frequencies[j]``.
    """

    strokes: np.ndarray
    frequencies: np.ndarray
    design: dict[str, float]
    points: dict[str, list[list[PeriodicResponse]]]
    design_source: str = "the article's design"
    problem_source: str = ""
    wall_time: float = math.nan
    workers: int = 1
    load_average: tuple[float, ...] = ()
    limit_db: float = ERROR_LIMIT_DB

    def _array(self, car: str, attribute: str) -> np.ndarray:
        return np.array([[getattr(p, attribute) for p in row] for row in self.points[car]], dtype=float)

    def gain(self, car: str) -> np.ndarray:
        return self._array(car, "gain")

    def phase(self, car: str) -> np.ndarray:
        return self._array(car, "phase")

    def error_db(self, car: str) -> np.ndarray:
        """``20 log10(|H_car| / |H_passive|)`` (NaN where either is missing)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 20 * np.log10(self.gain(car) / self.gain("passive"))

    def excluded(self) -> list[dict[str, Any]]:
        return [
            {"car": car, "stroke": p.stroke, "frequency": p.frequency, "reason": p.reason}
            for car in CARS for row in self.points[car] for p in row if not p.ok
        ]

    def frequency_ranges(self, car: str) -> list[list[tuple[float, float]]]:
        """Per stroke, the runs of consecutive grid frequencies where ``|error| < limit`` (first, last in Hz)."""
        within = np.abs(self.error_db(car)) < self.limit_db
        ranges = []
        for row in within:
            runs, start = [], None
            for j, good in enumerate([*row, False]):
                if good and start is None:
                    start = j
                elif not good and start is not None:
                    runs.append((float(self.frequencies[start]), float(self.frequencies[j - 1])))
                    start = None
            ranges.append(runs)
        return ranges

    def largest_strokes(self, car: str) -> list[float]:
        """Per frequency, the largest stroke up to which every stroke of the grid is within the limit (NaN: none)."""
        within = np.abs(self.error_db(car)) < self.limit_db
        result = []
        for j in range(self.frequencies.size):
            largest = math.nan
            for i in range(self.strokes.size):
                if not within[i, j]:
                    break
                largest = float(self.strokes[i])
            result.append(largest)
        return result

    def summary_lines(self) -> list[str]:
        """Where each air car's gain is within the limit of the passive car's, per stroke; and the time taken."""
        lines = [f"gain error within {self.limit_db:g} dB of the passive car ({self.design_source}; "
                 f"{self.strokes.size} strokes x {self.frequencies.size} frequencies):"]
        for car in AIR_CARS:
            error = self.error_db(car)
            count = int(np.sum(np.abs(error) < self.limit_db))
            lines.append(f"  {car}: {count} of {error.size} points")
            for stroke, runs in zip(self.strokes, self.frequency_ranges(car)):
                text = ", ".join(f"{a:.3g} Hz" if a == b else f"{a:.3g}-{b:.3g} Hz" for a, b in runs) or "nowhere"
                lines.append(f"    stroke {stroke * 1e3:6.3g} mm: {text}")
            largest = self.largest_strokes(car)
            found = [f"{s * 1e3:.3g} mm at {f:.3g} Hz" for f, s in zip(self.frequencies, largest) if not math.isnan(s)]
            missing = sum(math.isnan(s) for s in largest)
            text = ", ".join(found) or "none"
            if found and missing:
                text += f"; none at the other {missing} frequencies"
            lines.append(f"    largest stroke with every smaller one within {self.limit_db:g} dB: {text}")
        excluded = self.excluded()
        if excluded:
            lines.append(f"  excluded (NaN): {len(excluded)} points")
            for item in excluded[:10]:
                lines.append(f"    {item['car']} at {item['stroke'] * 1e3:.3g} mm, {item['frequency']:.3g} Hz: {item['reason']}")
            if len(excluded) > 10:
                lines.append(f"    ... and {len(excluded) - 10} more (see {JSON_NAME})")
        load = ", ".join(f"{v:.2f}" for v in self.load_average) or "unknown"
        lines.append(f"wall time {self.wall_time:.1f} s with {self.workers} worker(s); load average {load}")
        return lines

    def document(self) -> dict[str, Any]:
        """The map as a JSON document (NaN stays NaN here; :func:`airspring.storage.dumps_strict` writes null + a note)."""
        cars = {}
        for car, text in CARS.items():
            points = self.points[car]
            entry = {
                "model": text,
                "gain": self.gain(car).tolist(),
                "phase_deg": self.phase(car).tolist(),
                "periodicity_residual": self._array(car, "residual").tolist(),
                "newton_iterations": [[p.iterations for p in row] for row in points],
                "floquet_max": self._array(car, "floquet").tolist(),
                "reasons": [[p.reason for p in row] for row in points],
            }
            if car == "polytropic":
                entry["min_volume_ratio"] = [[min(p.min_volume_ratio.values()) if p.min_volume_ratio else math.nan
                                              for p in row] for row in points]
                entry["min_bag_volume_ratio"] = [[p.min_volume_ratio.get("bag_volume_ratio", math.nan) for p in row]
                                                 for row in points]
            cars[car] = entry
        return {
            "design": dict(self.design),
            "design_units": {n: unit(n) for n in DESIGN_PARAMETERS},
            "design_source": self.design_source,
            "problem": self.problem_source,
            "road": "z_r = a sin(2 pi f t)",
            "grid": {
                "strokes": self.strokes.tolist(),
                "frequencies": self.frequencies.tolist(),
                "stroke_unit": "m",
                "frequency_unit": "Hz",
                "layout": "every array is [stroke index][frequency index]",
            },
            "transmissibility": "first harmonic of the body displacement over the road's, in periodic steady state: "
            "gain |H| (-), phase arg H (deg, in (-180, 180], positive: the body leads)",
            "cars": cars,
            "gain_error_db": {car: self.error_db(car).tolist() for car in AIR_CARS},
            "gain_error_definition": "20 log10(|H_air| / |H_passive|)",
            "within_limit": {
                "limit_db": self.limit_db,
                **{car: {
                    "points": int(np.sum(np.abs(self.error_db(car)) < self.limit_db)),
                    "frequency_ranges_per_stroke": [[list(r) for r in runs] for runs in self.frequency_ranges(car)],
                    "largest_stroke_per_frequency": self.largest_strokes(car),
                } for car in AIR_CARS},
            },
            "excluded": self.excluded(),
            "method": {
                "periodic_steady_state": "shooting on one period: Newton on x(T; x0) = x0, CVODES for x(T) and for the "
                "monodromy matrix (variational equations); first guess the describing-function balance, then the "
                "next smaller stroke's state, then integration from rest (airspring.analysis.equivalence_map)",
                "stall_tolerance": STALL_TOLERANCE,
                "monodromy_tolerances": dict(MONODROMY_TOLERANCES),
                "exact_terms": "v|v| and |v|^beta sign v exact (no smoothing)",
                "periodicity_tolerance": PERIODICITY_TOLERANCE,
                "periodicity_residual": "max over states of |x(T) - x(0)| / the state's amplitude",
                "integrator": {"solver": "cvodes", **INTEGRATOR_OPTIONS},
                "check": f"integration from rest until the cycle repeats to {SETTLE_TOLERANCE:g} "
                "(settled_response; tests/test_equivalence_map.py)",
                "floquet_max": "largest |eigenvalue| of the last Newton matrix's monodromy: below 1, a stable state",
            },
            "timing": {"wall_time_s": self.wall_time, "workers": self.workers, "load_average": list(self.load_average)},
        }


def _grid(values: Sequence[float] | np.ndarray, name: str, low: float, high: float, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).ravel()
    if array.size == 0 or not np.all(np.isfinite(array)) or np.any(array <= 0) or np.any(np.diff(array) <= 0):
        raise ParameterError(f"{name} must be finite numbers > 0 {what}, strictly increasing; got {list(values)!r}")
    if array[0] < low * (1 - 1e-9) or array[-1] > high * (1 + 1e-9):
        raise ParameterError(f"{name} must lie within [{low:g}, {high:g}] {what}; got {array[0]:g} to {array[-1]:g}")
    return array


def _column(task: tuple) -> tuple[int, dict[str, list[PeriodicResponse]]]:
    """One frequency: every stroke (upwards) of every car."""
    index, frequency, strokes, parameters, constants, tolerance = task
    column = {}
    for name in CARS:
        car = _car(name, constants)
        pv = car.model.parameter_vector(parameters[name])
        results, previous = [], None
        for stroke in strokes:
            result = _periodic(car, pv, stroke, frequency, tolerance, previous)
            results.append(result)
            previous = result if result.ok else previous
        column[name] = results
    return index, column


def _prepare(constants: Mapping[str, float]) -> None:
    """A worker's initializer: die with the parent (a killed run leaves no worker), build the integrators once."""
    from airspring.pipeline import die_with_parent

    die_with_parent()
    for name in CARS:
        _car(name, constants)


def equivalence_map(
    problem: Any,
    design: Mapping[str, float] | None = None,
    *,
    strokes: Sequence[float] | np.ndarray = DEFAULT_STROKES,
    frequencies: Sequence[float] | np.ndarray = DEFAULT_FREQUENCIES,
    workers: int = 2,
    tolerance: float = PERIODICITY_TOLERANCE,
    design_source: str | None = None,
    printer: Callable[[str], None] | None = None,
) -> EquivalenceMap:
    """The first-harmonic body transmissibility of the three cars over a grid of sine roads (module notes).

    Parameters
    ----------
    problem : Problem
        Gives the passive car, the vehicle of the air cars and the air-spring constants.
    design : mapping, optional
        The six design parameters (SI, pressure absolute), within the Table 1 box;
        default :data:`ARTICLE_DESIGN`.
    strokes, frequencies : sequence of float
        Road amplitudes (m, within [1e-6, 0.5]) and frequencies (Hz, within
        [1e-3, 100]), strictly increasing; default :data:`DEFAULT_STROKES` x
        :data:`DEFAULT_FREQUENCIES`, 8 x 16 log-spaced from 1 to 100 mm and from
        0.5 to 20 Hz.
    workers : int
        Processes (1: in this one).
    printer : callable, optional
        Gets one line per finished frequency.
    """
    chosen = check_design(ARTICLE_DESIGN if design is None else design,
                          source="design" if design_source is None else design_source)
    if design_source is None:
        design_source = "the article's design" if design is None else "the given design"
    stroke_grid = _grid(strokes, "strokes", 1e-6, 0.5, "m")
    frequency_grid = _grid(frequencies, "frequencies", 1e-3, 100.0, "Hz")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1; got {workers!r}")
    constants = {k: float(v) for k, v in problem.constants.items()}
    parameters = car_parameters(problem, chosen)
    start = time.perf_counter()
    # Low frequencies have the longest periods: hand them out first.
    tasks = [(j, float(f), tuple(stroke_grid), parameters, constants, tolerance) for j, f in enumerate(frequency_grid)]
    columns: dict[int, dict[str, list[PeriodicResponse]]] = {}
    used = min(workers, len(tasks))

    def done(index: int, column: dict[str, list[PeriodicResponse]]) -> None:
        columns[index] = column
        if printer is not None:
            bad = sum(not p.ok for c in column.values() for p in c)
            printer(f"  {frequency_grid[index]:7.3g} Hz done ({len(columns)}/{len(tasks)}; "
                    f"{time.perf_counter() - start:5.1f} s{f'; {bad} points excluded' if bad else ''})")

    if used == 1:
        for task in tasks:
            done(*_column(task))
    else:
        import multiprocessing

        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        context = multiprocessing.get_context(method)
        with context.Pool(used, initializer=_prepare, initargs=(constants,)) as pool:
            for index, column in pool.imap_unordered(_column, tasks):
                done(index, column)
    points = {car: [[columns[j][car][i] for j in range(frequency_grid.size)] for i in range(stroke_grid.size)]
              for car in CARS}
    wall = time.perf_counter() - start
    try:
        load = tuple(os.getloadavg())
    except OSError:  # pragma: no cover - not on this platform
        load = ()
    return EquivalenceMap(stroke_grid, frequency_grid, chosen, points, design_source=design_source,
                          problem_source=str(getattr(problem, "source", "")), wall_time=wall, workers=used,
                          load_average=load)


# -- files -------------------------------------------------------------------------


def map_figure(result: EquivalenceMap) -> Any:
    """Heat maps of the gain error (dB) of the GENSYS and the polytropic car, side by side."""
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    figure = Figure(figsize=(12, 4.8), layout="constrained")
    axes = figure.subplots(1, 2, sharey=True)
    errors = {car: result.error_db(car) for car in AIR_CARS}
    finite = np.concatenate([e[np.isfinite(e)] for e in errors.values()] or [np.zeros(1)])
    span = max(3.0, float(np.max(np.abs(finite))) if finite.size else 3.0)
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-span, vmax=span)

    def edges(values: np.ndarray) -> np.ndarray:
        if values.size == 1:
            return np.array([values[0] / 1.2, values[0] * 1.2])
        middle = np.sqrt(values[:-1] * values[1:])
        return np.concatenate([[values[0] ** 2 / middle[0]], middle, [values[-1] ** 2 / middle[-1]]])

    f_edges, a_edges = edges(result.frequencies), edges(result.strokes * 1e3)
    mesh = None
    for axis, car in zip(axes, AIR_CARS):
        error = errors[car]
        axis.set_facecolor("0.8")  # excluded points show grey
        mesh = axis.pcolormesh(f_edges, a_edges, np.ma.masked_invalid(error), cmap="RdBu_r", norm=norm, shading="flat")
        within = np.abs(error) < result.limit_db
        for i, stroke in enumerate(result.strokes * 1e3):
            for j, frequency in enumerate(result.frequencies):
                value = error[i, j]
                text = "x" if not np.isfinite(value) else f"{value:.1f}"
                axis.text(frequency, stroke, text, ha="center", va="center", fontsize=6,
                          fontweight="bold" if within[i, j] else "normal",
                          color="black" if not np.isfinite(value) or abs(value) < 0.6 * span else "white")
                if within[i, j]:  # outline the cells within the limit
                    axis.add_patch(Rectangle((f_edges[j], a_edges[i]), f_edges[j + 1] - f_edges[j], a_edges[i + 1] - a_edges[i],
                                             fill=False, edgecolor="black", linewidth=1.0))
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("road frequency (Hz)")
        axis.set_title(f"{car}: body gain error vs passive (dB)\noutlined: |error| < {result.limit_db:g} dB",
                       fontsize=10)
    axes[0].set_ylabel("road stroke (mm)")
    figure.colorbar(mesh, ax=list(axes), label="20 log10(|H_air| / |H_passive|) (dB)")
    figure.suptitle(f"Where the equivalence holds ({result.design_source}); x: excluded", fontsize=11)
    return figure


def write_equivalence_map(result: EquivalenceMap, folder: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``equivalence_map.json`` (strict JSON) and ``equivalence_map.png`` into ``folder``, each atomically."""
    import io

    from airspring.storage import dumps_strict, write_atomic

    folder = Path(folder)
    json_path, png_path = folder / JSON_NAME, folder / PNG_NAME
    write_atomic(json_path, dumps_strict(result.document()))
    buffer = io.BytesIO()
    map_figure(result).savefig(buffer, dpi=120, format="png")
    write_atomic(png_path, buffer.getvalue())
    return json_path, png_path

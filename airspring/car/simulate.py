"""Integrate the full car over a :class:`~airspring.car.roads.CarRoad` with CVODES.

As :mod:`airspring.analysis.simulation` does for the quarter cars: SUNDIALS
CVODES (variable-order BDF, ``casadi.integrator``) at tight tolerances, never
stepped across an edge of the road. The horizon is split at
:meth:`CarRoad.edges` (every corner's jumps and the rear start ``t = delay``);
on each smooth stretch every corner's road is the CasADi expression of its
track's piece (:meth:`Road.symbolic`, the rear ones in ``t - delay``, or the
held level ground before the rear start), and at a jump time the state is mapped
by the model's jump map with the four corners' jumps (each wheel's velocity is
kicked by ``c_ti jump_i / m_ui``, model.md section 4).

A stretch on which every corner's road is affine in time (the pieces of exact
square and sawtooth roads, the held ground) is integrated by an integrator that
takes the road's values and rates at the stretch's start as parameters, shared by
every stretch with the same local output grid: building a CVODES integrator costs
more than integrating a stretch.

The car starts at rest: with the four corners' roads at one height ``h`` at the
start, on it (:meth:`FullCarModel.initial_state`); otherwise (left and right
tracks differing at the start) in its static equilibrium on them, solved by
Newton's method for the positions with every velocity zero.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from airspring.analysis.simulation import DEFAULT_TOLERANCES, Trajectory
from airspring.car.roads import CORNERS, CarRoad
from airspring.errors import ParameterError, SolveError
from airspring.physics.model import Model
from airspring.registry import FULL_CAR_BODY_RATES, FULL_CAR_BODY_STATES

__all__ = ["FullCarTrajectory", "simulate_full_car", "static_equilibrium", "rest_function", "road_inputs",
           "chain_states", "grid_inputs", "outputs_on_grid", "integration_options"]


@dataclass(frozen=True, eq=False)
class FullCarTrajectory(Trajectory):
    """Named trajectories of one full-car simulation on a time grid.

    As :class:`~airspring.analysis.simulation.Trajectory`: ``states`` and
    ``outputs`` map the model's names to arrays; at a grid time that is a road
    jump the value just after it, except at the last time. ``road_displacement``
    and ``road_rate`` have shape ``(4, n_times)`` in corner order;
    ``inputs`` maps the model's input names (``road_displacement_front_left``, ...)
    to their rows. ``trajectory[name]`` looks a name up in outputs, states, then inputs.
    """

    inputs: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in self.inputs:
            return self.inputs[name]
        try:
            return super().__getitem__(name)
        except KeyError:
            raise KeyError(
                f"{name!r} is not a state, output or input of {self.model}; "
                f"available: {', '.join([*self.outputs, *self.states, *self.inputs])}"
            ) from None


def road_inputs(model: Model, road: CarRoad, times: np.ndarray, *, side: str = "right") -> np.ndarray:
    """The model's input vector ``u`` on ``times``: shape ``(n_inputs, n_times)``, in ``model.inputs`` order."""
    z, v = road.displacement(times, side=side), road.rate(times, side=side)
    rows = {}
    for k, corner in enumerate(CORNERS):
        rows[f"road_displacement_{corner}"] = z[k]
        rows[f"road_rate_{corner}"] = v[k]
    missing = [n for n in model.inputs if n not in rows]
    if missing:
        raise ParameterError(f"{model.name} is not a full car: its inputs {', '.join(missing)} are no corner's road")
    return np.vstack([rows[n] for n in model.inputs])


def _checked_heights(heights: Sequence[float]) -> np.ndarray:
    values = np.asarray(heights, dtype=float).ravel()
    if values.size != len(CORNERS) or not np.all(np.isfinite(values)):
        raise ParameterError(f"heights must be {len(CORNERS)} finite road heights (m); got {heights!r}")
    return values


def rest_function(model: Model, heights: Sequence[float]) -> ca.Function:
    """``p -> x``: the state at rest on constant corner road heights (m, corner order), every velocity zero.

    A CasADi Function of the model's parameter vector, so it can be called with numbers
    (:func:`static_equilibrium`) or symbols (the exported simulators and identification,
    :mod:`airspring.export.full_car_simulators`). On equal heights the state does not depend on
    ``p`` (:meth:`~airspring.physics.full_car.FullCarModel.initial_state`); otherwise Newton's
    method (``casadi.rootfinder``, ``error_on_fail``) for the body's and wheels' positions, from
    the car standing on the heights' mean, each air corner's internal states at its element's rest
    state at the corner's deflection (:attr:`~airspring.physics.full_car.FullCarModel.internal_rest`:
    any element, whatever its states).
    """
    heights = _checked_heights(heights)
    p = type(model.p).sym("p", model.p.shape[0])
    if np.all(heights == heights[0]):
        return ca.Function("full_car_rest", [p], [ca.DM(model.initial_state(float(heights[0])))], ["p"], ["x"])
    guess = model.initial_state(float(heights.mean()))
    for k, corner in enumerate(CORNERS):
        guess[model.state_index(f"wheel_displacement_{corner}")] = heights[k]
    # the unknowns are the body's and the wheels' positions; their rates are zero, and each air
    # corner's internal states are its element's rest state at the corner's deflection
    positions = [model.state_index(n) for n in (*FULL_CAR_BODY_STATES, *(f"wheel_displacement_{c}" for c in CORNERS))]
    velocities = [model.state_index(n) for n in (*FULL_CAR_BODY_RATES, *(f"wheel_velocity_{c}" for c in CORNERS))]
    internal = [i for i in range(model.n_states) if i not in positions and i not in velocities]
    unknown = ca.SX.sym("positions", len(positions))
    parameters = ca.SX.sym("p", model.p.shape[0])
    state = ca.SX.zeros(model.n_states)
    for n, i in enumerate(positions):
        state[i] = unknown[n]
    if internal:
        rest = ca.Function("internal_rest", [model.x, model.p], [model.internal_rest])
        internal_state = rest(state, parameters)
        for n, i in enumerate(internal):
            state[i] = internal_state[n]
    named = {f"road_displacement_{c}": heights[k] for k, c in enumerate(CORNERS)}
    u = ca.DM([named.get(n, 0.0) for n in model.inputs])  # every rate zero
    residual = model.rhs(state, u, parameters)[velocities]
    solver = ca.rootfinder("full_car_rest_newton", "newton",
                           ca.Function("rest", [unknown, parameters], [residual]),
                           {"abstol": 1e-13, "max_iter": 100, "error_on_fail": True})
    to_state = ca.Function("rest_state", [unknown, parameters], [state])
    return ca.Function("full_car_rest", [p], [to_state(solver(ca.DM(guess[positions]), p), p)], ["p"], ["x"])


def static_equilibrium(model: Model, parameters: Mapping[str, float], heights: Sequence[float]) -> np.ndarray:
    """The state at rest on constant corner road heights (m, corner order): every velocity zero.

    :func:`rest_function` with numbers; a failure of Newton's method raises :class:`SolveError`.
    """
    heights = _checked_heights(heights)
    p = model.parameter_vector(parameters)
    try:
        return np.array(rest_function(model, heights)(p)).ravel()
    except RuntimeError as error:
        raise SolveError(f"{model.name}: Newton found no static equilibrium on heights {heights}: {error}") from error


class _Stretches:
    """CVODES integrators for the smooth stretches (module notes); affine ones shared."""

    def __init__(self, model: Model, road: CarRoad, p: Any, options: Mapping[str, Any]) -> None:
        self.model, self.road, self.p, self.options = model, road, p, dict(options)
        self.affine: dict[tuple[float, ...], ca.Function] = {}
        self.t = ca.SX.sym("t")

    def _corner_expressions(self, t_a: float, t_b: float) -> list[tuple[Any, Any]]:
        """``(z, v)`` of each corner's road on the stretch, in the SX time ``t``."""
        road, t, middle = self.road, self.t, 0.5 * (t_a + t_b)
        result, built = [], {}
        for k, track in enumerate(road.tracks):
            shift = 0.0 if k < 2 else road.delay
            if middle < shift:  # the rear before its start: level ground
                result.append((ca.SX(float(track.displacement(0.0))), ca.SX(0.0)))
                continue
            piece = None
            if track.exact:  # no edge inside the stretch: one piece of the track
                piece = track.pieces(max(0.0, t_a - shift), t_b - shift)[0][2]
            key = (id(track), shift, piece)  # equal tracks: one expression for left and right
            if key not in built:
                built[key] = track.symbolic(t - shift, piece=piece)
            result.append(built[key])
        return result

    def _u(self, corners: list[tuple[Any, Any]]) -> Any:
        named = {}
        for k, corner in enumerate(CORNERS):
            named[f"road_displacement_{corner}"], named[f"road_rate_{corner}"] = corners[k]
        return ca.vertcat(*[named[n] for n in self.model.inputs])

    def __call__(self, state: Any, t_a: float, grid: list[float]) -> Any:
        corners = self._corner_expressions(t_a, grid[-1])
        u = self._u(corners)
        model, t = self.model, self.t
        if not any(ca.depends_on(v, t) for _, v in corners):
            values = np.array(ca.Function("u", [t], [u])(t_a)).ravel()
            rates = np.array(ca.Function("v", [t], [ca.jacobian(u, t)])(t_a)).ravel()
            local = tuple(round(time - t_a, 12) for time in grid)
            if local not in self.affine:
                tau, start, slope = ca.SX.sym("tau"), ca.SX.sym("u_start", u.numel()), ca.SX.sym("u_rate", u.numel())
                ode = model.rhs(model.x, start + slope * tau, model.p)
                dae = {"x": model.x, "p": ca.vertcat(model.p, start, slope), "t": tau, "ode": ode}
                self.affine[local] = ca.integrator(f"{model.name}_affine_{len(self.affine)}", "cvodes", dae, 0.0,
                                                   list(local), self.options)
            result = self.affine[local](x0=state, p=ca.vertcat(self.p, values, rates))["xf"]
        else:
            dae = {"x": model.x, "p": model.p, "t": t, "ode": model.rhs(model.x, u, model.p)}
            integrator = ca.integrator(f"{model.name}_stretch", "cvodes", dae, t_a, grid, self.options)
            result = integrator(x0=state, p=self.p)["xf"]
        return result


def _time_grid(times: Sequence[float] | np.ndarray) -> np.ndarray:
    grid = np.asarray(times, dtype=float).ravel()
    if grid.size < 2 or not np.all(np.isfinite(grid)) or np.any(np.diff(grid) <= 0) or grid[0] < 0:
        raise ParameterError("times must be at least two finite, strictly increasing values >= 0 s")
    return grid


def integration_options(road: CarRoad, reltol: float, abstol: float) -> dict[str, Any]:
    """CVODES's options on a car road: the package's defaults, the tolerances, the road's step limit."""
    options = {**DEFAULT_TOLERANCES, "reltol": float(reltol), "abstol": float(abstol)}
    if road.integration_step_limit:
        options["max_step_size"] = road.integration_step_limit
    return options


def chain_states(model: Model, road: CarRoad, grid: np.ndarray, p: Any, state: Any, options: Mapping[str, Any]) -> Any:
    """The states on ``grid`` (``n_x`` by ``n_times``) from ``state`` at ``grid[0]``: the road's smooth
    stretches integrated by CVODES, joined by the jump map (module notes).

    Numbers in (``p`` and ``state`` as arrays or DM), a DM out; symbols in (MX), an expression
    out, the chain the exported simulators are made of
    (:mod:`airspring.export.full_car_simulators`). At a grid time that is a jump the state just after it.
    """
    stretches = _Stretches(model, road, p, options)
    jumps = {time: sizes for time, sizes in road.jumps(grid[0], grid[-1])}
    blocks = [state]
    for t_a, t_b in road.pieces(grid[0], grid[-1]):
        inside = np.nonzero((grid > t_a) & (grid <= t_b))[0]
        outputs_at = [float(grid[i]) for i in inside if grid[i] < t_b] + [t_b]
        try:
            values = stretches(state, t_a, outputs_at)
        except RuntimeError as error:
            raise SolveError(
                f"CVODES failed for {model.name} on road {road.name!r} over [{t_a:g}, {t_b:g}] s: {error}"
            ) from error
        state = values[:, -1]
        if t_b in jumps:
            state = model.jump_function(state, jumps[t_b], p)
        if inside.size:
            on_jump = grid[inside[-1]] == t_b and t_b in jumps  # at a jump on the grid, the state after it
            blocks += [values[:, : inside.size - 1], state if on_jump else values[:, inside.size - 1]]
    return ca.horzcat(*blocks)


def grid_inputs(model: Model, road: CarRoad, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The model's inputs ``u``, the corners' road displacements and rates on ``grid``, each the left
    limit at the last time."""
    u = road_inputs(model, road, grid)
    u[:, -1] = road_inputs(model, road, grid[-1:], side="left")[:, 0]
    z, v = road.displacement(grid), road.rate(grid)
    z[:, -1] = road.displacement(grid[-1], side="left")[:, 0]
    v[:, -1] = road.rate(grid[-1], side="left")[:, 0]
    return u, z, v


def outputs_on_grid(model: Model, samples: Any, u: np.ndarray, p: Any) -> list[Any]:
    """The model's outputs at every column of ``samples`` (numbers or symbols), in ``model.outputs`` order."""
    count = u.shape[1]
    evaluated = model.output_function.map(count)(samples, ca.DM(u), ca.repmat(p, 1, count))
    return list(evaluated) if isinstance(evaluated, (list, tuple)) else [evaluated]


def simulate_full_car(
    model: Model,
    parameters: Mapping[str, float],
    road: CarRoad,
    *,
    times: Sequence[float] | np.ndarray,
    reltol: float = 1e-10,
    abstol: float = 1e-12,
    start: Sequence[float] | np.ndarray | None = None,
) -> FullCarTrajectory:
    """Simulate a full car (:func:`~airspring.physics.full_car.build_full_car`) on a car road.

    Parameters
    ----------
    model : FullCarModel
        Any suspension per axle, exact or smooth (the smoothing width at its setting).
    parameters : mapping
        A value for every name in ``model.parameters``
        (:func:`~airspring.physics.full_car.full_car_parameters`).
    road : CarRoad
        The four corners' roads (:func:`airspring.car.roads.car_road`).
    times : array
        Output times, strictly increasing, ``>= 0``; the first is the start time.
    reltol, abstol : float
        CVODES tolerances.
    start : array, optional
        The initial state; default at rest (module notes).

    Returns
    -------
    FullCarTrajectory

    Raises
    ------
    SolveError
        If CVODES fails (its message and the stretch are given).
    """
    if not isinstance(road, CarRoad):
        raise ParameterError(f"road must be a CarRoad (airspring.car.roads.car_road); got {type(road).__name__}")
    grid = _time_grid(times)
    p = model.parameter_vector(parameters)
    if start is None:
        state = static_equilibrium(model, parameters, road.displacement(grid[0]).ravel())
    else:
        state = np.asarray(start, dtype=float).ravel()
        if state.size != model.n_states or not np.all(np.isfinite(state)):
            raise ParameterError(f"start must have {model.n_states} finite entries ({', '.join(model.states)}); "
                                 f"got {state.size}")
    options = integration_options(road, reltol, abstol)
    samples = np.array(chain_states(model, road, grid, ca.DM(p), ca.DM(state), options))
    u, z, v = grid_inputs(model, road, grid)
    evaluated = outputs_on_grid(model, samples, u, ca.DM(p))
    return FullCarTrajectory(
        time=grid,
        states={name: samples[i] for i, name in enumerate(model.states)},
        outputs={name: np.array(value).ravel() for name, value in zip(model.outputs, evaluated)},
        road_displacement=z,
        road_rate=v,
        model=model.name,
        settings={"integrator": "cvodes", **options, "smoothing": model.settings.get("smoothing"),
                  "speed": road.speed, "delay": road.delay, "right_track": road.right_track},
        inputs={name: u[i] for i, name in enumerate(model.inputs)},
    )

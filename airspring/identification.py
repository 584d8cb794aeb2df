"""The identification: collocate both cars on every road and let Ipopt find the design.

Pipeline of :func:`identify`:

1. For every road, a mesh with an edge at each jump of the road
   (:func:`airspring.collocation.make_mesh`), the road at the collocation points,
   and the target: the passive car's body displacement, collocated on the same
   mesh by marching its collocation equations (the passive car has no free
   parameter, so in the NLP its equations would only reproduce this solution at
   a higher cost), or measured samples.
2. The air car marched on the same meshes at the initial design: a starting
   point that satisfies the collocation equations (model.md section 7).
3. One NLP over all roads, sharing the six design parameters, scaled to [0, 1]
   in the Table 1 box (logarithmically by default); states scaled by their
   largest value in the initial trajectory. The interval equations are one
   CasADi Function mapped over the intervals of each road.
4. Ipopt solves it for each smoothing width of the schedule, largest first, each
   solve warm-started from the last.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from airspring.air_spring import (
    DESIGN_PARAMETERS,
    RESPONSE_COEFFICIENTS,
    VEHICLE_PARAMETERS,
    build_air_quarter_car,
    coefficient_expressions,
    coefficients,
)
from airspring.collocation import CollocationTrajectory, Mesh, interval_function, make_mesh, march, road_inputs
from airspring.errors import SolveError
from airspring.problem import Problem, RoadCase
from airspring.quarter_car import build_passive_quarter_car

__all__ = ["identify", "IdentificationResult", "RoadFit", "DEFAULT_IPOPT_OPTIONS"]

#: Ipopt options used unless the problem overrides them. MUMPS's own scaling is
#: switched off: the NLP is scaled by construction, and with MUMPS scaling on, the
#: first factorisation of this KKT system was seen to stall (model.md section 7).
DEFAULT_IPOPT_OPTIONS: dict[str, Any] = {
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "max_iter": 500,
    "linear_solver": "mumps",
    "mumps_permuting_scaling": 0,
    "mumps_scaling": 0,
    "mumps_pivot_order": 2,
    "nlp_scaling_method": "none",
    "mu_strategy": "adaptive",
}

_WARM_START_OPTIONS: dict[str, Any] = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-5,
}


@dataclass(frozen=True, eq=False)
class RoadFit:
    """The fit on one road, from the collocation solution.

    ``rms_error`` is ``sqrt((1/T) int (z_passive - z_air)^2 dt)`` (m), ``nrmse`` that
    over the RMS of the target, ``max_error`` the largest absolute difference (m)
    on the validation grid.
    """

    name: str
    weight: float
    rms_error: float
    nrmse: float
    max_error: float
    target_rms: float
    air: CollocationTrajectory
    target: CollocationTrajectory | None
    mesh: Mesh


@dataclass(frozen=True, eq=False)
class IdentificationResult:
    """What :func:`identify` found, in SciPy's vocabulary (``success``, ``status``, ...)."""

    success: bool
    status: str
    message: str
    design: dict[str, float]
    coefficients: dict[str, float]
    objective: float
    roads: tuple[RoadFit, ...]
    at_bounds: dict[str, str]
    nit: int
    stages: tuple[dict[str, Any], ...]
    timing: dict[str, float]
    problem: Problem
    history: tuple[dict[str, float], ...] = field(default=())
    diagnostics: dict[str, Any] = field(default_factory=dict)

    @property
    def x(self) -> np.ndarray:
        """The design as a vector, in the order of ``DESIGN_PARAMETERS``."""
        return np.array([self.design[n] for n in DESIGN_PARAMETERS])

    @property
    def fun(self) -> float:
        return self.objective


@dataclass(eq=False)
class _RoadData:
    case: RoadCase
    mesh: Mesh
    inputs: np.ndarray
    initial_state: np.ndarray
    target: CollocationTrajectory | None
    target_points: np.ndarray | None  # (d + 1, N) target at every point (passive target)
    samples: tuple[Any, np.ndarray, np.ndarray] | None  # (evaluation matrix, values, weights)
    target_mean_square: float
    kicks: np.ndarray  # (n_x, N) state jump at the start of every interval


class _Progress(ca.Callback):
    """Ipopt iteration callback: records and prints iteration, objective, infeasibility."""

    def __init__(self, n_x: int, n_g: int, lbg: np.ndarray, ubg: np.ndarray, printer: Callable[[str], None] | None):
        ca.Callback.__init__(self)
        self.n_x, self.n_g = n_x, n_g
        self.lbg, self.ubg = lbg, ubg
        self.printer = printer
        self.records: list[dict[str, float]] = []
        self.stage = ""
        self.construct("airspring_progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.n_x)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.n_g)
        return ca.Sparsity(0, 0)

    def eval(self, arguments: list) -> list:
        g = np.array(arguments[ca.nlpsol_out().index("g")]).ravel()
        objective = float(arguments[ca.nlpsol_out().index("f")])
        violation = float(np.max(np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0), initial=0.0))
        iteration = len([r for r in self.records if r["stage"] == self.stage])
        record = {"stage": self.stage, "iteration": iteration, "objective": objective, "inf_pr": violation}
        self.records.append(record)
        if self.printer is not None:
            self.printer(f"{self.stage:>10s} {iteration:4d}  objective {objective:.6e}  inf_pr {violation:.2e}")
        return [0]


def _vehicle_vector(problem: Problem) -> np.ndarray:
    return np.array([problem.vehicle_parameters[n] for n in VEHICLE_PARAMETERS])


def _sample_matrix(mesh: Mesh, times: np.ndarray) -> Any:
    """Sparse map from the body displacement at every point (column-major (d+1, N)) to sample times."""
    k = np.clip(np.searchsorted(mesh.start, times, side="right") - 1, 0, mesh.n_intervals - 1)
    tau = (times - mesh.start[k]) / mesh.length[k]
    basis = mesh.scheme.interpolation_matrix(tau)  # (d + 1, n)
    width = mesh.scheme.degree + 1
    rows = np.repeat(np.arange(times.size), width)
    columns = (k[:, None] * width + np.arange(width)[None, :]).ravel()
    values = basis.T.ravel()
    return ca.DM.triplet(rows.tolist(), columns.tolist(), values.tolist(), times.size, mesh.n_intervals * width)


def _trapezoid_weights(times: np.ndarray) -> np.ndarray:
    weights = np.zeros(times.size)
    steps = np.diff(times)
    weights[:-1] += steps / 2
    weights[1:] += steps / 2
    return weights / (times[-1] - times[0])


def _prepare_road(case: RoadCase, problem: Problem, passive_model, air_model) -> _RoadData:
    mesh_options = dict(problem.mesh)
    mesh = make_mesh(
        case.road,
        problem.horizon,
        intervals_per_second=float(mesh_options["intervals_per_second"]),
        degree=int(mesh_options["degree"]),
        scheme=str(mesh_options["scheme"]),
        grading=float(mesh_options.get("grading", 1.0)),
    )
    inputs = road_inputs(case.road, mesh)
    start_height = float(case.road.displacement(0.0))
    initial_state = air_model.initial_state(start_height)
    n_x = air_model.n_states
    wheel = air_model.state_index("wheel_velocity")
    vehicle = problem.vehicle_parameters
    kicks = np.zeros((n_x, mesh.n_intervals))
    kicks[wheel] = vehicle["tyre_damping_coefficient"] * mesh.jump_before / vehicle["unsprung_mass"]
    if case.target is None:
        passive = march(
            passive_model,
            mesh,
            inputs,
            passive_model.parameter_vector(problem.passive_parameters),
            passive_model.initial_state(start_height),
        )
        points = passive.values("body_displacement").T  # (d + 1, N)
        gram = mesh.scheme.gram
        mean_square = float(np.sum(mesh.length * np.sum(points * (gram @ points), axis=0)) / problem.horizon)
        return _RoadData(case, mesh, inputs, initial_state, passive, points, None, mean_square, kicks)
    target = case.target
    inside = (target.time >= mesh.horizon[0]) & (target.time <= mesh.horizon[1])
    times, values = target.time[inside], target.body_displacement[inside]
    weights = _trapezoid_weights(times)
    matrix = _sample_matrix(mesh, times)
    mean_square = float(np.sum(weights * values**2))
    return _RoadData(case, mesh, inputs, initial_state, None, None, (matrix, values, weights), mean_square, kicks)


def identify(
    problem: Problem,
    *,
    initial_design: Mapping[str, float] | None = None,
    printer: Callable[[str], None] | None = None,
) -> IdentificationResult:
    """Identify the air-spring design whose body response best matches the target.

    Parameters
    ----------
    problem : Problem
        Roads, targets, bounds, mesh and solver options.
    initial_design : mapping, optional
        Overrides the problem's initial guess (used by multistart).
    printer : callable, optional
        Receives one line per Ipopt iteration (``print`` for a live log).

    Returns
    -------
    IdentificationResult
        ``success`` is Ipopt's own verdict on the last stage; a result whose
        ``success`` is False is not an optimum and is marked as such everywhere.
    """
    clock = time.perf_counter()
    design_space = problem.design
    guess = dict(design_space.initial if initial_design is None else initial_design)
    passive_model = build_passive_quarter_car(smoothing="exact")
    air_model = build_air_quarter_car(problem.constants, smoothing="smooth", parametrisation="coefficients")
    n_x = air_model.n_states
    vehicle = _vehicle_vector(problem)
    eps_schedule = tuple(float(e) for e in problem.eps_schedule)
    road_data = [_prepare_road(case, problem, passive_model, air_model) for case in problem.roads]

    guess_coefficients = coefficients(guess, problem.constants)
    p_guess = np.concatenate([[guess_coefficients[n] for n in RESPONSE_COEFFICIENTS], vehicle])
    initial_air = [
        march(air_model, data.mesh, data.inputs, p_guess, data.initial_state, eps=eps_schedule[0]) for data in road_data
    ]
    largest = np.max(np.hstack([np.abs(t.states).reshape(n_x, -1) for t in initial_air]), axis=1)
    scale = np.maximum(largest, 1e-3)

    # --- the NLP ---------------------------------------------------------------
    theta = ca.MX.sym("theta", len(DESIGN_PARAMETERS))
    eps = ca.MX.sym("eps")
    design_expression = design_space.from_unit(theta)
    coefficient_values = coefficient_expressions(design_expression, problem.constants)
    scheme = road_data[0].mesh.scheme
    step = interval_function(air_model, scheme)
    degree = scheme.degree
    body = air_model.state_index("body_displacement")

    # The four response coefficients are carried per interval as variables tied by
    # equality to their neighbour, and tied to the design only at the first
    # interval of each road. A parameter shared by every interval would make six
    # dense rows in the Hessian of the Lagrangian, whose colouring CasADi does in
    # time quadratic in the number of intervals (3.5 s at 800 intervals, 0.3 s at
    # 200); carried this way, every block stays local and building is linear.
    coefficient_scale = np.array([guess_coefficients[n] for n in RESPONSE_COEFFICIENTS])
    design_coefficients_scaled = ca.vertcat(*[coefficient_values[n] for n in RESPONSE_COEFFICIENTS]) / ca.DM(coefficient_scale)
    variables = [theta]
    lower = [np.zeros(theta.numel())]
    upper = [np.ones(theta.numel())]
    initial = [design_space.to_unit(guess)]
    constraints = []
    objective_terms = []
    blocks = []
    offset = theta.numel()
    for data, air in zip(road_data, initial_air):
        n = data.mesh.n_intervals
        start = ca.MX.sym(f"{data.case.name}_start", n_x, n)
        points = ca.MX.sym(f"{data.case.name}_points", n_x, n * degree)
        carried = ca.MX.sym(f"{data.case.name}_coefficients", len(RESPONSE_COEFFICIENTS), n)
        p = ca.vertcat(carried * ca.repmat(ca.DM(coefficient_scale), 1, n), ca.repmat(ca.DM(vehicle), 1, n))
        residual, end = step.map(n)(start, points, ca.DM(data.mesh.length).T, ca.DM(data.inputs), p, eps, ca.DM(scale))
        continuity = start[:, 1:] - end[:, :-1] - ca.DM(data.kicks[:, 1:] / scale[:, None])
        constraints += [
            ca.vec(residual),
            ca.vec(continuity),
            ca.vec(carried[:, 1:] - carried[:, :-1]),
            carried[:, 0] - design_coefficients_scaled,
        ]
        start_lower = np.full((n_x, n), -np.inf)
        start_upper = np.full((n_x, n), np.inf)
        start_lower[:, 0] = start_upper[:, 0] = data.initial_state / scale
        variables += [ca.vec(start), ca.vec(points), ca.vec(carried)]
        lower += [start_lower.T.ravel(), np.full(n_x * n * degree, -np.inf), np.full(carried.numel(), -np.inf)]
        upper += [start_upper.T.ravel(), np.full(n_x * n * degree, np.inf), np.full(carried.numel(), np.inf)]
        initial += [
            (air.states[:, :, 0] / scale[:, None]).T.ravel(),
            (air.states[:, :, 1:] / scale[:, None, None]).transpose(1, 2, 0).ravel(),
            np.ones(carried.numel()),
        ]
        z_points = scale[body] * ca.vertcat(start[body, :], ca.reshape(points[body, :], degree, n))
        if data.target_points is not None:
            error = z_points - ca.DM(data.target_points)
            integral = ca.dot(ca.DM(data.mesh.length), ca.sum1(error * ca.mtimes(ca.DM(data.mesh.scheme.gram), error)).T)
            mean_square = integral / problem.horizon
        else:
            matrix, values, weights = data.samples
            error = ca.mtimes(matrix, ca.vec(z_points)) - ca.DM(values)
            mean_square = ca.dot(ca.DM(weights) * error, error)
        objective_terms.append(mean_square)
        blocks.append((offset, n))
        offset += n_x * n * (degree + 1) + carried.numel()

    x = ca.vertcat(*variables)
    g = ca.vertcat(*constraints)
    weights = [case.weight for case in problem.roads]
    objective = sum(w * term for w, term in zip(weights, objective_terms))
    mean_squares = ca.Function("mean_squares", [x, eps], objective_terms)
    reference = sum(w * data.target_mean_square for w, data in zip(weights, road_data))
    lbx, ubx, x_start = np.concatenate(lower), np.concatenate(upper), np.concatenate(initial)
    lbg = ubg = np.zeros(g.numel())

    progress = _Progress(x.numel(), g.numel(), lbg, ubg, printer)
    ipopt_options = {**DEFAULT_IPOPT_OPTIONS, "obj_scaling_factor": 1.0 / max(reference, 1e-12), **dict(problem.solver)}
    base = {"ipopt": {**ipopt_options, "print_level": 0, "sb": "yes"}, "print_time": False, "iteration_callback": progress}
    nlp = {"x": x, "p": eps, "f": objective, "g": g}
    cold = ca.nlpsol("airspring_identification", "ipopt", nlp, base)
    build_seconds = time.perf_counter() - clock

    # --- solve: continuation in eps ---------------------------------------------
    clock = time.perf_counter()
    constraint_function = ca.Function("g", [x, eps], [g])
    initial_infeasibility = float(np.max(np.abs(np.array(constraint_function(x_start, eps_schedule[0])))))
    stages: list[dict[str, Any]] = []
    solution: dict[str, Any] = {}
    warm = None
    stats: dict[str, Any] = {}
    for index, width in enumerate(eps_schedule):
        progress.stage = f"eps={width:.0e}"
        if index == 0:
            solution = cold(x0=x_start, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=width)
            stats = cold.stats()
        else:
            if warm is None:
                warm_options = {**base, "ipopt": {**base["ipopt"], **_WARM_START_OPTIONS}}
                warm = ca.nlpsol("airspring_identification_warm", "ipopt", nlp, warm_options)
            solution = warm(
                x0=solution["x"], lam_x0=solution["lam_x"], lam_g0=solution["lam_g"],
                lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, p=width,
            )
            stats = warm.stats()
        timings = {k[2:]: float(v) for k, v in stats.items() if k.startswith("t_wall_")}
        stages.append(
            {
                "timing": timings,
                "eps": width,
                "status": stats.get("return_status", "unknown"),
                "success": bool(stats.get("success", False)),
                "iterations": int(stats.get("iter_count", 0)),
                "objective": float(solution["f"]),
            }
        )
        if not stats.get("success", False):
            break
    solve_seconds = time.perf_counter() - clock

    final = np.array(solution["x"]).ravel()
    theta_value = final[: theta.numel()]
    design = {n: float(v) for n, v in design_space.from_unit(theta_value).items()}
    design_coefficients = coefficients(design, problem.constants)
    last_eps = stages[-1]["eps"]
    per_road = [float(v) for v in mean_squares.call([final, last_eps])]
    fits = []
    for data, (start_offset, n), ms in zip(road_data, blocks, per_road):
        size = n_x * n
        start_values = final[start_offset : start_offset + size].reshape(n, n_x).T
        point_values = final[start_offset + size : start_offset + size * (degree + 1)].reshape(n, degree, n_x)
        states = np.empty((n_x, n, degree + 1))
        states[:, :, 0] = start_values * scale[:, None]
        states[:, :, 1:] = point_values.transpose(2, 0, 1) * scale[:, None, None]
        air = CollocationTrajectory(data.mesh, states, air_model.states)
        sample_times = np.arange(0.0, problem.horizon + 1e-12, float(problem.validation.get("sample_step", 1e-3)))
        if data.target is not None:
            difference = data.target.evaluate("body_displacement", sample_times) - air.evaluate("body_displacement", sample_times)
        else:
            difference = data.samples[1] - np.array(ca.mtimes(data.samples[0], ca.DM(states[body].T.ravel()))).ravel()
        rms = math.sqrt(max(ms, 0.0))
        fits.append(
            RoadFit(
                name=data.case.name,
                weight=data.case.weight,
                rms_error=rms,
                nrmse=rms / math.sqrt(data.target_mean_square),
                max_error=float(np.max(np.abs(difference))),
                target_rms=math.sqrt(data.target_mean_square),
                air=air,
                target=data.target,
                mesh=data.mesh,
            )
        )
    at_bounds = {}
    for i, name in enumerate(DESIGN_PARAMETERS):
        if theta_value[i] <= 1e-6:
            at_bounds[name] = "lower"
        elif theta_value[i] >= 1 - 1e-6:
            at_bounds[name] = "upper"
    success = all(stage["success"] for stage in stages) and len(stages) == len(eps_schedule)
    last = stages[-1]
    message = (
        f"Ipopt converged ({last['status']}) in {sum(s['iterations'] for s in stages)} iterations "
        f"over {len(stages)} smoothing stage(s)"
        if success
        else f"Ipopt did not converge: {last['status']} at eps = {last['eps']:g} m/s (stage {len(stages)} of {len(eps_schedule)})"
    )
    return IdentificationResult(
        success=success,
        status=str(last["status"]),
        message=message,
        design=design,
        coefficients=design_coefficients,
        objective=float(solution["f"]),
        roads=tuple(fits),
        at_bounds=at_bounds,
        nit=sum(s["iterations"] for s in stages),
        stages=tuple(stages),
        timing={"build": build_seconds, "solve": solve_seconds},
        problem=problem,
        history=tuple(progress.records),
        diagnostics={
            "initial_infeasibility": initial_infeasibility,
            "n_variables": int(x.numel()),
            "n_constraints": int(g.numel()),
            "state_scale": dict(zip(air_model.states, scale.tolist())),
            "initial_design": guess,
        },
    )

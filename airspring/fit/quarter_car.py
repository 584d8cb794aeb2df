"""The quarter car as a plant of the one transcription (:mod:`airspring.fit.plant`).

Segments are the problem's roads, each on a mesh with an edge at every road
jump (:func:`problem_mesh`), the road at the collocation points, and its
target: the passive car collocated on the same mesh (it has no free
parameter, so inside the NLP its equations would only reproduce its march at
a higher cost: it is marched once and its values are the NLP's parameters) or
measured samples. The terms are the body displacement and, with weights in
``[objective]``, the ride terms (:func:`term_combinations`), each scaled to the
body displacement's mean square on its road. The carried parameters are the
element's own (:attr:`~airspring.physics.springs.base.AirSpring.parameters`:
GENSYS's four response coefficients, the polytropic spring's design) over
their starting values; the fixed ones are the vehicle's (sprung mass, wheel,
tyre). With ``static_load`` the spring's static force must carry the body.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ProblemError
from airspring.fit.collocation import CollocationTrajectory, Mesh, make_mesh, march, march_function, road_inputs, sample_matrix
from airspring.fit.plant import Constraint, Plant, Samples, Segment, Term
from airspring.fit.transcription import Transcription, gram_mean_square, march_segment
from airspring.numerics import trapezoid_weights
from airspring.physics.comfort_filter import output_combination, with_weighted_acceleration
from airspring.physics.model import Model
from airspring.physics.quarter_car import build_passive_quarter_car, build_quarter_car
from airspring.physics.springs.base import carried_load_residual
from airspring.problem.problem import Problem
from airspring.registry import VEHICLE_PARAMETERS

__all__ = ["QuarterCarPlant", "problem_mesh", "term_combinations", "start_marches", "symbolic_targets", "models",
           "quarter_car_transcription"]

#: The main term of a road: the body displacement (the article's objective).
BODY = "body_displacement"


def term_combinations(problem: Problem) -> dict[str, dict[str, float]]:
    """Each objective term (:data:`airspring.settings.OBJECTIVE_TERMS`) as a linear
    combination of the cars' states, ``{state: coefficient}``.

    Both cars have these states under the same names, so the error of a term is
    the combination of the two cars' state differences: quadratic in the states,
    the objective keeps its constant Gauss-Newton Hessian. The tyre load is the
    tyre force's linear part ``k_t e + c_t e'`` (``e = z_u - z_r``: the road is the
    same, so it cancels from the error); its cubic and quadratic terms
    (``zeta_t``, model.md section 1) are left out of the fit, not out of the
    reported ride metrics. The weighted acceleration is ISO 2631-1's ``W_k``
    without its 100 Hz band limit
    (:func:`airspring.physics.comfort_filter.with_weighted_acceleration`).
    """
    values = problem.passive_parameters
    return {
        BODY: {"body_displacement": 1.0},
        "weighted_acceleration": output_combination(low_pass=False),
        "suspension_travel": {"body_displacement": 1.0, "wheel_displacement": -1.0},
        "tyre_load": {"wheel_displacement": float(values["tyre_stiffness"]),
                      "wheel_velocity": float(values["tyre_damping_coefficient"])},
    }


def problem_mesh(problem: Problem, road: Any, intervals_per_second: float) -> Mesh:
    """The mesh of one road with the problem's scheme, degree and grading.

    A road without jumps gets at most ``mesh.smooth_intervals_per_second``.
    """
    smooth = problem.mesh.smooth_intervals_per_second
    if smooth > 0 and not road.jumps(0.0, problem.horizon):
        intervals_per_second = min(intervals_per_second, smooth)
    return make_mesh(road, problem.horizon, intervals_per_second=intervals_per_second, degree=problem.mesh.degree,
                     scheme=problem.mesh.scheme, grading=problem.mesh.grading)


def _combined_points(trajectory: CollocationTrajectory, combination: Mapping[str, float]) -> np.ndarray:
    """A combination of states at every point, ``(d + 1, N)``."""
    return sum(c * trajectory.values(name) for name, c in combination.items()).T


class QuarterCarPlant(Plant):
    """The quarter car's identification as a plant (module notes)."""

    state_floor = 1e-3

    def __init__(self, problem: Problem, passive_model: Model, air_model: Model) -> None:
        self.problem = problem
        self.ride_terms = problem.objective.ride_terms
        if "weighted_acceleration" in self.ride_terms:
            passive_model = with_weighted_acceleration(passive_model, low_pass=False)
            air_model = with_weighted_acceleration(air_model, low_pass=False)
        self.passive_model, self.model = passive_model, air_model
        self.spring = problem.spring
        self.springs = {"": self.spring}
        self.design_names = problem.design.names
        self.carried_names = self.spring.parameters
        self.fixed_names = VEHICLE_PARAMETERS
        self.horizon = float(problem.horizon)

    # -- the design -------------------------------------------------------------------------

    def design_of(self, theta: Any) -> dict[str, Any]:
        return self.problem.design.from_unit(theta)

    def theta_of(self, design: Mapping[str, float]) -> np.ndarray:
        return self.problem.design.to_unit(design)

    def theta_of_symbolic(self, design: Mapping[str, Any]) -> Any:
        return self.problem.design.to_unit_symbolic(design)

    def carried(self, theta: Any) -> Any:
        values = self.spring.parameters_of(self.design_of(theta))
        return ca.vertcat(*[values[n] for n in self.carried_names])

    def model_parameters(self, carried: Any, fixed: Any, n: int) -> Any:
        return ca.vertcat(carried, ca.repmat(fixed, 1, n))

    def fixed_values(self) -> np.ndarray:
        return np.array([self.problem.vehicle_parameters[n] for n in VEHICLE_PARAMETERS], dtype=float)

    def rest_state(self, segment: Segment, parameters: Any) -> Any:
        return self.model.initial_state(float(segment.case.road.displacement(0.0)))

    def constraints(self, theta: Any, fixed: Any) -> Sequence[Constraint]:
        if not self.problem.static_load:
            return ()
        sprung_mass = fixed[VEHICLE_PARAMETERS.index("sprung_mass")]
        return (Constraint("static_load", carried_load_residual(self.spring, self.design_of(theta), sprung_mass)),)

    # -- the data ---------------------------------------------------------------------------

    def segments(self, intervals_per_second: float) -> list[Segment]:
        problem = self.problem
        term_weights = problem.objective.weights
        combinations = term_combinations(problem)
        result = []
        for case in problem.roads:
            mesh = problem_mesh(problem, case.road, intervals_per_second)
            inputs = road_inputs(case.road, mesh)
            terms = []
            if case.target is None:
                passive = march(self.passive_model, mesh, inputs,
                                self.passive_model.parameter_vector(problem.passive_parameters),
                                self.passive_model.initial_state(float(case.road.displacement(0.0))))
                points = passive.values(BODY).T  # (d + 1, N)
                body_square = gram_mean_square(points, mesh, problem.horizon)
                terms.append(Term(BODY, case.weight * term_weights[BODY], combination=combinations[BODY],
                                  points=points, mean_square=body_square, trajectory=passive))
                for name in self.ride_terms:  # each in the units of the body displacement's mean square on its road
                    values = _combined_points(passive, combinations[name])
                    square = gram_mean_square(values, mesh, problem.horizon)
                    terms.append(Term(name, case.weight * term_weights[name] * body_square / square,
                                      combination=combinations[name], points=values, mean_square=square))
            else:
                target = case.target
                inside = (target.time >= mesh.horizon[0]) & (target.time <= mesh.horizon[1])
                times, values = target.time[inside], target.body_displacement[inside]
                weights = trapezoid_weights(times)
                samples = Samples(sample_matrix(mesh, times), values, weights, times=times)
                terms.append(Term(BODY, case.weight * term_weights[BODY], combination=combinations[BODY],
                                  samples=samples, mean_square=float(np.sum(weights * values**2))))
            result.append(Segment(case.name, case.weight, mesh, inputs, mesh.jump_before[None, :], terms, case))
        return result


def start_marches(plant: QuarterCarPlant, intervals_per_second: float, design: Mapping[str, float],
                  eps: float) -> tuple[tuple[ca.DM, ca.DM, float], ...]:
    """The air car's march on every road of the plant's mesh at ``intervals_per_second``, at a design:
    what :meth:`~airspring.fit.transcription.Transcription.start` marches, made without the
    transcription (0.1 s on the article's 20 s), so that another process can make it and hand it
    over (:func:`airspring.fit.identification.solve_first_horizon`)."""
    theta = plant.theta_of(design)
    p = plant.model_parameters(plant.carried(ca.DM(theta)), ca.DM(plant.fixed_values()), 1)
    result = []
    for case in plant.problem.roads:
        mesh = problem_mesh(plant.problem, case.road, intervals_per_second)
        segment = Segment(case.name, case.weight, mesh, road_inputs(case.road, mesh), mesh.jump_before[None, :], [], case)
        result.append(march_segment(plant.model, segment, p, plant.rest_state(segment, p), eps))
    return tuple(result)


def symbolic_targets(plant: QuarterCarPlant, segments: Sequence[Segment], passive_parameters: Any,
                     eps: float) -> list[Any]:
    """Every term's target as an expression in the passive car's parameters (the export): the passive
    car marched symbolically (:func:`~airspring.fit.collocation.march_function`) on every segment."""
    model = plant.passive_model
    targets = []
    for segment in segments:
        mesh, n = segment.mesh, segment.mesh.n_intervals
        degree = mesh.scheme.degree
        for term in segment.terms:
            if term.samples is not None or term.name != BODY:
                raise ProblemError(f"[objective] in {plant.problem.source}: the identification with ride terms or "
                                   f"measured targets ({term.name} on road {segment.name}) cannot be exported yet; "
                                   "set the ride terms' weights to 0")
        inputs = segment.inputs.reshape((len(model.inputs) * degree, n), order="F")
        initial = ca.DM(model.initial_state(float(segment.case.road.displacement(0.0))))
        _, x0, xc, _ = march_function(model, mesh.scheme, n)(
            initial, ca.DM(mesh.length).T, ca.DM(inputs), ca.DM(segment.jumps), ca.repmat(passive_parameters, 1, n),
            ca.DM.ones(1, n) * eps)
        i, n_x = model.state_index(BODY), model.n_states
        targets.append(ca.vertcat(x0[i, :], *[xc[j * n_x + i, :] for j in range(degree)]))
    return targets


def models(problem: Problem) -> tuple[Model, Model]:
    """The passive car (exact: its target is marched, never smoothed) and the air car the NLP
    collocates (smooth): the problem's element in its own parameters (GENSYS's four
    coefficients; the polytropic spring's design)."""
    passive = build_passive_quarter_car(smoothing="exact")
    return passive, build_quarter_car(problem.spring, smoothing="smooth", parametrisation="coefficients")


def quarter_car_transcription(problem: Problem, *, intervals_per_second: float, passive_model: Model | None = None,
                              air_model: Model | None = None, **options: Any) -> Transcription:
    """The one transcription of the quarter car's plant (``options``: the transcription's,
    ``assembled_jacobian``, ``chained``); the cars of :func:`models` by default."""
    if passive_model is None or air_model is None:
        passive_model, air_model = models(problem)
    return Transcription(QuarterCarPlant(problem, passive_model, air_model), intervals_per_second=intervals_per_second,
                         **options)

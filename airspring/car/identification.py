"""The full car's identification: its plant (:class:`~airspring.car.plant.FullCarPlant`), solved by the
one continuation driver (:mod:`airspring.fit.continuation`).

As the quarter car's: the final mesh at every smoothing width of the schedule
in turn, each warm-started from the last, after an optional coarse first
solve. With the Gauss-Newton Hessian a solve that does not converge is done
again from the same point with the exact Hessian (unless
``solver.exact_retry`` is off). The result, the one
:class:`~airspring.fit.result.FitResult`, is a success only when Ipopt
converged in every planned stage; otherwise it carries Ipopt's status and says
so. Its roads' terms are the heave, pitch and roll.

A seed (:func:`identify_full_car`'s ``seed``) replaces the problem's own start:
a quarter-car design for both axles, a design per axle, or a quarter-car
:class:`~airspring.fit.identification.IdentificationResult`. Without one, a
problem with ``[start] quarter_car`` identifies that quarter car first and
starts both axles from its design (:func:`quarter_car_seed`; its wall time is
the result's ``timing["seed"]``), which halves the full car's iterations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from airspring.car.kinematics import check_small_angles
from airspring.car.plant import FullCarPlant
from airspring.car.problem import FullCarProblem
from airspring.errors import ProblemError
from airspring.fit.continuation import Plan, mesh_plan, run_plan
from airspring.fit.identification import identify
from airspring.fit.result import FitResult, SegmentFit, fit_result, term_fit
from airspring.fit.transcription import Transcription
from airspring.numerics import sample_grid
from airspring.physics.full_car import axle_of, build_full_car
from airspring.physics.model import Model
from airspring.problem.loader import load_problem

__all__ = ["identify_full_car", "FullCarResult", "CarRoadFit", "full_car_models", "seed_designs", "loaded_starts",
           "quarter_car_seed"]

#: The full car's result is the one result type; its roads are segment fits (heave, pitch, roll).
FullCarResult = FitResult
CarRoadFit = SegmentFit


def full_car_models(problem: FullCarProblem, *, parametrisation: str = "design",
                    smoothing: str = "smooth") -> tuple[Model, Model]:
    """The passive car (exact: its target is marched, never smoothed) and the smooth air car the NLP collocates
    (``smoothing="exact"``: the exact air car, as the exported simulators integrate it).

    ``parametrisation="coefficients"`` builds a GENSYS axle in its four response coefficients
    (:func:`airspring.physics.full_car.build_full_car`), as :func:`identify_full_car` collocates it;
    the default, in the design, takes :func:`airspring.car.transcription.air_parameters`' values.
    Both take the problem's body kinematics.
    """

    passive = build_full_car(problem.vehicle, smoothing="exact", kinematics=problem.kinematics)
    air = build_full_car(problem.vehicle, front=problem.springs["front"], rear=problem.springs["rear"],
                         constants=problem.constants, smoothing=smoothing, eps=problem.eps_schedule[-1],
                         parametrisation=parametrisation, symmetric=problem.symmetric,
                         kinematics=problem.kinematics)
    return passive, air


def seed_designs(problem: FullCarProblem, seed: Any) -> dict[str, dict[str, float]]:
    """The start per design position: the problem's own (``seed`` None), one design for every
    position (a mapping of the element's design parameters, or a quarter-car result), a design
    per axle (``{"front": ..., "rear": ...}``; with four corner designs each corner takes its
    axle's), or a design per corner. Each must lie in its position's box."""
    if seed is None:
        return problem.initial_designs
    if hasattr(seed, "design") and isinstance(seed.design, Mapping) and not isinstance(seed, Mapping):
        seed = seed.design
    if not isinstance(seed, Mapping):
        raise ProblemError("seed must be None, a design (a mapping of its design parameters), a design per axle or "
                           f"corner, or a quarter-car result; got {type(seed).__name__}")
    places = (*problem.positions, *problem.air_axles)
    if any(p in seed for p in places):
        per_position = {p: seed.get(p, seed.get(axle_of(p))) for p in problem.positions}
    else:
        per_position = dict.fromkeys(problem.positions, seed)
    result = {}
    for position in problem.positions:
        where = position.replace("_", " ") + (" axle" if problem.symmetric else " corner")
        design, space = per_position[position], problem.designs[position]
        if design is None:
            raise ProblemError(f"seed has no design for the {where}; give one design, one per axle "
                               f"({', '.join(problem.air_axles)}) or one per design position "
                               f"({', '.join(problem.positions)})")
        missing = [n for n in space.names if n not in design]
        if missing:
            raise ProblemError(f"seed of the {where} is missing {', '.join(missing)}")
        for name in space.names:
            value = float(design[name])
            low, high = space.lower[name], space.upper[name]
            if not (math.isfinite(value) and low <= value <= high):
                raise ProblemError(f"seed {name} of the {where} must be within [{low:g}, {high:g}] "
                                   f"(design.{axle_of(position)}.{name} in {problem.source}); got {value!r}")
        result[position] = {n: float(design[n]) for n in space.names}
    return result


def loaded_starts(problem: FullCarProblem, designs: Mapping[str, Mapping[str, float]]) -> dict[str, dict[str, float]]:
    """Each position's start moved, within its box, onto its corner's static load
    (:meth:`~airspring.physics.springs.base.AirSpring.carrying_design`: for a bag the pressure that
    carries the corner); an element that cannot be moved keeps its start, and Ipopt meets the
    condition from there."""
    result = {}
    for position, design in designs.items():
        spring, space = problem.spring_at(position), problem.designs[position]
        try:
            result[position] = spring.carrying_design(design, problem.position_mass(position), space.lower, space.upper)
        except NotImplementedError:
            result[position] = dict(design)
    return result


def quarter_car_seed(problem: FullCarProblem) -> tuple[dict[str, dict[str, float]] | None, dict[str, Any]]:
    """The quarter-car identification of ``problem.seed_problem`` (``[start] quarter_car``): its design on
    every air axle, or None (no seed problem, or its solve did not converge: the ``[design]`` guesses
    start then), and what happened (``source``, ``success``, ``message``, ``seconds``, ``iterations``)."""
    if problem.seed_problem is None:
        return None, {}

    tick = time.perf_counter()
    result = identify(load_problem(problem.seed_problem))
    record = {"source": result.problem.source, "success": bool(result.success), "message": result.message,
              "seconds": time.perf_counter() - tick, "iterations": int(result.nit)}
    return (seed_designs(problem, result.design) if result.success else None), record


def identify_full_car(problem: FullCarProblem, seed: Any = None, *,
                      printer: Callable[[str], None] | None = None, parametrisation: str = "coefficients",
                      ipopt_options: Mapping[str, Any] | None = None) -> FitResult:
    """Identify the air springs of the front and rear axles together (module notes).

    Parameters
    ----------
    problem : FullCarProblem
    seed : None, mapping or quarter-car result, optional
        The start (:func:`seed_designs`); None: the problem's own.
    printer : callable, optional
        Receives one line per Ipopt iteration.
    parametrisation : {"coefficients", "design"}
        What the NLP carries per interval for an axle whose element sees its design through
        fewer parameters (GENSYS): those parameters (its four response coefficients, 8
        numbers for two axles, tied to the design at the first interval, as the quarter car),
        or its scaled design coordinates.
    ipopt_options : mapping, optional
        Further Ipopt options, over the problem's (e.g. ``mumps_mem_percent``,
        ``mu_init``), for experiments (``benchmarks/full_car_bench.py``).

    Raises
    ------
    ProblemError
        Before anything is solved, for a problem with ``kinematics = "small_angle"`` whose
        passive car leaves the small-angle range (:func:`airspring.car.kinematics.check_small_angles`).
    """
    check_small_angles(problem)  # before any solve: a small-angle problem beyond its range is refused
    clock = {"seed": 0.0, "build": 0.0, "solve": 0.0}
    quarter = {}
    if seed is None and problem.seed_problem is not None:
        seed, quarter = quarter_car_seed(problem)
        clock["seed"] = quarter["seconds"]
    tick = time.perf_counter()
    initial = seed_designs(problem, seed)
    if problem.static_load:
        initial = loaded_starts(problem, initial)
    cars = full_car_models(problem, parametrisation=parametrisation)
    clock["build"] += time.perf_counter() - tick

    def build(stage: Any) -> Transcription:
        return Transcription(FullCarPlant(problem, *cars), intervals_per_second=stage.intervals_per_second)

    def key(stage: Any) -> Any:
        return None  # a full car's level is large (its NLP and Ipopt's memory): built for this solve only

    plan = Plan(mesh_plan(problem.eps_schedule, problem.mesh.intervals_per_second,
                          problem.mesh.coarse_intervals_per_second), build, key, problem.solver,
                extra=dict(ipopt_options or {}))
    flat = {f"{n}_{a}": v for a, d in initial.items() for n, v in d.items()}
    outcome = run_plan(plan, flat, printer, clock=clock)
    start_record = {"seeded": seed is not None, "initial_designs": initial, "quarter_car": quarter}
    return _result(problem, outcome, start_record)


def _result(problem: FullCarProblem, outcome: Any, start_record: dict[str, Any]) -> FitResult:
    level = outcome.level
    transcription, solution, start = level.transcription, level.solution, level.start
    x = np.array(solution["x"]).ravel()
    p = np.concatenate([[outcome.stages[-1]["eps"]], start["fixed"]])
    return fit_result(transcription, solution, p, success=outcome.success,
                      message=outcome.message().replace("continuation stages", "stage(s)"),
                      roads=_road_fits(problem, transcription, x, p), stages=outcome.stages, timing=outcome.clock,
                      problem=problem, history=outcome.records, diagnostics={
                          "initial_infeasibility": outcome.infeasibility,
                          "march_residual": start["residual"],
                          "intervals": {s.name: s.mesh.n_intervals for s in transcription.segments},
                          **start_record,
                      })


def _road_fits(problem: FullCarProblem, transcription: Transcription, x: np.ndarray,
               p: np.ndarray) -> tuple[SegmentFit, ...]:
    """Each road's fit per output (heave m, pitch and roll rad): RMS error over the horizon,
    NRMSE over the passive RMS (NaN for an output the road does not excite), largest difference
    on the validation grid."""
    times = sample_grid(problem.horizon, problem.validation.sample_step)
    fits = []
    for segment, air, squares in zip(transcription.segments, transcription.air_trajectories(x, p),
                                     transcription.term_mean_squares(x, p)):
        target = segment.terms[0].trajectory
        terms = {}
        for term in segment.terms:
            largest = float(np.max(np.abs(air.evaluate(term.name, times) - target.evaluate(term.name, times))))
            excited = 0.0 if term.weight > 0 else 1e-18
            terms[term.name] = term_fit(squares[term.name], term.mean_square, term.weight, largest, excited=excited)
        fits.append(SegmentFit(segment.name, segment.weight, terms, air, target, segment.mesh, segment.jumps.T))
    return tuple(fits)

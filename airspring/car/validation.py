"""The full car's check by CVODES: both cars re-simulated at the identified designs on the exact roads.

Per fitted road: the largest gap between the collocated and the integrated air
car, as the body displacement above each corner (heave, pitch and roll
together, in m: ``z - x_i theta + y_i phi``, or with the problem's exact
kinematics ``z - x_i sin(theta) + y_i sin(phi) cos(theta)``), must be at most
``validation.max_gap`` (the quarter car's limit, on its body displacement), and
so must the passive car's (its collocated target against CVODES); the NRMSE of
heave, pitch and roll recomputed from the integrator's trajectories is
reported beside the collocation's. The smooth air car is integrated too, so
that the stand-ins' share of the gap is known (``smoothing_effect``). With
``kinematics = "small_angle"`` the integrated air car's largest pitch and roll
on a fitted road must also stay in the small-angle range
(:func:`airspring.car.kinematics.small_angle_reason`: its corner-height error
within ``validation.max_gap``), as the passive car's must for the problem to be solved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airspring.analysis.validation import fit_metrics
from airspring.car.identification import full_car_models
from airspring.car.kinematics import small_angle_reason
from airspring.car.plant import air_parameters, passive_parameters
from airspring.car.problem import OUTPUTS
from airspring.car.ride import full_car_ride
from airspring.car.simulate import simulate_full_car
from airspring.errors import AirspringError
from airspring.numerics import sample_grid
from airspring.physics.full_car import CORNERS, build_full_car, corner_geometry, corner_height

__all__ = ["CarRoadCheck", "validate_full_car", "validation_reasons", "corner_displacements"]


@dataclass(frozen=True, eq=False)
class CarRoadCheck:
    """CVODES check of one road (fitted or a check road); lengths in m, angles in rad.

    ``failure`` is the reason the integrator could not simulate the road (None
    when it could); ``passive``, ``air`` the integrated trajectories.
    """

    name: str
    fitted: bool
    time: np.ndarray
    passive: Any = None
    air: Any = None
    nrmse: dict[str, float] = field(default_factory=dict)
    max_error: dict[str, float] = field(default_factory=dict)
    gaps: dict[str, float] = field(default_factory=dict)
    max_collocation_gap: float = math.nan
    passive_collocation_gap: float = math.nan
    smoothing_effect: float = math.nan
    ride: dict[str, Any] = field(default_factory=dict)
    failure: str | None = None
    #: The integrated air car's largest ``|body_pitch|`` and ``|body_roll|`` (rad).
    angles: dict[str, float] = field(default_factory=dict)


def corner_displacements(values: dict[str, np.ndarray], parameters: dict[str, float],
                         kinematics: str = "small_angle") -> np.ndarray:
    """The body displacement above each corner, ``(4, n)``, from heave, pitch and roll (model.md section 9),
    in the model's kinematics (:func:`airspring.physics.full_car.corner_height`)."""
    rows = []
    for corner in CORNERS:
        x, y = corner_geometry(parameters, corner)
        rows.append(corner_height(values["body_heave"], values["body_pitch"], values["body_roll"], x, y, kinematics))
    return np.vstack(rows)


def _largest_gap(first: dict[str, np.ndarray], second: dict[str, np.ndarray], parameters: dict[str, float],
                 kinematics: str = "small_angle") -> float:
    return float(np.max(np.abs(corner_displacements(first, parameters, kinematics)
                               - corner_displacements(second, parameters, kinematics))))


def validate_full_car(result: Any) -> tuple[CarRoadCheck, ...]:
    """Re-simulate the passive and the air car (exact, and smooth at the final width) on every road."""
    problem = result.problem
    times = sample_grid(problem.horizon, problem.validation.sample_step)
    tolerances = {"reltol": problem.validation.reltol, "abstol": problem.validation.abstol}
    passive_model, smooth_model = full_car_models(problem)
    exact_model = build_full_car(problem.vehicle, front=problem.springs["front"], rear=problem.springs["rear"],
                                 smoothing="exact", symmetric=problem.symmetric, kinematics=problem.kinematics)
    passive_values, air_values = passive_parameters(problem), air_parameters(problem, result.designs)
    fits = {fit.name: fit for fit in result.roads}
    roads = [(case.name, case.road, True) for case in problem.roads] + [(r.name, r, False) for r in problem.checks]
    checks = []
    for name, road, fitted in roads:
        try:
            passive = simulate_full_car(passive_model, passive_values, road, times=times, **tolerances)
            air = simulate_full_car(exact_model, air_values, road, times=times, **tolerances)
            smooth = simulate_full_car(smooth_model, air_values, road, times=times, **tolerances) if fitted else None
        except AirspringError as error:
            checks.append(CarRoadCheck(name, fitted, times, failure=" ".join(str(error).split())))
            continue
        nrmse, largest = {}, {}
        for o in OUTPUTS:
            metrics = fit_metrics(times, passive[o], air[o])
            excited = float(np.sqrt(np.mean(passive[o] ** 2))) > 1e-9
            nrmse[o] = metrics["nrmse"] if excited else math.nan
            largest[o] = metrics["max_error"]
        ride = {"passive": full_car_ride(passive, passive_values), "air": full_car_ride(air, air_values)}
        angles = {o: float(np.max(np.abs(air[o]))) for o in ("body_pitch", "body_roll")}
        entry = dict(name=name, fitted=fitted, time=times, passive=passive, air=air, nrmse=nrmse, max_error=largest,
                     ride=ride, angles=angles)
        if fitted:
            fit = fits[name]
            collocated = {o: fit.air.evaluate(o, times) for o in OUTPUTS}
            target = {o: fit.target.evaluate(o, times) for o in OUTPUTS}
            exact = {o: air[o] for o in OUTPUTS}
            kinematics = problem.kinematics
            entry.update(
                gaps={o: float(np.max(np.abs(collocated[o] - exact[o]))) for o in OUTPUTS},
                max_collocation_gap=_largest_gap(collocated, exact, air_values, kinematics),
                passive_collocation_gap=_largest_gap(target, {o: passive[o] for o in OUTPUTS}, passive_values,
                                                     kinematics),
                smoothing_effect=_largest_gap({o: smooth[o] for o in OUTPUTS}, exact, air_values, kinematics),
            )
        checks.append(CarRoadCheck(**entry))
    return tuple(checks)


def validation_reasons(result: Any, checks: tuple[CarRoadCheck, ...]) -> list[str]:
    """Why CVODES does not confirm the fit, one sentence each (empty: confirmed)."""
    limit = result.problem.validation.max_gap
    reasons = []
    for check in checks:
        if check.failure is not None:
            reasons.append(f"road {check.name!r}: {check.failure}")
            continue
        if not check.fitted:
            continue
        for what, gap in (("air", check.max_collocation_gap), ("passive", check.passive_collocation_gap)):
            if not gap <= limit:
                reasons.append(f"road {check.name!r}: the collocated {what} car is {gap * 1e3:.3g} mm from CVODES's "
                               f"above a corner; validation.max_gap = {limit * 1e3:g} mm")
        if result.problem.kinematics == "small_angle" and check.angles:
            reason = small_angle_reason(result.problem, "the identified air car", check.name,
                                        check.angles["body_pitch"], check.angles["body_roll"])
            if reason is not None:
                reasons.append(reason)
    return reasons

"""Intervals of a quarter-car fit to a measured body displacement (airspring.analysis.car_uncertainty).

The targets come from CVODES at a known interior design with seeded Gaussian
noise; the Jacobian the intervals use (CVODES forward sensitivities) is checked
against central finite differences of independent simulations.
"""

from __future__ import annotations

import numpy as np
import pytest
from reference import INTERIOR_DESIGN as TRUTH

from airspring.analysis.car_uncertainty import _road_sensitivities, measured_fit_uncertainty
from airspring.analysis.simulation import simulate
from airspring.physics.gensys import RESPONSE_COEFFICIENTS, build_air_quarter_car, coefficients
from airspring.problem.loader import load_problem
from airspring.problem.problem import MeasuredTarget, RoadCase
from airspring.roads import Sine, Square

HORIZON = 2.0
NOISE = 1e-3  # m


def _cases(problem, noise: float, seed: int = 11):
    model = build_air_quarter_car(problem.constants)
    rng = np.random.default_rng(seed)
    times = np.linspace(0.0, HORIZON, int(HORIZON * 500) + 1)
    cases = []
    for road in (Sine(), Square()):
        z = simulate(model, {**TRUTH, **problem.vehicle_parameters}, road, times=times)["body_displacement"]
        cases.append(RoadCase(road.name, road, 1.0, MeasuredTarget(times, z + noise * rng.standard_normal(times.size),
                                                                   source=f"synthetic {road.name}")))
    return tuple(cases)


@pytest.fixture(scope="module")
def article():
    return load_problem()


def test_sensitivities_equal_finite_differences(article):
    case = _cases(article, 0.0)[1]  # the square road: jumps and kicks inside
    model = build_air_quarter_car(article.constants, smoothing="exact", parametrisation="coefficients")
    values = {**article.vehicle_parameters, **{n: coefficients(TRUTH, article.constants)[n] for n in RESPONSE_COEFFICIENTS}}
    _, jacobian, _ = _road_sensitivities(model, values, case, HORIZON)
    times = case.target.time
    for k, name in enumerate(RESPONSE_COEFFICIENTS):
        step = 1e-4 * values[name]
        up = simulate(model, {**values, name: values[name] + step}, case.road, times=times)["body_displacement"]
        down = simulate(model, {**values, name: values[name] - step}, case.road, times=times)["body_displacement"]
        difference = (up - down) / (2 * step)
        # central differences: error ~ (step)^2 times the third derivative, and the integrator's 1e-10 / step
        assert np.max(np.abs(jacobian[:, k] - difference)) < 1e-4 * np.max(np.abs(difference)), name


def test_no_measured_road_means_no_intervals(article):
    class Result:
        problem = article

    assert measured_fit_uncertainty(Result()) is None


@pytest.mark.slow
def test_noisy_fit_gets_the_noise_and_intervals_around_the_truth(article):
    """Through the pipeline, as `airspring identify` runs it: result.json and the summary hold the intervals."""
    from airspring.output.text import summary_text
    from airspring.pipeline import run

    problem = article.with_options(roads=_cases(article, NOISE), horizon=HORIZON, checks=(),
                                   mesh={"smooth_intervals_per_second": 0.0, "intervals_per_second": 60.0})
    outcome = run(problem)
    result = outcome.result
    assert result.success, result.message
    report = outcome.document["uncertainty"]
    summary = summary_text(result, outcome.checks)
    assert "Measured roads (sine, square): noise" in summary and "95 % intervals" in summary
    assert report["computed"] and report["roads"] == ["sine", "square"]
    coefficients_report = report["coefficients"]
    # 2002 samples: the estimate's spread is ~1.6 %, plus the mesh's error (~1e-5 m)
    assert coefficients_report["noise_std"] == pytest.approx(NOISE, rel=0.06)
    truth = coefficients(TRUTH, article.constants)
    for name in RESPONSE_COEFFICIENTS:
        entry = coefficients_report["parameters"][name]
        standard_error = entry["standard_error"]
        assert standard_error > 0
        # a correct standard error puts the truth within 4 of them (a chance of 6e-5 to fail per coefficient)
        assert abs(entry["value"] - truth[name]) < 4 * standard_error, (name, entry, truth[name])
    # the design: six parameters, four seen
    assert report["design_rank"] == 4 and len(report["design_free_directions"]) == 2

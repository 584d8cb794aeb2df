"""The full car's identification (issue 12): problem file, NLP, Ipopt, CVODES check, pipeline.

Independent numbers: the NLP's objective at a start is compared with the same
objective from CVODES simulations of both cars (trapezoidal means on a 1 ms
grid); the identified design's collocated response with CVODES's at that
design; the objective with the sum of the squared NRMSE it must equal under the
automatic weights.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from airspring.car.problem import OUTPUTS, is_full_car_problem, load_full_car_problem
from airspring.errors import ProblemError
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_SUCCESS
from airspring.problem.data import data_path
from airspring.problem.schema import load_toml

PROBLEM_FILE = data_path("problems", "full_car")
#: The quarter car's identified design for the article's case (model.md section 8): a seed.
QUARTER_CAR_DESIGN = {"initial_pressure": 633e3, "bag_diameter": 0.2, "bag_height": 0.75,
                      "reservoir_volume": 0.0272, "pipe_length": 5.0, "pipe_diameter": 0.0188}


@pytest.fixture(scope="module")
def problem():
    return load_full_car_problem(PROBLEM_FILE)


@pytest.fixture(scope="module")
def short(problem):
    return problem.with_options(horizon=2.0)


def _variant(tmp_path: Path, old: str, new: str) -> Path:
    text = PROBLEM_FILE.read_text()
    assert old in text, old
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_problem_file(problem):
    assert is_full_car_problem(load_toml(PROBLEM_FILE))
    assert not is_full_car_problem(load_toml(data_path("problems", "paper")))
    assert len(problem.design_names) == 12 and problem.air_axles == ("front", "rear")
    assert [c.name for c in problem.roads] == ["sine", "square", "sawtooth"]
    wheelbase = 1.011 + 1.803
    for case in problem.roads:
        assert case.road.speed == 20.0 and case.road.right_track == "phase"
        assert case.road.delay == pytest.approx(wheelbase / 20.0, rel=1e-12)  # rounding: measured 0
        assert case.road.left.amplitude == 0.1 and case.road.left.frequency == 1.0
        assert case.road.right.phase - case.road.left.phase == pytest.approx(math.pi / 2, rel=1e-12)  # measured 0
    assert problem.checks[0].right_track == "independent"
    for axle in ("front", "rear"):
        assert problem.designs[axle].lower["initial_pressure"] == 1e5
        assert problem.designs[axle].upper["pipe_diameter"] == 0.025
    assert problem.solver.tol == 1e-7 and problem.solver.hessian == "gauss-newton"
    assert problem.horizon == 4.0 and problem.seed_problem is None


def test_every_road_weight_zero_is_refused(tmp_path):
    """Found by mutating paper.toml (issue 28): every weight 0 ran a whole solve before."""
    text = PROBLEM_FILE.read_text()
    roads = text[text.index("[[roads]]"):text.index("[outputs]")]
    path = tmp_path / "zero.toml"
    path.write_text(text.replace(roads, roads.replace("frequency = 1.0\n", "frequency = 1.0\nweight = 0\n")))
    with pytest.raises(ProblemError, match=r"roads\[\]\.weight in .*zero\.toml: at least one fitted road must have a "
                                           r"weight > 0; got 0, 0, 0"):
        load_full_car_problem(path)


@pytest.mark.parametrize("old, new, words", [
    ('speed = 20.0\nright = "phase"', 'speed = 200.0\nright = "phase"', ["track.speed", "(0, 100]", "200.0"]),
    ('front = "gensys"', 'front = "steel"', ["air_spring.front", "'gensys'", "'steel'"]),
    ("[design.rear.pipe_diameter]\ninitial = 0.01", "[design.rear.pipe_diameter]\ninitial = 0.5",
     ["design.rear.pipe_diameter.initial", "[0.003, 0.025]", "0.5"]),
    ("[design.front.bag_height]\ninitial = 0.3", "[design.front.bag_height]\nlower = 0.8\ninitial = 0.3",
     ["design.front.bag_height", "lower bound 0.8", "upper bound 0.75"]),
    ("[outputs]", "[outputs]\nbody_yaw = 1.0", ["unknown key 'body_yaw'", "[outputs]"]),
    ("[outputs]", "[outputs]\nbody_roll = -1.0", ["outputs.body_roll", "[0, 1e+12]", "-1.0"]),
    ("horizon = 4.0", "horizon = 0.0", ["horizon", "(0, 3600]", "0.0"]),
    ("right_phase = 90.0", "right_phase = 400.0", ["track.right_phase", "[-360, 360]", "400.0"]),
    ('kind = "square"', 'kind = "triangle"', ["roads[1]", "unknown road kind 'triangle'"]),
    ('max_wavenumber = 0.5\nright = "independent"', 'max_wavenumber = 0.5\nright = "independent"\nweight = 2.0',
     ["'weight'", "checks are not fitted"]),
])
def test_problem_file_errors(tmp_path, old, new, words):
    path = _variant(tmp_path, old, new)
    with pytest.raises(ProblemError) as error:
        load_full_car_problem(path)
    message = str(error.value)
    assert "variant.toml" in message
    for word in words:
        assert word in message, (word, message)


def test_a_quarter_car_problem_is_not_a_full_car_one():
    with pytest.raises(ProblemError, match="model in .*paper.toml must be 'full_car'"):
        load_full_car_problem(data_path("problems", "paper"))


def test_seeds(problem):
    from airspring.car.identification import seed_designs

    assert seed_designs(problem, None) == problem.initial_designs
    both = seed_designs(problem, QUARTER_CAR_DESIGN)
    assert both["front"] == both["rear"] == QUARTER_CAR_DESIGN
    rear = {**QUARTER_CAR_DESIGN, "initial_pressure": 4e5}
    assert seed_designs(problem, {"front": QUARTER_CAR_DESIGN, "rear": rear})["rear"]["initial_pressure"] == 4e5
    with pytest.raises(ProblemError, match=r"seed pipe_length of the front axle must be within \[1, 5\].*; got 9.0"):
        seed_designs(problem, {**QUARTER_CAR_DESIGN, "pipe_length": 9.0})
    with pytest.raises(ProblemError, match="no design for the rear axle"):
        seed_designs(problem, {"front": QUARTER_CAR_DESIGN})


def _cvodes_objective(problem, designs, smoothing):
    """``sum_r sum_o MS(air - passive) / MS(passive)`` from CVODES simulations (the automatic weights)."""
    from airspring.car.identification import full_car_models
    from airspring.car.plant import air_parameters, passive_parameters
    from airspring.car.simulate import simulate_full_car
    from airspring.numerics import sample_grid, trapezoid_mean_square
    from airspring.physics.full_car import build_full_car

    times = sample_grid(problem.horizon, 1e-3)
    passive_model, smooth = full_car_models(problem)
    air_model = smooth if smoothing == "smooth" else build_full_car(front="gensys", rear="gensys",
                                                                  constants=problem.constants)
    total = 0.0
    for case in problem.roads:
        passive = simulate_full_car(passive_model, passive_parameters(problem), case.road, times=times)
        air = simulate_full_car(air_model, air_parameters(problem, designs), case.road, times=times)
        for o in OUTPUTS:
            total += trapezoid_mean_square(times, air[o] - passive[o]) / trapezoid_mean_square(times, passive[o])
    return total


@pytest.mark.slow
def test_objective_at_the_quarter_car_seed_matches_cvodes(short):
    """The NLP's objective at its start (the quarter car's design on both axles, marched) against
    CVODES's of the smooth air car, on a mesh of 90/s (square, sawtooth) and 40/s (sine).

    What separates the two is the collocation's discretisation error of the objective, a sum of
    nine ratios of mean squares of differences of responses, each far more sensitive than the
    responses. On the file's 45/s and 20/s it is 9.4e-4 relative (the sine's pitch term alone is
    5e-3 off, partly cancelled by the others; 6.7e-4 on the earlier 40/s and 20/s), within 6 % of
    the former bound 1e-3; it falls to 4.3e-4 at 45/s and 30/s, 6.1e-5 at 60/s and
    40/s, 5.5e-6 at 90/s and 40/s, 8e-6 at 120/s and 60/s (converged: the rest is the CVODES
    side's 1 ms quadrature). From 90/s to 120/s the single terms still move by up to 1e-5, 4e-5
    of the sum if none cancelled, so the bound is 2e-4 (5x that, 36x the measured 5.5e-6).
    The start is feasible to 1e-9 (the march's Newton solves: measured 1.6e-11)."""
    from airspring.car.identification import full_car_models, seed_designs
    from airspring.car.plant import FullCarPlant
    from airspring.car.size import estimate_full_car_size
    from airspring.fit.transcription import Transcription

    designs = seed_designs(short, QUARTER_CAR_DESIGN)
    cvodes = _cvodes_objective(short, designs, "smooth")
    short = short.with_options(mesh={"intervals_per_second": 90.0, "smooth_intervals_per_second": 40.0})
    objectives = {}
    for parametrisation, carried in (("coefficients", 8), ("design", 12)):
        passive, air = full_car_models(short, parametrisation=parametrisation)
        transcription = Transcription(FullCarPlant(short, passive, air), intervals_per_second=short.mesh.intervals_per_second)
        assert len(transcription.carried_names) == carried
        start = transcription.start(designs, eps=1e-3)
        # counted from the meshes alone: exact
        estimate = estimate_full_car_size(short, parametrisation=parametrisation)
        assert (estimate["variables"], estimate["constraints"]) == (transcription.n_x_nlp, transcription.n_g)
        assert start["residual"] < 1e-9  # the march's Newton solves: measured 1.5e-11
        assert transcription.infeasibility(start["x0"], start["p"]) < 1e-9  # measured 8.3e-12
        objectives[parametrisation] = sum(term.weight * squares[term.name] for segment, squares in zip(
            transcription.segments, transcription.term_mean_squares(start["x0"], start["p"])) for term in segment.terms)
        # 3 roads x 3 outputs, each weight 1/MS: rounding, measured 0
        assert transcription.reference == pytest.approx(9.0, rel=1e-12)
        assert objectives[parametrisation] == pytest.approx(cvodes, rel=2e-4)  # the discretisation error: docstring
    # the same NLP in two parametrisations: the same march, the same objective to rounding (measured 0)
    assert objectives["coefficients"] == pytest.approx(objectives["design"], rel=1e-9)


def test_the_coefficient_parametrisation_is_the_same_car():
    """``build_full_car(parametrisation="coefficients")`` at a design's four coefficients per axle
    (:func:`airspring.physics.gensys.coefficients`) has the design car's right-hand side, to 1e-12."""
    from airspring.physics.full_car import build_full_car, full_car_parameters
    from airspring.physics.springs.bag import coefficients
    from airspring.problem.parameter_sets import load_vehicle

    vehicle = load_vehicle()
    rear = {**QUARTER_CAR_DESIGN, "initial_pressure": 4.1e5, "pipe_length": 2.5}
    designs = {"front": QUARTER_CAR_DESIGN, "rear": rear}
    rng = np.random.default_rng(12)
    state, inputs = rng.normal(scale=0.05, size=22), rng.normal(scale=0.05, size=8)
    rates = {}
    for parametrisation in ("design", "coefficients"):
        model = build_full_car(front="gensys", rear="gensys", smoothing="smooth", parametrisation=parametrisation)
        values = full_car_parameters(vehicle, front="gensys", rear="gensys", designs=designs,
                                     parametrisation=parametrisation)
        rates[parametrisation] = np.array(model.rhs(state, inputs, model.parameter_vector(values))).ravel()
        if parametrisation == "coefficients":
            assert model.parameters[-8:] == ("C_z1_front", "C_z2_front", "M_front", "b_z_front",
                                             "C_z1_rear", "C_z2_rear", "M_rear", "b_z_rear")
            assert values["M_rear"] == pytest.approx(coefficients(rear)["M"], rel=1e-15)  # the same function: measured 0
            assert model.units["C_z1_front"] == "N/m" and model.units["b_z_rear"] == model.units["b_z_front"]
    assert np.allclose(rates["coefficients"], rates["design"], rtol=1e-12, atol=1e-12)  # rounding: measured 0
    assert np.max(np.abs(rates["design"])) > 1.0  # not a trivial state
    from airspring.errors import ParameterError

    with pytest.raises(ParameterError, match="parametrisation must be one of design, coefficients; got 'unit'"):
        build_full_car(front="gensys", parametrisation="unit")


@pytest.fixture(scope="module")
def identified(short):
    from airspring.car.identification import identify_full_car

    return identify_full_car(short)


@pytest.mark.slow
def test_identification_converges_and_cvodes_confirms_it(identified):
    from airspring.analysis.validation import NRMSE_AGREEMENT
    from airspring.car.validation import validate_full_car, validation_reasons

    result = identified
    assert result.success, result.message
    assert result.status == "Solve_Succeeded" and 0 < result.nit < 100
    assert result.diagnostics["initial_infeasibility"][0] < 1e-9  # the march: measured 1.1e-11
    # the automatic weights make the objective the sum of the squared NRMSE over roads and outputs
    # (the same numbers summed another way: rounding, measured 1.3e-16)
    squares = sum(fit.terms[o].nrmse ** 2 for fit in result.roads for o in OUTPUTS)
    assert result.objective == pytest.approx(squares, rel=1e-9)
    assert result.objective < 0.9 * _cvodes_objective(result.problem, result.problem.initial_designs, "smooth")
    checks = validate_full_car(result)
    assert not validation_reasons(result, checks)
    limit = result.problem.validation.max_gap
    for check in (c for c in checks if c.fitted):
        assert check.max_collocation_gap <= limit and check.passive_collocation_gap <= limit
        fit = next(f for f in result.roads if f.name == check.name)
        for o in OUTPUTS:
            # the validation's own limit, 2 %: measured 2.7e-3
            assert check.nrmse[o] == pytest.approx(fit.terms[o].nrmse, rel=NRMSE_AGREEMENT), (check.name, o)


@pytest.mark.slow
def test_a_solve_that_does_not_converge_says_so(short):
    from airspring.car.identification import identify_full_car

    problem = short.with_options(horizon=1.0, solver={"max_iter": 2, "exact_retry": False})
    result = identify_full_car(problem)
    assert not result.success
    assert result.status == "Maximum_Iterations_Exceeded"
    assert "did not converge" in result.message and result.nit == 2


@pytest.mark.slow
def test_the_pipeline_writes_result_json(tmp_path):
    from airspring.car.pipeline import run_full_car_problem

    path = _variant(tmp_path, "horizon = 4.0", "horizon = 1.0")
    lines = []
    code = run_full_car_problem(path, tmp_path / "out", quiet=True, printer=lines.append)
    assert code == EXIT_SUCCESS, lines
    document = json.loads((tmp_path / "out" / "result.json").read_text())
    for key in ("design", "at_bounds", "objective", "iterations", "status", "roads", "largest_gaps", "static_load",
                "passive_modes", "checks", "validation"):
        assert key in document, key
    assert document["success"] and document["validation"]["passed"] and document["failures"] == []
    assert set(document["design"]) == {"front", "rear"} and len(document["design"]["rear"]) == 6
    assert set(document["static_load"]) == {"front_left", "front_right", "rear_left", "rear_right"}
    weight = document["static_load"]["front_left"]["corner_weight"]
    assert weight == pytest.approx(1460 * 1.803 / (2 * 2.814) * 9.80665, rel=1e-9)  # rounding: measured 0
    road = document["roads"][0]
    assert set(road["nrmse"]) == set(OUTPUTS) and set(road["validation"]["nrmse"]) == set(OUTPUTS)
    assert road["ride"]["air"]["corners"]["rear_right"]["rms_suspension_travel"] > 0
    modes = document["passive_modes"]
    assert len(modes) == 7 and all(set(m) == {"frequency_hz", "damping_ratio", "motion"} for m in modes)
    assert [m["motion"] for m in modes[:3]] == ["heave", "pitch", "roll"]
    assert document["largest_gaps"]["air_collocation_gap"] <= document["largest_gaps"]["limit"]
    assert all((tmp_path / "out" / f"{name}.png").stat().st_size > 0 for name in ("sine", "square", "sawtooth"))
    assert any(line.startswith("  square") for line in lines)


def test_the_pipeline_refuses_a_bad_file(tmp_path):
    from airspring.car.pipeline import run_full_car_problem

    lines = []
    path = _variant(tmp_path, "horizon = 4.0", "horizon = -1.0")
    assert run_full_car_problem(path, tmp_path / "out", printer=lines.append) == EXIT_BAD_INPUT
    assert "horizon" in lines[0] and not (tmp_path / "out").exists()
    assert EXIT_NOT_CONVERGED == 1


def test_a_missing_quarter_car_seed_file_is_refused(tmp_path):
    path = _variant(tmp_path, 'quarter_car = ""', 'quarter_car = "no_such_problem"')
    with pytest.raises(ProblemError) as error:
        load_full_car_problem(path)
    for word in ("start.quarter_car", "'no_such_problem'", "variant.toml", "no such problem file"):
        assert word in str(error.value), (word, str(error.value))


@pytest.mark.slow
def test_the_quarter_car_seed_starts_both_axles(tmp_path):
    """``[start] quarter_car``: the quarter car is identified first (its own solve, timed in
    ``timing["seed"]``) and its design, the same as ``airspring.identify`` finds, starts both axles."""
    import airspring
    from airspring.car.identification import identify_full_car

    quarter = tmp_path / "quarter.toml"
    quarter.write_text(data_path("problems", "paper").read_text().replace("horizon = 20.0", "horizon = 2.0", 1))
    path = _variant(tmp_path, 'quarter_car = ""', 'quarter_car = "quarter.toml"')
    # 1 s: on 0.5 s the 12 design parameters are barely determined (the small-angle car took 128
    # iterations there, Gauss-Newton failing first); with the file's exact kinematics Ipopt did not
    # converge there in 500, and converges in 29 on 1 s
    path.write_text(path.read_text().replace("horizon = 4.0", "horizon = 1.0", 1))
    problem = load_full_car_problem(path)
    assert problem.seed_problem == quarter
    reference = airspring.identify(airspring.load_problem(quarter))
    assert reference.success
    result = identify_full_car(problem)
    assert result.success, result.message
    record = result.diagnostics["quarter_car"]
    assert record["success"] and record["iterations"] == reference.nit
    assert result.diagnostics["seeded"] and result.timing["seed"] == record["seconds"]  # the same number, copied
    for axle in ("front", "rear"):
        for name, value in reference.design.items():
            # the same solve of the same problem: measured 0
            assert result.diagnostics["initial_designs"][axle][name] == pytest.approx(value, rel=1e-9), (axle, name)
    # an explicit seed wins over the file's
    seeded = identify_full_car(problem.with_options(solver={"max_iter": 1, "exact_retry": False}), QUARTER_CAR_DESIGN)
    assert seeded.diagnostics["quarter_car"] == {} and seeded.timing["seed"] == 0.0


def test_size_estimate_is_under_the_memory_aim(problem):
    from airspring.car.size import estimate_full_car_size

    estimate = estimate_full_car_size(problem)
    assert 0 < estimate["memory"] < 4e9 and np.isfinite(estimate["nonzeros"])


def test_article_horizon_file_is_the_benchmark_case():
    """problems/full_car_article.toml: the article's 20 s, seeded by the quarter car, exact Hessian,
    the quarter car's mesh (docs/full_car.md: 7.8 times the quarter car, 0.24 mm gap)."""
    problem = load_full_car_problem(data_path("problems", "full_car_article"))
    assert problem.horizon == 20.0
    assert problem.seed_problem is not None and problem.seed_problem.name == "paper.toml"
    assert problem.solver.hessian == "exact" and problem.mesh.intervals_per_second == 40.0
    short = load_full_car_problem(PROBLEM_FILE)
    assert [case.road for case in problem.roads] == [case.road for case in short.roads]

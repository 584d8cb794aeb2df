"""The export of a full-car problem: its simulators and its identification as CasADi Functions.

Against independent computations: the package's CVODES path
(:func:`airspring.car.simulate.simulate_full_car`), SciPy's DOP853 on the
model's right-hand side, the package's identification
(:func:`airspring.car.identification.identify_full_car`), and a fresh Python
that imports only casadi and numpy.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from airspring.car.identification import full_car_models, identify_full_car
from airspring.car.plant import air_parameters, passive_parameters
from airspring.car.problem import OUTPUTS, load_full_car_problem
from airspring.car.simulate import simulate_full_car
from airspring.cli.export import main
from airspring.export import FULL_CAR_GROUP, load_export, read_manifest
from airspring.export.files import export
from airspring.export.full_car_identification import full_car_identification_function
from airspring.numerics import sample_grid
from airspring.registry import QUANTITIES

HORIZON = 1.0
#: A coarse mesh, so that the identification builds and solves in a few seconds.
MESH = {"intervals_per_second": 20.0, "smooth_intervals_per_second": 10.0}
ROADS = ("sine", "square", "sawtooth", "random")


@pytest.fixture(scope="module")
def problem():
    # the exact Hessian: on 1 s of exact-kinematics roads Gauss-Newton did not converge in its 100
    # iterations and the package redid the solve with the exact Hessian (36 more), a retry the
    # exported Function does not make; with the exact Hessian from the start both make the same solve
    return load_full_car_problem("problems/full_car.toml").with_options(
        horizon=HORIZON, mesh=MESH, validation={"sample_step": 0.005}, solver={"hessian": "exact"})


@pytest.fixture(scope="module")
def folder(problem, tmp_path_factory):
    out = tmp_path_factory.mktemp("full_car_export")
    export(problem, out, identification_horizon=HORIZON)
    return out


@pytest.fixture(scope="module")
def loaded(folder):
    return load_export(folder)


@pytest.fixture(scope="module")
def identified(problem):
    """The package's identification on the same problem, horizon and mesh."""
    return identify_full_car(problem)


def _design(problem):
    return {f"{n}_{position}": v for position, d in problem.initial_designs.items() for n, v in d.items()}


def test_manifest_lists_the_simulators_and_the_identification(folder, problem):
    manifest = read_manifest(folder)
    expected = {f"full_car_{car}_simulate_{road}" for car in ("passive", "air") for road in ROADS} | {"full_car_identify"}
    assert set(manifest["functions"]) == expected
    assert manifest["problem"]["model"] == "full_car" and manifest["problem"]["checks"] == ["random"]
    assert "c_code" not in manifest  # CasADi generates no C for CVODES or Ipopt
    group = read_manifest(folder / FULL_CAR_GROUP)
    # the problem's exact kinematics: the model functions are the exact-rotation cars the simulators integrate
    assert {"full_car_passive_exact_kinematics_rhs", "full_car_gensys_exact_kinematics_rhs"} <= set(group["functions"])
    assert not any(name == "full_car_gensys_rhs" for name in group["functions"])
    assert (folder / FULL_CAR_GROUP / "airspring_full_car.c").is_file()

    passive, air = full_car_models(problem, smoothing="exact")
    entry = manifest["functions"]["full_car_air_simulate_square"]
    assert [r["name"] for r in entry["inputs"]] == list(air.parameters)
    assert all(r["unit"] == QUANTITIES[r["name"]].unit and r["meaning"] for r in entry["inputs"])
    defaults = {r["name"]: r["default"] for r in entry["inputs"]}
    vehicle = air_parameters(problem, problem.initial_designs)
    assert all(defaults[n] is None for n in problem.design_names)  # the design defaults to NaN
    assert all(defaults[n] == vehicle[n] for n in air.parameters if n not in problem.design_names)
    assert entry["settings"]["initial_design_default"] == _design(problem)
    outputs = {r["name"]: r for r in entry["outputs"]}
    count = int(round(HORIZON / 0.005)) + 1
    assert list(outputs)[:4] == ["time", "road_displacement", "road_rate", "x"]
    assert outputs["road_displacement"]["shape"] == [4, count] and outputs["road_displacement"]["unit"] == "m"
    assert outputs["x"]["shape"] == [air.n_states, count]
    assert [e["name"] for e in outputs["x"]["elements"]] == list(air.states)
    assert outputs["body_pitch"]["unit"] == "rad" and outputs["tyre_force_rear_right"]["unit"] == "N"
    assert outputs["body_heave_acceleration"]["unit"] == "m/s^2"
    passive_entry = manifest["functions"]["full_car_passive_simulate_sine"]
    assert {r["name"]: r["default"] for r in passive_entry["inputs"]} == passive_parameters(problem)

    identify = manifest["functions"]["full_car_identify"]
    (design_input,) = identify["inputs"]
    assert design_input["name"] == "initial_design" and design_input["shape"] == [len(problem.design_names), 1]
    assert [e["name"] for e in design_input["elements"]] == list(problem.design_names)
    assert design_input["elements"][0]["unit"] == "Pa"
    outputs = {r["name"]: r for r in identify["outputs"]}
    assert list(outputs) == ["design", "objective", "road_mean_squares", "infeasibility", "initial_infeasibility",
                             "march_residual"]
    squares = outputs["road_mean_squares"]
    assert squares["shape"] == [len(problem.roads) * len(OUTPUTS), 1]
    assert [e["name"] for e in squares["elements"][:3]] == [f"{o}_sine" for o in OUTPUTS]
    assert [e["unit"] for e in squares["elements"][:3]] == ["m^2", "rad^2", "rad^2"]
    assert identify["settings"]["horizon"] == HORIZON and "numerically" in identify["settings"]["passive_target"]


@pytest.mark.parametrize("road", ["square", "sawtooth", "random"])
def test_simulator_reproduces_simulate_full_car(loaded, problem, road):
    """The exported air car at the problem's design against the package's CVODES path on the same road:
    the same chain, so equal within CVODES's own error control (abstol + reltol |x|)."""
    _, air = full_car_models(problem, smoothing="exact")
    car_road = next(r for r in (*(c.road for c in problem.roads), *problem.checks) if r.name == road)
    times = sample_grid(problem.horizon, problem.validation.sample_step)
    package = simulate_full_car(air, air_parameters(problem, problem.initial_designs), car_road, times=times,
                                **problem.validation.tolerances)
    exported = loaded[f"full_car_air_simulate_{road}"](**_design(problem))
    states = np.array(exported["x"])
    tolerance = problem.validation.abstol + problem.validation.reltol * np.abs(states)
    expected = np.vstack([package.states[s] for s in air.states])
    assert np.all(np.abs(states - expected) <= tolerance)
    for output in ("body_heave", "body_pitch", "body_roll", "tyre_force_front_left", "body_roll_acceleration"):
        value = np.array(exported[output]).ravel()
        assert np.allclose(value, package.outputs[output], rtol=1e-9, atol=1e-12)
    assert np.array_equal(np.array(exported["road_displacement"]), package.road_displacement)
    assert np.array_equal(np.array(exported["time"]).ravel(), times)
    if road != "random":
        assert np.ptp(np.array(exported["body_roll"])) > 1e-3  # the right track a quarter period ahead: it rolls


def test_simulator_agrees_with_scipy(loaded, problem):
    """The passive car on the sine road against SciPy's DOP853 on the model's right-hand side from the
    same start (split at the rear wheels' start, where their road has a kink). CVODES at 1e-10
    relative, 1e-12 absolute, DOP853 at 1e-11 and 1e-13: over 1 s heave, pitch and roll agree to
    1.3e-11 m (rad); asserted to 1e-9, a hundred times CVODES's relative tolerance on the 0.1 m road."""
    passive, _ = full_car_models(problem, smoothing="exact")
    road = problem.roads[0].road
    exported = loaded["full_car_passive_simulate_sine"]()
    times = np.array(exported["time"]).ravel()
    states = np.array(exported["x"])
    p = passive.parameter_vector(passive_parameters(problem))
    rhs = ca.Function("rhs", [passive.x, passive.u, passive.p], [passive.rhs(passive.x, passive.u, passive.p)])

    def u(t):
        z, v = road.displacement(t), road.rate(t)
        named = {}
        for k, corner in enumerate(("front_left", "front_right", "rear_left", "rear_right")):
            named[f"road_displacement_{corner}"], named[f"road_rate_{corner}"] = z[k, 0], v[k, 0]
        return [named[n] for n in passive.inputs]

    start = states[:, 0]
    # the exported start is at rest on the road's first heights (static equilibrium): with the road's
    # rates zero (the tyre dampers aside) nothing accelerates
    held = [0.0 if n.startswith("road_rate") else value for n, value in zip(passive.inputs, u(0.0))]
    assert np.max(np.abs(np.array(rhs(start, held, p)))) < 1e-9
    assert np.ptp(start[[passive.state_index(f"wheel_displacement_{c}") for c in ("front_left", "front_right")]]) > 0.05
    result = np.empty_like(states)
    result[:, 0] = start
    x = start
    for t_a, t_b in road.pieces(0.0, HORIZON):
        inside = (times > t_a) & (times <= t_b)
        grid = np.append(times[inside], t_b) if times[inside][-1] < t_b else times[inside]
        solution = solve_ivp(lambda t, y: np.array(rhs(y, u(t), p)).ravel(), (t_a, t_b), x, method="DOP853",
                             t_eval=grid, rtol=1e-11, atol=1e-13)
        assert solution.success
        result[:, inside] = solution.y[:, : int(np.sum(inside))]
        x = solution.y[:, -1]
    positions = [passive.state_index(n) for n in ("body_heave", "body_pitch", "body_roll")]
    assert np.max(np.abs(result[positions] - states[positions])) < 1e-9
    assert np.max(np.abs(states[positions[0]] - states[positions[0], 0])) > 1e-2  # it moved


def test_identification_matches_identify_full_car(loaded, problem, identified):
    """The exported identification from the problem's start against identify_full_car on the same
    problem, horizon and mesh: the same NLP and the same iterates, so the same design and objective
    to far below Ipopt's tol (1e-7)."""
    assert identified.success
    result = loaded["full_car_identify"](initial_design=[_design(problem)[n] for n in problem.design_names])
    design = np.array(result["design"]).ravel()
    expected = np.array([identified.design[n] for n in problem.design_names])
    assert np.max(np.abs(design / expected - 1)) < 1e-7
    assert float(result["objective"]) == pytest.approx(identified.fun, rel=1e-9)
    squares = np.array(result["road_mean_squares"]).ravel()
    package = [fit.terms[o].rms_error ** 2 for fit in identified.roads for o in OUTPUTS]
    assert squares == pytest.approx(package, rel=1e-9, abs=1e-20)
    weights = [fit.terms[o].weight for fit in identified.roads for o in OUTPUTS]
    assert float(np.dot(weights, squares)) == pytest.approx(identified.fun, rel=1e-9)
    # at the solution, Ipopt's own criterion on the scaled NLP (tol; measured 4.3e-8 with the exact Hessian);
    # at the marched start, the march's residual (measured below 1e-10)
    assert float(result["infeasibility"]) < problem.solver.tol and float(result["initial_infeasibility"]) < 1e-8


FRESH = textwrap.dedent("""
    import json, sys
    import casadi as ca, numpy as np
    folder, design = sys.argv[1], json.loads(sys.argv[2])
    square = ca.Function.load(folder + "/full_car_air_simulate_square.casadi")
    out = square(**design)
    identify = ca.Function.load(folder + "/full_car_identify.casadi")
    found = identify(initial_design=[design[n] for n in json.loads(sys.argv[3])])
    print(json.dumps({"body_pitch": np.array(out["body_pitch"]).ravel().tolist(),
                      "x_end": np.array(out["x"])[:, -1].tolist(),
                      "design": np.array(found["design"]).ravel().tolist(), "objective": float(found["objective"]),
                      "airspring": any(m.split(".")[0] == "airspring" for m in sys.modules)}))
""")


def test_fresh_process_with_only_casadi_gives_the_same_numbers(folder, loaded, problem, identified, tmp_path):
    design = _design(problem)
    run = subprocess.run([sys.executable, "-c", FRESH, str(folder), json.dumps(design),
                          json.dumps(list(problem.design_names))],
                         capture_output=True, text=True, cwd=tmp_path, timeout=120, check=True)
    fresh = json.loads(run.stdout.strip().splitlines()[-1])
    assert fresh["airspring"] is False
    here = loaded["full_car_air_simulate_square"](**design)
    assert np.array_equal(fresh["body_pitch"], np.array(here["body_pitch"]).ravel())
    assert np.array_equal(fresh["x_end"], np.array(here["x"])[:, -1])
    expected = np.array([identified.design[n] for n in problem.design_names])
    assert np.max(np.abs(np.array(fresh["design"]) / expected - 1)) < 1e-7
    assert fresh["objective"] == pytest.approx(identified.fun, rel=1e-9)


def test_failed_solve_raises(problem):
    """Two Ipopt iterations cannot converge: the call raises instead of returning a design."""
    function, _ = full_car_identification_function(problem.with_options(horizon=0.5, solver={"max_iter": 2}))
    with pytest.raises(RuntimeError, match="nlpsol|Maximum_Iterations|failed"):
        function(initial_design=[_design(problem)[n] for n in problem.design_names])


def test_command_line_exports_a_full_car_problem(tmp_path, capsys):
    out = tmp_path / "export"
    code = main(["problems/full_car.toml", "--out", str(out), "--no-c", "--identification-horizon", "0",
                 "--sample-step", "0.02"])
    assert code == 0
    manifest = read_manifest(out)
    assert manifest["problem"]["model"] == "full_car"
    assert "full_car_air_simulate_random" in manifest["functions"] and "full_car_identify" not in manifest["functions"]
    entry = manifest["functions"]["full_car_passive_simulate_sine"]
    assert entry["outputs"][0]["shape"] == [1, int(round(4.0 / 0.02)) + 1]
    assert not list(out.rglob("*.c"))  # --no-c: not even the full_car/ group's model functions
    assert read_manifest(out / FULL_CAR_GROUP)["functions"]["full_car_gensys_exact_kinematics_rhs"]["c_code"] is None
    assert "full_car_identify" not in capsys.readouterr().out


def test_command_line_refuses_fmus_of_a_full_car_problem(tmp_path, capsys):
    code = main(["problems/full_car.toml", "--out", str(tmp_path / "fmu"), "--fmu-only"])
    assert code == 2
    error = capsys.readouterr().err
    assert "full-car problem" in error and "--fmu" in error and len(error.strip().splitlines()) == 1


def test_docs_example_runs_without_airspring(folder, problem, identified, tmp_path):
    """docs/export.md's full-car example (its ``py`` block) on the tests' export, in ``python -I``."""
    text = (Path(__file__).parents[1] / "docs" / "export.md").read_text()
    (example,) = [part.split("```", 1)[0] for part in text.split("```py\n")[1:]]
    (tmp_path / "exported_full_car").symlink_to(folder, target_is_directory=True)
    script = example + "\nimport sys\nassert not any(m.split('.')[0] == 'airspring' for m in sys.modules)\n"
    run = subprocess.run([sys.executable, "-I", "-c", script], capture_output=True, text=True, timeout=120,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-2000:]
    first, second = run.stdout.strip().splitlines()
    assert first == f"({len(full_car_models(problem)[1].states)}, {int(round(HORIZON / 0.005)) + 1}) True"
    assert float(second.rsplit(" ", 1)[1]) == pytest.approx(identified.fun, rel=1e-9)


def test_model_functions_have_the_problems_kinematics(folder, problem):
    """The full_car/ group's right-hand side is the exact-kinematics car's, not the small-angle one's: at a
    state with 0.2 rad of roll the two differ, and the exported one equals build_full_car(kinematics="exact")
    to rounding (the same expressions, saved and loaded)."""
    from airspring.physics.full_car import build_full_car, full_car_parameters

    group = load_export(folder / FULL_CAR_GROUP)
    exported = group["full_car_gensys_exact_kinematics_rhs"]
    exact = build_full_car(problem.vehicle, front="gensys", rear="gensys", kinematics="exact")
    small = build_full_car(problem.vehicle, front="gensys", rear="gensys")
    designs = problem.initial_designs
    state = np.zeros(exact.n_states)
    state[exact.state_index("body_roll")] = 0.2
    state[exact.state_index("body_pitch_rate")] = 0.5
    values = full_car_parameters(problem.vehicle, front="gensys", rear="gensys", designs=designs, kinematics="exact")
    rate = np.array(exported(state, np.zeros(8), exact.parameter_vector(values))).ravel()
    np.testing.assert_allclose(rate, np.array(exact.rhs(state, np.zeros(8), exact.parameter_vector(values))).ravel(),
                               rtol=1e-14, atol=1e-12)  # the same expressions: rounding
    small_values = full_car_parameters(problem.vehicle, front="gensys", rear="gensys", designs=designs)
    other = np.array(small.rhs(state, np.zeros(8), small.parameter_vector(small_values))).ravel()
    assert np.max(np.abs(rate - other)) > 1.0  # the rotation matters at 0.2 rad

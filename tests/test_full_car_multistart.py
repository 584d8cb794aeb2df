"""The full car's multistart and identifiability: the quarter car's engine and accounting, the full car's kind."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from airspring.car.identifiability import _model, full_car_identifiability, position_kernels
from airspring.car.identification import identify_full_car
from airspring.car.multistart import FULL_CAR, designs_per_position, position_springs
from airspring.car.problem import load_full_car_problem
from airspring.fit.multistart import fingerprint, multistart, run_start, start_designs

ROOT = Path(__file__).resolve().parents[1]
FAILING = 1  # the start a runner makes fail


@pytest.fixture(scope="module")
def short():
    """1 s of the three roads on a 20/s mesh, exploring at 15/s (at most 60 iterations), the best optimum
    refined: a direct solve takes about 9 s."""
    return load_full_car_problem().with_options(
        horizon=1.0, checks=(), mesh={"intervals_per_second": 20.0, "smooth_intervals_per_second": 20.0},
        multistart={"intervals_per_second": 15.0, "refine": 1, "max_iter": 60})


def failing_runner(problem, index, design):
    """Start FAILING gets one Ipopt iteration: a real Maximum_Iterations_Exceeded, to be counted and never chosen.
    Every call is recorded in the file of AIRSPRING_TEST_CALLS when it is set."""
    calls = os.environ.get("AIRSPRING_TEST_CALLS")
    if calls:
        with open(calls, "a", encoding="utf-8") as stream:
            stream.write(f"{index}\n")
    if index == FAILING:
        problem = problem.with_options(solver={"max_iter": 1, "exact_retry": False})
    return run_start(problem, index, design)


def test_start_designs_span_every_positions_box(short):
    designs = start_designs(short, 4, seed=3)
    assert len(designs) == 5
    assert designs[0] == {f"{n}_{p}": v for p, s in short.designs.items() for n, v in s.initial.items()}
    assert list(designs[1]) == list(short.design_names)
    points = np.array([FULL_CAR.to_unit(short, d) for d in designs[1:]])
    assert points.shape == (4, len(short.design_names)) and np.all((points >= 0) & (points <= 1))
    for axis in range(points.shape[1]):  # one start in each of the four strata of every axis
        assert sorted(np.floor(points[:, axis] * 4).astype(int)) == [0, 1, 2, 3]
    # the flat design cut into positions is what the box holds
    for position, design in designs_per_position(short, designs[2]).items():
        space = short.designs[position]
        assert all(space.lower[n] <= v <= space.upper[n] for n, v in design.items())
    # the fingerprint depends on the problem's content, not on how it was loaded
    again = load_full_car_problem().with_options(
        horizon=1.0, checks=(), mesh={"intervals_per_second": 20.0, "smooth_intervals_per_second": 20.0},
        multistart={"intervals_per_second": 15.0, "refine": 1, "max_iter": 60})
    assert fingerprint(again, designs) == fingerprint(short, designs)
    assert fingerprint(short.with_options(horizon=0.9), designs) != fingerprint(short, designs)


@pytest.fixture(scope="module")
def run(short, tmp_path_factory):
    folder = tmp_path_factory.mktemp("full_car_multistart")
    calls = folder / "calls.txt"
    os.environ["AIRSPRING_TEST_CALLS"] = str(calls)
    try:
        result = multistart(short, starts=2, seed=4, workers=2, folder=folder / "first", runner=failing_runner)
    finally:
        del os.environ["AIRSPRING_TEST_CALLS"]
    return result, folder


@pytest.mark.slow
def test_every_start_is_counted_and_a_failure_is_never_chosen(run, short):
    result, folder = run
    assert len(result.outcomes) == 3 and sorted(o.index for o in result.outcomes) == [0, 1, 2]
    converged = [o for o in result.outcomes if o.success]
    assert len(converged) + len(result.failures) == 3
    failed = {o.index: o for o in result.failures}
    assert FAILING in failed and 0 in {o.index for o in converged}  # start 2 may fail on its own (60 iterations)
    assert failed[FAILING].status == "Maximum_Iterations_Exceeded" and failed[FAILING].iterations == 1
    assert all(o.status != "Solve_Succeeded" for o in result.failures)
    chosen = {i for optimum in (*result.optima, *result.exploration_optima) for i in optimum.starts}
    assert not chosen & set(failed) and chosen == {o.index for o in converged}
    assert result.best is not None and result.best.success
    assert result.best.objective == min(o.objective for o in result.optima)
    saved = sorted(p.name for p in (folder / "first" / "starts").iterdir())
    assert saved == ["settings.json", "start_000.json", "start_001.json", "start_002.json"]
    stored = json.loads((folder / "first" / "starts" / f"start_{FAILING:03d}.json").read_text())
    assert stored["outcome"]["success"] is False and stored["outcome"]["status"] == "Maximum_Iterations_Exceeded"
    document = result.to_dict()
    assert document["starts"] == 3 and [f["index"] for f in document["failures"]] == sorted(failed)
    # clustered by the per-position invariants: GENSYS's four coefficients of each position
    springs = position_springs(short)
    names = {f"{n}_{p}" for p, d in short.designs.items() for n in springs[p].invariants(dict(d.initial))}
    assert set(result.optima[0].coefficients) == names and len(names) == 4 * len(short.designs)


@pytest.mark.slow
def test_the_answer_is_a_direct_identification_from_its_start(run, short):
    result, _ = run
    best = result.optima[0]
    direct = identify_full_car(short, seed=designs_per_position(short, best.refined.initial_design))
    assert direct.success
    # the same solve in another process: measured equal; rel 1e-9 leaves room for another BLAS
    assert result.best.objective == pytest.approx(direct.objective, rel=1e-9, abs=0)
    for position, design in direct.designs.items():
        for name, value in design.items():
            assert result.best.designs[position][name] == pytest.approx(value, rel=1e-6), (position, name)


@pytest.mark.slow
def test_resume_runs_only_the_missing_start(run, short):
    result, folder = run
    shutil.copytree(folder / "first", folder / "cut")
    (folder / "cut" / "starts" / "start_002.json").unlink()  # as if the run had been cut before its last start
    calls = folder / "calls.txt"
    calls.write_text("")
    os.environ["AIRSPRING_TEST_CALLS"] = str(calls)
    try:
        resumed = multistart(short, starts=2, seed=4, workers=1, folder=folder / "second", resume=folder / "cut",
                             refine=1, runner=failing_runner)
    finally:
        del os.environ["AIRSPRING_TEST_CALLS"]
    assert calls.read_text().split() == ["2"]
    assert len(resumed.outcomes) == 3 and [o.index for o in resumed.failures] == [o.index for o in result.failures]
    again = {o.index: o for o in resumed.outcomes}
    for outcome in result.outcomes:  # the same solve from the same start: the same outcome
        assert again[outcome.index].status == outcome.status
        assert again[outcome.index].objective == pytest.approx(outcome.objective, rel=1e-9, abs=0)
    assert resumed.best.objective == pytest.approx(result.best.objective, rel=1e-9, abs=0)


@pytest.mark.slow
def test_a_local_dask_cluster_counts_the_same_starts(run, short):
    pytest.importorskip("distributed")
    result, _ = run
    dask = multistart(short, starts=2, seed=4, workers=2, scheduler="local", refine=1)
    assert len(dask.outcomes) == 3 and dask.best is not None and dask.best.success
    pool = {o.index: o for o in result.outcomes}
    for outcome in dask.outcomes:  # start 1 fails only under the failing runner, in the pool's run
        if outcome.index != FAILING:
            assert outcome.status == pool[outcome.index].status
            assert outcome.objective == pytest.approx(pool[outcome.index].objective, rel=1e-9, abs=0)


def test_analytic_kernel_is_two_dimensional_per_gensys_position_and_holds_the_invariants(short):
    designs = {p: dict(s.initial) for p, s in short.designs.items()}
    kernels = position_kernels(short, designs)
    springs = position_springs(short)
    rng = np.random.default_rng(0)
    for position, part in kernels.items():
        assert springs[position].name == "gensys" and part["kernel_dimension"] == 2
        spring, design = springs[position], designs[position]
        names = part["design_parameters"]

        def log_invariants(log_design, spring=spring, names=names):
            values = spring.invariants({n: float(np.exp(v)) for n, v in zip(names, log_design)})
            return np.log(np.array([float(v) for v in values.values()]))

        base = np.log([design[n] for n in names])
        step = 1e-4
        for column in part["kernel"].T:  # finite differences, independent of the CasADi Jacobian
            change = (log_invariants(base + step * column) - log_invariants(base - step * column)) / (2 * step)
            assert np.max(np.abs(change)) < 1e-8
        other = rng.standard_normal(len(names))
        other -= part["kernel"] @ (part["kernel"].T @ other)
        other /= np.linalg.norm(other)
        change = (log_invariants(base + step * other) - log_invariants(base - step * other)) / (2 * step)
        assert np.max(np.abs(change)) > 0.1  # off the kernel the invariants move at first order
        assert part["free_coordinates"] == ("initial_pressure", "bag_diameter")


@pytest.mark.slow
def test_output_sensitivity_has_the_rank_the_invariants_leave(short):
    designs = {p: dict(s.initial) for p, s in short.designs.items()}
    report = full_car_identifiability(short, designs)
    n = len(short.design_names)
    assert report.expected_rank == n - 2 * len(short.designs) == 8
    assert report.rank == 8 and report.gap > 1e3
    assert np.max(report.principal_angles) < 1e-5
    # Independently: march the car along a kernel direction and along the most determined direction;
    # the weighted residuals move at second order along the first, at first order along the second.
    model = _model(short, None)
    theta = report.theta
    base = model.residuals(theta)
    kernel_theta = report.analytic_kernel[:, 0] / np.array(
        [np.log(s.upper[m] / s.lower[m]) for s in short.designs.values() for m in s.names])
    kernel_theta /= np.linalg.norm(kernel_theta)
    _, _, vt = np.linalg.svd(report.sensitivity, full_matrices=False)
    t = 1e-3
    along_kernel = np.linalg.norm(model.residuals(theta + t * kernel_theta) - base)
    along_first = np.linalg.norm(model.residuals(theta + t * vt[0]) - base)
    assert along_kernel < 1e-4 * along_first
    assert report.to_dict()["determined"] is True


@pytest.mark.slow
def test_identify_command_runs_a_full_car_multistart(tmp_path, capsys):
    from airspring.cli.identify import main

    text = (ROOT / "problems" / "full_car.toml").read_text()
    text = text.replace("horizon = 4.0", "horizon = 1.0", 1).replace("intervals_per_second = 45.0",
                                                                      "intervals_per_second = 20.0", 1)
    assert "[multistart]\nintervals_per_second = 30.0" in text
    text = text.replace("[multistart]\nintervals_per_second = 30.0", "[multistart]\nintervals_per_second = 15.0\nrefine = 1")
    problem = tmp_path / "short.toml"
    problem.write_text(text)
    out = tmp_path / "out"
    code = main([str(problem), "--starts", "1", "--workers", "2", "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    printed = captured.out
    assert (out / "result.json").is_file(), captured.err
    document = json.loads((out / "result.json").read_text())
    # 20/s on 1 s: the collocation is too coarse for CVODES's gap limit on the roads with jumps (exit 1, said so)
    assert code in (0, 1) and all("CVODES" in f or "collocated" in f for f in document["failures"])
    assert document["multistart"]["starts"] == 2 and document["success"] is True
    assert document["objective"] == pytest.approx(document["multistart"]["best"]["objective"], rel=0, abs=0)
    assert document["identifiability"]["rank"] == 8 and document["identifiability"]["determined"] is True
    assert json.loads((out / "multistart.json").read_text())["starts"] == 2
    assert sorted(p.name for p in (out / "starts").glob("start_*.json")) == ["start_000.json", "start_001.json"]
    assert "multistart: the best of 2 starts" in printed and "identifiability: rank 8 of 12" in printed

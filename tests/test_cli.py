"""Tests of the command line ``python -m airspring.identify`` (run in a subprocess) and atomic writes."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

SIX = ("initial_pressure", "bag_diameter", "bag_height", "reservoir_volume", "pipe_length", "pipe_diameter")
UNITS = {
    "initial_pressure": "Pa",
    "bag_diameter": "m",
    "bag_height": "m",
    "reservoir_volume": "m^3",
    "pipe_length": "m",
    "pipe_diameter": "m",
}
from cli_support import CSV_COLUMNS, MAX_GAP, SHORT  # noqa: E402  (tests/ is on the path)


def run_cli(*arguments: str, cwd: Path, timeout: float = 300.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["MPLBACKEND"] = "Agg"
    return subprocess.run(
        [sys.executable, "-m", "airspring.identify", *arguments],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def read_csv(path: Path) -> tuple[list[str], list[str], np.ndarray]:
    """(comment lines, header, data) of a road CSV."""
    lines = path.read_text().splitlines()
    comments = [line for line in lines if line.startswith("#")]
    rest = [line for line in lines if not line.startswith("#")]
    header = rest[0].split(",")
    data = np.array([[float(cell) for cell in line.split(",")] for line in rest[1:]])
    return comments, header, data


# -- bad input: exit 2, one line, nothing written -------------------------------------


def bad_problem(folder: Path) -> tuple[list[str], tuple[str, ...]]:
    text = SHORT + "\n[design.bag_diameter]\nlower = 0.2\nupper = 0.05\n"
    (folder / "inverted.toml").write_text(text)
    return ["inverted.toml"], ("inverted.toml", "design.bag_diameter", "0.2", "0.05")


def missing_problem(folder: Path) -> tuple[list[str], tuple[str, ...]]:
    return ["no_such_problem.toml"], ("no_such_problem.toml", "not found")


def unknown_option(folder: Path) -> tuple[list[str], tuple[str, ...]]:
    (folder / "short.toml").write_text(SHORT)
    return ["short.toml", "--bogus"], ("--bogus", "unrecognized arguments")


def unknown_road_kind(folder: Path) -> tuple[list[str], tuple[str, ...]]:
    (folder / "kind.toml").write_text(SHORT.replace('kind = "square"', 'kind = "triangle"'))
    return ["kind.toml"], ("kind.toml", "roads[1]", "'triangle'", "valid kinds")


def several_problems(folder: Path) -> tuple[list[str], tuple[str, ...]]:
    (folder / "several.toml").write_text(SHORT + "\n[solver]\nmax_iter = 0\ntol = -1.0\n")
    return ["several.toml"], ("2 problems in several.toml", "solver.max_iter", "solver.tol")


@pytest.mark.parametrize("make", [bad_problem, missing_problem, unknown_option, unknown_road_kind, several_problems])
def test_bad_input_exits_2_with_one_line(tmp_path, make):
    arguments, fragments = make(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    old = '{"old": true}\n'
    (out / "result.json").write_text(old)
    completed = run_cli(*arguments, "--out", "out", "--quiet", cwd=tmp_path, timeout=120)
    assert completed.returncode == 2, completed.stderr
    assert "Traceback" not in completed.stderr
    lines = completed.stderr.splitlines()
    assert len(lines) == 1, completed.stderr
    assert lines[0].startswith("airspring.identify: error: ")
    for fragment in fragments:
        assert fragment in lines[0]
    assert completed.stdout == ""
    assert (out / "result.json").read_text() == old
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]


def test_bad_input_creates_no_output_folder(tmp_path):
    bad_problem(tmp_path)
    completed = run_cli("inverted.toml", "--out", "fresh", cwd=tmp_path, timeout=120)
    assert completed.returncode == 2
    assert not (tmp_path / "fresh").exists()
    assert not (tmp_path / "runs").exists()


def test_out_is_a_file(tmp_path):
    (tmp_path / "short.toml").write_text(SHORT)
    (tmp_path / "taken").write_text("a file\n")
    completed = run_cli("short.toml", "--out", "taken", cwd=tmp_path, timeout=120)
    assert completed.returncode == 2
    assert "Traceback" not in completed.stderr
    (line,) = completed.stderr.splitlines()
    assert "--out taken" in line and "not a folder" in line
    assert (tmp_path / "taken").read_text() == "a file\n"


# -- a fast successful run --------------------------------------------------------------


@pytest.fixture(scope="module")
def success_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli_success")
    (folder / "short.toml").write_text(SHORT)
    completed = run_cli("short.toml", "--out", "out", "--quiet", cwd=folder)
    return folder / "out", completed


@pytest.mark.slow
def test_success_exit_code_and_streams(success_run):
    out, completed = success_run
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert completed.stderr.strip() == ""
    assert sorted(p.name for p in out.iterdir()) == [
        "overview.png",
        "report.html",
        "result.json",
        "sine.csv",
        "sine.png",
        "square.csv",
        "square.png",
    ]
    for name in ("overview.png", "sine.png", "square.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_success_result_json(success_run):
    out, _ = success_run
    document = json.loads((out / "result.json").read_text())
    assert document["success"] is True
    assert document["status"] == "Solve_Succeeded"
    assert isinstance(document["message"], str) and "converged" in document["message"]
    assert set(document["design"]) == set(SIX)
    for name, value in document["design"].items():
        low, high = document["bounds"][name]
        # bound_relax_factor = 0 keeps Ipopt inside the box; the design's scaling back rounds, 1e-15 relative.
        assert low * (1 - 1e-12) <= value <= high * (1 + 1e-12), name
    assert {"C_z1", "C_z2", "M", "b_z"} <= set(document["coefficients"])
    assert all(math.isfinite(v) and v > 0 for v in document["coefficients"].values())
    assert math.isfinite(document["objective"]) and document["objective"] > 0
    assert [road["name"] for road in document["roads"]] == ["sine", "square"]
    for road in document["roads"]:
        for key in ("rms_error", "nrmse", "max_error"):
            assert math.isfinite(road[key]) and road[key] > 0
        assert {"rms_error", "nrmse", "max_error", "max_collocation_gap"} <= set(road["validation"])
    assert set(document["at_bounds"]) <= set(SIX)
    assert set(document["at_bounds"].values()) <= {"lower", "upper"}
    assert set(document["timing"]) >= {"build", "solve", "validate"}
    assert all(v >= 0 for v in document["timing"].values())
    assert isinstance(document["iterations"], int) and document["iterations"] > 0
    assert {"airspring", "casadi", "numpy", "python"} <= set(document["versions"])
    assert document["validation"]["passed"] is True
    assert document["problem"]["horizon"] == 2.0


@pytest.mark.slow
def test_success_numbers_are_consistent(success_run):
    out, _ = success_run
    document = json.loads((out / "result.json").read_text())
    assert document["validation"]["max_gap_limit"] == MAX_GAP
    for road in document["roads"]:
        check = road["validation"]
        # the problem's own limit on the collocation's error (measured 1.2e-4 and 1.8e-4 m)
        assert 0 <= check["max_collocation_gap"] < MAX_GAP, road["name"]
        # the integrator agrees with the collocation (the 2 % of the exit-code rule; measured 4e-4)
        assert check["nrmse"] == pytest.approx(road["nrmse"], rel=0.02)
        comments, header, data = read_csv(out / f"{road['name']}.csv")
        # only the ride metrics of both cars, as in result.json
        assert [c.split(":")[0] for c in comments] == ["# ride, passive car", "# ride, air car"]
        assert f"weighted_rms_acceleration = {road['ride']['air']['weighted_rms_acceleration']:.6g}" in comments[1]
        assert header == CSV_COLUMNS
        columns = dict(zip(header, data.T))
        time = columns["time"]
        assert time[0] == 0.0 and time[-1] == pytest.approx(2.0, rel=1e-8)  # 9 digits: 5e-9 at most (measured 0)
        assert np.all(np.diff(time) > 0)
        # The CSV holds 9 significant digits: below 1 m each of passive, air and error
        # is rounded by at most 5e-10 m, so passive - air from the file can differ from
        # the error column by up to 1.5e-9 m, plus the subtraction's 1e-16 (measured
        # 1.0e-9: with 2000 rows the two roundings of passive and air do add up; 1e-9
        # exactly was seen to fail by 1e-17).
        assert np.max(np.abs(data[:, 1:4])) < 1.0
        np.testing.assert_allclose(
            columns["error"], columns["passive_body_displacement"] - columns["air_body_displacement"], rtol=0, atol=1.6e-9
        )
        # the CSV's error column is the one the JSON's integrator metrics come from: the
        # file's rounding, at most 5e-10 m a value (5e-9 relative), is all that separates them
        error = columns["error"]
        assert np.max(np.abs(error)) == pytest.approx(check["max_error"], abs=1e-9)  # measured 2.2e-11 m
        mean_square = np.sum((error[1:] ** 2 + error[:-1] ** 2) * np.diff(time)) / 2 / (time[-1] - time[0])
        assert math.sqrt(mean_square) == pytest.approx(check["rms_error"], rel=1e-8)  # measured 1e-11 relative
        gap = np.max(np.abs(columns["air_body_displacement_collocation"] - columns["air_body_displacement"]))
        assert gap == pytest.approx(check["max_collocation_gap"], abs=2e-9)  # two roundings, 1e-9; measured 3.4e-10 m


@pytest.mark.slow
def test_success_stdout_table(success_run):
    from airspring.physics.springs.gensys import Gensys

    FOUR_COEFFICIENTS_NOTE = Gensys.response_note

    out, completed = success_run
    stdout = completed.stdout
    document = json.loads((out / "result.json").read_text())
    assert "Ipopt converged: Solve_Succeeded" in stdout
    assert re.search(r"^design parameter\s+symbol\s+value\s+lower\s+upper\s+unit$", stdout, re.M)
    for name in SIX:
        row = re.search(rf"^{name}\s+\S+\s+(\S+)\s+\S+\s+\S+\s+(\S+)", stdout, re.M)
        assert row, name
        assert row.group(2) == UNITS[name]
        # the table prints 5 significant digits: at most 5e-5 relative (measured 1.5e-5)
        assert float(row.group(1)) == pytest.approx(document["design"][name], rel=1e-4)
    assert re.search(r"C_z1 = \S+ N/m, C_z2 = \S+ N/m, M = \S+ kg, b_z = ", stdout)
    assert FOUR_COEFFICIENTS_NOTE in stdout
    assert "Integrator check passed" in stdout
    assert "outputs: out" in stdout


@pytest.mark.slow
def test_quiet_prints_no_iterations(success_run):
    _, completed = success_run
    assert "inf_pr" not in completed.stdout
    assert not re.search(r"^\s*(coarse|final) .*\d+\s+objective", completed.stdout, re.M)


# -- non-convergence ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unconverged_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli_unconverged")
    (folder / "short.toml").write_text(SHORT + "\n[solver]\nmax_iter = 2\n")
    completed = run_cli("short.toml", "--out", "out", cwd=folder)  # not quiet: iterations printed
    return folder / "out", completed


@pytest.mark.slow
def test_unconverged_exit_code_and_message(unconverged_run):
    _, completed = unconverged_run
    assert completed.returncode == 1, completed.stdout + completed.stderr
    assert "Traceback" not in completed.stderr
    (line,) = completed.stderr.splitlines()
    assert "did not converge" in line and "Maximum_Iterations_Exceeded" in line
    assert "NOT CONVERGED" in completed.stdout


@pytest.mark.slow
def test_unconverged_prints_iterations_when_not_quiet(unconverged_run):
    _, completed = unconverged_run
    iterations = re.findall(r"^\s*coarse \S+ eps=\S+\s+(\d+)\s+objective .* inf_pr ", completed.stdout, re.M)
    assert iterations and len(iterations) <= 3
    assert iterations[0] == "0"


@pytest.mark.slow
def test_unconverged_outputs_are_marked(unconverged_run):
    out, _ = unconverged_run
    document = json.loads((out / "result.json").read_text())
    assert document["success"] is False
    assert document["status"] == "Maximum_Iterations_Exceeded"
    assert "did not converge" in document["message"]
    for name in ("sine", "square"):
        first = (out / f"{name}.csv").read_text().splitlines()[0]
        assert first.startswith("# NOT CONVERGED")
        comments, header, _ = read_csv(out / f"{name}.csv")
        assert comments[0].startswith("# NOT CONVERGED") and header == CSV_COLUMNS
        assert all(c.startswith("# ride, ") for c in comments[1:])
    assert (out / "overview.png").is_file()


# -- atomic writes ------------------------------------------------------------------------------


def test_write_atomic_writes(tmp_path):
    from airspring.storage import write_atomic

    target = tmp_path / "result.json"
    write_atomic(target, "first\n")
    write_atomic(target, "second\n")
    assert target.read_text() == "second\n"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


@pytest.mark.parametrize("where", ["fsync", "replace"])
def test_write_atomic_interrupted_keeps_old_file(tmp_path, monkeypatch, where):
    import airspring.storage as report

    target = tmp_path / "result.json"
    target.write_text("old\n")

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report.os, where, interrupt)
    with pytest.raises(KeyboardInterrupt):
        report.write_atomic(target, "new content that must not appear\n" * 1000)
    monkeypatch.undo()
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["result.json"]


def test_write_atomic_failing_write_keeps_old_file(tmp_path):
    from airspring.storage import write_atomic

    target = tmp_path / "data.csv"
    target.write_text("old\n")
    with pytest.raises(UnicodeEncodeError):
        write_atomic(target, "a,b\n" * 1000 + "\ud800\n")  # a lone surrogate cannot be encoded
    assert target.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == ["data.csv"]


# -- the article's case, no arguments -------------------------------------------------------------


@pytest.mark.slow
def test_default_run(tmp_path):
    completed = run_cli("--quiet", "--out", "out", cwd=tmp_path, timeout=1200)
    assert completed.returncode == 0, completed.stdout + completed.stderr
    assert completed.stdout.splitlines()[-1] == "outputs: out", completed.stdout[-500:]
    document = json.loads((tmp_path / "out" / "result.json").read_text())
    assert document["success"] is True
    assert document["validation"]["passed"] is True
    assert document["problem"]["horizon"] == 20.0
    assert [road["name"] for road in document["roads"]] == ["sine", "square", "sawtooth"]
    assert [check["name"] for check in document["checks"]] == ["random"]
    # what an engineer reads beside the fit: the static load, both air-spring models, the ride
    load = document["static_load"]
    # M/4 times standard gravity, and the ratio of the two reported numbers: rounding only (both measured 0)
    assert load["corner_weight"] == pytest.approx(365.0 * 9.80665, rel=1e-12)
    assert load["ratio"] == pytest.approx(load["carried_force"] / load["corner_weight"], rel=1e-12)
    assert 4.0 < load["ratio"] < 5.5  # the article's design pushes about 4.7 times the corner's weight
    for road in document["roads"] + document["checks"]:
        gensys, polytropic = road["resimulated"]["gensys"], road["resimulated"]["polytropic"]
        assert 0 < gensys["nrmse"] and 0 < polytropic["nrmse"] and 0 < polytropic["min_bag_volume_ratio"] <= 1
        for car in ("passive", "air"):
            assert set(road["ride"][car]) >= {"weighted_rms_acceleration", "rms_suspension_travel",
                                              "peak_suspension_travel", "rms_dynamic_tyre_load_ratio"}
    # what the three active bounds cost, first order (the re-solves are tests/test_bound_costs.py's)
    costs = {cost["parameter"]: cost for cost in document["bound_costs"]}
    assert set(costs) == set(document["at_bounds"]) == {"bag_diameter", "bag_height", "pipe_length"}
    for cost in costs.values():
        assert cost["side"] == "upper" and cost["sensitivity"] < 0  # relaxing an upper bound can only help
    sine = document["roads"][0]
    # the same CVODES run reported twice: measured equal, 1e-12 is rounding
    assert sine["resimulated"]["gensys"]["nrmse"] == pytest.approx(sine["validation"]["nrmse"], rel=1e-12)
    # model.md section 8: the bag falls to about 78 % on the sine road, the polytropic NRMSE is about 1.8x GENSYS's
    # (measured 0.779 and 1.82; the quoted figures are rounded, and the ratio moves with the design's
    # rounding over 1.80-2.01, tests/test_polytropic.py)
    assert sine["resimulated"]["polytropic"]["min_bag_volume_ratio"] == pytest.approx(0.78, abs=0.01)
    assert 1.55 < sine["resimulated"]["polytropic"]["nrmse"] / sine["resimulated"]["gensys"]["nrmse"] < 2.15
    for name in ("sine", "square", "sawtooth", "random"):
        assert (tmp_path / "out" / f"{name}.csv").is_file()
        assert (tmp_path / "out" / f"{name}.png").is_file()
    assert not (tmp_path / "runs").exists()


def test_the_versions_are_matplotlibs_own(monkeypatch):
    """result.json's versions: found once per process, from matplotlib's module where it is
    imported or from its installed metadata where it is not; the two are the same."""
    from importlib import metadata

    import matplotlib

    from airspring.output import document

    monkeypatch.setattr(document, "_VERSIONS", {})
    found = document.versions()
    assert found["matplotlib"] == matplotlib.__version__ == metadata.version("matplotlib")

"""Issue 13, the command line and its outputs: one line for every error, nothing lost, resume from the
folder alone, no stale temporary file, strict JSON, and a kill test.

Each reproducer asserts the exit code (2 bad input, 1 not converged or not
checked), that stderr is exactly one line naming the key or option and the value
given, and that no traceback is printed. Most run in this process
(``main([...])``) and stop before any solve; the ones that solve use problems of
1 to 2 s and are marked slow.
"""

from __future__ import annotations

import json
import math
import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from airspring.cli.export import main as export_main
from airspring.cli.identify import main
from airspring.storage import dumps_strict, loads_strict, remove_stale_temporaries, write_atomic

REPO = Path(__file__).resolve().parents[1]
from cli_support import CSV_COLUMNS, SHORT  # noqa: E402  (tests/ is on the path)

RANDOM_CHECK = """
[[checks]]
kind = "iso8608"
name = "random"
road_class = "C"
speed = 20.0
seed = 1
max_wavenumber = 0.5
"""

# One road, 1 s, coarse meshes: a multistart of 3 starts in a few seconds.
TINY_MULTISTART = """\
title = "tiny multistart"
horizon = 1.0

[[roads]]
kind = "sine"
amplitude = 0.1
frequency = 1.0

[mesh]
intervals_per_second = 20.0
coarse_intervals_per_second = 0.0

[smoothing]
eps = [1e-3]

[multistart]
refine = 1
intervals_per_second = 10.0
"""


def environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["MPLBACKEND"] = "Agg"
    env.pop("AIRSPRING_WRITE_PAUSE", None)
    return env


def run_cli(*arguments: str, cwd: Path, module: str = "airspring.identify", timeout: float = 300.0,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *arguments], cwd=cwd, env=env or environment(),
                          capture_output=True, text=True, timeout=timeout)


def one_line(stderr: str, *fragments: str, prefix: str = "airspring.identify: ") -> str:
    """The single line of ``stderr``, checked to name every fragment."""
    assert "Traceback" not in stderr, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    (line,) = lines
    assert line.startswith(prefix), line
    for fragment in fragments:
        assert fragment in line, (fragment, line)
    return line


def call(capsys, *arguments: str) -> tuple[int, str, str]:
    """``main([...])`` in this process: (exit code, stdout, stderr)."""
    code = main(list(arguments))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def short(tmp_path) -> Path:
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def strict_json(path: Path) -> object:
    return loads_strict(path.read_text())


def assert_complete_csv(path: Path, rows: int | None = None) -> None:
    """Full header, every row with six cells that are numbers or empty."""
    lines = path.read_text().splitlines()
    body = [line for line in lines if not line.startswith("#")]
    assert body and body[0].split(",") in (CSV_COLUMNS, [*CSV_COLUMNS[:2], "measured_body_displacement", *CSV_COLUMNS[3:]])
    assert len(body) > 2
    if rows is not None:
        assert len(body) - 1 == rows, (path, len(body) - 1)
    for line in body[1:]:
        cells = line.split(",")
        assert len(cells) == 6, (path, line)
        for cell in cells:
            if cell:
                float(cell)
    assert path.read_text().endswith("\n")


# -- 1. every error is one line ------------------------------------------------------------


def test_equivalent_request_outside_the_box_is_refused_before_any_solve(capsys, short, tmp_path, monkeypatch):
    import airspring.pipeline

    def no_solve(*args, **kwargs):
        raise AssertionError("the request must be refused before any solve")

    monkeypatch.setattr(airspring.pipeline, "run", no_solve)
    out = tmp_path / "out"
    code, stdout, stderr = call(capsys, str(short), "--out", str(out), "--equivalent", "colour=3")
    assert code == 2
    one_line(stderr, "--equivalent 'colour=3'", "'colour'", "bag_diameter")
    code, _, stderr = call(capsys, str(short), "--out", str(out), "--equivalent", "bag_diameter=5")
    assert code == 2
    one_line(stderr, "--equivalent 'bag_diameter=5'", "[0.05, 0.2] m", "5")
    code, _, stderr = call(capsys, str(short), "--out", str(out), "--equivalent", "bag_diameter=nan")
    assert code == 2
    one_line(stderr, "bag_diameter", "nan")
    code, _, stderr = call(capsys, str(short), "--out", str(out), "--equivalent", "biggest")
    assert code == 2
    one_line(stderr, "'biggest'", "smallest_air_volume")
    assert not out.exists()


def test_unreachable_scheduler_is_refused_within_seconds(capsys, short, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "out"
    clock = time.monotonic()
    code, _, stderr = call(capsys, str(short), "--out", str(out), "--starts", "1", "--scheduler", "tcp://127.0.0.1:1")
    assert time.monotonic() - clock < 15
    assert code == 2
    one_line(stderr, "--scheduler tcp://127.0.0.1:1", "no Dask scheduler")
    assert not out.exists()


def test_scheduler_garbage_address(capsys, short, tmp_path):
    pytest.importorskip("distributed")
    code, _, stderr = call(capsys, str(short), "--out", str(tmp_path / "o"), "--starts", "1", "--scheduler", "nonsense://x")
    assert code == 2
    one_line(stderr, "--scheduler nonsense://x")


def test_out_under_a_regular_file(capsys, short, tmp_path):
    (tmp_path / "afile").write_text("a file\n")
    code, stdout, stderr = call(capsys, str(short), "--out", str(tmp_path / "afile" / "sub"))
    assert code == 2 and stdout == ""
    one_line(stderr, f"--out {tmp_path / 'afile' / 'sub'}", "cannot make the folder", "Not a directory")
    assert (tmp_path / "afile").read_text() == "a file\n"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc is Linux's")
def test_out_in_an_impossible_place(capsys, short):
    code, _, stderr = call(capsys, str(short), "--out", "/proc/airspring-out")
    assert code == 2
    one_line(stderr, "--out /proc/airspring-out", "cannot make the folder")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root writes into read-only folders")
def test_out_in_a_read_only_folder(capsys, short, tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        code, _, stderr = call(capsys, str(short), "--out", str(locked / "out"))
        assert code == 2
        one_line(stderr, f"--out {locked / 'out'}", "Permission denied")
        code, _, stderr = call(capsys, str(short), "--out", str(locked))
        assert code == 2
        one_line(stderr, f"--out {locked}", "cannot write into the folder")
    finally:
        locked.chmod(0o755)


def test_out_that_cannot_be_written(capsys, short, tmp_path, monkeypatch):
    """What a read-only folder gives (tested even as root, where chmod does not stop writes)."""
    import airspring.cli.folder_lock as folder_lock

    def refuse(path, *args, **kwargs):  # the lock is the first file a run writes into its folder
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(folder_lock, "_create", refuse)
    code, _, stderr = call(capsys, str(short), "--out", str(tmp_path / "new" / "out"))
    assert code == 2
    one_line(stderr, f"--out {tmp_path / 'new' / 'out'}", "cannot write into the folder", "Permission denied")
    assert not (tmp_path / "new").exists()  # what it made is removed again


def test_horizon_too_short_is_refused_before_any_solve(capsys, tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(SHORT.replace("horizon = 2.0", "horizon = 1e-9"))
    code, _, stderr = call(capsys, str(problem), "--out", str(tmp_path / "out"))
    assert code == 2
    one_line(stderr, "horizon", "1e-09", "p.toml", "sample_step")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("key, value, fragments", [
    ("amplitude", "1e9", ("amplitude",)),
    ("speed", "1e9", ("speed",)),
    ("max_wavenumber", "1e9", ("max_wavenumber",)),
])
def test_out_of_range_road_values_are_one_line(capsys, tmp_path, key, value, fragments):
    """The issue's reproducers amplitude, speed and max_wavenumber = 1e9 (now refused when the problem is read)."""
    text = SHORT + RANDOM_CHECK
    if key == "amplitude":
        text = text.replace("amplitude = 0.1", f"amplitude = {value}", 1)
    else:
        text = text.replace(f"{key} = ", f"{key} = {value}\n# was ", 1)
    problem = tmp_path / "p.toml"
    problem.write_text(text)
    code, _, stderr = call(capsys, str(problem), "--out", str(tmp_path / "out"))
    line = one_line(stderr, *fragments)
    assert code == 2
    assert "1e+09" in line or "1000000000" in line or "1e9" in line
    assert not (tmp_path / "out").exists()


def test_tiny_sprung_mass_is_one_line(capsys, tmp_path):
    """The issue's reproducer sprung_mass = 1e-9: one line naming it, whether the schema or the build refuses it."""
    problem = tmp_path / "p.toml"
    problem.write_text(SHORT + "\n[passive.overrides]\nsprung_mass = 1e-9\n")
    code, stdout, stderr = call(capsys, str(problem), "--out", str(tmp_path / "out"), "--quiet")
    assert code == 2 and stdout == ""
    one_line(stderr, "sprung_mass", "1e-09", "p.toml")
    assert not (tmp_path / "out").exists()


def test_error_while_building_is_one_line_naming_the_inputs(capsys, short, tmp_path, monkeypatch):
    """A package error raised while the fit is built or solved (what sprung_mass = 1e-9 gave before the
    schema bounded it): one line with the problem's inputs, the libraries' messages held back, the run's
    stale temporary files removed, a folder it made removed again."""
    import airspring.pipeline
    from airspring.errors import SolveError

    def failing(problem, **kwargs):
        print("At t = 0.000651532, mxstep steps taken before reaching tout.\nFunction x (0x5566)", file=sys.stderr)
        raise SolveError("collocation march of passive_quarter_car failed in interval 0 (t = 0 s): residual 6.69e-06")

    monkeypatch.setattr(airspring.pipeline, "identify", failing)
    out = tmp_path / "out"
    out.mkdir()
    stale = [".sine.csv.a1b2c3.tmp", ".result.json.x_y.tmp", ".overview.png.q.tmp", ".square.png.zz.tmp"]
    foreign = [".notes.txt.a1.tmp", "keep.tmp", ".sine.csv.tmp", "notes.txt"]
    for name in stale + foreign:
        (out / name).write_text("left over\n")
    code, stdout, stderr = call(capsys, str(short), "--out", str(out), "--quiet")
    assert code == 2 and stdout == ""
    one_line(stderr, "short.toml: the identification could not be built or solved", "collocation march",
             "horizon = 2 s", "square (amplitude = 0.1, frequency = 1", "sprung_mass = 365 kg")
    assert sorted(p.name for p in out.iterdir()) == sorted(foreign)  # its own temporary files only
    fresh = tmp_path / "fresh" / "out"
    code, _, stderr = call(capsys, str(short), "--out", str(fresh), "--quiet")
    assert code == 2
    one_line(stderr, "collocation march")
    assert not (tmp_path / "fresh").exists()


def test_debug_shows_the_traceback(capsys, short, tmp_path):
    code, _, stderr = call(capsys, str(short), "--out", str(tmp_path / "o"), "--equivalent", "colour=3", "--debug")
    assert code == 2
    assert "Traceback" in stderr
    assert stderr.splitlines()[-1].startswith("airspring.identify: error: --equivalent 'colour=3'")


def test_interrupt_and_unexpected_errors_are_one_line(capsys, short, tmp_path, monkeypatch):
    import airspring.pipeline

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(airspring.pipeline, "run", interrupted)
    code, _, stderr = call(capsys, str(short), "--out", str(tmp_path / "a"), "--quiet")
    assert code == 130
    one_line(stderr, "interrupted")

    def broken(*args, **kwargs):
        print("library noise\non two lines", file=sys.stderr)
        raise RuntimeError("boom\nsecond line")

    monkeypatch.setattr(airspring.pipeline, "run", broken)
    code, _, stderr = call(capsys, str(short), "--out", str(tmp_path / "b"), "--quiet")
    assert code == 1
    one_line(stderr, "unexpected RuntimeError", "boom second line", "--debug")


def test_export_errors_are_one_line(capsys, short, tmp_path):
    (tmp_path / "afile").write_text("x")
    for arguments, code, fragments in [
        ([str(short), "--out", str(tmp_path / "afile" / "sub")], 2, ("--out", "afile", "Not a directory")),
        ([str(short), "--out", str(tmp_path / "o"), "--sample-step", "nan"], 2, ("--sample-step", "nan")),
        ([str(short), "--out", str(tmp_path / "o"), "--sample-step", "5"], 2, ("--sample-step", "(0, 1]", "5")),
        ([str(short), "--out", str(tmp_path / "o"), "--identification-horizon", "-1"], 2, ("--identification-horizon", "-1")),
    ]:
        assert export_main(arguments) == code
        one_line(capsys.readouterr().err, *fragments, prefix="airspring.export: error: ")
    assert not (tmp_path / "o").exists()
    if sys.platform.startswith("linux"):
        assert export_main([str(short), "--out", "/proc/airspring-export"]) == 2
        one_line(capsys.readouterr().err, "--out /proc/airspring-export", prefix="airspring.export: error: ")


# -- 2. nothing lost: a road the integrator cannot follow -------------------------------------


@pytest.mark.slow
def test_a_check_road_the_integrator_cannot_follow_keeps_the_fit(capsys, tmp_path, monkeypatch):
    """CVODES failing on the check road (as with speed = 1e9 before the speed was bounded): the fit is
    written, the road is marked in result.json and the summary, exit 1, one line."""
    import airspring.analysis.validation as validation
    from airspring.errors import SolveError

    real = validation.simulate

    def failing(model, parameters, road, **kwargs):
        if road.name == "random":
            raise SolveError("CVODES failed for a car on road 'random' over [0, 2] s: CVode returned \"CV_TOO_MUCH_WORK\"")
        return real(model, parameters, road, **kwargs)

    monkeypatch.setattr(validation, "simulate", failing)  # the forked helper process inherits it
    problem = tmp_path / "p.toml"
    problem.write_text(SHORT + RANDOM_CHECK)
    out = tmp_path / "out"
    out.mkdir()
    (out / "random.png").write_bytes(b"an older run's figure")
    code, stdout, stderr = call(capsys, str(problem), "--out", str(out), "--quiet")
    assert code == 1
    one_line(stderr, "check road 'random'", "CV_TOO_MUCH_WORK", f"the fit is written to {out}")
    document = strict_json(out / "result.json")
    assert document["success"] is True and document["validation"]["passed"] is True
    assert len(document["failures"]) == 1 and "random" in document["failures"][0]
    (check,) = document["checks"]
    assert check["name"] == "random" and "CV_TOO_MUCH_WORK" in check["integrator_failure"]
    assert check["nrmse"] is None and check["nrmse_note"] == "not a number (NaN)"
    for road in document["roads"]:
        assert road["validation"]["integrator_failure"] is None
        assert_complete_csv(out / f"{road['name']}.csv", rows=2001)
        assert (out / f"{road['name']}.png").read_bytes()[:4] == b"\x89PNG"
    lines = (out / "random.csv").read_text().splitlines()
    assert lines[0].startswith("# INTEGRATOR FAILED:") and "CV_TOO_MUCH_WORK" in lines[0]
    assert_complete_csv(out / "random.csv", rows=2001)
    assert not (out / "random.png").exists()  # no figure, and not the older run's either
    assert (out / "overview.png").is_file()
    assert "INTEGRATOR FAILED" in stdout and "Road random (check road) NOT CHECKED" in stdout
    assert not list(out.rglob("*.tmp"))


@pytest.mark.slow
def test_a_helper_killed_after_the_solve_costs_nothing(capsys, tmp_path, monkeypatch):
    """The helper process dies while it makes its share of the runs (as when the system kills
    it): this process makes them itself, and the figures too, and the run is whole and a success."""
    import os

    import airspring.analysis.validation as validation

    home, real = os.getpid(), validation._made

    def killed(*arguments):
        if os.getpid() != home:  # the forked helper inherits the patch and dies on its first run
            os._exit(9)
        return real(*arguments)

    monkeypatch.setattr(validation, "_made", killed)
    problem = tmp_path / "p.toml"
    problem.write_text(SHORT + RANDOM_CHECK)
    out = tmp_path / "out"
    code, stdout, stderr = call(capsys, str(problem), "--out", str(out), "--quiet")
    assert code == 0, stderr
    document = strict_json(out / "result.json")
    assert document["success"] is True and document["validation"]["passed"] is True
    assert document["failures"] == []
    for name in [road["name"] for road in document["roads"]] + ["random"]:
        assert_complete_csv(out / f"{name}.csv", rows=2001)
        assert (out / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "overview.png").read_bytes()[:4] == b"\x89PNG"
    for road in document["roads"]:
        assert road["validation"]["max_collocation_gap"] < 5e-4


@pytest.mark.slow
def test_an_unforeseen_error_after_the_solve_keeps_the_fit(capsys, short, tmp_path, monkeypatch):
    """Whatever fails after the solve (here the whole integrator check, as a zero target's
    ZeroDivisionError did), result.json keeps the fit and says what failed; exit 1, one line."""
    import airspring.pipeline

    def broken(*args, **kwargs):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr(airspring.pipeline, "validate_result", broken)
    out = tmp_path / "out"
    code, stdout, stderr = call(capsys, str(short), "--out", str(out), "--quiet")
    assert code == 1
    one_line(stderr, "the integrator's check failed", "ZeroDivisionError", f"the fit is written to {out}")
    document = strict_json(out / "result.json")
    assert document["success"] is True and set(document["design"]) and document["objective"] > 0
    assert document["validation"]["passed"] is False
    assert any("ZeroDivisionError" in failure for failure in document["failures"])
    assert [road["validation"] for road in document["roads"]] == [None, None]
    assert "Integrator check NOT DONE" in stdout
    assert not list(out.rglob("*.tmp"))


# -- 3. resume from the folder alone --------------------------------------------------------


def test_fingerprint_is_the_problem_content_not_its_path(tmp_path, monkeypatch):
    from airspring.fit.multistart import exploration_problem, fingerprint, start_designs
    from airspring.problem.loader import load_problem

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "p.toml").write_text(TINY_MULTISTART)
    (tmp_path / "b" / "copy.toml").write_text(TINY_MULTISTART)

    def key(path: str) -> str:
        problem = load_problem(path)
        return fingerprint(exploration_problem(problem), start_designs(problem, 2, 3))

    monkeypatch.chdir(tmp_path / "a")
    here = key("p.toml")
    assert key(str(tmp_path / "a" / "p.toml")) == here
    monkeypatch.chdir(tmp_path / "b")
    assert key("../a/p.toml") == here and key("copy.toml") == here
    (tmp_path / "b" / "other.toml").write_text(TINY_MULTISTART.replace("amplitude = 0.1", "amplitude = 0.09"))
    assert key("other.toml") != here


def _settings(folder: Path, problem: Path, starts: int = 1, seed: int = 0) -> None:
    from airspring.fit.multistart import exploration_problem, fingerprint, start_designs
    from airspring.problem.loader import load_problem

    loaded = load_problem(str(problem))
    key = fingerprint(exploration_problem(loaded), start_designs(loaded, starts, seed))
    (folder / "starts").mkdir(parents=True)
    (folder / "starts" / "settings.json").write_text(json.dumps(
        {"format": "airspring-multistart", "starts": starts, "seed": seed, "refine": 1, "fingerprint": key,
         "problem_file": str(problem)}))


def test_corrupt_start_file_on_resume_is_one_line(capsys, tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(TINY_MULTISTART)
    run = tmp_path / "run"
    _settings(run, problem)
    (run / "starts" / "start_000.json").write_text('{"fingerprint": "abc", "outcome": {"ind')
    code, _, stderr = call(capsys, "--resume", str(run), "--quiet")
    assert code == 2
    one_line(stderr, str(run / "starts" / "start_000.json"), "not valid (strict) JSON")
    (run / "starts" / "start_000.json").write_text('{"fingerprint": "abc", "outcome": {"index": "zero"}}')
    code, _, stderr = call(capsys, "--resume", str(run), "--quiet")
    assert code == 2
    one_line(stderr, "start_000.json", "not a finished start")
    (run / "starts" / "settings.json").write_text('{"starts": NaN}')
    code, _, stderr = call(capsys, "--resume", str(run), "--quiet")
    assert code == 2
    one_line(stderr, "settings.json", "NaN")


def test_resume_refuses_contradicting_settings_and_another_problem(capsys, tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(TINY_MULTISTART)
    run = tmp_path / "run"
    _settings(run, problem, starts=2, seed=3)
    code, _, stderr = call(capsys, "--resume", str(run), "--starts", "5", "--quiet")
    assert code == 2
    one_line(stderr, "--starts 5", "starts = 2", "settings.json")
    code, _, stderr = call(capsys, "--resume", str(run), "--seed", "4", "--quiet")
    assert code == 2
    one_line(stderr, "--seed 4", "seed = 3")
    other = tmp_path / "other.toml"
    other.write_text(SHORT)
    code, _, stderr = call(capsys, str(other), "--resume", str(run), "--quiet")
    assert code == 2
    one_line(stderr, f"--resume {run}", "another problem", str(problem))
    problem.unlink()
    code, _, stderr = call(capsys, "--resume", str(run), "--quiet")
    assert code == 2
    one_line(stderr, str(problem), "is gone")
    code, _, stderr = call(capsys, "--resume", str(tmp_path / "nowhere"), "--quiet")
    assert code == 2
    one_line(stderr, "--resume", "nowhere", "no such folder")


def test_a_new_multistart_never_overwrites_finished_starts(capsys, tmp_path):
    problem = tmp_path / "p.toml"
    problem.write_text(TINY_MULTISTART)
    out = tmp_path / "out"
    (out / "starts").mkdir(parents=True)
    finished = out / "starts" / "start_000.json"
    text = json.dumps({"fingerprint": "0123", "outcome": {"index": 0, "initial_design": {}, "success": False,
                                                          "status": "x", "message": "y"}})
    finished.write_text(text)
    code, _, stderr = call(capsys, str(problem), "--starts", "1", "--out", str(out), "--quiet")
    assert code == 2
    one_line(stderr, str(out / "starts"), "not overwritten", f"--resume {out}")
    assert finished.read_text() == text


@pytest.mark.slow
def test_resume_alone_reads_the_settings_and_keeps_finished_starts(tmp_path):
    (tmp_path / "p.toml").write_text(TINY_MULTISTART)
    first = run_cli("p.toml", "--starts", "2", "--seed", "3", "--workers", "1", "--out", "run", "--quiet", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    run = tmp_path / "run"
    for path in [run / "result.json", run / "multistart.json", *run.glob("starts/*.json")]:
        strict_json(path)
    settings = strict_json(run / "starts" / "settings.json")
    assert settings["starts"] == 2 and settings["seed"] == 3 and settings["problem_file"] == str(tmp_path / "p.toml")
    # as if interrupted after two starts
    for name in ("result.json", "multistart.json", "starts/start_002.json"):
        (run / name).unlink()
    kept = {p.name: (p.stat().st_mtime_ns, p.stat().st_ino, p.read_text()) for p in run.glob("starts/start_*.json")}
    assert sorted(kept) == ["start_000.json", "start_001.json"]
    # --resume DIR alone, from another working folder
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    resumed = run_cli("--resume", "../run", "--workers", "1", "--quiet", cwd=elsewhere)
    assert resumed.returncode == 0, resumed.stderr
    assert resumed.stderr == ""
    summary = strict_json(run / "multistart.json")
    assert summary["starts"] == 3 and summary["settings"]["seed"] == 3 and summary["interrupted"] is False
    assert "2 Latin hypercube, seed 3" in resumed.stdout
    for name, (mtime, inode, text) in kept.items():  # never overwritten
        path = run / "starts" / name
        assert (path.stat().st_mtime_ns, path.stat().st_ino, path.read_text()) == (mtime, inode, text)
    assert (run / "starts" / "start_002.json").is_file()
    assert strict_json(run / "result.json")["success"] is True
    # the problem named by another path, from another folder: the same fingerprint, the starts reused
    (run / "starts" / "start_001.json").unlink()
    again = run_cli(str(tmp_path / "p.toml"), "--resume", str(run), "--workers", "1", "--quiet", cwd=elsewhere)
    assert again.returncode == 0, again.stderr
    path = run / "starts" / "start_000.json"
    assert (path.stat().st_mtime_ns, path.stat().st_ino) == kept["start_000.json"][:2]
    assert not list(run.rglob("*.tmp"))


# -- 4. temporary files ---------------------------------------------------------------------


def test_stale_temporaries_of_own_outputs_only_are_removed(tmp_path):
    from airspring.output.files import output_names
    from airspring.problem.loader import load_problem

    problem_file = tmp_path / "p.toml"
    problem_file.write_text(SHORT + RANDOM_CHECK)
    names = output_names(load_problem(str(problem_file)))
    assert sorted(names) == sorted(["result.json", "overview.png", "report.html", "sine.csv", "sine.png", "square.csv", "square.png",
                                    "random.csv", "random.png"])
    own = [".sine.csv.k2j_3.tmp", ".result.json.abc.tmp", ".random.png.x.tmp", ".overview.png.1.tmp", ".report.html.q.tmp"]
    foreign = [".sine.csv.tmp", ".other.csv.abc.tmp", "sine.csv", ".result.json.abc.tmp.bak", "x.tmp", ".sine.csvX.a.tmp"]
    for name in own + foreign:
        (tmp_path / name).write_text("x")
    removed = remove_stale_temporaries(tmp_path, names)
    assert sorted(p.name for p in removed) == sorted(own)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name != "p.toml") == sorted(foreign)
    starts = tmp_path / "starts"
    starts.mkdir()
    for name in (".start_003.json.ab.tmp", ".settings.json.c.tmp", ".start_x.tmp", "start_001.json"):
        (starts / name).write_text("x")
    remove_stale_temporaries(starts, ["start_*.json", "settings.json"])
    assert sorted(p.name for p in starts.iterdir()) == [".start_x.tmp", "start_001.json"]


def test_figures_are_written_atomically(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from airspring.output.plots import save_figure

    figure = Figure()
    figure.subplots().plot([0, 1], [0, 1])
    save_figure(figure, tmp_path / "a.png")
    assert (tmp_path / "a.png").read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    import airspring.storage

    monkeypatch.setattr(airspring.storage.os, "fsync", fail)
    with pytest.raises(OSError):
        save_figure(figure, tmp_path / "b.png")
    assert [p.name for p in tmp_path.iterdir()] == ["a.png"]


# -- 5. strict JSON -----------------------------------------------------------------------------


def test_dumps_strict_writes_null_with_a_note():
    document = {
        "a": math.nan,
        "b": [1.0, math.inf, [2.0, -math.inf]],
        "c": {"d": -math.inf, "e": 1.5},
        "f": np.float64("nan"),
        "g": np.array([1.0, np.nan]),
        "h": np.int64(3),
        "i": None,
        "j": True,
    }
    text = dumps_strict(document)
    value = loads_strict(text)
    assert value["a"] is None and value["a_note"] == "not a number (NaN)"
    assert value["b"] == [1.0, None, [2.0, None]] and value["b_note"] == "[1]: +infinity; [2][1]: -infinity"
    assert value["c"] == {"d": None, "d_note": "-infinity", "e": 1.5}
    assert value["f"] is None and value["f_note"] == "not a number (NaN)"
    assert value["g"] == [1.0, None] and value["g_note"] == "[1]: not a number (NaN)"
    assert value["h"] == 3 and value["i"] is None and "i_note" not in value and value["j"] is True
    # Python's own parser accepts NaN; the strict one does not
    for bad in ('{"x": NaN}', '{"x": Infinity}', '[-Infinity]'):
        json.loads(bad)
        with pytest.raises(ValueError):
            loads_strict(bad)


def test_result_json_and_start_files_are_strict(tmp_path):
    from airspring.fit.multistart import StartOutcome, _read_starts, _save
    from airspring.output.files import write_result

    write_result(tmp_path / "result.json", {"objective": math.nan, "roads": [{"nrmse": math.inf}]})
    value = strict_json(tmp_path / "result.json")
    assert value == {"objective": None, "objective_note": "not a number (NaN)",
                     "roads": [{"nrmse": None, "nrmse_note": "+infinity"}]}
    outcome = StartOutcome(4, {"bag_diameter": 0.1}, False, "Invalid_Number_Detected", "nan", objective=math.nan,
                           nrmse={"sine": math.inf})
    _save(tmp_path, "abcd", outcome)
    saved = strict_json(tmp_path / "starts" / "start_004.json")
    assert saved["outcome"]["objective"] is None and saved["outcome"]["objective_note"] == "not a number (NaN)"
    ((_, key, read),) = _read_starts(tmp_path)
    assert key == "abcd" and read.index == 4 and read.objective is None and read.nrmse == {"sine": None}


def test_write_atomic_writes_bytes_and_leaves_no_temporary(tmp_path):
    write_atomic(tmp_path / "a.bin", b"\x00\x01")
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01"
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


# -- 6. the kill test -----------------------------------------------------------------------


def _paper_short(folder: Path) -> Path:
    text = (REPO / "problems" / "paper.toml").read_text()
    assert "horizon = 20.0" in text
    path = folder / "paper_2s.toml"
    path.write_text(text.replace("horizon = 20.0", "horizon = 2.0", 1))
    return path


def _assert_no_partial_file(out: Path) -> None:
    """Every file a run writes is complete (temporary files aside)."""
    for path in out.iterdir():
        if path.name.startswith("."):
            continue
        if path.suffix == ".json":
            strict_json(path)
        elif path.suffix == ".csv":
            assert_complete_csv(path, rows=2001)
        elif path.suffix == ".html":
            assert path.read_text().endswith("</html>\n"), path
        elif path.suffix == ".png":
            data = path.read_bytes()
            assert data[:8] == b"\x89PNG\r\n\x1a\n" and data.endswith(b"IEND\xaeB`\x82"), path


@pytest.mark.slow
def test_sigkill_while_writing_leaves_no_partial_file_and_a_clean_run_no_temporary(tmp_path):
    """SIGKILL at seeded random moments while the outputs are written (each write paused
    half-way by AIRSPRING_WRITE_PAUSE, so that the kills land inside writes), then a clean run.

    The pause (0.5 s per text file, five of them) keeps a temporary file on disk for most of the
    2 s the kill is drawn from: with 0.15 s the writes of a faster identification were over
    before all three kills in one CI run."""
    problem = _paper_short(tmp_path)
    out = tmp_path / "out"
    rng = random.Random(13)
    env = {**environment(), "AIRSPRING_WRITE_PAUSE": "0.5"}
    outputs = {"result.json", "overview.png", "report.html"} | {f"{road}.{ext}" for road in ("sine", "square", "sawtooth", "random")
                                                  for ext in ("csv", "png")}
    killed_with_temporaries = 0
    for _ in range(3):
        process = subprocess.Popen([sys.executable, "-m", "airspring.identify", str(problem), "--out", str(out), "--quiet"],
                                   cwd=tmp_path, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                   start_new_session=True)
        deadline = time.monotonic() + 300
        while process.poll() is None and time.monotonic() < deadline:  # until the first write begins
            if out.is_dir() and any(out.glob(".*.tmp")):
                break
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 2.0))
        process.kill()  # SIGKILL to the run; its helper process dies with it
        process.wait(timeout=60)
        time.sleep(0.3)
        try:
            os.killpg(process.pid, signal.SIGKILL)  # in case anything was left
        except ProcessLookupError:
            pass
        process.stderr.close()
        killed_with_temporaries += bool(list(out.glob(".*.tmp")))
        _assert_no_partial_file(out)
    assert killed_with_temporaries >= 1  # the kills did land inside writes
    clean = run_cli(str(problem), "--out", str(out), "--quiet", cwd=tmp_path)
    assert clean.returncode == 0, clean.stderr
    # the killed runs left their folder lock behind: the clean run takes it over and says so, in one
    # note (airspring/cli/folder_lock.py); nothing else on stderr
    lines = clean.stderr.splitlines()
    assert len(lines) <= 1 and all("note: took over the lock of" in line and "no longer running" in line
                                   for line in lines), clean.stderr
    assert not list(out.rglob("*.tmp"))
    assert {p.name for p in out.iterdir()} == outputs
    _assert_no_partial_file(out)
    assert strict_json(out / "result.json")["success"] is True


def test_export_removes_the_partial_files_a_killed_export_left(tmp_path):
    """A SIGKILL during an export leaves NAME.partial files; the next export into the folder removes them."""
    from airspring.export.files import export

    out = tmp_path / "exported"
    out.mkdir()
    (out / "air_rhs.casadi.partial").write_text("half a function")
    (out / "manifest.json.partial").write_text("{")
    export(None, out, simulators=False, c_code=False, identification_horizon=0.0)
    assert not list(out.glob("*.partial"))
    assert (out / "manifest.json").is_file()


@pytest.mark.slow
def test_a_run_with_a_helper_writes_the_files_of_a_run_without(tmp_path):
    """The helper makes half of the check's runs and draws the figures (airspring.executor): every
    file is byte for byte what one process writes, result.json but its timings."""
    from airspring.executor import Executor
    from airspring.pipeline import run
    from airspring.problem.loader import load_problem

    path = tmp_path / "p.toml"
    path.write_text(SHORT + RANDOM_CHECK)
    problem = load_problem(path)
    folders = {}
    for helper in (False, True):
        folder = folders[helper] = tmp_path / f"helper_{helper}"
        folder.mkdir()
        with Executor(helper=helper) as executor:
            assert run(problem, folder=folder, write=True, executor=executor).exit_code == 0
    names = sorted(p.name for p in folders[False].iterdir())
    assert names == sorted(p.name for p in folders[True].iterdir())
    assert {"overview.png", "random.png", "sine.png", "square.png", "result.json"} <= set(names)
    for name in names:
        if name == "report.html":  # the same page but its timings
            pages = [re.sub(r"<p>Timing: [^<]*</p>", "", (folders[h] / name).read_text()) for h in (True, False)]
            assert pages[0] == pages[1] and "<svg" in pages[0]
        elif name != "result.json":
            assert (folders[True] / name).read_bytes() == (folders[False] / name).read_bytes(), name

    def untimed(value):
        if isinstance(value, dict):
            return {k: untimed(v) for k, v in value.items() if k not in ("timing", "seconds", "function_seconds")}
        return [untimed(v) for v in value] if isinstance(value, list) else value

    assert untimed(strict_json(folders[True] / "result.json")) == untimed(strict_json(folders[False] / "result.json"))

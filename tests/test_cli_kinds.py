"""`airspring identify` runs rig and full-car problem files too, and refuses options they do not take."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from airspring.cli.identify import main

ROOT = Path(__file__).resolve().parents[1]
RIG = ROOT / "problems" / "rig_example.toml"
FULL_CAR = ROOT / "problems" / "full_car.toml"


@pytest.mark.parametrize("problem, option, kind", [
    (RIG, ["--identifiability"], "a rig problem"),
    (RIG, ["--starts", "3"], "a rig problem"),
    (FULL_CAR, ["--bound-costs"], "a full-car problem"),
    (FULL_CAR, ["--equivalent", "pipe_length=2"], "a full-car problem"),
])
def test_quarter_car_options_are_refused(problem, option, kind, tmp_path, capsys):
    code = main([str(problem), "--out", str(tmp_path / "out"), *option])
    error = capsys.readouterr().err
    assert code == 2
    assert kind in error and option[0] in error and str(problem) in error
    assert not (tmp_path / "out" / "result.json").exists()


@pytest.mark.slow
def test_a_rig_problem_runs_through_identify(tmp_path, capsys):
    code = main([str(RIG), "--out", str(tmp_path / "rig")])
    assert code == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "rig" / "result.json").read_text())
    assert result["success"] is True
    assert sorted(p.name for p in (tmp_path / "rig").glob("loop_*.png")) == [
        "loop_sine_1hz_20mm.png", "loop_sine_3hz_10mm.png", "loop_sine_8hz_3mm.png"]

"""The README keeps its promises: its two commands, and a sample output that a real run prints."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def _sample_output_module():
    spec = importlib.util.spec_from_file_location("sample_output", REPO / "docs" / "sample_output.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_readme_starts_with_the_two_commands():
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    block = lines[lines.index("```bash") + 1: lines.index("```")]
    assert block == ['pip install . && python -m airspring.identify', 'pip install ".[test]" && python -m pytest']


def test_ci_runs_the_readme_test_command():
    script = (REPO / ".ci" / "run").read_text(encoding="utf-8").splitlines()
    assert 'pip install --quiet ".[test]"' in script
    assert "python -m pytest" in script


def test_sample_block_round_trips():
    sample_output = _sample_output_module()
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    text = sample_output.readme_sample(readme)
    assert "Ipopt converged" in text
    assert sample_output.with_sample(readme, text) == readme
    with pytest.raises(ValueError, match="markers"):
        sample_output.readme_sample("# no sample here\n")


@pytest.mark.slow
def test_readme_sample_output_is_a_real_run(tmp_path):
    """Every line of the README's sample but the timing is what the article's case prints."""
    sample_output = _sample_output_module()
    env = {**os.environ, "MPLBACKEND": "Agg"}
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    completed = subprocess.run([sys.executable, "-m", "airspring.identify", "--quiet", "--out", str(tmp_path / "out")],
                               cwd=tmp_path, env=env, capture_output=True, text=True, timeout=1200)
    assert completed.returncode == 0, completed.stderr
    readme = sample_output.readme_sample((REPO / "README.md").read_text(encoding="utf-8"))
    run = sample_output.sample(completed.stdout)
    assert sample_output.comparable(readme) == sample_output.comparable(run), (
        "README.md's sample output differs from a real run: run `python docs/sample_output.py`\n" + run)

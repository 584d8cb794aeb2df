"""``report.html`` (airspring/output/html.py): written by a run, again by ``airspring report DIR``,
and loaded by a real browser (headless Chromium: the rendered DOM, the console, a screenshot).

One short run (the article's case on 2 s) makes the folder every test reads. Chromium is the
Debian package (``.ci/run`` installs it); where it is missing and cannot be installed (not
root, no apt-get), the browser tests skip and say so.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["MPLBACKEND"] = "Agg"
    return env


def _airspring(*arguments: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "airspring", *arguments], cwd=cwd, env=_environment(),
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory) -> Path:
    """A finished run of the article's case on 2 s (three fitted roads and the random check)."""
    folder = tmp_path_factory.mktemp("report")
    text = (REPO / "problems" / "paper.toml").read_text()
    assert "horizon = 20.0" in text and "first_horizon = 3.0" in text
    problem = folder / "paper_2s.toml"
    problem.write_text(text.replace("horizon = 20.0", "horizon = 2.0", 1).replace("first_horizon = 3.0", "first_horizon = 1.0"))
    completed = _airspring("identify", str(problem), "--out", str(folder / "run"), "--quiet", cwd=folder)
    assert completed.returncode == 0, completed.stderr
    return folder / "run"


@pytest.fixture(scope="module")
def chromium() -> str:
    """The path of Chromium, installed with apt-get when missing and this process may."""
    found = shutil.which("chromium")
    if found is None and hasattr(os, "geteuid") and os.geteuid() == 0 and shutil.which("apt-get"):
        subprocess.run(["apt-get", "install", "-y", "chromium"], capture_output=True, timeout=900)
        if shutil.which("chromium") is None:
            subprocess.run(["apt-get", "update"], capture_output=True, timeout=900)
            subprocess.run(["apt-get", "install", "-y", "chromium"], capture_output=True, timeout=900)
        found = shutil.which("chromium")
    if found is None:
        pytest.skip("Chromium is not installed and cannot be installed here (needs root and apt-get): "
                    "apt-get install -y chromium")
    return found


def _browse(chromium: str, page: Path, *extra: str) -> subprocess.CompletedProcess:
    """Chromium headless on ``page`` (a file:// URL), with a new profile; its stdout and stderr."""
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", "--enable-logging=stderr",
                               "--v=0", *extra, page.resolve().as_uri()],
                              capture_output=True, text=True, timeout=120)


def _script_errors(log: str) -> list[str]:
    return [line for line in log.splitlines() if "Uncaught" in line or "ERROR:CONSOLE" in line]


def _inked(chromium: str, page: Path, shot: Path) -> float:
    """The share of a 1200 x 2000 screenshot of ``page`` that is not white."""
    import matplotlib.pyplot as plt
    import numpy as np

    completed = _browse(chromium, page, f"--screenshot={shot}", "--window-size=1200,2000")
    assert completed.returncode == 0 and shot.is_file(), completed.stderr[-2000:]
    pixels = plt.imread(shot)[..., :3]
    assert pixels.shape[:2] == (2000, 1200)
    return float(np.mean(np.any(pixels < 0.95, axis=-1)))


def test_the_run_writes_a_self_contained_page(run_folder):
    page = (run_folder / "report.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and page.rstrip().endswith("</html>")
    lowered = page.lower()
    for reference in ("<script", "<link", "<img", "<iframe", "@import"):
        assert reference not in lowered, reference  # nothing is loaded at view time (the PNGs are traces here)
    assert re.findall(r'(?:src|href)\s*=\s*"(?!#|data:)|url\((?!#)', lowered) == []  # within the page only
    assert 'href="#' in lowered or "url(#" in lowered  # (which there are: the figures' clip paths)
    document = json.loads((run_folder / "result.json").read_text())
    assert page.count("<svg") == len(document["roads"]) + len(document["checks"])  # one zoomable trace per road
    assert "road displacement" in page  # the road input is drawn, its legend text kept as text
    for name in document["design"]:
        assert f"<td class=name>{name}</td>" in page
    assert document["versions"]["casadi"] in page
    assert "failures" in json.dumps(document) and document["failures"] == []


def test_airspring_report_writes_the_same_page_again(run_folder, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(run_folder, copy)
    (copy / "report.html").unlink()
    completed = _airspring("report", str(copy), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    assert completed.stdout.strip() == str(copy / "report.html")
    assert (copy / "report.html").read_text() == (run_folder / "report.html").read_text()


def test_airspring_report_of_a_folder_without_result_json_is_one_line_exit_2(tmp_path):
    (tmp_path / "sine.csv").write_text("time,error\n0,0\n")
    completed = _airspring("report", str(tmp_path), cwd=tmp_path)
    assert completed.returncode == 2
    lines = completed.stderr.splitlines()
    assert len(lines) == 1 and str(tmp_path) in lines[0] and "result.json" in lines[0], completed.stderr
    assert not (tmp_path / "report.html").exists()
    assert _airspring("report", str(tmp_path / "missing"), cwd=tmp_path).returncode == 2


def test_every_text_of_the_run_is_escaped(tmp_path):
    from airspring.output.html import report_page

    document = {"problem": {"title": "<script>alert(1)</script>", "source": "a&b.toml"}, "objective": 1.5,
                "roads": [{"name": "<b>bump</b>", "nrmse": 0.1}], "failures": ["x < y & <i>z</i>"]}
    page = report_page(tmp_path, document)
    assert "<script" not in page and "<b>bump" not in page and "<i>z" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page and "&lt;b&gt;bump&lt;/b&gt;" in page
    assert "a&amp;b.toml" in page and "x &lt; y &amp; &lt;i&gt;z&lt;/i&gt;" in page


def test_chromium_renders_the_objective_and_every_road(run_folder, chromium):
    from airspring.output.html import objective_text

    document = json.loads((run_folder / "result.json").read_text())
    completed = _browse(chromium, run_folder / "report.html", "--dump-dom")
    assert completed.returncode == 0, completed.stderr[-2000:]
    dom = completed.stdout
    assert "<h1>" in dom and document["problem"]["title"].replace("'", "&#x27;") not in dom  # rendered, not source
    assert document["problem"]["title"] in dom
    assert objective_text(document["objective"]) in dom
    names = [road["name"] for road in document["roads"]] + [check["name"] for check in document["checks"]]
    assert names == ["sine", "square", "sawtooth", "random"]
    for name in names:
        assert f'id="road-{name}"' in dom and f">{name}</td>" in dom


def test_chromium_logs_no_script_error_and_would_see_one(run_folder, chromium, tmp_path):
    completed = _browse(chromium, run_folder / "report.html", "--dump-dom")
    assert completed.returncode == 0
    assert _script_errors(completed.stderr) == []
    broken = tmp_path / "broken.html"  # the same check on a page with an error finds it
    broken.write_text("<!DOCTYPE html><html><body><p>x</p><script>undefinedFunction();</script></body></html>")
    assert _script_errors(_browse(chromium, broken, "--dump-dom").stderr)


def test_chromium_screenshot_of_the_page_is_not_blank(run_folder, chromium, tmp_path):
    assert _inked(chromium, run_folder / "report.html", tmp_path / "page.png") > 0.05
    blank = tmp_path / "blank.html"  # and a blank page would be told apart
    blank.write_text("<!DOCTYPE html><html><body></body></html>")
    assert _inked(chromium, blank, tmp_path / "blank.png") < 0.01


def test_a_full_car_document_gives_its_axles_corners_and_outputs(tmp_path):
    """The full car's result.json nests the design by axle and the errors by output."""
    from airspring.output.html import report_page

    document = {"problem": {"title": "car", "source": "c.toml", "horizon": 1.0, "suspensions": {"front": "gensys"}},
                "success": True, "status": "Solve_Succeeded", "objective": 0.25,
                "design": {"front": {"bag_height": 0.5}}, "bounds": {"front": {"bag_height": [0.1, 0.5]}},
                "design_units": {"bag_height": "m"}, "at_bounds": {"bag_height_front": "upper"},
                "roads": [{"name": "sine", "nrmse": {"body_heave": 0.125, "body_roll": 0.375},
                           "validation": {"nrmse": {"body_heave": 0.126, "body_roll": 0.376}}}],
                "static_load": {"front_left": {"carried_force": 1000.0, "ratio": 2.0}},
                "versions": {"casadi": "9.9"}}
    page = report_page(tmp_path, document)
    assert "<td class=name>front: bag_height</td><td>0.5</td><td>m</td><td>0.1</td><td>0.5</td>" in page
    assert '<span class="bound">upper</span>' in page and "model front gensys" in page
    assert "<td class=name>body_roll</td><td></td><td></td><td>0.375</td>" in page and ">0.376<" in page
    assert "front left: carried force" in page and "2.500000e-01" in page and ">9.9<" in page

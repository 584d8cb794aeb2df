"""``report.html``: a run's folder as one self-contained page to open and send.

Written from the folder's ``result.json`` and CSVs only (:func:`write_report`),
so that ``airspring report DIR`` writes it again from a finished folder; the
pipeline writes it just before ``result.json`` from the same document
(:func:`report_page`). The page holds no script and loads nothing: its styles
are inline and its figures are inline SVG (:mod:`airspring.output.html_figures`).
Every text taken from the run is escaped (``html.escape``).

What a section needs is looked up in the document and the section left out when
it is absent, so the quarter car's, the full car's and the rig's documents all
give a page: the problem, the design beside its box, the fit and check tables,
the static load, the ride, the warnings, the figures, and the versions.
"""

from __future__ import annotations

import json
import math
from html import escape
from pathlib import Path
from typing import Any

from airspring.errors import AirspringError
from airspring.storage import write_atomic

__all__ = ["report_page", "write_report", "REPORT_NAME", "objective_text"]

REPORT_NAME = "report.html"

_STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1100px;color:#222;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:.2em .6em;text-align:right}
th{background:#f2f2f2}td.name,th.name{text-align:left}.bound{color:#b00;font-weight:bold}
.ok{color:#070;font-weight:bold}.bad{color:#b00;font-weight:bold}svg.figure{width:100%;height:auto;display:block}
.warnings li{color:#8a4b00}code{font-size:.95em}
"""


def objective_text(value: Any) -> str:
    """The objective as the page prints it."""
    return "n/a" if value is None else f"{float(value):.6e}"


def _number(value: Any, scale: float = 1.0, digits: int = 5) -> str:
    if value is None or isinstance(value, bool) or not isinstance(value, (int, float)):
        return "" if value is None else escape(str(value))
    if not math.isfinite(value):
        return escape(str(value))
    return f"{value * scale:.{digits}g}"


def _table(header: list[str], rows: list[list[str]], names: int = 1) -> str:
    """A table whose cells are already HTML (escaped); the first ``names`` columns left-aligned."""
    def row(cells: list[str], tag: str) -> str:
        return "<tr>" + "".join(f'<{tag}{" class=name" if i < names else ""}>{c}</{tag}>' for i, c in enumerate(cells)) + "</tr>"

    return "<table>" + row([escape(h) for h in header], "th") + "".join(row(r, "td") for r in rows) + "</table>"


def _design(document: dict[str, Any]) -> str:
    design = document.get("design") or {}
    if not isinstance(design, dict) or not design:
        return ""
    units, bounds = document.get("design_units") or {}, document.get("bounds") or {}
    at, initial = document.get("at_bounds") or {}, document.get("initial_design") or {}
    rows = []
    for name, value in design.items():
        lower, upper = (bounds.get(name) or [None, None])[:2]
        side = at.get(name)
        rows.append([escape(name), _number(value), escape(str(units.get(name, ""))), _number(lower), _number(upper),
                     f'<span class="bound">{escape(str(side))}</span>' if side else "", _number(initial.get(name))])
    text = "<h2>Design and its box</h2>" + _table(["name", "value", "unit", "lower", "upper", "at bound", "initial"], rows)
    coefficients = document.get("coefficients") or {}
    if coefficients:
        cunits = document.get("coefficient_units") or {}
        text += _table(["coefficient", "value", "unit"],
                       [[escape(n), _number(v), escape(str(cunits.get(n, "")))] for n, v in coefficients.items()])
    return text


def _fit(document: dict[str, Any]) -> str:
    roads = document.get("roads") or []
    checks = document.get("checks") or []
    if not roads and not checks:
        return ""
    rows = []
    for road in roads:
        check = road.get("validation") or {}
        rows.append([escape(str(road.get("name"))), "fitted", _number(road.get("weight")), _number(road.get("rms_error"), 1e3),
                     _number(road.get("nrmse"), digits=4), _number(road.get("max_error"), 1e3),
                     _number(check.get("rms_error"), 1e3), _number(check.get("nrmse"), digits=4),
                     _number(check.get("max_error"), 1e3), _number(check.get("max_collocation_gap"), 1e3),
                     escape(str(check.get("integrator_failure") or ""))])
    for check in checks:
        rows.append([escape(str(check.get("name"))), "check", "", "", "", "", _number(check.get("rms_error"), 1e3),
                     _number(check.get("nrmse"), digits=4), _number(check.get("max_error"), 1e3), "",
                     escape(str(check.get("integrator_failure") or ""))])
    header = ["road", "role", "weight", "rms error (mm)", "NRMSE", "max error (mm)", "integrator rms (mm)",
              "integrator NRMSE", "integrator max (mm)", "collocation gap (mm)", "integrator failure"]
    text = "<h2>Fit and check</h2>" + _table(header, rows, names=2)
    validation = document.get("validation") or {}
    if validation:
        passed = validation.get("passed")
        verdict = '<span class="ok">passed</span>' if passed else '<span class="bad">not passed</span>'
        text += (f"<p>Integrator check ({escape(str(validation.get('integrator', '')))}): {verdict}; gap limit "
                 f"{_number(validation.get('max_gap_limit'), 1e3)} mm, NRMSE agreement within "
                 f"{_number(validation.get('nrmse_agreement'), 100)} %.</p>")
    return text


_RIDE = (("weighted_rms_acceleration", "a_w (m/s^2)", 1.0), ("rms_suspension_travel", "RMS travel (mm)", 1e3),
         ("peak_suspension_travel", "peak travel (mm)", 1e3), ("rms_dynamic_tyre_load_ratio", "RMS tyre load / static", 1.0))


def _ride(document: dict[str, Any]) -> str:
    rows = []
    for entry in [*(document.get("roads") or []), *(document.get("checks") or [])]:
        ride = entry.get("ride") or {}
        if not isinstance(ride, dict) or not ride:
            continue
        for car, metrics in ride.items():
            if isinstance(metrics, dict) and metrics:
                rows.append([escape(str(entry.get("name"))), escape(str(car))]
                            + [_number(metrics.get(key), scale) for key, _, scale in _RIDE])
    if not rows:
        return ""
    return "<h2>Ride</h2>" + _table(["road", "car", *[label for _, label, _ in _RIDE]], rows, names=2)


def _static(document: dict[str, Any]) -> str:
    static = document.get("static_load")
    if not isinstance(static, dict):
        return ""
    rows = [[escape(str(k).replace("_", " ")), _number(v)] for k, v in static.items() if not isinstance(v, (dict, list))]
    return "<h2>Static load</h2>" + _table(["quantity", "value (N, or a ratio)"], rows)


def _warnings(document: dict[str, Any], comments: list[str]) -> str:
    items = []
    if document.get("success") is False:
        items.append(f"the solver did not converge: {document.get('message', '')}")
    items += [str(f) for f in document.get("failures") or []]
    items += [f"{part} failed: {text}" for part, text in (document.get("failed_parts") or {}).items()]
    items += [str(r) for r in (document.get("validation") or {}).get("reasons") or []]
    at = document.get("at_bounds") or {}
    if at:
        items.append("at a bound of the box: " + ", ".join(f"{n} ({s})" for n, s in at.items()))
    items += comments
    note = document.get("identifiability")
    body = "".join(f"<li>{escape(' '.join(item.split()))}</li>" for item in items) or "<li>none</li>"
    text = f'<h2>Warnings and failures</h2><ul class="warnings">{body}</ul>'
    if isinstance(note, str) and note:
        text += f"<p>{escape(note)}</p>"
    return text


def _versions(document: dict[str, Any]) -> str:
    rows = [[escape(str(k)), escape(str(v))] for k, v in (document.get("versions") or {}).items()]
    timing = document.get("timing") or {}
    text = "<h2>Versions</h2>" + _table(["package", "version"], rows, names=2) if rows else ""
    if timing:
        text += "<p>Timing: " + escape(", ".join(f"{k} {v:.1f} s" for k, v in timing.items()
                                                   if isinstance(v, (int, float)))) + "</p>"
    return text


def _road_names(document: dict[str, Any]) -> list[str]:
    return [str(entry.get("name")) for entry in [*(document.get("roads") or []), *(document.get("checks") or [])]
            if isinstance(entry, dict) and entry.get("name") is not None]


def _figures(folder: Path, document: dict[str, Any]) -> tuple[str, list[str]]:
    """Every road's traces (from its CSV), and the CSVs' comment lines (one warning each)."""
    from airspring.output.html_figures import read_table, trace_svg

    names = _road_names(document)
    paths = [folder / f"{name}.csv" for name in names if (folder / f"{name}.csv").is_file()]
    paths += sorted(p for p in folder.glob("*.csv") if p not in paths)
    parts, comments = [], []
    for path in paths:
        table = read_table(path)
        comments += [f"{path.stem}: {c}" for c in table.comments if not c.startswith("ride,")]
        if len(table.names) < 2 or table.names[0] != "time" or not table.columns[0].size:
            continue
        parts.append(f'<figure id="road-{escape(path.stem)}">{trace_svg(table, path.stem)}'
                     f"<figcaption>{escape(path.name)}</figcaption></figure>")
    return ("<h2>Time traces</h2>" + "".join(parts)) if parts else "", comments


def report_page(folder: Path, document: dict[str, Any]) -> str:
    """The page of the run in ``folder`` whose ``result.json`` content is ``document``."""
    problem = document.get("problem") or {}
    title = str(problem.get("title") or "airspring run")
    figures, comments = _figures(Path(folder), document)
    success = document.get("success")
    verdict = '<span class="ok">converged</span>' if success else '<span class="bad">did not converge</span>'
    head = (f"<h1>{escape(title)}</h1><p>Problem: <code>{escape(str(problem.get('source', '')))}</code>"
            f"; horizon {_number(problem.get('horizon'))} s; model {escape(str(document.get('air_spring_model', '')))}</p>"
            f"<p>Solver: {verdict} ({escape(str(document.get('status', '')))}; {_number(document.get('iterations'))} "
            f"iterations); objective <b>{escape(objective_text(document.get('objective')))}</b> m^2.</p>")
    body = head + _design(document) + _fit(document) + _static(document) + _ride(document)
    body += _warnings(document, comments) + figures + _versions(document)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{escape(title)}</title>'
            f"<style>{_STYLE}</style></head><body>{body}</body></html>\n")


def write_report(folder: str | Path) -> Path:
    """Write ``folder/report.html`` from the folder's ``result.json`` and CSVs; returns its path."""
    folder = Path(folder)
    source = folder / "result.json"
    if not folder.is_dir():
        raise AirspringError(f"{folder} is not a folder (a run's output folder has result.json)")
    if not source.is_file():
        raise AirspringError(f"{folder} has no result.json: it is not a finished run's folder")
    try:
        document = json.loads(source.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as error:
        raise AirspringError(f"{source} is not valid JSON ({error})") from None
    if not isinstance(document, dict):
        raise AirspringError(f"{source} does not hold a run's result (a JSON object)")
    path = folder / REPORT_NAME
    write_atomic(path, report_page(folder, document))
    return path

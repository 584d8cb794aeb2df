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

import base64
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
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}td,th{border:1px solid #ccc;padding:.2em .6em;text-align:right}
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


def _groups(values: Any) -> list[tuple[str, dict[str, Any]]]:
    """``{name: value}`` as one unnamed group; ``{group: {name: value}}`` (the full car's axles) as its groups."""
    if not isinstance(values, dict) or not values:
        return []
    if all(isinstance(v, dict) for v in values.values()):
        return [(str(group), inner) for group, inner in values.items()]
    return [("", values)]


def _design(document: dict[str, Any]) -> str:
    groups = _groups(document.get("design"))
    if not groups:
        return ""
    units, bounds = document.get("design_units") or {}, document.get("bounds") or {}
    at, initial = document.get("at_bounds") or {}, document.get("initial_design") or {}
    rows = []
    for group, design in groups:
        box = bounds.get(group, {}) if group else bounds
        start = initial.get(group, {}) if group and isinstance(initial.get(group), dict) else initial
        for name, value in design.items():
            lower, upper = (box.get(name) or [None, None])[:2] if isinstance(box, dict) else (None, None)
            side = at.get(f"{name}_{group}") or at.get(name) if group else at.get(name)
            rows.append([escape(f"{group}: {name}" if group else name), _number(value), escape(str(units.get(name, ""))),
                         _number(lower), _number(upper), f'<span class="bound">{escape(str(side))}</span>' if side else "",
                         _number(start.get(name) if isinstance(start, dict) else None)])
    text = "<h2>Design and its box</h2>" + _table(["name", "value", "unit", "lower", "upper", "at bound", "initial"], rows)
    cunits = document.get("coefficient_units") or {}
    rows = [[escape(f"{group}: {n}" if group else n), _number(v), escape(str(cunits.get(n, "")))]
            for group, coefficients in _groups(document.get("coefficients")) for n, v in coefficients.items()]
    if rows:
        text += _table(["coefficient", "value", "unit"], rows)
    return text


def _outputs(entry: dict[str, Any]) -> list[str | None]:
    """The outputs an entry's errors are given for: None, a single one (the quarter car's body
    displacement); else the keys of its ``nrmse`` (the full car's heave, pitch, roll)."""
    nrmse = entry.get("nrmse")
    return list(nrmse) if isinstance(nrmse, dict) and nrmse else [None]


def _of(entry: dict[str, Any], key: str, output: str | None) -> Any:
    value = entry.get(key)
    return value.get(output) if isinstance(value, dict) and output is not None else value


def _fit(document: dict[str, Any]) -> str:
    roads = [r for r in document.get("roads") or [] if isinstance(r, dict)]
    checks = [c for c in document.get("checks") or [] if isinstance(c, dict)]
    if not roads and not checks:
        return ""
    rows = []
    for entry, role in [*((r, "fitted") for r in roads), *((c, "check") for c in checks)]:
        check = entry.get("validation") or {} if role == "fitted" else entry
        for output in _outputs(entry):
            fitted = role == "fitted"
            gap = _of(check, "output_gaps", output) if isinstance(check.get("output_gaps"), dict) else \
                check.get("max_collocation_gap")
            rows.append([escape(str(entry.get("name"))), role, escape(output or ""),
                         _number(_of(entry, "weights", output) if "weights" in entry else entry.get("weight")) if fitted else "",
                         _number(_of(entry, "rms_error", output), 1e3) if fitted else "",
                         _number(_of(entry, "nrmse", output), digits=4) if fitted else "",
                         _number(_of(entry, "max_error", output), 1e3) if fitted else "",
                         _number(_of(check, "rms_error", output), 1e3), _number(_of(check, "nrmse", output), digits=4),
                         _number(_of(check, "max_error", output), 1e3), _number(gap, 1e3) if fitted else "",
                         escape(str(check.get("integrator_failure") or ""))])
    header = ["road", "role", "output", "weight", "rms error (mm)", "NRMSE", "max error (mm)", "integrator rms (mm)",
              "integrator NRMSE", "integrator max (mm)", "collocation gap (mm)", "integrator failure"]
    if all(row[2] == "" for row in rows):
        header.pop(2)
        rows = [row[:2] + row[3:] for row in rows]
    text = "<h2>Fit and check</h2>" + _table(header, rows, names=3 if len(header) == 12 else 2)
    validation = document.get("validation") or {}
    if validation:
        passed = validation.get("passed")
        verdict = '<span class="ok">passed</span>' if passed else '<span class="bad">not passed</span>'
        agreement = validation.get("nrmse_agreement")
        text += (f"<p>Integrator check ({escape(str(validation.get('integrator', '')))}): {verdict}; gap limit "
                 f"{_number(validation.get('max_gap_limit'), 1e3)} mm"
                 + (f", NRMSE agreement within {_number(agreement, 100)} %" if agreement is not None else "") + ".</p>")
    return text


_RIDE = (("weighted_rms_acceleration", "a_w (m/s^2)", 1.0), ("rms_suspension_travel", "RMS travel (mm)", 1e3),
         ("peak_suspension_travel", "peak travel (mm)", 1e3), ("rms_dynamic_tyre_load_ratio", "RMS tyre load / static", 1.0))


def _ride(document: dict[str, Any]) -> str:
    rows = []
    for entry in [*(document.get("roads") or []), *(document.get("checks") or [])]:
        ride = entry.get("ride") if isinstance(entry, dict) else None
        for car, metrics in (ride.items() if isinstance(ride, dict) else ()):
            if not isinstance(metrics, dict):
                continue
            corners = metrics.get("corners")  # the full car: one row per corner
            for corner, values in (corners.items() if isinstance(corners, dict) else [("", metrics)]):
                if isinstance(values, dict) and values:
                    rows.append([escape(str(entry.get("name"))), escape(f"{car} {corner}".strip())]
                                + [_number(values.get(key), scale) for key, _, scale in _RIDE])
    if not rows:
        return ""
    return "<h2>Ride</h2>" + _table(["road", "car", *[label for _, label, _ in _RIDE]], rows, names=2)


def _static(document: dict[str, Any]) -> str:
    rows = []
    for group, static in _groups(document.get("static_load")):  # the full car: one group per corner
        rows += [[escape(f"{group}: {k}".replace("_", " ") if group else str(k).replace("_", " ")), _number(v)]
                 for k, v in static.items() if not isinstance(v, (dict, list))]
    if not rows:
        return ""
    return "<h2>Static load</h2>" + _table(["quantity", "value (N, kg, or a ratio)"], rows)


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
    drawn = {part.split('"', 2)[1][len("road-"):] for part in parts}
    # the run's PNG figures that have no trace above (the full car's, the rig's; the quarter car's
    # overview is its roads' traces again), inlined as data: URIs
    for path in sorted(folder.glob("*.png")):
        if path.stem in drawn or (path.name == "overview.png" and drawn):
            continue
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        parts.append(f'<figure id="figure-{escape(path.stem)}"><img alt="{escape(path.name)}" style="max-width:100%" '
                     f'src="data:image/png;base64,{data}"><figcaption>{escape(path.name)}</figcaption></figure>')
    return ("<h2>Figures</h2>" + "".join(parts)) if parts else "", comments


def _rows_table(heading: str, entries: list[tuple[str, dict[str, Any]]]) -> str:
    """A table of named entries, one column per plain value any of them has (the rig's records,
    a comparison's models)."""
    keys: list[str] = []
    for _, entry in entries:
        keys += [k for k, v in entry.items() if k not in keys and (v is None or isinstance(v, (str, int, float)))]
    if not entries or not keys:
        return ""
    rows = [[escape(name)] + [_number(entry.get(k)) if not isinstance(entry.get(k), str) else escape(entry[k])
                              for k in keys] for name, entry in entries]
    return f"<h2>{escape(heading)}</h2>" + _table(["name", *keys], rows)


def _kinds(document: dict[str, Any]) -> str:
    """The rig's sections: its records, and a comparison's models."""
    records = document.get("records")
    text = ""
    if isinstance(records, dict):
        text += _rows_table("Records", [(str(n), e) for n, e in records.items() if isinstance(e, dict)])
    comparison = document.get("comparison")
    if isinstance(comparison, list):
        text += _rows_table("Models compared", [(str(e.get("model")), e) for e in comparison if isinstance(e, dict)])
    return text


def report_page(folder: Path, document: dict[str, Any]) -> str:
    """The page of the run in ``folder`` whose ``result.json`` content is ``document``."""
    problem = document.get("problem") if isinstance(document.get("problem"), dict) else {
        "title": document.get("title"), "source": document.get("source")}  # the rig's document
    if "at_bounds" not in document and isinstance(document.get("design_at_bounds"), dict):
        document = {**document, "at_bounds": document["design_at_bounds"]}
    title = str(problem.get("title") or document.get("kind") or "airspring run")
    figures, comments = _figures(Path(folder), document)
    success = document.get("success")
    verdict = '<span class="ok">converged</span>' if success else '<span class="bad">did not converge</span>'
    model = document.get("air_spring_model") or document.get("air_spring")
    model = model or ", ".join(f"{k} {v}" for k, v in (problem.get("suspensions") or {}).items())
    horizon = problem.get("horizon")
    model = model or document.get("model") or document.get("best") or ""
    head = (f"<h1>{escape(title)}</h1><p>Problem: <code>{escape(str(problem.get('source', '')))}</code>"
            + (f"; horizon {_number(horizon)} s" if horizon is not None else "") + f"; model {escape(str(model))}</p>")
    if "status" in document:  # a comparison has one per model (its table)
        head += (f"<p>Solver: {verdict} ({escape(str(document.get('status', '')))}; {_number(document.get('iterations'))} "
                 f"iterations); objective <b>{escape(objective_text(document.get('objective')))}</b>"
                 f"{' m^2' if 'air_spring_model' in document else ''}.</p>")
    if document.get("kind"):
        head = f"<p>Run: {escape(str(document['kind']))}</p>" + head
    body = head + _design(document) + _fit(document) + _kinds(document) + _static(document) + _ride(document)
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

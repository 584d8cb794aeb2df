"""What a run writes into its folder: one CSV and one figure per road, the overview, ``report.html``
(:mod:`airspring.output.html`), ``result.json``.

Every file is written atomically (:func:`airspring.storage.write_atomic`), and
``result.json`` last, so its presence means the run's files are complete.
:func:`output_names` lists the files a run of a problem writes, so that a run
removes the temporary files a killed earlier run left for them
(:func:`airspring.storage.remove_stale_temporaries`) and nothing else.

A road the integrator could not check (``RoadValidation.failure``) still gets
its CSV, with a ``# INTEGRATOR FAILED: ...`` comment line first and the cells
the integrator could not give left empty; it gets no figure (a figure of an
earlier run under its name is removed, so none is mistaken for this run's).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from airspring.analysis.validation import RoadValidation
from airspring.errors import AirspringError
from airspring.fit.identification import IdentificationResult
from airspring.storage import dumps_strict, write_atomic

__all__ = ["write_result", "write_road_csv", "write_figures", "prepare_figures", "write_outputs", "output_names",
           "output_path", "write_report_page", "table_text", "CSV_COLUMNS", "RESULT_NAME", "OVERVIEW_NAME", "REPORT_NAME"]

RESULT_NAME = "result.json"
OVERVIEW_NAME = "overview.png"
REPORT_NAME = "report.html"  # airspring.output.html
#: Columns of a road's CSV; the third is ``measured_body_displacement`` for a measured target.
CSV_COLUMNS = ("time", "road_displacement", "passive_body_displacement", "air_body_displacement",
               "air_body_displacement_collocation", "error")


def output_names(problem: Any) -> list[str]:
    """The files a run of ``problem`` writes into its folder (multistart files aside)."""
    names = [RESULT_NAME, OVERVIEW_NAME, REPORT_NAME]
    for name in [case.name for case in problem.roads] + [road.name for road in problem.checks]:
        names += [f"{name}.csv", f"{name}.png"]
    return names


def output_path(folder: Path, name: str) -> Path:
    """``folder / name``, refused unless it is a plain file name inside ``folder``."""
    path = Path(folder) / name
    if not name or name in (".", "..") or Path(name).name != name or "\0" in name:
        raise AirspringError(f"output file name {name!r} is not a plain file name inside {folder}")
    return path


def write_result(path: Path, document: dict[str, Any]) -> None:
    """Write ``result.json`` atomically, in strict JSON (:func:`airspring.storage.dumps_strict`)."""
    write_atomic(Path(path), dumps_strict(document, indent=2))


def _cells(values: np.ndarray | None, size: int) -> list[str]:
    if values is None:
        return [""] * size
    values = np.asarray(values, dtype=float)  # Python floats format 3.4 times faster than NumPy scalars
    return [f"{v:.9g}" if ok else "" for v, ok in zip(values.tolist(), np.isfinite(values).tolist())]


def write_road_csv(path: Path, result: IdentificationResult, check: RoadValidation, *, converged: bool) -> None:
    """One road: time, road, passive and air body displacement (integrator), collocation, error."""
    fits = {fit.name: fit for fit in result.roads}
    fit = fits.get(check.name)
    time = np.asarray(check.time, dtype=float)
    air = road = None
    if check.air is not None:
        air = np.interp(time, check.air.time, check.air["body_displacement"])
        road = np.interp(time, check.air.time, check.air.road_displacement)
    else:
        roads = {case.name: case.road for case in result.problem.roads} | {r.name: r for r in result.problem.checks}
        try:
            road = np.asarray(roads[check.name].displacement(time), dtype=float)
        except (AirspringError, KeyError, ValueError):
            road = None
    collocation = fit.air.evaluate("body_displacement", time) if fit is not None else None
    target = np.asarray(check.target, dtype=float)
    error = target - air if air is not None else None
    buffer = io.StringIO()
    if not converged:
        buffer.write(f"# NOT CONVERGED: {' '.join(result.message.split())}\n")
    if check.failure is not None:
        buffer.write(f"# INTEGRATOR FAILED: {' '.join(check.failure.split())}\n")
    for car, metrics in (check.ride or {}).items():
        if metrics:
            buffer.write(f"# ride, {car} car: " + ", ".join(f"{name} = {value:.6g}" for name, value in metrics.items()) + "\n")
    writer = csv.writer(buffer, lineterminator="\n")
    header = list(CSV_COLUMNS)
    if fit is not None and fit.target is None:
        header[2] = "measured_body_displacement"
    writer.writerow(header)
    buffer.write(table_text([time, road, target, air, collocation, error], time.size))
    write_atomic(Path(path), buffer.getvalue())


def table_text(columns: Sequence[np.ndarray | None], size: int) -> str:
    """CSV rows of ``columns`` (``size`` values each, None: an empty column), ``%.9g``, a
    non-finite value as an empty cell."""
    if all(values is not None and np.all(np.isfinite(values)) for values in columns):
        # every cell a number: one %-format of the whole table, 2.4 times faster than row by row
        # through csv.writer, the same text (%.9g and format(v, ".9g") print a float alike)
        table = np.column_stack([np.asarray(values, dtype=float) for values in columns])
        return (",".join(["%.9g"] * table.shape[1]) + "\n") * table.shape[0] % tuple(table.ravel().tolist())
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    for row in zip(*[_cells(values, size) for values in columns]):
        writer.writerow(row)
    return buffer.getvalue()


#: The canvases :func:`write_figures` draws on in this process, by kind ("road", or the number of
#: the overview's columns): made once, redrawn for every road and run (plots.RoadCanvas).
_CANVASES: dict[Any, Any] = {}


def _canvas(key: Any) -> Any:
    from airspring.output.plots import OverviewCanvas, RoadCanvas

    if key not in _CANVASES:
        _CANVASES[key] = RoadCanvas() if key == "road" else OverviewCanvas(key)
    return _CANVASES[key]


def prepare_figures(problem: Any) -> None:
    """Make the canvases :func:`write_figures` will draw the problem's figures on, and their
    ticks (0.05 s and 0.07 s; plots.RoadCanvas.prepare): the pipeline's helper does it while
    Ipopt solves."""
    for key in ("road", len(problem.roads) + len(problem.checks)):
        _canvas(key).prepare(0.0, float(problem.horizon))


def write_figures(folder: Path, checks: Sequence[RoadValidation], converged: bool) -> None:
    """One figure per road the integrator checked, and the overview of those (PNG, written
    atomically)."""
    write_road_figures(folder, checks, converged)
    drawn = [check for check in checks if check.failure is None]
    if drawn:
        from airspring.output.plots import save_figure

        save_figure(_canvas(len(drawn)).draw(drawn, converged=converged), output_path(folder, OVERVIEW_NAME))
    else:
        output_path(folder, OVERVIEW_NAME).unlink(missing_ok=True)


def write_road_figures(folder: Path, checks: Sequence[RoadValidation], converged: bool) -> None:
    """The figure of each road of ``checks`` (removed where the integrator could not check it)."""
    from airspring.output.plots import save_figure

    for check in checks:
        path = output_path(folder, f"{check.name}.png")
        if check.failure is not None:
            path.unlink(missing_ok=True)
        else:
            save_figure(_canvas("road").draw(check, converged=converged), path)


def write_report_page(folder: Path, document: dict[str, Any], problems: Sequence[str] = ()) -> list[str]:
    """``report.html`` of the run (:mod:`airspring.output.html`) from ``document`` (the content
    ``result.json`` is about to get, with ``problems`` among its failures) and the folder's CSVs;
    written before ``result.json``. A page that cannot be made costs nothing else: returns the
    failure, one sentence (else nothing)."""
    from airspring.output.html import report_page

    if problems:
        document = {**document, "failures": [*document.get("failures", []), *problems]}
    try:
        write_atomic(output_path(folder, REPORT_NAME), report_page(folder, document))
    except OSError:
        raise
    except Exception as error:  # the page is not worth the fit: record it, write the rest
        return [f"report.html could not be written ({type(error).__name__}: {' '.join(str(error).split())})"]
    return []


def write_outputs(
    folder: Path,
    result: IdentificationResult,
    checks: Sequence[RoadValidation],
    document: dict[str, Any],
    *,
    figures: Any = None,
) -> list[str]:
    """Every file of a run: one CSV and one figure per road, the overview, ``report.html``, then
    ``result.json``.

    ``figures``: the figures handed to another process (the
    :class:`~airspring.executor.Task` of :func:`write_figures`), waited for after the
    CSVs; None: drawn here. ``result.json`` is written last, so its presence means
    the run's files are complete. Figures that could not be drawn do not cost the
    rest: the failure is recorded in ``result.json`` (``failures``) and returned, one
    sentence each.
    """
    converged = result.success
    for name in output_names(result.problem):  # every name is checked before anything is written
        output_path(folder, name)
    for check in checks:
        write_road_csv(output_path(folder, f"{check.name}.csv"), result, check, converged=converged)
    problems = []
    try:
        if figures is None:
            write_figures(folder, checks, converged)
        else:
            figures.result()
    except OSError:
        raise
    except Exception as error:  # a figure is not worth the fit: record it, write the rest
        problems.append(f"the figures could not be drawn ({type(error).__name__}: {' '.join(str(error).split())})")
    problems += write_report_page(folder, document, problems)
    if problems:
        document = {**document, "failures": [*document.get("failures", []), *problems]}
    write_result(output_path(folder, RESULT_NAME), document)
    return problems

"""What a run writes into its folder: one CSV and one figure per road, the overview, ``result.json``."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from airspring.analysis.validation import RoadValidation
from airspring.fit.identification import IdentificationResult
from airspring.storage import write_atomic

__all__ = ["write_result", "write_road_csv", "write_figures", "write_outputs"]


def write_result(path: Path, document: dict[str, Any]) -> None:
    """Write ``result.json`` atomically."""
    write_atomic(Path(path), json.dumps(document, indent=2, allow_nan=True) + "\n")


def write_road_csv(path: Path, result: IdentificationResult, check: RoadValidation, *, converged: bool) -> None:
    """One road: time, road, passive and air body displacement (integrator), collocation, error."""
    fits = {fit.name: fit for fit in result.roads}
    fit = fits.get(check.name)
    time = check.time
    air = np.interp(time, check.air.time, check.air["body_displacement"])
    road = np.interp(time, check.air.time, check.air.road_displacement)
    collocation = fit.air.evaluate("body_displacement", time) if fit is not None else np.full(time.size, np.nan)
    buffer = io.StringIO()
    if not converged:
        buffer.write(f"# NOT CONVERGED: {result.message}\n")
    writer = csv.writer(buffer, lineterminator="\n")
    target = "passive_body_displacement" if fit is None or fit.target is not None else "measured_body_displacement"
    writer.writerow(["time", "road_displacement", target, "air_body_displacement", "air_body_displacement_collocation", "error"])
    for row in zip(time, road, check.target, air, collocation, check.target - air):
        writer.writerow([f"{value:.9g}" for value in row])
    write_atomic(Path(path), buffer.getvalue())


def write_figures(folder: Path, checks: Sequence[RoadValidation], converged: bool) -> None:
    """One figure per road and the overview (PNG, written atomically)."""
    from airspring.output.plots import overview_figure, road_figure, save_figure

    for check in checks:
        save_figure(road_figure(check, converged=converged), folder / f"{check.name}.png")
    save_figure(overview_figure(checks, converged=converged), folder / "overview.png")


def write_outputs(
    folder: Path,
    result: IdentificationResult,
    checks: Sequence[RoadValidation],
    document: dict[str, Any],
    *,
    executor: Any = None,
) -> None:
    """Every file of a run: one CSV and one figure per road, the overview, then ``result.json``.

    With an ``executor`` (a process pool) the figures are drawn there while the
    CSVs are written here. ``result.json`` is written last, so its presence
    means the run's files are complete.
    """
    converged = result.success
    figures = executor.submit(write_figures, folder, checks, converged) if executor is not None else None
    for check in checks:
        write_road_csv(folder / f"{check.name}.csv", result, check, converged=converged)
    if figures is None:
        write_figures(folder, checks, converged)
    else:
        figures.result()
    write_result(folder / "result.json", document)

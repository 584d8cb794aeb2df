"""A model comparison from records to folder: the ranked table, ``result.json`` and the loops.

What :func:`airspring.rig.report.run_rig_problem` does for a rig problem with
``[rig] compare`` (:mod:`airspring.rig.compare`). It writes into ``out_dir``:

- ``result.json``: ``kind = "rig model comparison"``, ``comparison`` (the
  entries ranked by BIC: ``model``, ``parameters`` with their intervals,
  ``success``, ``rms_error``, ``aic``, ``bic``, ``holdout_rms_error``, ...) and
  ``best``, the first-ranked model;
- ``compare_<record>.png``: the record's hysteresis loop, measured, with every
  converged model's fitted loop over it.

The exit code is 0 when every listed model converged, ``EXIT_NOT_CONVERGED``
when one did not (the others' entries are written all the same).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from airspring.executor import Executor
from airspring.output.files import write_report_page
from airspring.pipeline import EXIT_NOT_CONVERGED, EXIT_SUCCESS
from airspring.rig.compare import compare_models, comparison_text
from airspring.rig.loops import finish_loop, loop_axes
from airspring.rig.problem import RigProblem
from airspring.storage import dumps_strict, write_atomic

__all__ = ["comparison_document", "comparison_figure", "run_comparison"]


def comparison_figure(record: Any, entries: Sequence[dict[str, Any]], index: int) -> Figure:
    """One record's loop: the measured force against the deflection, every converged model's fit over it."""
    figure, axes = loop_axes(record, size=(7, 5.2))
    for entry in entries:
        if entry["rank"] is None:
            continue
        rms = entry["record_rms_error"][record.name]
        axes.plot(record.deflection * 1e3, np.asarray(entry["fitted_forces"][index]), linewidth=1.0,
                  label=f"{entry['rank']}. {entry['model']} (RMS {rms:.3g} N)")
    return finish_loop(figure, axes, f"{record.name}: the models' loops over the record")


def comparison_document(problem: RigProblem, entries: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The ``result.json`` of a comparison (the fitted forces stay out: the figures show them)."""
    listed = [{k: v for k, v in e.items() if k != "fitted_forces"} for e in entries]
    best = next((e["model"] for e in entries if e["rank"] == 1), None)
    return {
        "kind": "rig model comparison",
        "source": problem.source,
        "title": problem.title,
        "success": all(e["success"] for e in entries),
        "models": [e["model"] for e in entries],
        "best": best,
        "ranking": "by BIC of the Gaussian likelihood, one noise variance for every sample (docs/rig.md)",
        "records": {r.name: {"source": r.source, "samples": r.samples, "duration": r.duration,
                             "frequency": r.frequency} for r in problem.records},
        "comparison": listed,
        "target": None if problem.target is None else problem.target.to_dict(),
        "mesh": {"scheme": problem.settings.scheme, "degree": problem.settings.degree,
                 "intervals_per_second": problem.settings.intervals_per_second, "eps": problem.settings.eps},
        "constants": dict(problem.constants),
    }


def run_comparison(problem: RigProblem, folder: Path, *, say: Callable[[str], None],
                   printer: Callable[[str], None]) -> int:
    """Compare the problem's models and write the folder (module notes); returns the exit code."""
    from airspring.output.plots import save_figure

    say(f"comparing {len(problem.compare)} models on {len(problem.records)} record(s): {', '.join(problem.compare)}")
    with Executor() as executor:
        entries = compare_models(problem, problem.compare, executor=executor)
    document = comparison_document(problem, entries)
    write_atomic(folder / "result.json", dumps_strict(document))
    for index, record in enumerate(problem.records):
        save_figure(comparison_figure(record, entries, index), folder / f"compare_{record.name}.png")
    for failure in write_report_page(folder, document):  # report.html: the tables and the figures
        printer(f"warning: {failure}")
    say(comparison_text(entries))
    failed = [e for e in entries if e["rank"] is None]
    for entry in failed:
        printer(f"warning: the {entry['model']} fit did not converge ({entry['status']}); it is listed unranked")
    say(f"wrote {folder / 'result.json'}")
    return EXIT_NOT_CONVERGED if failed else EXIT_SUCCESS

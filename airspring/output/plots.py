"""Figures like the article's Figures 6 to 9: passive against air body displacement.

Drawn on plain ``matplotlib.figure.Figure`` objects, not through pyplot: no
backend is chosen or changed, so they save without a display and show inline
in a notebook, whatever backend the user has.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from airspring.analysis.validation import RoadValidation

__all__ = ["road_figure", "overview_figure", "save_figure", "envelope"]


#: Largest number of points drawn per line: about two per pixel column of a figure.
MAX_POINTS = 2000


def envelope(time: np.ndarray, values: np.ndarray, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """A line thinned to about ``max_points`` points that keeps every bucket's minimum and
    maximum, so peaks stay where they are (what a raster line of that width shows)."""
    time, values = np.asarray(time), np.asarray(values)
    buckets = max_points // 2
    if time.size <= max_points:
        return time, values
    edges = np.linspace(0, time.size, buckets + 1).astype(int)
    edges = edges[np.concatenate([np.diff(edges) > 0, [True]])]  # no empty bucket
    starts = edges[:-1]
    # each bucket's extremes at once: reduceat over the buckets, then the first index of each
    # extreme inside its bucket (argmin and argmax pick the first too)
    lowest = np.minimum.reduceat(values, starts)
    highest = np.maximum.reduceat(values, starts)
    bucket = np.repeat(np.arange(starts.size), np.diff(edges))
    positions = np.arange(time.size)
    first_low = np.full(starts.size, time.size)
    first_high = np.full(starts.size, time.size)
    np.minimum.at(first_low, bucket[values == lowest[bucket]], positions[values == lowest[bucket]])
    np.minimum.at(first_high, bucket[values == highest[bucket]], positions[values == highest[bucket]])
    index = np.unique(np.concatenate([[0, time.size - 1], first_low, first_high]))
    return time[index], values[index]


def _draw(axes_top, axes_bottom, check: RoadValidation) -> None:
    air = check.air
    axes_top.plot(*envelope(air.time, air.road_displacement * 1e3), color="0.6", linewidth=0.8, label="road")
    axes_top.plot(*envelope(check.time, check.target * 1e3), color="black", linewidth=1.2, label="passive")
    axes_top.plot(*envelope(air.time, air["body_displacement"] * 1e3), color="tab:red", linewidth=1.0, linestyle="--",
                  label="air spring")
    axes_top.set_ylabel("displacement (mm)")
    # Above the axes, off the data: on the square road the last peaks reach every corner.
    axes_top.legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=8, frameon=False, borderaxespad=0.2)
    axes_top.grid(alpha=0.3)
    error = check.target - np.interp(check.time, air.time, air["body_displacement"])
    axes_bottom.plot(*envelope(check.time, error * 1e3), color="tab:blue", linewidth=0.8)
    axes_bottom.set_ylabel("error (mm)")
    axes_bottom.set_xlabel("time (s)")
    axes_bottom.grid(alpha=0.3)


def road_figure(check: RoadValidation, *, converged: bool = True) -> Figure:
    """One road: both body displacements above, their difference below."""
    figure = Figure(figsize=(9, 5.5))
    # Fixed margins rather than tight_layout, which cost a third of the drawing time.
    figure.subplots_adjust(left=0.09, right=0.98, top=0.88, bottom=0.09, hspace=0.08)
    top, bottom = figure.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    _draw(top, bottom, check)
    state = "" if converged else "  [NOT CONVERGED]"
    kind = "fitted" if check.fitted else "check road, not fitted"
    figure.suptitle(f"{check.name} road ({kind}): NRMSE {check.nrmse:.3f}, RMS error {check.rms_error * 1e3:.2f} mm{state}",
                    x=0.09, ha="left", fontsize=10)
    return figure


def overview_figure(checks: Sequence[RoadValidation], *, converged: bool = True) -> Figure:
    """All roads side by side (like the article's Figure 6)."""
    figure = Figure(figsize=(4.5 * len(checks), 5.5))
    figure.subplots_adjust(left=0.2 / len(checks), right=1 - 0.04 / len(checks), top=0.86, bottom=0.09, hspace=0.08,
                           wspace=0.35)
    axes = figure.subplots(2, len(checks), sharex=True, squeeze=False, gridspec_kw={"height_ratios": [2, 1]})
    for column, check in enumerate(checks):
        _draw(axes[0, column], axes[1, column], check)
        # at a fixed height: placing it automatically measures every axis' bounding box (0.15 s)
        axes[0, column].set_title(f"{check.name}: NRMSE {check.nrmse:.3f}", loc="left", fontsize=10, y=1.0, pad=16.0)
    if not converged:
        figure.suptitle("NOT CONVERGED", color="red")
    return figure


def save_figure(figure: Figure, path: Path) -> None:
    """Save a PNG atomically (:func:`airspring.storage.write_atomic`: a temporary file, then a rename)."""
    import io

    from airspring.storage import write_atomic

    buffer = io.BytesIO()
    # zlib level 1: the PNG's encoding 2 to 3 times faster than at the default 6, files 7 % larger
    figure.savefig(buffer, dpi=110, format="png", pil_kwargs={"compress_level": 1})
    write_atomic(Path(path), buffer.getvalue())

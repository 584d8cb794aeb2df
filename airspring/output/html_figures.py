"""The figures of ``report.html``: each road's CSV drawn by matplotlib as an inline SVG.

An inline SVG is vector: the browser zooms a time trace without blur, it needs
no script and no network, and the page stays small (matplotlib's path
simplification drops the points a line would not show, 1/9 pixel apart). Text
is kept as text (``svg.fonttype = "none"``), so the labels are in the page's DOM.

:func:`read_table` reads a run's CSV (``#`` comment lines first, then a header,
an empty cell a missing number); :func:`trace_svg` draws one: every column
against the first (time); a column whose name has ``road`` in it is the road
input (grey), ``error`` gets its own panel below.
"""

from __future__ import annotations

import csv
import io
import re
from pathlib import Path

import numpy as np

__all__ = ["read_table", "trace_svg", "Table"]


class Table:
    """A CSV of a run: its comment lines, column names and columns (float arrays, NaN where empty)."""

    def __init__(self, comments: list[str], names: list[str], columns: list[np.ndarray]) -> None:
        self.comments = comments
        self.names = names
        self.columns = columns


def read_table(path: Path) -> Table:
    """The comment lines, header and numbers of a run's CSV at ``path``."""
    comments: list[str] = []
    with open(path, newline="", encoding="utf-8") as handle:
        lines = handle.read().splitlines()
    start = 0
    while start < len(lines) and lines[start].startswith("#"):
        comments.append(lines[start][1:].strip())
        start += 1
    rows = list(csv.reader(lines[start:]))
    if not rows:
        return Table(comments, [], [])
    names, body = rows[0], rows[1:]
    columns = []
    for index in range(len(names)):
        columns.append(np.array([_number(row[index]) if index < len(row) else np.nan for row in body], dtype=float))
    return Table(comments, names, columns)


def _number(text: str) -> float:
    try:
        return float(text) if text else np.nan
    except ValueError:
        return np.nan


def _label(name: str) -> str:
    return name.replace("_", " ")


def trace_svg(table: Table, title: str) -> str:
    """``table`` drawn against its first column (time, s): displacements in mm, the road input
    in grey, the error on a panel of its own. The ``<svg>`` element, sized to the page's width."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    time = table.columns[0]
    traces = [(n, c) for n, c in zip(table.names[1:], table.columns[1:]) if np.any(np.isfinite(c))]
    errors = [(n, c) for n, c in traces if n == "error"]
    traces = [(n, c) for n, c in traces if n != "error"]
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "airspring", "path.simplify": True}):
        figure = Figure(figsize=(9.0, 5.0 if errors else 3.6))
        if errors:
            grid = figure.add_gridspec(2, 1, height_ratios=(3, 1), hspace=0.08)
            top = figure.add_subplot(grid[0])
            bottom = figure.add_subplot(grid[1], sharex=top)
        else:
            top, bottom = figure.add_subplot(), None
        for name, values in traces:
            style = {"color": "0.6", "linewidth": 1.0} if "road" in name else {"linewidth": 1.2}
            if name.endswith("collocation"):
                style["linestyle"] = "--"
            top.plot(time, values * 1e3, label=_label(name), **style)
        top.set_ylabel("displacement (mm)")
        top.set_title(title)
        top.grid(True, linewidth=0.4, alpha=0.5)
        top.legend(loc="upper right", fontsize="small", ncols=2)
        axis = top
        if bottom is not None:
            for name, values in errors:
                bottom.plot(time, values * 1e3, color="tab:red", linewidth=1.0, label=_label(name))
            bottom.set_ylabel("error (mm)")
            bottom.grid(True, linewidth=0.4, alpha=0.5)
            top.tick_params(labelbottom=False)
            axis = bottom
        axis.set_xlabel("time (s)")
        figure.subplots_adjust(left=0.08, right=0.98, top=0.93, bottom=0.1 if errors else 0.14)
        buffer = io.StringIO()
        figure.savefig(buffer, format="svg", metadata={"Date": None})
    return _inline(buffer.getvalue())


def _inline(document: str) -> str:
    """The ``<svg>`` element of an SVG document, its fixed size made the page's width."""
    svg = document[document.index("<svg"):]
    head, rest = svg.split(">", 1)
    head = re.sub(r'\s(width|height)="[^"]*"', "", head)
    return head + ' class="figure" preserveAspectRatio="xMidYMid meet">' + rest

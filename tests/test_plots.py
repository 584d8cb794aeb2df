"""The figures' line thinning keeps what a raster line shows: every bucket's extremes."""

from __future__ import annotations

import numpy as np
import pytest

from airspring.output.plots import envelope


def bucket_by_bucket(time, values, max_points):
    """The definition, one bucket at a time: the first minimum and first maximum of each."""
    if time.size <= max_points:
        return time, values
    edges = np.linspace(0, time.size, max_points // 2 + 1).astype(int)
    keep = [0, time.size - 1]
    for a, b in zip(edges[:-1], edges[1:]):
        if b > a:
            keep += [a + int(np.argmin(values[a:b])), a + int(np.argmax(values[a:b]))]
    index = np.unique(keep)
    return time[index], values[index]


@pytest.mark.parametrize("size", [7, 2000, 2001, 2999, 20001, 33333])
@pytest.mark.parametrize("shape", ["noisy", "plateaus", "flat", "one spike"])
def test_envelope_keeps_each_buckets_first_extremes(size, shape):
    rng = np.random.default_rng(size)
    time = np.linspace(0.0, 20.0, size)
    values = {
        "noisy": np.sin(7 * time) + 0.1 * rng.standard_normal(size),
        "plateaus": np.round(np.sin(time), 1),  # ties inside buckets: the first index is kept
        "flat": np.zeros(size),
        "one spike": np.where(np.arange(size) == size // 3, 5.0, 0.0),
    }[shape]
    thinned = envelope(time, values, max_points=2000)
    expected = bucket_by_bucket(time, values, 2000)
    np.testing.assert_array_equal(thinned[0], expected[0])
    np.testing.assert_array_equal(thinned[1], expected[1])
    assert thinned[1].max() == values.max() and thinned[1].min() == values.min()
    assert thinned[0].size <= 2002


def test_csv_table_is_the_row_by_row_text():
    """The one-format table of a road's CSV (airspring.output.files.table_text) is what csv.writer
    writes cell by cell with format(v, ".9g"); a non-finite value leaves its cell empty."""
    import csv
    import io

    from airspring.output.files import table_text

    rng = np.random.default_rng(3)
    columns = [rng.standard_normal(50) * 10.0 ** rng.integers(-300, 300, 50) for _ in range(5)]
    columns.append(np.array([0.0, -0.0, 1.0, -1.0, 1e-310, 123456789.0, 1234567891.0] * 7 + [2.5]))

    def cell_by_cell(values):
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        for row in zip(*[[format(v, ".9g") if np.isfinite(v) else "" for v in column.tolist()]
                         if column is not None else [""] * 50 for column in values]):
            writer.writerow(row)
        return buffer.getvalue()

    assert table_text(columns, 50) == cell_by_cell(columns)
    holed = [column.copy() for column in columns]
    holed[2][[3, 7]] = [np.nan, np.inf]
    assert table_text(holed, 50) == cell_by_cell(holed)
    assert table_text([columns[0], None], 50) == cell_by_cell([columns[0], None])
    assert ",," in table_text(holed, 50) and "nan" not in table_text(holed, 50)


def _check(name, seed, fitted=True, size=20001):
    """A road's check with made-up but road-like data: a response lagging the target."""
    from airspring.analysis.simulation import Trajectory
    from airspring.analysis.validation import RoadValidation

    rng = np.random.default_rng(seed)
    time = np.linspace(0.0, 20.0, size)
    road = 0.1 * np.sign(np.sin(2 * np.pi * time + seed))
    target = 0.08 * np.sin(2 * np.pi * time + seed) + 0.002 * rng.standard_normal(size)
    body = 0.075 * np.sin(2 * np.pi * time + seed - 0.1 * (seed + 1))
    air = Trajectory(time, {"body_displacement": body}, {}, road, np.zeros(size), "air")
    error = target - body
    rms = float(np.sqrt(np.mean(error**2)))
    return RoadValidation(name=name, rms_error=rms, nrmse=rms / float(np.sqrt(np.mean(target**2))),
                          max_error=float(np.max(np.abs(error))), max_collocation_gap=None, passive_collocation_gap=None,
                          smoothing_effect=None, fitted=fitted, time=time, target=target, air=air)


def _png(figure):
    import io

    buffer = io.BytesIO()
    figure.savefig(buffer, dpi=60, format="png")
    return buffer.getvalue()


def _limits(lines):
    from matplotlib.figure import Figure

    axes = Figure().subplots()
    for line in lines:
        axes.plot(*line.get_data())
    return axes.get_xlim(), axes.get_ylim()


def test_a_redrawn_canvas_saves_the_bytes_of_a_new_figure():
    """RoadCanvas and OverviewCanvas (the file writer's, made once per process) give, road after
    road and converged or not, the same PNG bytes as a new road_figure / overview_figure:
    nothing of the road drawn before (limits, titles, the NOT CONVERGED mark) is left over."""
    from airspring.output.plots import OverviewCanvas, RoadCanvas, overview_figure, road_figure

    checks = [_check("sine", 0), _check("square", 1), _check("sawtooth", 2, size=4001), _check("random", 3, False)]
    road = RoadCanvas()
    road.prepare(0.0, 20.0)  # its ticks made ahead, as the pipeline's helper does
    made = [len(axis.majorTicks) for axes in road.figure.axes for axis in (axes.xaxis, axes.yaxis)]
    for check, converged in zip(checks + checks[:1], [True, False, True, True, True]):
        assert _png(road.draw(check, converged=converged)) == _png(road_figure(check, converged=converged))
        # the draws took no tick that was not made ahead
        assert [len(axis.majorTicks) for axes in road.figure.axes for axis in (axes.xaxis, axes.yaxis)] == made
        top, bottom = road.figure.axes
        # the limits are matplotlib's own for the data drawn, as on axes that plot it at once
        assert top.get_ylim() == _limits(top.get_lines())[1]
        assert bottom.get_ylim() == _limits(bottom.get_lines())[1]
        assert top.get_xlim() == _limits(top.get_lines() + bottom.get_lines())[0] == (-1.0, 21.0)
        assert top.get_lines()[1].get_data()[1].max() == pytest.approx(check.target.max() * 1e3, rel=1e-15)
    overview = OverviewCanvas(3)
    overview.prepare(0.0, 20.0)
    for roads, converged in [(checks[:3], False), (checks[1:], True), (checks[:3], True)]:
        assert _png(overview.draw(roads, converged=converged)) == _png(overview_figure(roads, converged=converged))
    with pytest.raises(ValueError, match="this overview has 3 columns; got 4 roads"):
        overview.draw(checks)

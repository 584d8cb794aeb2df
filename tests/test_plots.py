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

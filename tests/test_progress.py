"""The multistart progress bar (``airspring.output.progress.ProgressBar``, drawn by tqdm).

Checked: the counts, best objective and failures it is given appear in what it
writes; it finishes (100 %, a closing newline, no tqdm instance left open, no
thread started); a stream that is not a terminal gets whole lines and no carriage
return, throttled by ``log_interval``; disabled, or given no stream, it writes nothing.
"""

from __future__ import annotations

import io
import re
import threading

import pytest

from airspring.output.progress import ProgressBar, _Bar


class Terminal(io.StringIO):
    """A text stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


class Unwritable:
    """A stream that fails the test if anything is written to it."""

    def isatty(self) -> bool:
        return True

    def write(self, text: str) -> int:
        raise AssertionError(f"wrote {text!r}")

    def flush(self) -> None:
        raise AssertionError("flushed")


UPDATES = [(1, 5, None, 1), (2, 5, 0.25, 1), (3, 5, 0.125, 1), (4, 5, 0.125, 2), (5, 5, 0.0625, 2)]


def counts(text: str) -> list[tuple[int, int]]:
    return [(int(a), int(b)) for a, b in re.findall(r"(\d+)/(\d+) \[", text)]


def test_terminal_bar_reports_counts_and_finishes():
    threads = threading.active_count()
    stream = Terminal()
    bar = ProgressBar(stream)
    for update in UPDATES:
        bar(*update)
    text = stream.getvalue()
    # The first update is always drawn (the others only every tqdm mininterval).
    assert counts(text)[0] == (1, 5), text
    assert counts(text)[-1] == (5, 5), text
    last = text.rstrip("\n").split("\r")[-1]
    assert "100%" in last and "best 6.250000e-02, failures 2" in last, last
    assert text.endswith("\n") and text.count("\n") == 1, repr(text)
    assert bar.finished and bar.bar is None and (bar.done, bar.total) == (5, 5)
    assert not _Bar._instances  # closed
    assert threading.active_count() == threads  # no tqdm monitor thread
    bar(5, 5, 0.0625, 2)  # after the end: nothing more
    assert stream.getvalue() == text


def test_log_stream_gets_whole_lines_without_carriage_returns():
    stream = io.StringIO()
    bar = ProgressBar(stream, log_interval=0)
    for update in UPDATES:
        bar(*update)
    text = stream.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) == len(UPDATES) and text.endswith("\n")
    assert counts(text) == [(done, total) for done, total, _, _ in UPDATES]
    assert "best -, failures 1" in lines[0]
    assert "best 1.250000e-01, failures 2" in lines[3]
    assert "100%" in lines[-1] and "best 6.250000e-02, failures 2" in lines[-1]


def test_log_stream_is_throttled_but_keeps_the_first_and_last_update():
    stream = io.StringIO()
    bar = ProgressBar(stream, log_interval=3600)
    for done in range(1, 101):
        bar(done, 100, 1.0 / done, 0)
    assert counts(stream.getvalue()) == [(1, 100), (100, 100)]


def test_resumed_run_starts_from_its_first_count():
    stream = io.StringIO()
    bar = ProgressBar(stream, log_interval=0)
    bar(7, 10, 0.5, 0)  # six starts were read back from an earlier run
    bar(10, 10, 0.5, 0)
    assert counts(stream.getvalue()) == [(7, 10), (10, 10)]
    terminal = Terminal()
    bar = ProgressBar(terminal)
    bar(7, 10, 0.5, 0)
    bar(10, 10, 0.5, 0)
    assert counts(terminal.getvalue())[0] == (7, 10) and counts(terminal.getvalue())[-1] == (10, 10)


@pytest.mark.parametrize("make", [lambda: ProgressBar(Unwritable(), disable=True), lambda: ProgressBar(None)])
def test_disabled_bar_writes_nothing(make):
    bar = make()
    for update in UPDATES:
        bar(*update)
    bar.close()
    assert bar.finished and (bar.done, bar.total) == (5, 5)


def test_unfinished_bar_is_closed_when_dropped():
    stream = Terminal()
    bar = ProgressBar(stream)
    bar(1, 4, None, 0)
    bar(2, 4, 0.5, 1)
    del bar  # an interrupted run: the line is ended before the next message
    assert stream.getvalue().endswith("\n") and not _Bar._instances


def test_bad_log_interval_is_refused():
    with pytest.raises(ValueError, match="log_interval must be >= 0 seconds; got -1"):
        ProgressBar(io.StringIO(), log_interval=-1)

"""A progress line for long runs (multistart), drawn by :mod:`tqdm`.

The caller's interface is one callable, ``bar(done, total, best, failures)``, called
after each finished start (``airspring.fit.multistart.multistart``'s ``progress``
argument). Two ways of showing it, chosen from the stream:

* a terminal: a tqdm bar redrawn in place (count, percentage, elapsed time,
  estimate of the time left, rate, best objective, failures), closed with a
  newline when the last start is done;
* anything else (a CI log, a file, a pipe): no carriage returns. One plain line,
  formatted by :meth:`tqdm.tqdm.format_meter`, is written for the first update,
  then at most one every ``log_interval`` seconds, and always for the last one, so
  a log stays readable and does not grow by one line per start on long runs.

``disable=True`` (or a stream of ``None``) writes nothing at all; ``--quiet`` in the
identify command passes no bar to the run, which is the same.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

from tqdm import tqdm

__all__ = ["ProgressBar"]


class _Bar(tqdm):
    """tqdm without its monitor thread and with a thread lock in place of tqdm's default
    (a multiprocessing lock): the multistart forks worker processes, and a process
    that forks should not hold extra threads or semaphores made by a progress bar."""

    monitor_interval = 0
    _lock = threading.RLock()


def _terminal_size(stream: Any) -> tuple[int, int]:
    """Columns and rows of the terminal behind ``stream``, read once; 80 columns when it does not
    say. Rows: at least 20, because tqdm hides a bar whose position is not above the last row,
    and a pseudo-terminal that reports 0 rows (``script``, a container before its first resize)
    would otherwise show nothing."""
    try:
        size = os.get_terminal_size(stream.fileno())
        columns, rows = size.columns, size.lines
    except (AttributeError, OSError, ValueError):
        columns, rows = 0, 0
    return (columns if columns > 0 else 80), max(rows, 20)


class ProgressBar:
    """``done/total starts  best J  failures F`` on ``stream``.

    Parameters
    ----------
    stream : file-like or None
        Where the bar is written (the identify command gives the real stderr).
        ``None``: nothing is written.
    disable : bool
        Write nothing (the counts are still kept, see :attr:`done`).
    log_interval : float
        When ``stream`` is not a terminal: the least number of seconds between two
        written lines (the first and the last update are always written).
    """

    def __init__(self, stream: Any, *, disable: bool = False, log_interval: float = 10.0) -> None:
        if not log_interval >= 0:
            raise ValueError(f"log_interval must be >= 0 seconds; got {log_interval!r}")
        self.stream = stream
        self.disable = disable or stream is None
        self.log_interval = float(log_interval)
        self.terminal = False
        if not self.disable:
            try:
                self.terminal = bool(stream.isatty())
            except (AttributeError, OSError, ValueError):
                self.terminal = False
        self.done = 0
        self.total = 0
        self.started = time.time()  # tqdm's clock (``tqdm._time``) is time.time
        self.initial: int | None = None  # the count at the first update (a resumed run starts above 0)
        self.last_line = -float("inf")
        self.bar: tqdm | None = None
        self.finished = False

    @staticmethod
    def postfix(best: float | None, failures: int) -> str:
        return f"best {'-' if best is None else f'{best:.6e}'}, failures {failures}"

    def __call__(self, done: int, total: int, best: float | None, failures: int) -> None:
        if self.initial is None:
            self.initial = max(done - 1, 0)
        self.done, self.total = done, total
        last = done >= total
        if self.disable or self.finished:
            self.finished = self.finished or last
            return
        if self.terminal:
            self._draw(done, total, best, failures, last)
        else:
            self._log(done, total, best, failures, last)
        self.finished = last

    def _draw(self, done: int, total: int, best: float | None, failures: int, last: bool) -> None:
        first = self.bar is None
        if first:
            # Made at the first update (the total is known then), drawn from it on: no
            # "0/total" line at construction (``delay``), and elapsed time and rate
            # counted from when this ProgressBar was made, not from the first start's end.
            columns, rows = _terminal_size(self.stream)
            self.bar = _Bar(total=total, initial=self.initial, file=self.stream, unit="start",
                            ncols=columns, nrows=rows, leave=True, mininterval=0.1, delay=float("inf"))
            self.bar.delay = 0.0
            self.bar.start_t = self.bar.last_print_t = self.started
        self.bar.set_postfix_str(self.postfix(best, failures), refresh=False)
        if not self.bar.update(done - self.bar.n) and first:
            self.bar.refresh()
        if last:
            self.close()

    def _log(self, done: int, total: int, best: float | None, failures: int, last: bool) -> None:
        now = time.time()
        if not (last or now - self.last_line >= self.log_interval):
            return
        self.last_line = now
        line = tqdm.format_meter(done, total, now - self.started, prefix="multistart", unit="start", ascii=True,
                                 postfix=self.postfix(best, failures), initial=self.initial or 0)
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        """End the bar (on a terminal: its last state and a newline). Safe to call twice."""
        if self.bar is not None:
            bar, self.bar = self.bar, None
            bar.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - the stream may be gone at interpreter exit
            pass

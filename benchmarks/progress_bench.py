"""Cost of one progress update: the tqdm ProgressBar against the hand-written one it replaced.

Times ``bar(done, total, best, failures)`` (what the multistart calls after each
finished start) on four streams: a fake terminal and a log (both in-memory, so the
numbers are the bar's own cost, not the terminal's), for the old class (kept below,
verbatim) and for ``airspring.output.progress.ProgressBar``; and the new bar
disabled. Each case: ``--updates`` calls on one bar of that total, repeated
``--repeat`` times, median per call in microseconds. Run from the repository root:

    python benchmarks/progress_bench.py [--updates 2000] [--repeat 7]

A multistart start takes seconds (tens of milliseconds at the very least), so an
update costing tens of microseconds is far below one part in a thousand of a run.
"""

from __future__ import annotations

import argparse
import io
import statistics
import time
from typing import Any

from airspring.output.progress import ProgressBar


class OldProgressBar:
    """The hand-written bar of airspring/output/progress.py before tqdm (copied for this comparison)."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.clock = time.perf_counter()
        self.terminal = bool(getattr(stream, "isatty", lambda: False)())

    def __call__(self, done: int, total: int, best: float | None, failures: int) -> None:
        width = 24
        filled = int(width * done / max(total, 1))
        best_text = "-" if best is None else f"{best:.6e}"
        line = (
            f"[{'#' * filled}{'.' * (width - filled)}] {done}/{total} starts  best {best_text}  "
            f"failures {failures}  {time.perf_counter() - self.clock:.0f} s"
        )
        if self.terminal:
            self.stream.write("\r" + line + ("\n" if done == total else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def per_update(make: Any, updates: int, repeat: int) -> tuple[float, int]:
    """Median microseconds per call over ``repeat`` bars of ``updates`` calls; characters written by one bar."""
    times, written = [], 0
    for _ in range(repeat):
        bar, stream = make()
        start = time.perf_counter()
        for done in range(1, updates + 1):
            bar(done, updates, 1.0 / done, done // 10)
        times.append((time.perf_counter() - start) / updates * 1e6)
        written = len(stream.getvalue()) if stream is not None else 0
    return statistics.median(times), written


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=7)
    arguments = parser.parse_args()

    def pair(kind: type[io.StringIO], build: Any) -> Any:
        def make() -> tuple[Any, io.StringIO]:
            stream = kind()
            return build(stream), stream
        return make

    cases = [
        ("old, terminal", pair(Terminal, OldProgressBar)),
        ("tqdm, terminal", pair(Terminal, ProgressBar)),
        ("old, log", pair(io.StringIO, OldProgressBar)),
        ("tqdm, log (log_interval 10 s)", pair(io.StringIO, ProgressBar)),
        ("tqdm, log (log_interval 0: every update)", pair(io.StringIO, lambda s: ProgressBar(s, log_interval=0))),
        ("tqdm, disabled", lambda: (ProgressBar(None), None)),
    ]
    print(f"{arguments.updates} updates per bar, median of {arguments.repeat} bars")
    print(f"{'case':44s} {'us/update':>10s} {'chars written':>14s}")
    for name, make in cases:
        micro, written = per_update(make, arguments.updates, arguments.repeat)
        print(f"{name:44s} {micro:10.2f} {written:14d}")


if __name__ == "__main__":
    main()

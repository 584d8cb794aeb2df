"""``airspring report DIR``: write ``DIR/report.html`` again from a finished run's folder.

The page (:mod:`airspring.output.html`) is made from the folder's ``result.json``
and CSVs only, as the run made it. A folder without ``result.json`` is bad
input: one line naming the folder, exit 2 (:mod:`airspring.cli.guard`).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from airspring.cli.guard import EXIT_BAD_INPUT, Guard, guarded

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {' '.join(message.split())}\n")


def main(argv: Sequence[str] | None = None, *, prog: str = "airspring report") -> int:
    """Write ``report.html`` into each folder given; prints its path; returns the exit code."""
    parser = _Parser(prog=prog, description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, metavar="DIR", help="a finished run's output folder")
    parser.add_argument("--debug", action="store_true", help="on an error, show the traceback")
    arguments = parser.parse_args(argv)

    def body(guard: Guard) -> int:
        from airspring.output.html import write_report

        for folder in arguments.folders:
            print(write_report(folder), flush=True)
        return 0

    return guarded(prog, arguments.debug, body)

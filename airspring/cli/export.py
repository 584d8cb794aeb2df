"""Command line: ``python -m airspring.export [PROBLEM.toml] [--out DIR]`` (``airspring export``).

Writes the models, the GENSYS coefficient map, one-road simulators and the
identification as CasADi functions with their manifest (:func:`airspring.export.export`).
Exit codes: 0 written; 2 bad input; 1 an unexpected error. Every error ends as
one line on stderr (:mod:`airspring.cli.guard`); ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from airspring.cli.guard import Guard, guarded, output_folder
from airspring.export.files import IDENTIFICATION_HORIZON
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_SUCCESS

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"airspring.export: error: {' '.join(message.split())}\n")


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = _Parser(prog=prog, description="Write the models, the GENSYS coefficient map, one-road "
                     "simulators and the identification as CasADi functions, plus C code of the models.")
    parser.add_argument("problem", nargs="?", help="problem file (TOML); default: the article's case, problems/paper.toml")
    parser.add_argument("--out", type=Path, help="output folder (default: a new folder runs/export-<timestamp>/)")
    parser.add_argument("--identification-horizon", type=float, default=IDENTIFICATION_HORIZON, metavar="SECONDS",
                        help=f"horizon of the exported identification (default {IDENTIFICATION_HORIZON:g} s; 0: none)")
    parser.add_argument("--sample-step", type=float, metavar="SECONDS",
                        help="output step of the simulators (default: the problem's validation.sample_step)")
    parser.add_argument("--no-c", action="store_true", help="do not generate C code")
    parser.add_argument("--debug", action="store_true", help="on an error, show the traceback and what the libraries printed")
    return parser


def _default_folder() -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    folder, suffix = Path("runs") / f"export-{stamp}", 1
    while folder.exists():
        folder, suffix = Path("runs") / f"export-{stamp}-{suffix}", suffix + 1
    return folder


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m airspring.export") -> int:
    """Run the command line; returns the exit code."""
    arguments = _parser(prog).parse_args(argv)
    return guarded("airspring.export", arguments.debug, lambda guard: _main(arguments, guard))


def _main(arguments: argparse.Namespace, guard: Guard) -> int:
    import math

    from airspring.errors import ExportError
    from airspring.export.files import export
    from airspring.problem.loader import load_problem

    for option, value in (("--identification-horizon", arguments.identification_horizon),
                          ("--sample-step", arguments.sample_step)):
        if value is not None and not math.isfinite(value):
            raise ExportError(f"{option} must be a finite number of seconds; got {value}")
    problem = load_problem(arguments.problem)
    horizon = arguments.identification_horizon
    if not 0 <= horizon:
        raise ExportError(f"--identification-horizon must be a number of seconds >= 0 (0: none); got {horizon:g}")
    step = arguments.sample_step
    if step is not None and not 0 < step <= problem.horizon / 2:
        raise ExportError(f"--sample-step must be within (0, {problem.horizon / 2:g}] s (half the horizon); got {step:g}")
    folder = output_folder(arguments.out or _default_folder(), guard)
    guard.stage = "exporting"
    export(
        problem,
        folder,
        identification_horizon=horizon,
        sample_step=step,
        c_code=not arguments.no_c,
        printer=print,
    )
    return EXIT_SUCCESS


if __name__ == "__main__":
    sys.exit(main())

"""Command line: ``python -m airspring.identify [PROBLEM.toml] [options]``.

Without a problem file it runs the article's case (``problems/paper.toml``).
With ``--starts N`` it runs a multistart (N Latin-hypercube starts plus the
problem's guess) on a process pool or a Dask cluster and reports every distinct
optimum. Exit codes: 0 success; 1 Ipopt did not converge, the integrator did not
confirm the fit, or a requested equivalent design does not exist (outputs
marked as such); 2 bad input (one line on stderr); 130 interrupted (finished
starts are kept; ``--resume`` skips them).

This module parses the arguments, calls :func:`airspring.pipeline.run`, prints
and writes; the decisions (what to run, what counts as a failure, the exit
code) are the library's.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from airspring.errors import AirspringError

__all__ = ["main"]

from airspring.pipeline import EXIT_BAD_INPUT


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"airspring.identify: error: {message}\n")


def _whole(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}; got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be a whole number >= {minimum}; got {value}")
        return value

    return parse


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = _Parser(
        prog=prog,
        description="Identify the air-spring design whose quarter-car body response matches a target.",
    )
    parser.add_argument("problem", nargs="?", help="problem file (TOML); default: the article's case, problems/paper.toml")
    parser.add_argument("--out", type=Path, help="output folder (default: a new timestamped folder under runs/)")
    parser.add_argument("--quiet", action="store_true", help="print only the final table (no Ipopt lines, no progress bar)")
    group = parser.add_argument_group("multistart")
    group.add_argument("--starts", type=_whole(0), default=0,
                       help="Latin-hypercube starts besides the problem's guess (default 0: one run)")
    group.add_argument("--seed", type=_whole(0), default=0, help="seed of the Latin hypercube (default 0)")
    group.add_argument("--workers", type=_whole(1), default=os.cpu_count() or 1, help="processes (default: one per core)")
    group.add_argument("--scheduler", help="Dask scheduler address, or 'local' for a local Dask cluster (airspring[distributed])")
    group.add_argument("--resume", type=Path, help="folder of an interrupted multistart: its finished starts are skipped")
    group = parser.add_argument_group("answers beyond the fit")
    group.add_argument(
        "--equivalent",
        action="append",
        default=[],
        metavar="REQUEST",
        help="a design with the same response, best by: smallest_air_volume, shortest_pipe, static_load, "
        "or NAME=VALUE to hold a parameter (SI); repeatable",
    )
    group.add_argument(
        "--identifiability",
        action="store_true",
        help="sensitivity rank, correlations and free design combinations at the optimum (always with --starts)",
    )
    return parser


def _output_folder(requested: Path | None) -> Path:
    if requested is not None:
        folder = requested
    else:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        folder = Path("runs") / stamp
        suffix = 1
        while folder.exists():
            folder = Path("runs") / f"{stamp}-{suffix}"
            suffix += 1
    if folder.exists() and not folder.is_dir():
        raise AirspringError(f"--out {folder} exists and is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def _fail(message: str) -> int:
    print(f"airspring.identify: error: {message}".replace("\n", " "), file=sys.stderr)
    return EXIT_BAD_INPUT


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m airspring.identify") -> int:
    """Run the command line; returns the exit code."""
    arguments = _parser(prog).parse_args(argv)
    try:
        from airspring.analysis.equivalent import parse_request
        from airspring.problem.loader import load_problem

        requests = [parse_request(text) for text in arguments.equivalent]
        problem = load_problem(arguments.problem)
        if arguments.resume is not None and not arguments.resume.is_dir():
            raise AirspringError(f"--resume {arguments.resume}: no such folder")
        folder = _output_folder(arguments.out if arguments.out is not None or arguments.resume is None else arguments.resume)
    except AirspringError as error:
        return _fail(str(error))
    import json

    from airspring.output.progress import ProgressBar
    from airspring.output.text import equivalent_text, identifiability_text, multistart_text, summary_text
    from airspring.pipeline import RunOptions, run
    from airspring.storage import write_atomic

    say = (lambda line: None) if arguments.quiet else (lambda line: print(line, flush=True))
    say(f"airspring: {problem.title or problem.source} ({problem.source})")
    options = RunOptions(
        starts=arguments.starts,
        seed=arguments.seed,
        workers=arguments.workers,
        scheduler=arguments.scheduler,
        resume=arguments.resume,
        identifiability=arguments.identifiability,
        equivalent=requests,
    )
    if not options.multistart:
        say(f"{'stage':>10s} {'iter':>4s}  objective / inf_pr (Ipopt, one line per iteration)")
    try:
        report = run(problem, options, folder=folder, printer=say,
                     progress=None if arguments.quiet else ProgressBar(sys.stderr), write=True)
    except AirspringError as error:
        return _fail(str(error))
    if report.multistart is not None:
        write_atomic(folder / "multistart.json", json.dumps(report.multistart.to_dict(), indent=1) + "\n")
        print(multistart_text(report.multistart))
    if report.result is None:  # interrupted, or no refined optimum
        if report.interrupted:
            print(f"airspring.identify: interrupted; finished starts kept in {folder}; --resume {folder} skips them",
                  file=sys.stderr)
        else:
            print(f"airspring.identify: {report.failures[0]}", file=sys.stderr)
        return report.exit_code
    if report.identifiability is not None:
        print(identifiability_text(report.identifiability))
    for found, difference in report.equivalents:
        print(equivalent_text(found))
        if difference is not None:
            print("  largest body-displacement difference to the identified design: "
                  + ", ".join(f"{road} {gap:.1e} m" for road, gap in difference.items()))
    timing = report.timing
    print(summary_text(report.result, report.checks))
    print(f"timing: build {timing['build']:.1f} s, solve {timing['solve']:.1f} s, validate {timing['validate']:.1f} s")
    print(f"outputs: {folder}")
    for failure in report.failures:
        print(f"airspring.identify: {failure}", file=sys.stderr)
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())

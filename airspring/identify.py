"""Command line: ``python -m airspring.identify [PROBLEM.toml] [--out DIR] [--quiet]``.

Without a problem file it runs the article's case (``problems/paper.toml``).
Exit codes: 0 success; 1 Ipopt did not converge or the integrator did not
confirm the fit (outputs marked as such); 2 bad input (one line on stderr).
This module holds no logic of its own: it wires load -> identify -> validate
-> report.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path

from airspring.errors import AirspringError

__all__ = ["main"]

EXIT_SUCCESS, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"airspring.identify: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="python -m airspring.identify",
        description="Identify the air-spring design whose quarter-car body response matches a target.",
    )
    parser.add_argument("problem", nargs="?", help="problem file (TOML); default: the article's case, problems/paper.toml")
    parser.add_argument("--out", type=Path, help="output folder (default: a new timestamped folder under runs/)")
    parser.add_argument("--quiet", action="store_true", help="print only the final table")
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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    arguments = _parser().parse_args(argv)
    try:
        from airspring.problem_file import load_problem

        problem = load_problem(arguments.problem)
        folder = _output_folder(arguments.out)
    except AirspringError as error:
        message = str(error).replace("\n", " ")
        print(f"airspring.identify: error: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from airspring.identification import identify
    from airspring.plots import overview_figure, road_figure, save_figure
    from airspring.report import result_document, summary_text, validation_passed, write_result, write_road_csv
    from airspring.validation import validate_result

    say = (lambda line: None) if arguments.quiet else (lambda line: print(line, flush=True))
    say(f"airspring: {problem.title or problem.source} ({problem.source})")
    say(f"{'stage':>10s} {'iter':>4s}  objective / inf_pr (Ipopt, one line per iteration)")
    result = identify(problem, printer=say)
    clock = time.perf_counter()
    checks = validate_result(result)
    validate_seconds = time.perf_counter() - clock
    timing = {**result.timing, "validate": validate_seconds}
    passed, _ = validation_passed(result, checks)
    converged = result.success
    for check in checks:
        write_road_csv(folder / f"{check.name}.csv", result, check, converged=converged)
        save_figure(road_figure(check, converged=converged), folder / f"{check.name}.png")
    save_figure(overview_figure(checks, converged=converged), folder / "overview.png")
    write_result(folder / "result.json", result_document(result, checks, timing))
    print(summary_text(result, checks))
    print(
        f"timing: build {timing['build']:.1f} s, solve {timing['solve']:.1f} s, validate {timing['validate']:.1f} s"
    )
    print(f"outputs: {folder}")
    if not converged:
        print(f"airspring.identify: Ipopt did not converge ({result.status}); outputs are marked NOT CONVERGED", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    if not passed:
        print("airspring.identify: the integrator did not confirm the collocation fit (see above)", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_SUCCESS


if __name__ == "__main__":
    sys.exit(main())

"""Command line: ``python -m airspring.identify [PROBLEM.toml] [options]``.

Without a problem file it runs the article's case (``problems/paper.toml``).
With ``--starts N`` it runs a multistart (N Latin-hypercube starts plus the
problem's guess) on a process pool or a Dask cluster and reports every distinct
optimum; a full-car problem (``model = "full_car"``) takes ``--starts``,
``--resume`` and ``--identifiability`` too (:mod:`airspring.car.pipeline`).
Exit codes: 0 success; 1 Ipopt did not converge, the integrator did not
confirm the fit or could not simulate a road, or a requested equivalent design
does not exist (outputs written and marked as such); 2 bad input; 130
interrupted (finished starts are kept; ``--resume DIR`` alone resumes them).
Every error ends as one line on stderr (:mod:`airspring.cli.guard`);
``--debug`` shows the traceback and what the libraries printed.

``--resume DIR`` reads the interrupted run's settings (starts, seed, problem
file) from ``DIR/starts/settings.json``: a ``--starts``, ``--seed`` or problem
file that contradicts them is refused; ``--workers`` and ``--scheduler`` do
not change the result and are taken from the command line.

This module parses the arguments, calls :func:`airspring.pipeline.run`, prints
and writes; the decisions (what to run, what counts as a failure, the exit
code) are the library's.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from airspring.cli.guard import Guard, default_folder, guarded, output_folder
from airspring.errors import AirspringError

__all__ = ["main"]

from airspring.pipeline import EXIT_BAD_INPUT


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, as for any bad input
        self.exit(EXIT_BAD_INPUT, f"airspring.identify: error: {' '.join(message.split())}\n")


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
    parser.add_argument("problem", nargs="?", help="problem file (TOML); default: the article's case, problems/paper.toml "
                        "(with --resume: the problem the resumed run was started with)")
    parser.add_argument("--out", type=Path, help="output folder (default: a new timestamped folder under runs/; "
                        "with --resume: the resumed folder)")
    parser.add_argument("--quiet", action="store_true", help="print only the final table (no Ipopt lines, no progress bar)")
    parser.add_argument("--debug", action="store_true",
                        help="on an error, show the traceback and what the libraries printed on stderr")
    group = parser.add_argument_group("multistart")
    group.add_argument("--starts", type=_whole(0), default=None,
                       help="Latin-hypercube starts besides the problem's guess (default 0: one run; "
                       "with --resume: the resumed run's)")
    group.add_argument("--seed", type=_whole(0), default=None,
                       help="seed of the Latin hypercube (default 0; with --resume: the resumed run's)")
    group.add_argument("--workers", type=_whole(1), default=os.cpu_count() or 1, help="processes (default: one per core)")
    group.add_argument("--scheduler", help="Dask scheduler address, or 'local' for a local Dask cluster (airspring[distributed])")
    group.add_argument("--resume", type=Path, help="folder of an interrupted multistart: its settings are read from it "
                       "and its finished starts are skipped")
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
    group.add_argument(
        "--bound-costs",
        action="store_true",
        help="check what each active bound costs by re-solving with it moved 10 %% both ways "
        "(the first-order costs from the multipliers are always printed)",
    )
    return parser


def _resumed(arguments: argparse.Namespace) -> tuple[str | None, int, int]:
    """The problem file, starts and seed of the run: the command line's, or with ``--resume`` the stored ones."""
    starts = 0 if arguments.starts is None else arguments.starts
    seed = 0 if arguments.seed is None else arguments.seed
    problem = arguments.problem
    if arguments.resume is None:
        return problem, starts, seed
    from airspring.fit.multistart import read_settings

    folder = arguments.resume
    if not folder.is_dir():
        raise AirspringError(f"--resume {folder}: no such folder")
    stored = read_settings(folder)
    if stored is None:
        if arguments.starts is None:
            raise AirspringError(f"--resume {folder}: no multistart settings there (starts/settings.json or "
                                 "multistart.json); give the --starts and --seed the run was started with")
        return problem, starts, seed
    for option, given in (("--starts", arguments.starts), ("--seed", arguments.seed)):
        key = option[2:]
        if given is not None and given != stored[key]:
            raise AirspringError(f"{option} {given} contradicts the resumed run's {key} = {stored[key]} "
                                 f"({folder}/starts/settings.json); leave {option} out to resume it, or start a new "
                                 "run in another --out")
    if problem is None and stored.get("problem_file"):
        problem = stored["problem_file"]
        if not Path(problem).is_file():
            raise AirspringError(f"--resume {folder}: the problem file it was started with, {problem}, is gone; "
                                 "give the problem file on the command line")
    return problem, stored["starts"], stored["seed"]


def main(argv: Sequence[str] | None = None, *, prog: str = "python -m airspring.identify") -> int:
    """Run the command line; returns the exit code."""
    arguments = _parser(prog).parse_args(argv)
    return guarded("airspring.identify", arguments.debug, lambda guard: _main(arguments, guard))


#: Options of a quarter-car identification that a rig problem does not take.
_QUARTER_CAR_OPTIONS = ("starts", "resume", "identifiability", "bound_costs", "equivalent")
#: Of those, the ones a full-car problem does not take (it takes the multistart and --identifiability).
_NOT_FULL_CAR_OPTIONS = ("bound_costs", "equivalent")


def _other_kind(problem_file: str | None, arguments: argparse.Namespace):
    """``(runner, "full_car" or "rig")`` of a rig problem (a top-level ``[rig]`` table) or a full-car
    problem, or None for a quarter-car problem. Either refuses the quarter car's options it does not take."""
    if problem_file is None:
        return None
    from airspring.car.problem import is_full_car_problem
    from airspring.errors import ProblemError
    from airspring.problem.schema import load_toml
    from airspring.rig import is_rig_problem

    document = load_toml(problem_file, error=ProblemError)
    if is_rig_problem(document):
        from airspring.rig import run_rig_problem as runner
        kind, name, refused = "a rig problem", "rig", _QUARTER_CAR_OPTIONS
    elif is_full_car_problem(document):
        from airspring.car.pipeline import run_full_car_problem as runner
        kind, name, refused = "a full-car problem", "full_car", _NOT_FULL_CAR_OPTIONS
    else:
        return None
    given = [n for n in refused if getattr(arguments, n, None) not in (None, False, [], 0)]
    if given:
        raise ProblemError(f"{problem_file} is {kind}: the option(s) "
                           f"{', '.join('--' + n.replace('_', '-') for n in given)} apply to quarter-car problems only")
    return runner, name


def _full_car(runner, problem_file: str, starts: int, seed: int, arguments: argparse.Namespace, guard: Guard) -> int:
    """A full-car problem: one identification, or a multistart (``--starts``, ``--resume``), and
    ``--identifiability``, by :func:`airspring.car.pipeline.run_full_car_problem`."""
    from airspring.pipeline import RunOptions

    options = RunOptions(starts=starts, seed=seed, workers=arguments.workers, scheduler=arguments.scheduler,
                         resume=arguments.resume, identifiability=arguments.identifiability,
                         problem_file=str(Path(problem_file).resolve()))
    requested = arguments.out if arguments.out is not None else arguments.resume
    folder = output_folder(requested if requested is not None else default_folder(), guard)
    progress = None
    if options.multistart and not arguments.quiet:
        from airspring.output.progress import ProgressBar

        progress = ProgressBar(guard.stderr)
    guard.stage = "solving"
    return runner(problem_file, folder, quiet=arguments.quiet, options=options, progress=progress)


def _main(arguments: argparse.Namespace, guard: Guard) -> int:
    from airspring.analysis.equivalent import parse_request
    from airspring.pipeline import RunOptions, check_options
    from airspring.problem.loader import load_problem

    requests = [parse_request(text) for text in arguments.equivalent]
    problem_file, starts, seed = _resumed(arguments)
    other = _other_kind(problem_file, arguments)
    if other is not None:
        runner, name = other
        if name == "full_car":
            return _full_car(runner, problem_file, starts, seed, arguments, guard)
        requested = arguments.out if arguments.out is not None else default_folder()
        return runner(problem_file, output_folder(requested, guard), quiet=arguments.quiet)
    problem = load_problem(problem_file)
    options = RunOptions(
        starts=starts,
        seed=seed,
        workers=arguments.workers,
        scheduler=arguments.scheduler,
        resume=arguments.resume,
        identifiability=arguments.identifiability,
        bound_costs=arguments.bound_costs,
        equivalent=requests,
        problem_file=None if problem_file is None else str(Path(problem_file).resolve()),
    )
    check_options(problem, options)
    if arguments.resume is not None:
        from airspring.fit.multistart import check_resume

        check_resume(problem, arguments.resume, starts, seed)
    requested = arguments.out if arguments.out is not None else arguments.resume
    folder = output_folder(requested if requested is not None else default_folder(), guard)

    from airspring.analysis.bound_costs import bound_costs_text
    from airspring.output.text import equivalent_text, identifiability_text, multistart_text, summary_text
    from airspring.pipeline import run

    quiet = arguments.quiet
    say = (lambda line: None) if quiet else (lambda line: print(line, flush=True))
    say(f"airspring: {problem.title or problem.source} ({problem.source})")
    if not options.multistart:
        say(f"{'stage':>10s} {'iter':>4s}  objective / inf_pr (Ipopt, one line per iteration)")
    guard.stage = "solving"
    progress = None
    if options.multistart and not quiet:  # tqdm is imported only for a multistart's bar (0.04 s)
        from airspring.output.progress import ProgressBar

        progress = ProgressBar(guard.stderr)
    report = run(problem, options, folder=folder, printer=say, progress=progress, write=True)
    guard.stage = "reporting"
    if report.multistart is not None:
        print(multistart_text(report.multistart))
    if report.result is None:  # interrupted, or no refined optimum
        if report.interrupted:
            guard.say(f"interrupted; finished starts kept in {folder}; --resume {folder} skips them")
        else:
            guard.say(report.failures[0])
        return report.exit_code
    if report.identifiability is not None:
        print(identifiability_text(report.identifiability))
    for found, difference in report.equivalents:
        print(equivalent_text(found))
        if difference is not None:
            print("  largest body-displacement difference to the identified design: "
                  + ", ".join(f"{road} {gap:.1e} m" for road, gap in difference.items()))
    timing = report.timing
    print(summary_text(report.result, report.checks, report.uncertainty))
    if report.bound_costs is not None:
        print(bound_costs_text(report.bound_costs))
    print(f"timing: build {timing['build']:.1f} s, solve {timing['solve']:.1f} s, validate {timing['validate']:.1f} s")
    print(f"outputs: {folder}")
    if report.failures:
        guard.say("; ".join(report.failures) + f" (the fit is written to {folder})")
    return report.exit_code


if __name__ == "__main__":
    sys.exit(main())

"""``airspring identify problems/full_car.toml``: fit, check by CVODES, report, as a library call.

:func:`run_full_car_problem` loads a full-car problem, identifies the front
and rear air springs (:func:`airspring.car.identification.identify_full_car`),
re-simulates both cars by CVODES at the design on the exact roads
(:func:`airspring.car.simulate.simulate_full_car`), writes ``result.json``
and the figures, prints a summary, and returns the exit code of
:mod:`airspring.pipeline` (:data:`~airspring.pipeline.EXIT_SUCCESS`,
:data:`~airspring.pipeline.EXIT_NOT_CONVERGED` when Ipopt did not converge or
CVODES does not confirm the fit, :data:`~airspring.pipeline.EXIT_BAD_INPUT`).

The check is :func:`airspring.car.validation.validate_full_car`'s. With
``--starts N`` (:class:`~airspring.pipeline.RunOptions`) the identification is
the one multistart engine's (:mod:`airspring.fit.multistart` with the full
car's kind, :mod:`airspring.car.multistart`): its best refined optimum is what
CVODES checks, the run's summary is ``result.json``'s ``multistart`` and
``multistart.json``; an interrupted multistart writes only its starts and
``multistart.json`` and returns :data:`~airspring.pipeline.EXIT_INTERRUPTED`.
With ``--identifiability`` (and always with a multistart, as the quarter
car's) ``result.json``'s ``identifiability`` is
:func:`airspring.car.identifiability.full_car_identifiability`'s report.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from airspring.car.identification import identify_full_car
from airspring.car.kinematics import check_small_angles
from airspring.car.problem import load_full_car_problem
from airspring.car.report import full_car_document, summary_lines, write_full_car_outputs
from airspring.car.validation import validate_full_car, validation_reasons
from airspring.errors import AirspringError, ProblemError
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NOT_CONVERGED, EXIT_SUCCESS, RunOptions
from airspring.storage import dumps_strict, write_atomic

__all__ = ["run_full_car_problem"]


def run_full_car_problem(path: str | Path, out_dir: str | Path, *, quiet: bool = False,
                         printer: Callable[[str], None] = print, seed: Any = None,
                         options: RunOptions | None = None,
                         progress: Callable[[int, int, float | None, int], None] | None = None) -> int:
    """Identify, check by CVODES, write ``result.json`` and figures into ``out_dir``, print a summary.

    Returns an exit code of :mod:`airspring.pipeline` (module notes). A problem
    file that cannot be read or is invalid prints its error and returns
    :data:`EXIT_BAD_INPUT`; nothing is written then. So does a problem the identification
    refuses before solving (a :class:`ProblemError`: e.g. ``kinematics = "small_angle"`` on
    roads that roll the car beyond the small-angle range). ``options`` (the quarter
    car's :class:`~airspring.pipeline.RunOptions`) asks for a multistart
    (``starts``, ``seed``, ``workers``, ``scheduler``, ``resume``: the one engine of
    :mod:`airspring.fit.multistart`, its starts kept in ``out_dir/starts/`` and its
    summary in ``out_dir/multistart.json``; the answer is the best refined optimum,
    an interrupted run returns :data:`EXIT_INTERRUPTED`) and for the identifiability
    report (``identifiability``, :mod:`airspring.car.identifiability`); ``progress``
    receives the multistart's progress.
    """
    options = RunOptions() if options is None else options
    try:
        problem = load_full_car_problem(path)
        if options.multistart:
            _check_multistart(problem, options)
    except AirspringError as error:
        printer(f"error: {error}")
        return EXIT_BAD_INPUT
    out = Path(out_dir)
    run = None
    try:
        if options.multistart:
            check_small_angles(problem)  # refused once here, not in every start
            run = _multistart(problem, options, out, progress, printer)
            if run.interrupted:
                printer(f"interrupted; finished starts kept in {out}; --resume {out} skips them")
                return EXIT_INTERRUPTED
            result = run.best
            if result is None:
                printer("FAILED: no refined optimum converged; see multistart.json")
                return EXIT_NOT_CONVERGED
        else:
            result = identify_full_car(problem, seed, printer=None if quiet else printer)
    except ProblemError as error:
        printer(f"error: {' '.join(str(error).split())}")
        return EXIT_BAD_INPUT
    except AirspringError as error:
        printer(f"error: {problem.source}: the full-car identification could not be built or solved: {error}")
        return EXIT_NOT_CONVERGED
    tick = time.perf_counter()
    checks, failures = (), []
    if result.success:
        try:
            checks = validate_full_car(result)
        except AirspringError as error:
            failures.append(f"the integrator's check failed: {' '.join(str(error).split())}")
        failures += validation_reasons(result, checks)
    else:
        failures.append(f"Ipopt did not converge ({result.status}); outputs are marked NOT CONVERGED")
    timing = {**result.timing, "validate": time.perf_counter() - tick}
    document = full_car_document(result, checks, timing, failures)
    if run is not None:
        document["multistart"] = {k: v for k, v in run.to_dict().items() if k != "outcomes"}
    if (options.identifiability or run is not None) and result.success:
        failures += _identifiability(result, document)
    failures += write_full_car_outputs(out, result, checks, document)
    document["failures"] = failures
    for line in summary_lines(result, checks, document):
        printer(line)
    return EXIT_SUCCESS if not failures else EXIT_NOT_CONVERGED


def _check_multistart(problem: Any, options: RunOptions) -> None:
    """Refuse, before any solve, an unreachable scheduler and a resume of another run."""
    from airspring.fit.multistart import check_resume
    from airspring.fit.workers import check_scheduler

    if options.scheduler is not None:
        check_scheduler(options.scheduler)
    if options.resume is not None:
        check_resume(problem, options.resume, options.starts, options.seed)


def _multistart(problem: Any, options: RunOptions, out: Path, progress: Any, printer: Callable[[str], None]) -> Any:
    """The multistart of :mod:`airspring.fit.multistart`; ``multistart.json`` written, its table printed."""
    from airspring.fit.multistart import multistart
    from airspring.output.text import multistart_text

    run = multistart(problem, starts=options.starts, seed=options.seed, workers=options.workers,
                     scheduler=options.scheduler, folder=out, resume=options.resume, progress=progress,
                     problem_file=options.problem_file)
    write_atomic(out / "multistart.json", dumps_strict(run.to_dict()))
    for line in multistart_text(run).splitlines():
        printer(line)
    return run


def _identifiability(result: Any, document: dict[str, Any]) -> list[str]:
    """The identifiability report into ``document``; what failed, one sentence (the fit is kept either way)."""
    from airspring.car.identifiability import full_car_identifiability

    try:
        report = full_car_identifiability(result)
    except Exception as error:  # an analysis after the fit never costs the fit
        text = " ".join(str(error).split())
        return [f"identifiability failed: {type(error).__name__}: {text}"]
    document["identifiability"] = report.to_dict()
    return []

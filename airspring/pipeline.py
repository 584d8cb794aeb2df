"""The whole job of ``airspring identify``: fit, check, analyse, decide, as a library call.

:func:`run` takes a problem and :class:`RunOptions` and returns a
:class:`RunReport`: the identification (one start or a multistart), the
integrator's check, the identifiability report and the equivalent designs
asked for, the ``result.json`` document, and the exit code the command line
returns. The command line (:mod:`airspring.cli.identify`) only parses, prints
and writes; every decision is here, so a script gets the same answer.

Exit codes: :data:`EXIT_SUCCESS` (0); :data:`EXIT_NOT_CONVERGED` (1: Ipopt did
not converge, the integrator did not confirm the fit, or a requested
equivalent design does not exist); :data:`EXIT_BAD_INPUT` (2); and
:data:`EXIT_INTERRUPTED` (130: a multistart stopped by Ctrl-C or SIGTERM).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the heavy modules are imported when a run starts, not with the command line
    from airspring.analysis.validation import RoadValidation
    from airspring.fit.identification import IdentificationResult
    from airspring.problem.problem import Problem

__all__ = [
    "RunOptions",
    "RunReport",
    "run",
    "EXIT_SUCCESS",
    "EXIT_NOT_CONVERGED",
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
]

EXIT_SUCCESS, EXIT_NOT_CONVERGED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


@dataclass(frozen=True)
class RunOptions:
    """What to do beyond the fit.

    Attributes
    ----------
    starts, seed, workers, scheduler, resume :
        Multistart: Latin-hypercube starts besides the problem's guess (0: one
        run), their seed, local processes, a Dask scheduler address (or
        ``"local"``), a folder of an interrupted run to resume.
    identifiability : bool
        Compute the identifiability report (always done with a multistart).
    equivalent : sequence of (criterion, value)
        Equivalent-design requests, as :func:`airspring.analysis.equivalent.parse_request` gives them.
    """

    starts: int = 0
    seed: int = 0
    workers: int = 1
    scheduler: str | None = None
    resume: Path | None = None
    identifiability: bool = False
    equivalent: Sequence[tuple[str, Any]] = ()

    @property
    def multistart(self) -> bool:
        return self.starts > 0 or self.resume is not None


@dataclass
class RunReport:
    """Everything a run found (:func:`run`)."""

    result: IdentificationResult | None
    checks: tuple[RoadValidation, ...] = ()
    timing: dict[str, float] = field(default_factory=dict)
    multistart: Any = None
    identifiability: Any = None
    equivalents: list[tuple[Any, dict[str, float] | None]] = field(default_factory=list)
    document: dict[str, Any] = field(default_factory=dict)

    @property
    def interrupted(self) -> bool:
        return bool(self.multistart is not None and self.multistart.interrupted)

    @property
    def validated(self) -> bool:
        """Whether the integrator confirms the collocation fit."""
        from airspring.analysis.validation import validation_passed

        return self.result is not None and validation_passed(self.result, self.checks)[0]

    @property
    def failures(self) -> list[str]:
        """Why the run is not a success, one sentence each (empty when it is)."""
        if self.interrupted:
            return ["interrupted"]
        if self.result is None:
            return ["no refined optimum converged; see multistart.json"]
        if not self.result.success:
            return [f"Ipopt did not converge ({self.result.status}); outputs are marked NOT CONVERGED"]
        if not self.validated:
            return ["the integrator did not confirm the collocation fit (see above)"]
        return [f"no equivalent design for {found.criterion}: {found.message}" for found, _ in self.equivalents
                if not found.success]

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return EXIT_INTERRUPTED
        return EXIT_NOT_CONVERGED if self.failures else EXIT_SUCCESS


def helper_process() -> Any:
    """A one-process pool for the work a single run can do on the second core, or None.

    Forked, so it starts in milliseconds with what this process has imported;
    where fork is not the platform's way (Windows, macOS) the run stays in one
    process.
    """
    import concurrent.futures
    import multiprocessing
    import sys

    if not sys.platform.startswith("linux"):
        return None
    return concurrent.futures.ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork"))


def _warm_up() -> None:
    """Import the figure code in the helper process while the main one solves."""
    import airspring.output.plots  # noqa: F401


def run(
    problem: Problem,
    options: RunOptions | None = None,
    *,
    folder: Path | None = None,
    printer: Callable[[str], None] | None = None,
    progress: Callable[[int, int, float | None, int], None] | None = None,
    write: bool = False,
) -> RunReport:
    """Identify, check by the integrator, analyse, build the ``result.json`` document.

    A single start uses both cores: while Ipopt solves (one core), a helper
    process simulates the passive car for the integrator check and loads the
    figure code; then the air car's check simulations are shared between the
    two, and with ``write`` the figures are drawn there while the CSVs are
    written here.

    Parameters
    ----------
    problem : Problem
    options : RunOptions
    folder : Path, optional
        Where a multistart keeps its finished starts (``starts/``), and where
        ``write`` writes the outputs.
    printer : callable, optional
        Receives Ipopt's progress, one line per iteration (one start only).
    progress : callable, optional
        Receives a multistart's progress (done, total, best objective, failures).
    write : bool
        Write the outputs (CSVs, figures, ``result.json`` last) into ``folder``.
    """
    options = RunOptions() if options is None else options
    helper = None if options.multistart else helper_process()
    try:
        report = _run(problem, options, folder, printer, progress, helper)
        if write and report.result is not None:
            from airspring.output.files import write_outputs

            write_outputs(folder, report.result, report.checks, report.document, executor=helper)
        return report
    finally:
        if helper is not None:
            helper.shutdown(wait=False, cancel_futures=True)


def _run(problem: Problem, options: RunOptions, folder: Path | None, printer: Callable[[str], None] | None,
         progress: Callable[[int, int, float | None, int], None] | None, helper: Any) -> RunReport:
    from airspring.analysis.validation import reference_simulations, validate_result
    from airspring.fit.identification import identify
    from airspring.output.document import result_document

    references = helper.submit(reference_simulations, problem) if helper is not None else None
    if helper is not None:
        helper.submit(_warm_up)
    report = RunReport(result=None)
    if options.multistart:
        from airspring.fit.multistart import multistart

        report.multistart = multistart(
            problem,
            starts=options.starts,
            seed=options.seed,
            workers=options.workers,
            scheduler=options.scheduler,
            folder=folder,
            resume=options.resume,
            progress=progress,
        )
        if report.interrupted or report.multistart.best is None:
            return report
        report.result = report.multistart.best
    else:
        report.result = identify(problem, printer=printer)
    result = report.result
    clock = time.perf_counter()
    report.checks = validate_result(result, references=None if references is None else references.result(),
                                    executor=helper)
    report.timing = {**result.timing, "validate": time.perf_counter() - clock}
    report.document = result_document(result, report.checks, report.timing)
    if result.success and (options.identifiability or report.multistart is not None):
        from airspring.analysis.identifiability import identifiability_report

        report.identifiability = identifiability_report(result)
        report.document["identifiability_report"] = report.identifiability.to_dict()
    if result.success and options.equivalent:
        from airspring.analysis.equivalent import equivalent_designs, response_check

        report.document["equivalent"] = []
        for criterion, value in options.equivalent:
            found = equivalent_designs(result.coefficients, problem, criterion=criterion, value=value, start=result.design)
            entry = found.to_dict()
            difference = response_check(result, found) if found.success else None
            if difference is not None:
                entry["response_difference"] = difference
            report.equivalents.append((found, difference))
            report.document["equivalent"].append(entry)
    if report.multistart is not None:
        report.document["multistart"] = {k: v for k, v in report.multistart.to_dict().items() if k != "outcomes"}
    return report

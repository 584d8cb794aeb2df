"""``airspring identify problems/full_car.toml``: fit, check by CVODES, report, as a library call.

:func:`run_full_car_problem` loads a full-car problem, identifies the front
and rear air springs (:func:`airspring.car.identification.identify_full_car`),
re-simulates both cars by CVODES at the design on the exact roads
(:func:`airspring.car.simulate.simulate_full_car`), writes ``result.json``
and the figures, prints a summary, and returns the exit code of
:mod:`airspring.pipeline` (:data:`~airspring.pipeline.EXIT_SUCCESS`,
:data:`~airspring.pipeline.EXIT_NOT_CONVERGED` when Ipopt did not converge or
CVODES does not confirm the fit, :data:`~airspring.pipeline.EXIT_BAD_INPUT`).

The check is :func:`airspring.car.validation.validate_full_car`'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from airspring.car.identification import identify_full_car
from airspring.car.problem import load_full_car_problem
from airspring.car.report import full_car_document, summary_lines, write_full_car_outputs
from airspring.car.validation import validate_full_car, validation_reasons
from airspring.errors import AirspringError, ProblemError
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_SUCCESS

__all__ = ["run_full_car_problem"]


def run_full_car_problem(path: str | Path, out_dir: str | Path, *, quiet: bool = False,
                         printer: Callable[[str], None] = print, seed: Any = None) -> int:
    """Identify, check by CVODES, write ``result.json`` and figures into ``out_dir``, print a summary.

    Returns an exit code of :mod:`airspring.pipeline` (module notes). A problem
    file that cannot be read or is invalid prints its error and returns
    :data:`EXIT_BAD_INPUT`; nothing is written then. So does a problem the identification
    refuses before solving (a :class:`ProblemError`: e.g. ``kinematics = "small_angle"`` on
    roads that roll the car beyond the small-angle range).
    """
    try:
        problem = load_full_car_problem(path)
    except AirspringError as error:
        printer(f"error: {error}")
        return EXIT_BAD_INPUT
    out = Path(out_dir)
    try:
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
    failures += write_full_car_outputs(out, result, checks, document)
    document["failures"] = failures
    for line in summary_lines(result, checks, document):
        printer(line)
    return EXIT_SUCCESS if not failures else EXIT_NOT_CONVERGED

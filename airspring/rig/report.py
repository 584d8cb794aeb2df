"""A rig problem from file to folder: fit, uncertainty, dynamic stiffness, loops, ``result.json``.

:func:`run_rig_problem` is what ``airspring identify`` calls for a TOML with a
``[rig]`` table. It writes into ``out_dir``:

- ``result.json`` (strict JSON, :mod:`airspring.storage`): convergence, the
  design and the four GENSYS coefficients, the force RMS error per record,
  the uncertainty (:mod:`airspring.rig.analysis`), the dynamic stiffness of the
  sinusoidal records, and what the rig cannot identify;
- ``loop_<record>.png``: the hysteresis loop, force against deflection,
  measured and fitted.

Exit codes are :mod:`airspring.pipeline`'s: 0 success, 2 bad input,
``EXIT_NOT_CONVERGED`` when Ipopt did not converge (the result is then
written, marked ``"success": false`` (and ``"converged"``), without intervals).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from airspring.errors import AirspringError
from airspring.output.files import write_report_page
from airspring.physics.rig import build_rig_model
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.gensys import Gensys
from airspring.pipeline import EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_SUCCESS
from airspring.rig.analysis import rig_uncertainty
from airspring.rig.fit import RigSolution, RigTranscription, fitted_forces
from airspring.rig.loops import finish_loop, loop_axes
from airspring.rig.problem import RigProblem, load_rig_problem
from airspring.rig.stiffness import fit_closed_form, fit_measured_stiffness, model_stiffness, record_stiffness, stiffness_entry
from airspring.storage import dumps_strict, write_atomic

__all__ = ["run_rig_problem", "fit_rig_problem", "loop_figure", "rig_document"]


def loop_figure(record: Any, fitted: np.ndarray, *, converged: bool = True) -> Figure:
    """The hysteresis loop of one record: measured and fitted force against the deflection."""
    figure, axes = loop_axes(record)
    axes.plot(record.deflection * 1e3, fitted, color="tab:red", linewidth=1.0, label="fitted")
    rms = float(np.sqrt(np.mean((fitted - record.force) ** 2)))
    state = "" if converged else "  [NOT CONVERGED]"
    return finish_loop(figure, axes, f"{record.name}: force RMS error {rms:.3g} N{state}")


def fit_rig_problem(problem: RigProblem) -> tuple[RigTranscription, RigSolution]:
    """Build and solve a rig problem's collocated fit (unchecked: look at ``solution.success``)."""
    transcription = RigTranscription(problem.records, problem.constants, problem.design, problem.settings)
    return transcription, transcription.solve()


def _stiffness(problem: RigProblem, transcription: RigTranscription, solution: RigSolution) -> dict[str, Any]:

    sinusoidal = [r for r in problem.records if r.frequency is not None]
    if not sinusoidal or not problem.settings.dynamic_stiffness:
        return {}
    exact = build_rig_model(transcription.spring, smoothing="exact")
    measured = {}
    for record in sinusoidal:
        amplitude = float(np.ptp(record.deflection) / 2)
        k_model = model_stiffness(exact, solution.parameters, amplitude, record.frequency)
        measured[record.name] = {"frequency": record.frequency, "amplitude": amplitude,
                                 **stiffness_entry(record_stiffness(record), k_model)}
    result: dict[str, Any] = {
        "method": "first harmonics F_1 / D_1 over the last whole periods; the model's by CVODES at each record's "
                  "stroke and frequency, from the collocated fit",
        "collocated_fit": measured,
    }
    if isinstance(transcription.spring, Gensys) and transcription.spring.beta == 1:
        closed = fit_closed_form(problem.records, problem.constants, problem.design, start=solution.design)
        result["stiffness_fit"] = {**closed, "method": "GENSYS beta = 1 closed form K(jw) (model.md section 6), "
                                   "fitted to the records' F_1 / D_1 by Ipopt over the scaled design"}
    else:
        measured_fit = fit_measured_stiffness(problem.records, problem.constants, problem.design,
                                              air_spring=transcription.spring, start=solution.design,
                                              eps=problem.settings.eps)
        result["stiffness_fit"] = {**measured_fit, "method": "K measured on the model's periodic response (one "
                                   "collocated period per record), fitted to the records' F_1 / D_1 by Ipopt"}
    return result


def rig_document(problem: RigProblem, transcription: RigTranscription, solution: RigSolution,
                 analysis: Any | None, stiffness: dict[str, Any], failures: list[str]) -> dict[str, Any]:
    """The ``result.json`` document of a rig fit."""
    records = {}
    for record, fitted in zip(problem.records, fitted_forces(solution)):
        error = fitted - record.force
        records[record.name] = {
            "source": record.source,
            "samples": record.samples,
            "duration": record.duration,
            "force_rms_error": float(np.sqrt(np.mean(error**2))),
            "force_rms": float(np.sqrt(np.mean(record.force**2))),
            "largest_force_error": float(np.max(np.abs(error))),
            "deflection_curve": record.curve.method,
            "frequency": record.frequency,
        }
    settings = problem.settings
    return {
        "kind": "rig identification",
        "source": problem.source,
        "title": problem.title,
        "air_spring": settings.air_spring,
        "success": solution.success,  # the name every result.json of airspring uses
        "converged": solution.success,
        "status": solution.status,
        "iterations": solution.nit,
        "solve_time": solution.timing["solve"],
        "objective": solution.fun,
        "design": solution.design,
        "design_at_bounds": solution.at_bounds,
        "coefficients": {n: solution.coefficients[n] for n in transcription.spring.response_coefficients},
        "records": records,
        "mesh": {"scheme": settings.scheme, "degree": settings.degree,
                 "intervals_per_second": settings.intervals_per_second, "eps": settings.eps},
        "identifiability": _identifiability_text(transcription.spring),
        "uncertainty": analysis.as_dict() if analysis is not None else None,
        "dynamic_stiffness": stiffness,
        "failures": failures,
        "target": None if problem.target is None else problem.target.to_dict(),
        "constants": dict(problem.constants),
    }


def _identifiability_text(spring: AirSpring) -> str:
    if spring.reduced:
        return (f"the {spring.name} force depends on the design only through ({', '.join(spring.parameters)}): a rig "
                f"determines at most these {len(spring.parameters)}; the design is one of a family of "
                f"{len(spring.design_parameters) - len(spring.parameters)} parameters (uncertainty.design_free_directions)")
    return (f"the {spring.name} force sees the design itself (its parameters are its design; docs/model.md): the rank "
            "of the design's sensitivity is in uncertainty.design.rank")


def run_rig_problem(path: str | Path, out_dir: str | Path, *, quiet: bool = False,
                    printer: Callable[[str], None] = print) -> int:
    """Fit a rig problem and write its report into ``out_dir`` (module notes); returns the exit code."""
    from airspring.output.plots import save_figure

    say = (lambda text: None) if quiet else printer
    try:
        problem = load_rig_problem(path)
        folder = Path(out_dir)
        folder.mkdir(parents=True, exist_ok=True)
    except AirspringError as error:
        printer(f"error: {error}")
        return EXIT_BAD_INPUT
    except OSError as error:
        printer(f"error: cannot write into {out_dir}: {error}")
        return EXIT_BAD_INPUT
    if problem.compare:
        from airspring.rig.comparison_report import run_comparison  # the comparison's module, only when asked

        return run_comparison(problem, folder, say=say, printer=printer)
    say(f"rig fit of {problem.source}: {len(problem.records)} record(s), {problem.settings.air_spring} model")
    try:
        transcription, solution = fit_rig_problem(problem)
    except AirspringError as error:
        printer(f"error: {error}")
        return EXIT_BAD_INPUT
    say(f"Ipopt: {solution.status} after {solution.nit} iterations, {solution.timing['solve']:.2f} s")
    failures: list[str] = []
    analysis, stiffness = None, {}
    if solution.success:
        for part, compute in (("uncertainty", lambda: rig_uncertainty(transcription, solution)),
                              ("dynamic stiffness", lambda: _stiffness(problem, transcription, solution))):
            try:
                value = compute()
            except (AirspringError, RuntimeError, np.linalg.LinAlgError) as error:
                failures.append(f"{part}: {error}")
                continue
            if part == "uncertainty":
                analysis = value
            else:
                stiffness = value
    document = rig_document(problem, transcription, solution, analysis, stiffness, failures)
    write_atomic(folder / "result.json", dumps_strict(document))
    for record, fitted in zip(problem.records, fitted_forces(solution)):
        save_figure(loop_figure(record, fitted, converged=solution.success), folder / f"loop_{record.name}.png")
    failures += write_report_page(folder, document)  # report.html: the tables and the loops
    for name, entry in document["records"].items():
        say(f"  {name}: force RMS error {entry['force_rms_error']:.4g} N of RMS {entry['force_rms']:.4g} N")
    if analysis is not None:
        for name, interval in analysis.coefficient_intervals().items():
            value = solution.coefficients[name]
            shown = "not determined" if interval is None else f"[{interval[0]:.6g}, {interval[1]:.6g}]"
            say(f"  {name} = {value:.6g}, {100 * problem.settings.confidence:g} % interval {shown}")
        say(f"  design: {', '.join(f'{n} = {solution.design[n]:.4g}' for n in transcription.design_names)}; "
            f"{len(analysis.free_directions)} free direction(s) the rig cannot see")
    for failure in failures:
        printer(f"warning: {failure}")
    say(f"wrote {folder / 'result.json'}")
    if not solution.success:
        printer(f"error: the rig fit did not converge (Ipopt status {solution.status}); result.json is marked "
                "converged: false")
        return EXIT_NOT_CONVERGED
    return EXIT_SUCCESS if not failures else EXIT_NOT_CONVERGED

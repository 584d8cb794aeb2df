"""What a run prints: the summary table, the multistart's optima, identifiability and equivalent designs.

The prose lives here, apart from the numbers: the analysis modules compute, these
functions say it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from airspring.analysis.equivalent import EquivalentDesign
from airspring.analysis.identifiability import IdentifiabilityReport
from airspring.analysis.validation import RoadValidation, validation_passed
from airspring.fit.identification import IdentificationResult
from airspring.registry import DESIGN_PARAMETERS, RESPONSE_COEFFICIENTS, symbol, unit

__all__ = [
    "FOUR_COEFFICIENTS_NOTE",
    "POLYTROPIC_NOTE",
    "identifiability_note",
    "summary_text",
    "multistart_text",
    "identifiability_text",
    "equivalent_text",
]

_SHORT = {n: symbol(n) for n in DESIGN_PARAMETERS}

FOUR_COEFFICIENTS_NOTE = (
    "The response depends on the six design parameters only through the four coefficients "
    "(C_z1, C_z2, M, b_z): designs with the same four fit exactly as well (a two-parameter family; "
    "docs/model.md, section 2). Whether other members lie inside the box depends on the active bounds: "
    "--identifiability says, --equivalent finds them."
)
POLYTROPIC_NOTE = (
    "Identified with the polytropic model: its response sees the design through five combinations "
    "(h_b, V_r / A_e, p_i A_e, l_s A_e / A_s, K_tot (A_e / A_s)^beta), one more than GENSYS's four "
    "coefficients, so one design direction is left free (docs/model.md, section 8; the bag height shows "
    "only at large strokes). The GENSYS coefficients above are those of the design, for comparison."
)


def identifiability_note(model: str) -> str:
    """What the response can see of the design, for the model that was identified."""
    return POLYTROPIC_NOTE if model == "polytropic" else FOUR_COEFFICIENTS_NOTE



def multistart_text(run: Any) -> str:
    """The distinct optima of a multistart run, best first, and its failures."""
    lines = [
        f"multistart: {len(run.outcomes)} starts ({run.settings['starts']} Latin hypercube, seed {run.settings['seed']}, "
        f"plus the problem's guess) in {run.seconds:.0f} s; {len(run.failures)} failed"
        + ("; INTERRUPTED" if run.interrupted else "")
    ]
    for failure in run.failures:
        lines.append(f"  start {failure.index:3d} failed: {failure.status}")
    lines.append(f"  exploring starts reached {len(run.exploration_optima)} distinct optima (first seconds, coarse mesh)")
    if run.optima:
        lines.append(f"  distinct optima of the full problem (refined): {len(run.optima)}")
        lines.append(f"  {'objective':>14s} {'starts':>6s} {'C_z1':>10s} {'C_z2':>10s} {'M':>9s} {'b_z':>10s}")
        for optimum in run.optima:
            c = optimum.coefficients
            lines.append(
                f"  {optimum.objective:14.6e} {optimum.count:6d} {c['C_z1']:10.5g} {c['C_z2']:10.5g} {c['M']:9.4g} {c['b_z']:10.5g}"
            )
    return "\n".join(lines)


def _number(value: float, unit: str) -> str:
    return f"{value:.5g} {unit}".strip()


def _physics_lines(result: IdentificationResult, checks: Sequence[RoadValidation]) -> list[str]:
    """Static load, both air-spring models and the ride metrics, as an engineer reads them."""
    from airspring.physics.gensys import static_load

    problem = result.problem
    load = static_load(result.design, problem.constants, float(problem.passive_parameters["sprung_mass"]))
    verdict = ("carries the corner" if abs(load["ratio"] - 1) < 1e-3 else
               "would lift the corner" if load["ratio"] > 1 else "cannot carry the corner")
    lines = [f"Static load: at rest the design pushes (p_i - p_atm) A_e = {load['carried_force']:.0f} N against the "
             f"corner's weight m_s g = {load['corner_weight']:.0f} N (ratio {load['ratio']:.2f}): it {verdict}."]
    done = [c for c in checks if c.failure is None and c.resimulated and c.ride]
    if not done:
        return lines + [""]
    other = next(m for m in ("gensys", "polytropic") if m != problem.air_spring_model)
    lines.append(f"Identified with {problem.air_spring_model}; the same design re-simulated by the {other} model, and the "
                 "ride (ISO 2631-1 W_k weighted RMS body acceleration a_w, RMS suspension travel, RMS dynamic tyre "
                 "load over the static):")
    lines.append(f"{'road':10s} {'gensys':>8s} {'polytr.':>8s} {'min V_b':>8s} | {'a_w passive':>11s} {'air':>6s} | "
                 f"{'travel passive':>14s} {'air':>7s} | {'tyre passive':>12s} {'air':>5s}")
    for c in done:
        gensys, poly = c.resimulated.get("gensys", {}), c.resimulated.get("polytropic", {})
        passive, air = c.ride.get("passive"), c.ride["air"]

        def value(entry: dict | None, key: str, width: int, digits: int, factor: float = 1.0) -> str:
            number = entry.get(key) if entry else None
            return f"{number * factor:{width}.{digits}f}" if number is not None else f"{'-':>{width}s}"

        lines.append(
            f"{c.name:10s} {value(gensys, 'nrmse', 8, 4)} {value(poly, 'nrmse', 8, 4)} "
            f"{value(poly, 'min_bag_volume_ratio', 8, 3)} | {value(passive, 'weighted_rms_acceleration', 11, 3)} "
            f"{value(air, 'weighted_rms_acceleration', 6, 3)} | {value(passive, 'rms_suspension_travel', 12, 1, 1e3)}mm "
            f"{value(air, 'rms_suspension_travel', 5, 1, 1e3)}mm | {value(passive, 'rms_dynamic_tyre_load_ratio', 12, 3)} "
            f"{value(air, 'rms_dynamic_tyre_load_ratio', 5, 3)}"
        )
    lines.append("(NRMSE of each model against the target; min V_b: smallest bag volume over its rest value, polytropic; "
                 "a_w in m/s^2)")
    lines.append("")
    return lines


_TERM_LABELS = {"body_displacement": "displacement", "weighted_acceleration": "W_k accel.",
                "suspension_travel": "travel", "tyre_load": "tyre load"}


def _objective_term_lines(result: IdentificationResult) -> list[str]:
    """With ride terms in the objective: their weights and each road's NRMSE of every term."""
    terms = result.diagnostics.get("objective_terms")
    if not terms:
        return []
    weights = terms["weights"]
    names = [t for t in weights if t != "body_displacement" and weights[t] > 0]
    lines = ["", "Objective: " + ", ".join(f"{_TERM_LABELS[t]} x {w:g}" for t, w in weights.items() if w > 0)
             + " (ride terms scaled to the displacement's mean square on each road)",
             f"{'road':10s} " + " ".join(f"{_TERM_LABELS[t] + ' NRMSE':>18s}" for t in names)]
    for road, values in terms["roads"].items():
        lines.append(f"{road:10s} " + " ".join(f"{values[t]['nrmse']:18.4f}" for t in names))
    return lines


def _uncertainty_lines(result: IdentificationResult) -> list[str]:
    """A fit to measured roads: the noise level and the coefficients' 95 % intervals."""
    report = result.diagnostics.get("uncertainty")
    if not report:
        return []
    if not report.get("computed"):
        return ["", f"Confidence intervals NOT computed: {report.get('reason')}."]
    coefficients = report["coefficients"]
    level = coefficients["level"] * 100
    lines = ["", f"Measured roads ({', '.join(report['roads'])}): noise {coefficients['noise_std'] * 1e3:.3g} mm "
             f"(from the residuals); {level:g} % intervals (Gauss-Newton covariance, Student t):"]
    for name, entry in coefficients["parameters"].items():
        if entry["lower"] is None:
            lines.append(f"  {name:5s} = {entry['value']:.6g} {unit(name)}: not determined by the data")
        else:
            half = (entry["upper"] - entry["lower"]) / 2
            lines.append(f"  {name:5s} = {entry['value']:.6g} {unit(name)} +- {half:.3g} "
                         f"({half / abs(entry['value']) * 100:.2g} %)")
    if report["design_free_directions"]:
        lines.append(f"  the design: {len(report['design_free_directions'])} direction(s) the data do not see "
                     f"(rank {report['design_rank']} of 6)")
    return lines


def summary_text(result: IdentificationResult, checks: Sequence[RoadValidation]) -> str:
    """The table the command line prints after the solve."""
    problem = result.problem
    lines = []
    passed, reasons = validation_passed(result, checks)
    verdict = "converged" if result.success else "NOT CONVERGED"
    lines.append(f"Ipopt {verdict}: {result.status}; {result.nit} iterations; objective {result.objective:.6e} m^2")
    lines.append("")
    lines.append(f"{'design parameter':18s} {'symbol':6s} {'value':>12s} {'lower':>10s} {'upper':>10s}  unit")
    for name in DESIGN_PARAMETERS:
        mark = f"  <- at {result.at_bounds[name]} bound" if name in result.at_bounds else ""
        lines.append(
            f"{name:18s} {symbol(name):6s} {result.design[name]:12.5g} "
            f"{problem.design.lower[name]:10.4g} {problem.design.upper[name]:10.4g}  {unit(name)}{mark}"
        )
    lines.append("")
    lines.append("GENSYS coefficients: " + ", ".join(f"{n} = {_number(result.coefficients[n], unit(n))}" for n in RESPONSE_COEFFICIENTS))
    lines.append("  also: " + ", ".join(f"{n} = {_number(result.coefficients[n], unit(n))}" for n in ("k", "rho", "K_tot")))
    lines.append(identifiability_note(problem.air_spring_model))
    if result.at_bounds:
        lines.append("At a bound of the box: " + ", ".join(f"{n} ({b})" for n, b in result.at_bounds.items()) + ".")
    static = result.diagnostics.get("static_load")
    if static is not None:
        lines.append(
            f"Static load (p_i - p_atm) A_e = m_s g enforced (residual {static['condition_residual']:+.1e}): the objective is "
            f"{static['objective_increase'] * 100:+.1f} % against the free case ({static['free_objective']:.6e} m^2, "
            f"{'converged' if static['free_success'] else 'NOT converged: ' + static['free_status']})."
        )
    lines.append("")
    lines.append(
        f"{'road':10s} {'rms error':>10s} {'NRMSE':>8s} {'max error':>10s} | "
        f"{'integrator':>10s} {'NRMSE':>8s} {'max error':>10s} {'gap':>9s}"
    )
    by_name = {c.name: c for c in checks}
    for fit in result.roads:
        c = by_name.get(fit.name)
        if c is None:
            integrator = "NOT CHECKED"
        elif c.failure is None:
            gap = f"{c.max_collocation_gap * 1e3:7.3f}mm" if c.max_collocation_gap is not None else ""
            integrator = f"{c.rms_error * 1e3:8.3f}mm {c.nrmse:8.4f} {c.max_error * 1e3:8.3f}mm {gap:>9s}"
        else:
            integrator = "INTEGRATOR FAILED (see below)"
        lines.append(f"{fit.name:10s} {fit.rms_error * 1e3:8.3f}mm {fit.nrmse:8.4f} {fit.max_error * 1e3:8.3f}mm | {integrator}")
    for c in checks:
        if not c.fitted:
            integrator = (f"{c.rms_error * 1e3:8.3f}mm {c.nrmse:8.4f} {c.max_error * 1e3:8.3f}mm"
                          if c.failure is None else "INTEGRATOR FAILED (see below)")
            lines.append(f"{c.name:10s} {'(check road, not fitted)':>30s} | {integrator}")
    lines += _objective_term_lines(result)
    lines += _uncertainty_lines(result)
    lines.append("")
    lines += _physics_lines(result, checks)
    for c in checks:
        if c.failure is not None:
            lines.append(f"Road {c.name} {'(fitted)' if c.fitted else '(check road)'} NOT CHECKED: {c.failure}")
    if not checks:
        lines.append("Integrator check NOT DONE (see the error above).")
    elif passed:
        lines.append("Integrator check passed: every gap below the limit, NRMSE agrees within 2 %.")
    else:
        lines.append("Integrator check FAILED: " + "; ".join(reasons))
    return "\n".join(lines)


def identifiability_text(report: IdentifiabilityReport) -> str:
    """The identifiability report as the command line prints it (``--identifiability``)."""
    s = report.singular_values
    lines = [
        f"identifiability at the design, roads {', '.join(report.roads)} "
        f"(T = {report.sensitivity.problem.horizon:g} s, {report.sensitivity.intervals_per_second:g} intervals/s, "
        f"eps = {report.sensitivity.eps:.0e} m/s)",
        f"six design parameters act through four coefficients (C_z1, C_z2, M, b_z): "
        f"rank {report.rank} of {len(DESIGN_PARAMETERS)}",
        "singular values of the weighted sensitivity S_w (theta coordinates; S_w^T S_w = Gauss-Newton matrix of J):",
        "  " + "  ".join(f"s{i + 1} = {v:.3e}" for i, v in enumerate(s)),
        f"  relative threshold {report.tolerance:.0e} * s1 = {report.tolerance * s[0]:.1e}"
        + (f"; gap s{report.rank}/s{report.rank + 1} = {report.gap:.1e}" if report.rank < s.size else ""),
    ]
    if report.rank < s.size:
        lines.append("free combinations (the response does not change along them; log-design coordinates):")
        for j in range(report.null_directions.shape[1]):
            lines.append(f"  null direction {j + 1}: {_largest_components(report.null_directions[:, j])}")
        if report.free_coordinates:
            lines.append(
                f"  equivalently, choose {' and '.join(_SHORT[n] for n in report.free_coordinates)} freely; the rest follows:"
            )
            for j, pivot in enumerate(report.free_coordinates):
                others = [n for n in report.free_coordinates if n != pivot]
                lines.append(f"    {_direction_text(report.free_directions[:, j], pivot, others)}")
        lines.append(
            "  analytic kernel of d log c / d log design (CasADi): principal angles to the numerical null space "
            + ", ".join(f"{a:.1e}" for a in report.principal_angles)
            + " rad"
        )
    lines.append(
        "  the response sees only V_r/(D_b^2 h_b), p_i D_b^2/h_b, p_i l_s D_b^4/d_s^2, p_i K_tot D_b^6/d_s^4"
    )
    if report.static_load_direction is not None:
        direction = report.static_load_direction
        pivot = DESIGN_PARAMETERS[int(np.argmax(np.abs(direction)))]
        lines.append(
            "  with the static load (p_i - p_atm) A_e = m_s g imposed too, one free combination remains: "
            + _direction_text(direction, pivot, [])
        )
    lines.append(f"chain rule S_c dlogc/dtheta against the direct S_w: {report.chain_rule_mismatch:.1e} relative")
    lines.append(
        "coefficient sensitivity (log C_z1, log C_z2, log M, log b_z): singular values "
        + ", ".join(f"{v:.3e}" for v in report.coefficient_singular_values)
    )
    lines.append("coefficient correlation:")
    lines += _matrix_lines(report.coefficient_correlation, RESPONSE_COEFFICIENTS)
    lines.append(f"design correlation (pseudo-inverse on the rank-{report.rank} subspace; null directions given zero variance):")
    lines += _matrix_lines(report.correlation, tuple(_SHORT[n] for n in DESIGN_PARAMETERS))
    if report.at_bounds:
        bounds = ", ".join(f"{n} ({side})" for n, side in report.at_bounds.items())
        if report.free_in_box is False:
            lines.append(
                f"at bounds: {bounds}: every free direction leaves the box, so inside the box this design is "
                "locally the only one with its coefficients: the bounds, not the response, fix it"
            )
        elif report.free_in_box:
            lines.append(
                f"at bounds: {bounds}: some free directions stay inside the box (see airspring.analysis.equivalent for the family)"
            )
        else:
            lines.append(f"at bounds: {bounds}")
    return "\n".join(lines)


def _direction_text(column: np.ndarray, pivot: str, others: Sequence[str]) -> str:
    parts = [f"{_SHORT[pivot]} ~ s"]
    for i, name in enumerate(DESIGN_PARAMETERS):
        if name == pivot or name in others:
            continue
        exponent = column[i]
        if abs(exponent) < 5e-4:
            parts.append(f"{_SHORT[name]} fixed")
        else:
            parts.append(f"{_SHORT[name]} ~ s^{exponent:+.3f}")
    held = [f"{_SHORT[n]}" for n in others]
    return ", ".join(parts) + (f"  ({', '.join(held)} held)" if held else "")


def _largest_components(column: np.ndarray, count: int = 3) -> str:
    order = np.argsort(-np.abs(column))[:count]
    return ", ".join(f"{column[i]:+.3f} log {_SHORT[DESIGN_PARAMETERS[i]]}" for i in order)


def _matrix_lines(matrix: np.ndarray, names: Sequence[str]) -> list[str]:
    head = "        " + "".join(f"{n:>8s}" for n in names)
    rows = [head]
    for name, row in zip(names, matrix):
        rows.append(f"  {name:>6s}" + "".join(f"{v:8.3f}" for v in row))
    return rows


def equivalent_text(found: EquivalentDesign) -> str:
    """An equivalent design as the command line prints it (``--equivalent``)."""
    label = found.criterion + (
        " " + ", ".join(f"{n} = {v:g} {unit(n)}" for n, v in found.held.items()) if found.held else ""
    )
    lines = [f"equivalent design ({label}; objectives in order: {', '.join(found.objectives)}): {found.message}"]
    if found.design is not None:
        for name in DESIGN_PARAMETERS:
            mark = f"  (at {found.at_bounds[name]} bound)" if name in found.at_bounds else ""
            lines.append(f"  {name:18s} {found.design[name]:.6g} {unit(name)}{mark}")
        lines.append(
            f"  air volume {found.air_volume:.6g} m^3, pipe length {found.pipe_length:.6g} m, "
            f"coefficients within {found.coefficient_mismatch:.1e} relative, "
            f"static load (p_i - p_atm) A_e / (m_s g) - 1 = {found.static_load_mismatch:+.2e}"
        )
    return "\n".join(lines)


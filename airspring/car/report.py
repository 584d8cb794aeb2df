"""The full car's ``result.json``, its summary and its figures.

``result.json`` (strict JSON, :mod:`airspring.storage`) holds: the outcome
(``success``, ``status``, ``message``, ``failures``), the design per axle with
its bounds, its GENSYS coefficients and the parameters at a bound
(``at_bounds``), the objective and iterations, per fitted road the NRMSE of
heave, pitch and roll from the collocation and from CVODES with the largest
gaps, the check roads, the largest gaps over all roads, the static load of
each corner against its corner weight, the ride metrics of both cars, and the
passive car's modes as ``[{frequency_hz, damping_ratio, motion}]``; after a
multistart its ``multistart`` (as the quarter car's), with ``--identifiability``
its ``identifiability`` (:mod:`airspring.car.identifiability`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from airspring.car.problem import OUTPUTS
from airspring.car.validation import validation_reasons
from airspring.output.document import versions
from airspring.physics.full_car import passive_modes
from airspring.physics.springs.base import carried_load
from airspring.registry import GRAVITY, unit
from airspring.storage import dumps_strict, write_atomic

__all__ = ["full_car_document", "corner_designs", "static_loads", "summary_lines", "road_figure", "write_full_car_outputs"]

_SCALE = {"body_heave": (1e3, "mm"), "body_pitch": (1e3, "mrad"), "body_roll": (1e3, "mrad")}


def corner_designs(result: Any) -> dict[str, dict[str, float]]:
    """The design at every air corner: its position's (its axle's when left equals right)."""
    problem = result.problem
    return {corner: dict(result.designs[position]) for position in problem.positions
            for corner in problem.corners_of(position)}


def static_loads(result: Any) -> dict[str, dict[str, float]]:
    """What each air corner's spring carries at rest (its static force, ``(p_i - p_atm) A_e`` for a
    bag), against its corner weight: the body's weight shared by the axles by the lever rule,
    then by left and right (:meth:`~airspring.car.problem.FullCarProblem.corner_masses`,
    :func:`airspring.physics.springs.base.carried_load`)."""
    problem = result.problem
    masses = problem.corner_masses()
    loads = {}
    for corner, design in corner_designs(result).items():
        spring = problem.spring_at(corner)
        if spring.has_static_force:
            loads[corner] = {**carried_load(spring, design, masses[corner]), "corner_mass": masses[corner]}
    return loads


def _check_entry(check: Any) -> dict[str, Any]:
    if check is None:
        return {}
    return {
        "nrmse": check.nrmse,
        "max_error": check.max_error,
        "max_collocation_gap": check.max_collocation_gap if check.fitted else None,
        "passive_collocation_gap": check.passive_collocation_gap if check.fitted else None,
        "smoothing_effect": check.smoothing_effect if check.fitted else None,
        "output_gaps": check.gaps if check.fitted else None,
        "integrator_failure": check.failure,
    }


def _validated(result: Any, checks: Sequence[Any]) -> bool:

    return bool(result.success and checks and not validation_reasons(result, tuple(checks)))


def full_car_document(result: Any, checks: Sequence[Any], timing: dict[str, float],
                      failures: Sequence[str]) -> dict[str, Any]:
    """The content of ``result.json`` (module notes)."""

    problem = result.problem
    by_name = {c.name: c for c in checks}
    roads = []
    for fit in result.roads:
        check = by_name.get(fit.name)
        roads.append({
            "name": fit.name,
            "weights": {o: t.weight for o, t in fit.terms.items()},
            "nrmse": {o: t.nrmse for o, t in fit.terms.items()},
            "rms_error": {o: t.rms_error for o, t in fit.terms.items()},
            "max_error": {o: t.max_error for o, t in fit.terms.items()},
            "target_rms": {o: t.target_rms for o, t in fit.terms.items()},
            "intervals": fit.mesh.n_intervals,
            "validation": _check_entry(check) or None,
            "ride": check.ride if check is not None and check.failure is None else None,
        })
    fitted = [c for c in checks if c.fitted and c.failure is None]
    largest = {
        "air_collocation_gap": max((c.max_collocation_gap for c in fitted), default=None),
        "passive_collocation_gap": max((c.passive_collocation_gap for c in fitted), default=None),
        "smoothing_effect": max((c.smoothing_effect for c in fitted), default=None),
        "limit": problem.validation.max_gap,
    }
    return {
        "model": "full_car",
        "success": bool(result.success),
        "status": result.status,
        "message": result.message,
        "failures": list(failures),
        "problem": {"source": problem.source, "title": problem.title, "horizon": problem.horizon,
                    "suspensions": dict(problem.suspensions), "symmetric": problem.symmetric,
                    "static_load": problem.static_load,
                    "roads": [{"name": c.name, "speed": c.road.speed, "delay": c.road.delay,
                               "right_track": c.road.right_track} for c in problem.roads]},
        "design": {a: dict(d) for a, d in result.designs.items()},
        "designs": corner_designs(result),
        "design_units": {n: unit(n) for a in problem.positions for n in problem.designs[a].names},
        "bounds": {a: {n: [problem.designs[a].lower[n], problem.designs[a].upper[n]] for n in problem.designs[a].names}
                   for a in problem.positions},
        "initial_design": result.diagnostics.get("initial_designs"),
        "seeded": result.diagnostics.get("seeded", False),
        "coefficients": result.coefficients,
        "at_bounds": dict(result.at_bounds),
        "objective": result.objective,
        "iterations": result.nit,
        "roads": roads,
        "checks": [{"name": c.name, **_check_entry(c),
                    "ride": c.ride if c.failure is None else None} for c in checks if not c.fitted],
        "largest_gaps": largest,
        "validation": {"passed": _validated(result, checks), "integrator": "cvodes",
                       "max_gap_limit": problem.validation.max_gap,
                       "gap_measure": "body displacement above each corner, z - x_i theta + y_i phi (m)"},
        "static_load": static_loads(result),
        "passive_modes": passive_modes(problem.vehicle),
        "timing": timing,
        "stages": [dict(s) for s in result.stages],
        "diagnostics": {k: v for k, v in result.diagnostics.items() if k != "initial_designs"},
        "mesh": dataclasses.asdict(problem.mesh),
        "eps_schedule": list(problem.eps_schedule),
        "gravity": GRAVITY,
        "versions": versions(),
    }


def summary_lines(result: Any, checks: Sequence[Any], document: dict[str, Any]) -> list[str]:
    """What the command prints at the end."""
    lines = [f"{'' if result.success else 'NOT CONVERGED: '}{result.message}",
             f"objective {result.objective:.6e}, {result.nit} iterations, "
             f"solve {result.timing.get('solve', float('nan')):.1f} s"]
    for axle, design in result.designs.items():
        values = ", ".join(f"{n} {v:.4g} {unit(n)}".rstrip() for n, v in design.items())
        lines.append(f"{axle}: {values}")
    if result.at_bounds:
        lines.append("at bounds: " + ", ".join(f"{n} ({side})" for n, side in result.at_bounds.items()))
    by_name = {c.name: c for c in checks}
    lines.append("NRMSE heave / pitch / roll, collocation (CVODES); largest corner gap:")
    for fit in result.roads:
        check = by_name.get(fit.name)
        parts = []
        for o in OUTPUTS:
            text = f"{fit.terms[o].nrmse:.4f}"
            if check is not None and check.failure is None:
                text += f" ({check.nrmse[o]:.4f})"
            parts.append(text)
        gap = "" if check is None or check.failure else f"; gap {check.max_collocation_gap * 1e3:.3f} mm"
        lines.append(f"  {fit.name:10s} " + " / ".join(parts) + gap)
    for check in checks:
        if not check.fitted:
            lines.append(f"  {check.name:10s} (check) " + (check.failure or " / ".join(
                f"{check.nrmse[o]:.4f}" for o in OUTPUTS)))
    enforced = " (enforced)" if document.get("problem", {}).get("static_load") else ""
    for corner, load in document.get("static_load", {}).items():
        lines.append(f"static load {corner}{enforced}: carries {load['carried_force']:.0f} N of {load['corner_weight']:.0f} N "
                     f"(ratio {load['ratio']:.3f})")
    lines += _ride_lines(document.get("roads", []))
    modes = document.get("passive_modes") or []
    if modes:
        lines.append("passive car's modes (linearised at rest): " + ", ".join(
            f"{m['motion']} {m['frequency_hz']:.3g} Hz (zeta {m['damping_ratio']:.3f})" for m in modes))
    lines += _multistart_lines(document.get("multistart"))
    lines += _identifiability_lines(document.get("identifiability"))
    for failure in document.get("failures", []):
        lines.append(f"FAILED: {failure}")
    return lines


def _multistart_lines(entry: dict[str, Any] | None) -> list[str]:
    """One line: how many starts, how many failed, how many distinct optima, the answer's objective."""
    if not entry:
        return []
    best = entry.get("best") or {}
    return [f"multistart: the best of {entry['starts']} starts ({len(entry['failures'])} failed, "
            f"{len(entry['optima'])} distinct refined optima); objective {best.get('objective', float('nan')):.6e}"]


def _identifiability_lines(entry: dict[str, Any] | None) -> list[str]:
    """What the response determines: the rank of the output sensitivity, the kernel of every position."""
    if not entry:
        return []
    lines = [f"identifiability: rank {entry['rank']} of {len(entry['parameters'])} design parameters "
             f"(output sensitivity, {entry['method_short']}; gap {entry['gap']:.1e}), "
             f"{entry['expected_rank']} expected from the elements' invariants"]
    for position, part in entry["positions"].items():
        lines.append(f"  {position}: {len(part['design_parameters'])} design parameters act through "
                     f"{len(part['invariants'])} invariants: a {part['kernel_dimension']}-dimensional family; "
                     f"choose {' and '.join(part['free_coordinates']) or 'nothing'} freely, the rest follows")
    angles = entry.get("principal_angles_to_analytic_kernel_rad") or []
    if angles:
        lines.append("  numerical null space against the analytic kernels: largest principal angle "
                     f"{max(angles):.1e} rad")
    return lines


def _ride_lines(roads: Sequence[dict[str, Any]]) -> list[str]:
    """One line per fitted road: the passive and the air car's W_k-weighted heave acceleration."""
    lines = []
    for entry in roads:
        try:
            passive, air = (entry["ride"][c]["body"]["weighted_rms_heave_acceleration"] for c in ("passive", "air"))
        except (KeyError, TypeError):
            continue
        lines.append(f"ride {entry['name']}: W_k-weighted RMS heave acceleration, passive {passive:.3f} m/s^2, "
                     f"air {air:.3f} m/s^2")
    return lines


def road_figure(fit: Any, check: Any = None, *, converged: bool = True) -> Any:
    """Heave, pitch and roll of one road: passive against air (CVODES, and the collocation)."""
    from matplotlib.figure import Figure

    from airspring.output.plots import envelope

    figure = Figure(figsize=(9, 7))
    axes = figure.subplots(3, 1, sharex=True)
    times = check.time if check is not None and check.failure is None else np.linspace(*fit.mesh.horizon, 2001)
    for ax, o in zip(axes, OUTPUTS):
        factor, label = _SCALE[o]
        ax.plot(*envelope(times, fit.target.evaluate(o, times) * factor), color="black", linewidth=1.2, label="passive")
        ax.plot(*envelope(times, fit.air.evaluate(o, times) * factor), color="tab:red", linewidth=1.0, linestyle="--",
                label="air (collocation)")
        if check is not None and check.failure is None:
            ax.plot(*envelope(times, check.air[o] * factor), color="tab:blue", linewidth=0.8, linestyle=":",
                    label="air (CVODES)")
        ax.set_ylabel(f"{o.replace('body_', '')} ({label})")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="lower right", bbox_to_anchor=(1.0, 1.0), ncol=3, fontsize=8, frameon=False)
    axes[-1].set_xlabel("time (s)")
    figure.suptitle(f"{fit.name}: full car, passive against air springs" + ("" if converged else " (NOT CONVERGED)"))
    return figure


def write_full_car_outputs(folder: Path, result: Any, checks: Sequence[Any], document: dict[str, Any]) -> list[str]:
    """The figures (``<road>.png``), ``report.html``, then ``result.json`` (last, atomically); returns
    what failed."""
    from airspring.output.files import write_report_page
    from airspring.output.plots import save_figure

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    failed = []
    by_name = {c.name: c for c in checks}
    for fit in result.roads:
        try:
            save_figure(road_figure(fit, by_name.get(fit.name), converged=result.success), folder / f"{fit.name}.png")
        except Exception as error:  # a figure never costs the result
            failed.append(f"figure of road {fit.name!r} failed: {type(error).__name__}: {error}")
    failed += write_report_page(folder, document, failed)  # report.html, from the same document
    document["failures"] = [*document.get("failures", []), *failed]
    write_atomic(folder / "result.json", dumps_strict(document))
    return failed

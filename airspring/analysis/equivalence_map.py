"""Where the equivalence holds: first-harmonic body transmissibility over strokes and frequencies.

:func:`equivalence_map` drives the cars with the sine road
``z_r = a sin(2 pi f t)`` over a grid of strokes ``a`` and frequencies ``f`` and
finds each car's periodic steady state: the passive car
(:func:`~airspring.physics.quarter_car.build_passive_quarter_car`) and the car on
each built-in air-spring element of the article's six-parameter design
(:func:`~airspring.physics.quarter_car.build_quarter_car`: GENSYS and the polytropic spring,
:data:`AIR_CARS`), all exact (``v |v|`` and ``|v|^beta sign v`` as written, no smoothing), the air cars
at the same design and with the passive car's masses and tyre. From the
periodic body displacement it takes the first harmonic, over the road's::

    H = (b_1 + j a_1) / a,   a_1 = 2 f int_0^T z_s cos(w t) dt,   b_1 = 2 f int_0^T z_s sin(w t) dt

(``w = 2 pi f``; ``H = 1`` when the body follows the road), reports the gain
``|H|`` and the phase ``arg H`` (degrees, in ``(-180, 180]``, positive when the
body leads), and the gain error of each air car against the passive car in dB,
``20 log10(|H_air| / |H_passive|)``.

How the periodic state of each car is found, and checked, is
:mod:`airspring.analysis.periodic`'s notes (shooting on one period, Newton on the
periodicity condition, a describing-function first guess, integration from rest
as the last resort; points where it fails are kept as NaN with a reason).

The work is one task per frequency (all strokes, all three cars), spread over a
process pool (``workers``; 2 by default).
"""

from __future__ import annotations

import io
import math
import multiprocessing
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from airspring.analysis.periodic import CARS as ALL_CARS
from airspring.analysis.periodic import (
    INTEGRATOR_OPTIONS,
    MONODROMY_TOLERANCES,
    PASSIVE,
    PERIODICITY_TOLERANCE,
    SETTLE_TOLERANCE,
    STALL_TOLERANCE,
    PeriodicResponse,
    cached_car,
    linear_response,
    periodic_point,
    periodic_response,
    settled_response,
)
from airspring.errors import ParameterError, ProblemError
from airspring.executor import die_with_parent
from airspring.physics.springs.registry import ACTIVE, element_class
from airspring.registry import DESIGN_PARAMETERS, TABLE1_BOX, unit
from airspring.storage import dumps_strict, loads_strict, write_atomic

__all__ = [
    "ARTICLE_DESIGN",
    "CARS",
    "AIR_CARS",
    "DEFAULT_STROKES",
    "DEFAULT_FREQUENCIES",
    "PERIODICITY_TOLERANCE",
    "SETTLE_TOLERANCE",
    "ERROR_LIMIT_DB",
    "PeriodicResponse",
    "EquivalenceMap",
    "equivalence_map",
    "periodic_response",
    "settled_response",
    "linear_response",
    "car_parameters",
    "check_design",
    "read_design",
    "write_equivalence_map",
    "map_figure",
    "JSON_NAME",
    "PNG_NAME",
]

#: The design the article's case finds (``problems/paper.toml``; SI, pressure absolute).
ARTICLE_DESIGN: Mapping[str, float] = {
    "initial_pressure": 632890.0,
    "bag_diameter": 0.2,
    "bag_height": 0.75,
    "reservoir_volume": 0.027223,
    "pipe_length": 5.0,
    "pipe_diameter": 0.018846,
}
#: The air cars of the map: those of the elements whose design is the article's six parameters
#: (GENSYS and the polytropic spring), all at the same (Table 1) design. An element with a design
#: of its own (Berg's, the thermodynamic spring's, the Nishimura form's eight) has no same design to
#: be compared at, and is not mapped; nor are the active elements (the controlled spring, driven by
#: its valve command, and the levelling one, fed from a supply): the map is of passive springs.
AIR_CARS = tuple(car for car in ALL_CARS if car != PASSIVE and car not in ACTIVE
                 and set(element_class(car).design_parameters) == set(DESIGN_PARAMETERS))
#: The cars of the map and what each is: the passive car and :data:`AIR_CARS`.
CARS = {car: text for car, text in ALL_CARS.items() if car == PASSIVE or car in AIR_CARS}
#: Default grid: 8 strokes log-spaced from 1 to 100 mm, 16 frequencies log-spaced from 0.5 to 20 Hz.
DEFAULT_STROKES: tuple[float, ...] = tuple(float(v) for v in np.geomspace(1e-3, 0.1, 8))
DEFAULT_FREQUENCIES: tuple[float, ...] = tuple(float(v) for v in np.geomspace(0.5, 20.0, 16))
#: The gain error the summary calls "equivalent" (dB).
ERROR_LIMIT_DB = 1.0
#: Relative slack on the Table 1 box for a design read from a file (Ipopt may end a hair outside a bound).
BOX_SLACK = 1e-6
JSON_NAME = "equivalence_map.json"
PNG_NAME = "equivalence_map.png"



# -- inputs ------------------------------------------------------------------------


def check_design(design: Mapping[str, Any], *, source: str = "design") -> dict[str, float]:
    """The six design parameters of ``design`` as floats, each within the Table 1 box.

    Raises :class:`~airspring.errors.ProblemError` naming ``source``, the key, the
    box and the value: for a missing key, a value that is not a finite number,
    or one outside the box by more than :data:`BOX_SLACK` (relative).
    """
    if not isinstance(design, Mapping):
        raise ProblemError(f"{source}: the design must be a table of {', '.join(DESIGN_PARAMETERS)}; got {type(design).__name__}")
    missing = [n for n in DESIGN_PARAMETERS if n not in design]
    if missing:
        raise ProblemError(f"{source}: design is missing {', '.join(missing)}; expected {', '.join(DESIGN_PARAMETERS)}")
    values = {}
    for name in DESIGN_PARAMETERS:
        value = design[name]
        low, high = TABLE1_BOX[name]
        box = f"the Table 1 box [{low:g}, {high:g}] {unit(name)}"
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ProblemError(f"{source}: design.{name} must be a finite number within {box}; got {value!r}")
        if not low * (1 - BOX_SLACK) <= value <= high * (1 + BOX_SLACK):
            raise ProblemError(f"{source}: design.{name} = {value:g} {unit(name)} is outside {box}")
        values[name] = float(value)
    return values


def read_design(path: str | os.PathLike) -> dict[str, float]:
    """The ``"design"`` of a ``result.json`` (or any JSON file with that key), checked by :func:`check_design`.

    Raises :class:`~airspring.errors.ProblemError` with one line that names the
    file and what is wrong: missing or unreadable, not (strict) JSON, no
    ``design`` key, or a value missing, not a number or outside the Table 1 box.
    """

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ProblemError(f"--design {path}: no such file") from None
    except IsADirectoryError:
        raise ProblemError(f"--design {path}: is a folder, not a result.json") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ProblemError(f"--design {path}: cannot be read ({type(error).__name__}: {error})") from None
    try:
        document = loads_strict(text)
    except ValueError as error:
        raise ProblemError(f"--design {path}: not JSON ({' '.join(str(error).split())})") from None
    if not isinstance(document, dict) or "design" not in document:
        keys = ", ".join(list(document)[:8]) if isinstance(document, dict) else type(document).__name__
        raise ProblemError(f"--design {path}: no key 'design' (a result.json has one); found: {keys or 'nothing'}")
    if document["design"] is None:
        raise ProblemError(f"--design {path}: 'design' is null (the run found no design)")
    return check_design(document["design"], source=f"--design {path}")


def car_parameters(problem: Any, design: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """Each car's parameters: the passive car's from the problem, the air cars' the design plus its vehicle."""
    air = {**{n: float(design[n]) for n in DESIGN_PARAMETERS}, **problem.vehicle_parameters}
    return {PASSIVE: {n: float(v) for n, v in problem.passive_parameters.items()}, **{car: dict(air) for car in AIR_CARS}}


# -- the map -----------------------------------------------------------------------


@dataclass
class EquivalenceMap:
    """The map: per car, the complex transmissibility on the grid (strokes x frequencies), and what went with it.

    ``points[car][i][j]`` is the :class:`PeriodicResponse` at ``strokes[i]``,
    ``frequencies[j]``.
    """

    strokes: np.ndarray
    frequencies: np.ndarray
    design: dict[str, float]
    points: dict[str, list[list[PeriodicResponse]]]
    design_source: str = "the article's design"
    problem_source: str = ""
    wall_time: float = math.nan
    workers: int = 1
    load_average: tuple[float, ...] = ()
    limit_db: float = ERROR_LIMIT_DB

    def _array(self, car: str, attribute: str) -> np.ndarray:
        return np.array([[getattr(p, attribute) for p in row] for row in self.points[car]], dtype=float)

    def gain(self, car: str) -> np.ndarray:
        return self._array(car, "gain")

    def phase(self, car: str) -> np.ndarray:
        return self._array(car, "phase")

    def error_db(self, car: str) -> np.ndarray:
        """``20 log10(|H_car| / |H_passive|)`` (NaN where either is missing)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return 20 * np.log10(self.gain(car) / self.gain(PASSIVE))

    def excluded(self) -> list[dict[str, Any]]:
        return [
            {"car": car, "stroke": p.stroke, "frequency": p.frequency, "reason": p.reason}
            for car in CARS for row in self.points[car] for p in row if not p.ok
        ]

    def frequency_ranges(self, car: str) -> list[list[tuple[float, float]]]:
        """Per stroke, the runs of consecutive grid frequencies where ``|error| < limit`` (first, last in Hz)."""
        within = np.abs(self.error_db(car)) < self.limit_db
        ranges = []
        for row in within:
            runs, start = [], None
            for j, good in enumerate([*row, False]):
                if good and start is None:
                    start = j
                elif not good and start is not None:
                    runs.append((float(self.frequencies[start]), float(self.frequencies[j - 1])))
                    start = None
            ranges.append(runs)
        return ranges

    def largest_strokes(self, car: str) -> list[float]:
        """Per frequency, the largest stroke up to which every stroke of the grid is within the limit (NaN: none)."""
        within = np.abs(self.error_db(car)) < self.limit_db
        result = []
        for j in range(self.frequencies.size):
            largest = math.nan
            for i in range(self.strokes.size):
                if not within[i, j]:
                    break
                largest = float(self.strokes[i])
            result.append(largest)
        return result

    def summary_lines(self) -> list[str]:
        """Where each air car's gain is within the limit of the passive car's, per stroke; and the time taken."""
        lines = [f"gain error within {self.limit_db:g} dB of the passive car ({self.design_source}; "
                 f"{self.strokes.size} strokes x {self.frequencies.size} frequencies):"]
        for car in AIR_CARS:
            error = self.error_db(car)
            count = int(np.sum(np.abs(error) < self.limit_db))
            lines.append(f"  {car}: {count} of {error.size} points")
            for stroke, runs in zip(self.strokes, self.frequency_ranges(car)):
                text = ", ".join(f"{a:.3g} Hz" if a == b else f"{a:.3g}-{b:.3g} Hz" for a, b in runs) or "nowhere"
                lines.append(f"    stroke {stroke * 1e3:6.3g} mm: {text}")
            largest = self.largest_strokes(car)
            found = [f"{s * 1e3:.3g} mm at {f:.3g} Hz" for f, s in zip(self.frequencies, largest) if not math.isnan(s)]
            missing = sum(math.isnan(s) for s in largest)
            text = ", ".join(found) or "none"
            if found and missing:
                text += f"; none at the other {missing} frequencies"
            lines.append(f"    largest stroke with every smaller one within {self.limit_db:g} dB: {text}")
        excluded = self.excluded()
        if excluded:
            lines.append(f"  excluded (NaN): {len(excluded)} points")
            for item in excluded[:10]:
                lines.append(f"    {item['car']} at {item['stroke'] * 1e3:.3g} mm, {item['frequency']:.3g} Hz: {item['reason']}")
            if len(excluded) > 10:
                lines.append(f"    ... and {len(excluded) - 10} more (see {JSON_NAME})")
        load = ", ".join(f"{v:.2f}" for v in self.load_average) or "unknown"
        lines.append(f"wall time {self.wall_time:.1f} s with {self.workers} worker(s); load average {load}")
        return lines

    def document(self) -> dict[str, Any]:
        """The map as a JSON document (NaN stays NaN here; :func:`airspring.storage.dumps_strict` writes null + a note)."""
        cars = {}
        for car, text in CARS.items():
            points = self.points[car]
            entry = {
                "model": text,
                "gain": self.gain(car).tolist(),
                "phase_deg": self.phase(car).tolist(),
                "periodicity_residual": self._array(car, "residual").tolist(),
                "newton_iterations": [[p.iterations for p in row] for row in points],
                "floquet_max": self._array(car, "floquet").tolist(),
                "reasons": [[p.reason for p in row] for row in points],
            }
            if any(p.min_volume_ratio for row in points for p in row):  # a spring with a domain
                entry["min_volume_ratio"] = [[min(p.min_volume_ratio.values()) if p.min_volume_ratio else math.nan
                                              for p in row] for row in points]
                entry["min_bag_volume_ratio"] = [[p.min_volume_ratio.get("bag_volume_ratio", math.nan) for p in row]
                                                 for row in points]
            cars[car] = entry
        return {
            "design": dict(self.design),
            "design_units": {n: unit(n) for n in DESIGN_PARAMETERS},
            "design_source": self.design_source,
            "problem": self.problem_source,
            "road": "z_r = a sin(2 pi f t)",
            "grid": {
                "strokes": self.strokes.tolist(),
                "frequencies": self.frequencies.tolist(),
                "stroke_unit": "m",
                "frequency_unit": "Hz",
                "layout": "every array is [stroke index][frequency index]",
            },
            "transmissibility": "first harmonic of the body displacement over the road's, in periodic steady state: "
            "gain |H| (-), phase arg H (deg, in (-180, 180], positive: the body leads)",
            "cars": cars,
            "gain_error_db": {car: self.error_db(car).tolist() for car in AIR_CARS},
            "gain_error_definition": "20 log10(|H_air| / |H_passive|)",
            "within_limit": {
                "limit_db": self.limit_db,
                **{car: {
                    "points": int(np.sum(np.abs(self.error_db(car)) < self.limit_db)),
                    "frequency_ranges_per_stroke": [[list(r) for r in runs] for runs in self.frequency_ranges(car)],
                    "largest_stroke_per_frequency": self.largest_strokes(car),
                } for car in AIR_CARS},
            },
            "excluded": self.excluded(),
            "method": {
                "periodic_steady_state": "shooting on one period: Newton on x(T; x0) = x0, CVODES for x(T) and for the "
                "monodromy matrix (variational equations); first guess the describing-function balance, then the "
                "next smaller stroke's state, then integration from rest (airspring.analysis.periodic)",
                "stall_tolerance": STALL_TOLERANCE,
                "monodromy_tolerances": dict(MONODROMY_TOLERANCES),
                "exact_terms": "v|v| and |v|^beta sign v exact (no smoothing)",
                "periodicity_tolerance": PERIODICITY_TOLERANCE,
                "periodicity_residual": "max over states of |x(T) - x(0)| / the state's amplitude",
                "integrator": {"solver": "cvodes", **INTEGRATOR_OPTIONS},
                "check": f"integration from rest until the cycle repeats to {SETTLE_TOLERANCE:g} "
                "(settled_response; tests/test_equivalence_map.py)",
                "floquet_max": "largest |eigenvalue| of the last Newton matrix's monodromy: below 1, a stable state",
            },
            "timing": {"wall_time_s": self.wall_time, "workers": self.workers, "load_average": list(self.load_average)},
        }


def _grid(values: Sequence[float] | np.ndarray, name: str, low: float, high: float, what: str) -> np.ndarray:
    array = np.asarray(values, dtype=float).ravel()
    if array.size == 0 or not np.all(np.isfinite(array)) or np.any(array <= 0) or np.any(np.diff(array) <= 0):
        raise ParameterError(f"{name} must be finite numbers > 0 {what}, strictly increasing; got {list(values)!r}")
    if array[0] < low * (1 - 1e-9) or array[-1] > high * (1 + 1e-9):
        raise ParameterError(f"{name} must lie within [{low:g}, {high:g}] {what}; got {array[0]:g} to {array[-1]:g}")
    return array


def _column(task: tuple) -> tuple[int, dict[str, list[PeriodicResponse]]]:
    """One frequency: every stroke (upwards) of every car."""
    index, frequency, strokes, parameters, constants, tolerance = task
    column = {}
    for name in CARS:
        car = cached_car(name, constants)
        pv = car.model.parameter_vector(parameters[name])
        results, previous = [], None
        for stroke in strokes:
            result = periodic_point(car, pv, stroke, frequency, tolerance, previous)
            results.append(result)
            previous = result if result.ok else previous
        column[name] = results
    return index, column


def _prepare(constants: Mapping[str, float]) -> None:
    """A worker's initializer: die with the parent (a killed run leaves no worker), build the integrators once."""
    die_with_parent()
    for name in CARS:
        cached_car(name, constants)


def equivalence_map(
    problem: Any,
    design: Mapping[str, float] | None = None,
    *,
    strokes: Sequence[float] | np.ndarray = DEFAULT_STROKES,
    frequencies: Sequence[float] | np.ndarray = DEFAULT_FREQUENCIES,
    workers: int = 2,
    tolerance: float = PERIODICITY_TOLERANCE,
    design_source: str | None = None,
    printer: Callable[[str], None] | None = None,
) -> EquivalenceMap:
    """The first-harmonic body transmissibility of the cars over a grid of sine roads (module notes).

    Parameters
    ----------
    problem : Problem
        Gives the passive car, the vehicle of the air cars and the air-spring constants.
    design : mapping, optional
        The six design parameters (SI, pressure absolute), within the Table 1 box;
        default :data:`ARTICLE_DESIGN`.
    strokes, frequencies : sequence of float
        Road amplitudes (m, within [1e-6, 0.5]) and frequencies (Hz, within
        [1e-3, 100]), strictly increasing; default :data:`DEFAULT_STROKES` x
        :data:`DEFAULT_FREQUENCIES`, 8 x 16 log-spaced from 1 to 100 mm and from
        0.5 to 20 Hz.
    workers : int
        Processes (1: in this one).
    printer : callable, optional
        Gets one line per finished frequency.
    """
    chosen = check_design(ARTICLE_DESIGN if design is None else design,
                          source="design" if design_source is None else design_source)
    if design_source is None:
        design_source = "the article's design" if design is None else "the given design"
    stroke_grid = _grid(strokes, "strokes", 1e-6, 0.5, "m")
    frequency_grid = _grid(frequencies, "frequencies", 1e-3, 100.0, "Hz")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ParameterError(f"workers must be an integer >= 1; got {workers!r}")
    constants = {k: float(v) for k, v in problem.constants.items()}
    parameters = car_parameters(problem, chosen)
    start = time.perf_counter()
    # Low frequencies have the longest periods: hand them out first.
    tasks = [(j, float(f), tuple(stroke_grid), parameters, constants, tolerance) for j, f in enumerate(frequency_grid)]
    columns: dict[int, dict[str, list[PeriodicResponse]]] = {}
    used = min(workers, len(tasks))

    def done(index: int, column: dict[str, list[PeriodicResponse]]) -> None:
        columns[index] = column
        if printer is not None:
            bad = sum(not p.ok for c in column.values() for p in c)
            printer(f"  {frequency_grid[index]:7.3g} Hz done ({len(columns)}/{len(tasks)}; "
                    f"{time.perf_counter() - start:5.1f} s{f'; {bad} points excluded' if bad else ''})")

    if used == 1:
        for task in tasks:
            done(*_column(task))
    else:
        method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        context = multiprocessing.get_context(method)
        with context.Pool(used, initializer=_prepare, initargs=(constants,)) as pool:
            for index, column in pool.imap_unordered(_column, tasks):
                done(index, column)
    points = {car: [[columns[j][car][i] for j in range(frequency_grid.size)] for i in range(stroke_grid.size)]
              for car in CARS}
    wall = time.perf_counter() - start
    try:
        load = tuple(os.getloadavg())
    except OSError:  # pragma: no cover - not on this platform
        load = ()
    return EquivalenceMap(stroke_grid, frequency_grid, chosen, points, design_source=design_source,
                          problem_source=str(getattr(problem, "source", "")), wall_time=wall, workers=used,
                          load_average=load)


# -- files -------------------------------------------------------------------------


def map_figure(result: EquivalenceMap) -> Any:
    """Heat maps of the gain error (dB) of each air car (:data:`AIR_CARS`), side by side."""
    from matplotlib.colors import TwoSlopeNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    figure = Figure(figsize=(6 * len(AIR_CARS), 4.8), layout="constrained")
    axes = np.atleast_1d(figure.subplots(1, len(AIR_CARS), sharey=True))
    errors = {car: result.error_db(car) for car in AIR_CARS}
    finite = np.concatenate([e[np.isfinite(e)] for e in errors.values()] or [np.zeros(1)])
    span = max(3.0, float(np.max(np.abs(finite))) if finite.size else 3.0)
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-span, vmax=span)

    def edges(values: np.ndarray) -> np.ndarray:
        if values.size == 1:
            return np.array([values[0] / 1.2, values[0] * 1.2])
        middle = np.sqrt(values[:-1] * values[1:])
        return np.concatenate([[values[0] ** 2 / middle[0]], middle, [values[-1] ** 2 / middle[-1]]])

    f_edges, a_edges = edges(result.frequencies), edges(result.strokes * 1e3)
    mesh = None
    for axis, car in zip(axes, AIR_CARS):
        error = errors[car]
        axis.set_facecolor("0.8")  # excluded points show grey
        mesh = axis.pcolormesh(f_edges, a_edges, np.ma.masked_invalid(error), cmap="RdBu_r", norm=norm, shading="flat")
        within = np.abs(error) < result.limit_db
        for i, stroke in enumerate(result.strokes * 1e3):
            for j, frequency in enumerate(result.frequencies):
                value = error[i, j]
                text = "x" if not np.isfinite(value) else f"{value:.1f}"
                axis.text(frequency, stroke, text, ha="center", va="center", fontsize=6,
                          fontweight="bold" if within[i, j] else "normal",
                          color="black" if not np.isfinite(value) or abs(value) < 0.6 * span else "white")
                if within[i, j]:  # outline the cells within the limit
                    axis.add_patch(Rectangle((f_edges[j], a_edges[i]), f_edges[j + 1] - f_edges[j], a_edges[i + 1] - a_edges[i],
                                             fill=False, edgecolor="black", linewidth=1.0))
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("road frequency (Hz)")
        axis.set_title(f"{car}: body gain error vs passive (dB)\noutlined: |error| < {result.limit_db:g} dB",
                       fontsize=10)
    axes[0].set_ylabel("road stroke (mm)")
    figure.colorbar(mesh, ax=list(axes), label="20 log10(|H_air| / |H_passive|) (dB)")
    figure.suptitle(f"Where the equivalence holds ({result.design_source}); x: excluded", fontsize=11)
    return figure


def write_equivalence_map(result: EquivalenceMap, folder: str | os.PathLike) -> tuple[Path, Path]:
    """Write ``equivalence_map.json`` (strict JSON) and ``equivalence_map.png`` into ``folder``, each atomically."""


    folder = Path(folder)
    json_path, png_path = folder / JSON_NAME, folder / PNG_NAME
    write_atomic(json_path, dumps_strict(result.document()))
    buffer = io.BytesIO()
    map_figure(result).savefig(buffer, dpi=120, format="png")
    write_atomic(png_path, buffer.getvalue())
    return json_path, png_path

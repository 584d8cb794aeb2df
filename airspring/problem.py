"""The identification problem as data: what to fit, to what, on which roads.

:class:`Problem` is what :func:`airspring.identification.identify` solves. It is
usually read from a TOML file by :func:`airspring.problem_file.load_problem`, but
can be built directly in code.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from airspring.air_spring import DESIGN_PARAMETERS, VEHICLE_PARAMETERS
from airspring.errors import ProblemError

__all__ = ["Problem", "RoadCase", "MeasuredTarget", "DesignSpace", "SCALINGS"]

SCALINGS = ("log", "linear")


@dataclass(frozen=True, eq=False)
class MeasuredTarget:
    """A measured body displacement (m) at sample times (s), to fit instead of a model."""

    time: np.ndarray
    body_displacement: np.ndarray
    source: str = "<array>"

    def __post_init__(self) -> None:
        time = np.asarray(self.time, dtype=float).ravel()
        values = np.asarray(self.body_displacement, dtype=float).ravel()
        if time.size != values.size or time.size < 2:
            raise ProblemError(
                f"measured target {self.source}: time and body_displacement need the same length >= 2; "
                f"got {time.size} and {values.size}"
            )
        if not (np.all(np.isfinite(time)) and np.all(np.isfinite(values))):
            raise ProblemError(f"measured target {self.source}: values must be finite")
        if np.any(np.diff(time) <= 0):
            raise ProblemError(f"measured target {self.source}: time must be strictly increasing")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "body_displacement", values)


@dataclass(frozen=True, eq=False)
class RoadCase:
    """One road of the fit: the road, its weight ``w_r`` and its target.

    ``target`` is None for the passive car's response, or a :class:`MeasuredTarget`.
    """

    name: str
    road: Any
    weight: float = 1.0
    target: MeasuredTarget | None = None


@dataclass(frozen=True)
class DesignSpace:
    """Bounds and initial guess of the six design parameters (SI; pressure absolute)."""

    lower: Mapping[str, float]
    upper: Mapping[str, float]
    initial: Mapping[str, float]
    scaling: str = "log"

    def __post_init__(self) -> None:
        for name in DESIGN_PARAMETERS:
            for part in ("lower", "upper", "initial"):
                value = getattr(self, part).get(name)
                if value is None or not math.isfinite(value) or value <= 0:
                    raise ProblemError(f"design.{name}.{part} must be a finite number > 0; got {value!r}")
            low, high, guess = self.lower[name], self.upper[name], self.initial[name]
            if not low < high:
                raise ProblemError(f"design.{name}: lower bound {low:g} must be below upper bound {high:g}")
            if not low <= guess <= high:
                raise ProblemError(f"design.{name}.initial must be within [{low:g}, {high:g}]; got {guess:g}")
        if self.scaling not in SCALINGS:
            raise ProblemError(f"design scaling must be one of {', '.join(SCALINGS)}; got {self.scaling!r}")

    def to_unit(self, design: Mapping[str, float]) -> np.ndarray:
        """Design parameters -> scaled coordinates in [0, 1] (log or linear in the box)."""
        low = np.array([self.lower[n] for n in DESIGN_PARAMETERS])
        high = np.array([self.upper[n] for n in DESIGN_PARAMETERS])
        value = np.array([design[n] for n in DESIGN_PARAMETERS], dtype=float)
        if self.scaling == "log":
            return np.log(value / low) / np.log(high / low)
        return (value - low) / (high - low)

    def from_unit(self, theta: Any) -> dict[str, Any]:
        """Scaled coordinates -> design parameters (works on NumPy and CasADi values)."""
        result = {}
        for i, name in enumerate(DESIGN_PARAMETERS):
            low, high = self.lower[name], self.upper[name]
            if self.scaling == "log":
                result[name] = low * (high / low) ** theta[i]
            else:
                result[name] = low + (high - low) * theta[i]
        return result


@dataclass(frozen=True, eq=False)
class Problem:
    """An air-spring identification problem.

    Attributes
    ----------
    passive_parameters : mapping
        The passive quarter car (every name of ``PASSIVE_PARAMETERS``); its masses
        and tyre are also the air car's.
    constants : mapping
        The air spring's constants (model.md section 2).
    design : DesignSpace
        Bounds, initial guess and scaling of the six design parameters.
    roads : tuple of RoadCase
        The roads fitted jointly, sharing the design.
    checks : tuple of roads
        Roads only evaluated (integrated) at the identified design, not fitted.
    horizon : float
        Duration of every road, s.
    mesh : mapping
        ``scheme``, ``degree``, ``intervals_per_second``, ``coarse_intervals_per_second``
        (a first solve on a coarser mesh; 0 for none), ``grading``.
    eps_schedule : tuple of float
        Smoothing widths (m/s), largest first; the last is the final one.
    solver : mapping
        Ipopt options (without the ``ipopt.`` prefix).
    validation : mapping
        ``reltol``, ``abstol``, ``sample_step`` of the integrator check.
    source : str
        The file it came from, for messages.
    title : str
        One line saying what the problem is.
    multistart : mapping
        Exploration settings of :func:`airspring.multistart.multistart`: the
        ``horizon`` (the first seconds of every road), mesh
        (``intervals_per_second``) and ``max_iter`` of each start, and how many of
        the best distinct optima to ``refine`` on the final mesh.
    static_load : bool
        Enforce ``(p_i - p_atm) A_e = m_s g`` (the bag carries the body); the
        identification then also solves the free case and reports the difference.
    """

    passive_parameters: Mapping[str, float]
    constants: Mapping[str, float]
    design: DesignSpace
    roads: tuple[RoadCase, ...]
    horizon: float = 20.0
    checks: tuple[Any, ...] = ()
    mesh: Mapping[str, Any] = field(
        default_factory=lambda: {
            "scheme": "radau",
            "degree": 4,
            "intervals_per_second": 40.0,
            "coarse_intervals_per_second": 20.0,
            "grading": 1.0,
        }
    )
    eps_schedule: tuple[float, ...] = (1e-2, 1e-3)
    solver: Mapping[str, Any] = field(default_factory=dict)
    validation: Mapping[str, Any] = field(
        default_factory=lambda: {"reltol": 1e-10, "abstol": 1e-12, "sample_step": 1e-3, "max_gap": 5e-4}
    )
    source: str = "<problem>"
    title: str = ""
    static_load: bool = False
    multistart: Mapping[str, Any] = field(
        default_factory=lambda: {"horizon": 4.0, "intervals_per_second": 20.0, "max_iter": 150, "refine": 3}
    )

    def __post_init__(self) -> None:
        if not self.roads:
            raise ProblemError(f"[[roads]] in {self.source}: at least one road is needed")
        names = [case.name for case in self.roads]
        if len(set(names)) != len(names):
            raise ProblemError(f"{self.source}: road names must be unique; got {', '.join(names)}")
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ProblemError(f"horizon in {self.source} must be a finite number > 0 s; got {self.horizon}")
        if not self.eps_schedule or any(not (math.isfinite(e) and e > 0) for e in self.eps_schedule):
            raise ProblemError(f"eps_schedule in {self.source} must be positive numbers; got {self.eps_schedule}")

    @property
    def vehicle_parameters(self) -> dict[str, float]:
        """The air car's share of the passive parameters (sprung mass, wheel, tyre)."""
        return {n: float(self.passive_parameters[n]) for n in VEHICLE_PARAMETERS}

    def static_load_start(self, design: Mapping[str, float]) -> dict[str, float]:
        """A design near ``design`` that carries the body: the pressure set from the bag
        area, or, where that pressure leaves the box, the bag diameter set from the
        pressure bound."""
        from airspring.air_spring import GRAVITY

        load = float(self.passive_parameters["sprung_mass"]) * GRAVITY
        atmosphere = float(self.constants["atmospheric_pressure"])
        lower, upper = self.design.lower, self.design.upper
        result = dict(design)
        area = math.pi * design["bag_diameter"] ** 2 / 4
        pressure = atmosphere + load / area
        if lower["initial_pressure"] <= pressure <= upper["initial_pressure"]:
            result["initial_pressure"] = pressure
            return result
        pressure = min(max(pressure, lower["initial_pressure"]), upper["initial_pressure"])
        diameter = math.sqrt(4 * load / (math.pi * (pressure - atmosphere))) if pressure > atmosphere else upper["bag_diameter"]
        result["initial_pressure"] = pressure
        result["bag_diameter"] = min(max(diameter, lower["bag_diameter"]), upper["bag_diameter"])
        return result

    def with_options(self, **changes: Any) -> Problem:
        """A copy with some fields replaced (e.g. a shorter horizon for a test)."""
        return replace(self, **changes)

"""The identification problem as data: what to fit, to what, on which roads.

:class:`Problem` is what :func:`airspring.fit.identification.identify` solves. It is
usually read from a TOML file by :func:`airspring.problem.loader.load_problem`, but
can be built directly in code.
"""

from __future__ import annotations

import hashlib
import math
import pickle
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import AirspringError, ProblemError
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.registry import DEFAULT, element
from airspring.problem.schema import coerce
from airspring.registry import VEHICLE_PARAMETERS, quantity, unit
from airspring.settings import (
    SETTINGS_TABLES,
    ContinuationSettings,
    LimitSettings,
    MeshSettings,
    MultistartSettings,
    ObjectiveSettings,
    SmoothingSettings,
    SolverSettings,
    ValidationSettings,
)

__all__ = [
    "Problem",
    "RoadCase",
    "MeasuredTarget",
    "DesignSpace",
    "SCALINGS",
    "ROAD_NAME_PATTERN",
    "RESERVED_ROAD_NAMES",
    "road_name_problem",
    "check_road_names",
]

SCALINGS = ("log", "linear")

#: A road's name names its output files (``<name>.csv``, ``<name>.png`` in the output
#: folder), so it is a short slug: no path separator, no dot, no control character.
ROAD_NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")

#: Names a road may not take, compared without case (case-insensitive file systems):
#: the other files of an output folder (``overview.png``, ``result.json``,
#: ``multistart.json``, ``starts/``) and the device names of Windows.
RESERVED_ROAD_NAMES = frozenset(
    ("overview", "result", "multistart", "starts", "con", "prn", "aux", "nul")
    + tuple(f"com{i}" for i in range(1, 10))
    + tuple(f"lpt{i}" for i in range(1, 10))
)


def _shown_name(name: str) -> str:
    if len(name) <= 40:
        return repr(name)
    return f"{name[:40]!r}... ({len(name)} characters)"


def road_name_problem(name: object) -> str | None:
    """Why ``name`` cannot name a road, as the end of a sentence ``"<key> ... must ..."``; None if it can."""
    if not isinstance(name, str):
        return f"must be a string; got {name!r}"
    if not ROAD_NAME_PATTERN.fullmatch(name):
        return (
            "must be 1 to 64 letters, digits, '_' or '-', starting with a letter or a digit "
            f"(it names the output files <name>.csv and <name>.png); got {_shown_name(name)}"
        )
    if name.casefold() in RESERVED_ROAD_NAMES:
        return (
            "must not be a reserved name (overview, result, multistart, starts: other files of the output "
            f"folder; con, prn, aux, nul, com1-com9, lpt1-lpt9: devices on Windows), in any case; got {name!r}"
        )
    return None


def check_road_names(entries: Sequence[tuple], source: str) -> None:
    """Every road name a safe slug (:func:`road_name_problem`), and no two alike without case.

    ``entries`` are ``(key, name)`` or ``(key, name, defaulted)`` tuples, fitted
    roads first, the key as a message shows it (``"roads[0].name"``);
    ``defaulted`` says the name was not given (a road's name defaults to its kind).

    Raises
    ------
    ProblemError
        Naming the key, the rule and the name given.
    """
    seen: dict[str, tuple[str, str, bool]] = {}
    for entry in entries:
        key, name = entry[0], entry[1]
        defaulted = bool(entry[2]) if len(entry) > 2 else False
        problem = road_name_problem(name)
        if problem is not None:
            raise ProblemError(f"{key} in {source} {problem}")
        folded = str(name).casefold()
        if folded in seen:
            other_key, other, other_defaulted = seen[folded]
            raise ProblemError(
                f"{key} in {source} must differ from {other_key} = {other!r}"
                + (" (not given: the road's kind)" if other_defaulted else "")
                + ", without regard to case, since every road names its output files <name>.csv and <name>.png; "
                f"got {name!r}" + (" (not given: a road's name defaults to its kind)" if defaulted else "")
            )
        seen[folded] = (key, str(name), defaulted)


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



def _guess(name: str, low: float, high: float, start: Mapping[str, float] | None) -> float:
    """The initial guess of a design parameter without one: ``start``'s value where it lies in
    ``[low, high]``, else the geometric mean of the bounds."""
    value = None if start is None else start.get(name)
    return float(value) if value is not None and low <= value <= high else math.sqrt(low * high)

@dataclass(frozen=True)
class DesignSpace:
    """Bounds and initial guess of an air spring's design parameters (SI; pressure absolute).

    The parameters are the keys of ``lower``, in its order (an element's
    :attr:`~airspring.physics.springs.base.AirSpring.design_parameters`); every
    bound and guess is a finite number > 0 (the box is scaled logarithmically by
    default).
    """

    lower: Mapping[str, float]
    upper: Mapping[str, float]
    initial: Mapping[str, float]
    scaling: str = "log"

    def __post_init__(self) -> None:
        names = tuple(self.lower)
        if not names:
            raise ProblemError("design: at least one design parameter is needed")
        for part in ("upper", "initial"):
            if set(getattr(self, part)) != set(names):
                raise ProblemError(f"design: {part} must give the parameters of lower ({', '.join(names)}); got "
                                   f"{', '.join(getattr(self, part))}")
        for name in names:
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

    @property
    def names(self) -> tuple[str, ...]:
        """The design parameters, in the order of the scaled coordinates."""
        return tuple(self.lower)

    @classmethod
    def of(cls, names: tuple[str, ...], *, scaling: str = "log", start: Mapping[str, float] | None = None) -> DesignSpace:
        """The registry's box of each design parameter (:attr:`airspring.fields.Field.box`: the
        article's Table 1 for its six, an element's own for its), the initial guess ``start``'s
        value (an element's :attr:`~airspring.physics.springs.base.AirSpring.start_design`) where
        it is inside the box, else the geometric mean of the bounds: what a problem file's
        ``[design]`` table gives when it says nothing."""
        boxes = {}
        for name in names:
            box = quantity(name).box
            if box is None:
                raise ProblemError(f"design parameter {name} has no box in the registry; give its bounds "
                                   "(DesignSpace(lower, upper, initial)) or register it with box=(lower, upper)")
            boxes[name] = (float(box[0]), float(box[1]))
        return cls({n: b[0] for n, b in boxes.items()}, {n: b[1] for n, b in boxes.items()},
                   {n: _guess(n, *b, start) for n, b in boxes.items()}, scaling=scaling)

    @classmethod
    def from_table(cls, table: Mapping[str, Any], *, scaling: str, source: str, prefix: str = "design",
                   names: tuple[str, ...] | None = None, start: Mapping[str, float] | None = None) -> DesignSpace:
        """The box of a validated ``[design]`` table (``<prefix>.<name>.lower/upper/initial``,
        an initial guess defaulting to ``start``'s value inside the bounds, else the geometric
        mean of the bounds, as :meth:`of`), with errors that
        name the file, the key, the range and the value. Shared by the quarter-car, the
        full-car (``prefix="design.front"``) and the rig problem files; ``names`` are the
        element's design parameters (default: the table's subtables)."""
        lower, upper, initial = {}, {}, {}
        for name in names or tuple(k for k, v in table.items() if isinstance(v, Mapping)):
            entry = table[name]
            low, high = entry["lower"], entry["upper"]
            if not low < high:
                raise ProblemError(f"{prefix}.{name} in {source}: lower bound {low:g} must be below upper bound "
                                   f"{high:g} {unit(name)}")
            guess = _guess(name, low, high, start) if entry["initial"] is None else entry["initial"]
            if not low <= guess <= high:
                raise ProblemError(f"{prefix}.{name}.initial in {source} must be within [{low:g}, {high:g}] "
                                   f"{unit(name)}; got {guess:g}")
            lower[name], upper[name], initial[name] = low, high, guess
        return cls(lower, upper, initial, scaling=scaling)

    def to_unit(self, design: Mapping[str, float]) -> np.ndarray:
        """Design parameters -> scaled coordinates in [0, 1] (log or linear in the box)."""
        low = np.array([self.lower[n] for n in self.names])
        high = np.array([self.upper[n] for n in self.names])
        value = np.array([design[n] for n in self.names], dtype=float)
        if self.scaling == "log":
            return np.log(value / low) / np.log(high / low)
        return (value - low) / (high - low)

    def to_unit_symbolic(self, design: Mapping[str, Any]) -> Any:
        """:meth:`to_unit` of CasADi values (the export's symbolic design): a column."""
        low = ca.DM([self.lower[n] for n in self.names])
        high = ca.DM([self.upper[n] for n in self.names])
        value = ca.vertcat(*[design[n] for n in self.names])
        if self.scaling == "log":
            return ca.log(value / low) / ca.log(high / low)
        return (value - low) / (high - low)

    def from_unit(self, theta: Any) -> dict[str, Any]:
        """Scaled coordinates -> design parameters (works on NumPy and CasADi values)."""
        result = {}
        for i, name in enumerate(self.names):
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
        Bounds, initial guess and scaling of the air spring's design parameters.
    roads : tuple of RoadCase
        The roads fitted jointly, sharing the design.
    checks : tuple of roads
        Roads only evaluated (integrated) at the identified design, not fitted.
    horizon : float
        Duration of every road, s.
    mesh : MeshSettings
        Collocation scheme, degree and intervals per second (:mod:`airspring.settings`).
    smoothing : SmoothingSettings
        Smoothing widths (m/s), largest first; the last is the final one
        (also :attr:`eps_schedule`).
    solver : SolverSettings
        Ipopt options.
    validation : ValidationSettings
        Tolerances, sample step and gap limit of the integrator check.
    source : str
        The file it came from, for messages.
    title : str
        One line saying what the problem is.
    multistart : MultistartSettings
        How each start of :func:`airspring.fit.multistart.multistart` explores
        and how many of the best distinct optima are refined.
    limits : LimitSettings
        The largest problem accepted when loaded (:mod:`airspring.problem.size`).
    objective : ObjectiveSettings
        The weights of the objective's terms: the body displacement (the
        article's objective, weight 1 by default) and the ride quantities
        (W_k-weighted body acceleration, suspension travel, dynamic tyre load).
    continuation : ContinuationSettings
        The first solve on the first seconds of every road, whose design starts the
        full horizon (:func:`airspring.fit.identification.continuation`).
    air_spring_model : str
        The name of the air-spring element the design is identified for
        (:mod:`airspring.physics.springs`): GENSYS (model.md section 2, the
        article's, the default) or the polytropic two-volume spring (section 8), or
        any registered element; :attr:`spring` is the element itself.
    static_load : bool
        Enforce ``(p_i - p_atm) A_e = m_s g`` (the bag carries the body); the
        identification then also solves the free case and reports the difference.
    spring_target : mapping or None
        The ``[target]`` spring the roads' targets were simulated on
        (:mod:`airspring.problem.spring_target`).
    """

    passive_parameters: Mapping[str, float]
    constants: Mapping[str, float]
    design: DesignSpace
    roads: tuple[RoadCase, ...]
    horizon: float = 20.0
    checks: tuple[Any, ...] = ()
    mesh: MeshSettings = field(default_factory=MeshSettings)
    smoothing: SmoothingSettings = field(default_factory=SmoothingSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)
    validation: ValidationSettings = field(default_factory=ValidationSettings)
    source: str = "<problem>"
    title: str = ""
    static_load: bool = False
    multistart: MultistartSettings = field(default_factory=MultistartSettings)
    limits: LimitSettings = field(default_factory=LimitSettings)
    objective: ObjectiveSettings = field(default_factory=ObjectiveSettings)
    air_spring_model: str = DEFAULT
    continuation: ContinuationSettings = field(default_factory=ContinuationSettings)
    #: The ``[target]`` spring whose car the roads' targets come from (:mod:`airspring.problem.spring_target`):
    #: its ``air_spring``, ``design``, ``noise`` and ``seed``; None: the passive car or measured targets.
    spring_target: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        try:
            spring = element(self.air_spring_model, self.constants)
        except AirspringError as error:
            raise ProblemError(f"air_spring.model in {self.source}: {error}") from None
        object.__setattr__(self, "air_spring_model", spring.name)
        object.__setattr__(self, "_spring", spring)
        if self.design.names != spring.design_parameters:
            raise ProblemError(f"[design] in {self.source}: the {spring.name} air spring's design parameters are "
                               f"{', '.join(spring.design_parameters)}; the box gives {', '.join(self.design.names)}")
        for name, cls in SETTINGS_TABLES.items():
            object.__setattr__(self, name, coerce(cls, getattr(self, name), source=self.source, error=ProblemError))
        if not self.roads:
            raise ProblemError(f"[[roads]] in {self.source}: at least one road is needed")
        weights = self.objective.weights
        if not any(w > 0 for w in weights.values()):
            raise ProblemError(f"[objective] in {self.source}: at least one weight must be > 0; got "
                               + ", ".join(f"{k} = {v:g}" for k, v in weights.items()))
        measured = [c.name for c in self.roads if c.target is not None]
        if measured and self.objective.ride_terms:
            raise ProblemError(
                f"[objective] in {self.source}: {', '.join(self.objective.ride_terms)} need the passive car's "
                f"response, but road(s) {', '.join(measured)} fit a measured body displacement; set their weights to 0")
        check_road_names(
            [(f"roads[{i}].name", case.name) for i, case in enumerate(self.roads)]
            + [(f"checks[{i}].name", getattr(road, "name", None)) for i, road in enumerate(self.checks)],
            self.source,
        )
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ProblemError(f"horizon in {self.source} must be a finite number > 0 s; got {self.horizon}")
        eps = self.smoothing.eps
        if not eps:
            raise ProblemError(f"smoothing.eps in {self.source} must hold at least one width")
        if any(b > a for a, b in zip(eps, eps[1:])):
            raise ProblemError(f"smoothing.eps in {self.source} must not increase; got {list(eps)}")

    @property
    def eps_schedule(self) -> tuple[float, ...]:
        """The smoothing widths (m/s), largest first; the last is the final one."""
        return self.smoothing.eps

    @property
    def vehicle_parameters(self) -> dict[str, float]:
        """The air car's share of the passive parameters (sprung mass, wheel, tyre)."""
        return {n: float(self.passive_parameters[n]) for n in VEHICLE_PARAMETERS}

    @property
    def spring(self) -> AirSpring:
        """The air-spring element identified (:attr:`air_spring_model` with the problem's constants)."""
        return self._spring

    def static_load_start(self, design: Mapping[str, float]) -> dict[str, float]:
        """A design in the box near ``design`` that carries the body
        (:meth:`~airspring.physics.springs.base.AirSpring.carrying_design`)."""
        return self.spring.carrying_design(design, float(self.passive_parameters["sprung_mass"]), self.design.lower,
                                           self.design.upper)

    def content_key(self) -> bytes:
        """A digest of everything the problem holds (its pickle): equal problems have equal keys,
        in any process (the caches of built levels and of reference simulations use it)."""

        return hashlib.sha256(pickle.dumps(self)).digest()

    def with_options(self, **changes: Any) -> Problem:
        """A copy with some fields replaced (e.g. a shorter horizon for a test).

        A settings group given as a mapping changes only the keys it names
        (``mesh={"degree": 3}``); ``eps_schedule=(...)`` sets ``smoothing.eps``;
        another ``air_spring_model`` whose design parameters differ gets their
        registry box (:meth:`DesignSpace.of`) unless ``design`` is given.
        """
        if "eps_schedule" in changes:
            changes["smoothing"] = {"eps": tuple(changes.pop("eps_schedule"))}
        if "air_spring_model" in changes and "design" not in changes:  # another element: its own box, if its own
            spring = element(changes["air_spring_model"], changes.get("constants", self.constants))
            if spring.design_parameters != self.design.names:
                changes["design"] = DesignSpace.of(spring.design_parameters, scaling=self.design.scaling,
                                                   start=spring.start_design)
        for name in SETTINGS_TABLES:
            value = changes.get(name)
            if isinstance(value, Mapping):
                changes[name] = replace(getattr(self, name), **{k: tuple(v) if isinstance(v, list) else v for k, v in value.items()})
        return replace(self, **changes)

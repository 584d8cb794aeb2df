"""The full car's identification problem: read and check ``problems/full_car.toml``.

A full-car problem (issue 12, model.md section 9) identifies the air springs of
the front and the rear axle together (left equals right: 6 design parameters
per air axle, 12 with both), so that the air car's body heave, pitch and roll
match the passive car's of the same vehicle (Table 2, kept whole) on every
road. It is told from a quarter-car problem by its top-level key
``model = "full_car"`` (:func:`is_full_car_problem`).

The file's tables: ``[vehicle]`` (the Table 2 file), ``[air_spring]`` (the
constants and the model of each axle), ``[design.front.*]`` and
``[design.rear.*]`` (the Table 1 box and the start, as a quarter-car problem's
``[design.*]``), ``[start]`` (a quarter-car problem whose identified design
starts both axles instead), ``[track]`` (the speed and the right track's phase every road
entry gets unless it gives its own), ``[[roads]]`` and ``[[checks]]`` (road
tables as :func:`airspring.car.roads.car_road` reads them, plus ``weight`` for
a fitted road), ``[outputs]`` (the weight of heave, pitch and roll), and the
quarter car's ``[mesh]``, ``[smoothing]``, ``[solver]``, ``[validation]``,
``[limits]`` and ``[multistart]`` (:mod:`airspring.settings`).

Output weights: an output whose weight is not given gets, on every road, the
inverse of the passive car's mean square of that output on that road, so the
objective is the sum over roads and outputs of the squared NRMSE and heave (m),
pitch and roll (rad) count alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, ClassVar

from airspring.car.roads import car_road
from airspring.car.size import check_full_car_size
from airspring.errors import AirspringError, ProblemError
from airspring.physics.full_car import CORNERS, KINEMATICS, PASSIVE, axle_of, axle_springs, design_positions
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.registry import DEFAULT, element_class, names
from airspring.problem.data import data_path, resolve_data
from airspring.problem.loader import design_parameter_section
from airspring.problem.parameter_sets import load_air_spring_constants, load_vehicle
from airspring.problem.problem import SCALINGS, DesignSpace, check_road_names
from airspring.problem.schema import Field, Section, coerce, display_path, load_toml, validate
from airspring.registry import FULL_CAR_AXLES
from airspring.settings import (
    LimitSettings,
    MeshSettings,
    MultistartSettings,
    SmoothingSettings,
    SolverSettings,
    ValidationSettings,
    from_table,
    section,
)

__all__ = [
    "FullCarProblem",
    "CarRoadCase",
    "OUTPUTS",
    "FULL_CAR_SECTION",
    "is_full_car_problem",
    "load_full_car_problem",
]

#: The body outputs fitted, in this order (states of both cars).
OUTPUTS = ("body_heave", "body_pitch", "body_roll")
#: An output whose passive mean square on a road is below this share of the largest
#: output's (relative to its own scale: 1e-12 of m^2 or rad^2) is not excited there.
_NOT_EXCITED = 1e-12
_PERIODIC = ("sine", "square", "sawtooth")
_SETTINGS = {"mesh": MeshSettings, "smoothing": SmoothingSettings, "solver": SolverSettings,
             "validation": ValidationSettings, "limits": LimitSettings, "multistart": MultistartSettings}


def is_full_car_problem(document: Any) -> bool:
    """Whether a parsed problem file is a full-car problem (its top-level ``model = "full_car"``)."""
    return isinstance(document, Mapping) and document.get("model") == "full_car"


@dataclass(frozen=True, eq=False)
class CarRoadCase:
    """One fitted road of the full car: the road of the four corners and its weight ``w_r``."""

    name: str
    road: Any
    weight: float = 1.0


@dataclass(frozen=True, eq=False)
class FullCarProblem:
    """A full-car identification problem (module notes).

    Attributes
    ----------
    vehicle : Vehicle
        The full car (``models/article_vehicle.toml``, Table 2, whole).
    constants : mapping
        The air spring's constants (model.md section 2).
    suspensions : mapping
        ``{"front": ..., "rear": ...}``, each an air-spring element's name
        (:mod:`airspring.physics.springs`) or ``"passive"`` (that axle keeps its
        Table 2 spring and damper); :attr:`springs` holds the elements.
    designs : mapping
        A :class:`~airspring.problem.problem.DesignSpace` per design position
        (:attr:`positions`): per air axle, or per air corner with ``symmetric`` False.
    symmetric : bool
        Left equals right: one design per air axle (the default), or each corner its own.
    static_load : bool
        Enforce that every air corner's spring carries its corner weight at rest
        (``(p_i - p_atm) A_e = m_corner g`` for a bag; :meth:`corner_masses`).
    roads, checks : tuple
        Fitted :class:`CarRoadCase` and checked roads (:class:`airspring.car.roads.CarRoad`).
    output_weights : mapping
        Weight of each of :data:`OUTPUTS`; None: the inverse of the passive car's
        mean square of that output on each road.
    kinematics : {"small_angle", "exact"}
        The body kinematics of both cars (:func:`airspring.physics.full_car.build_full_car`);
        with "small_angle" a problem whose passive car leaves the small-angle range is
        refused (:func:`airspring.car.kinematics.check_small_angles`).
    """

    vehicle: Any
    constants: Mapping[str, float]
    suspensions: Mapping[str, str]
    designs: Mapping[str, DesignSpace]
    roads: tuple[CarRoadCase, ...]
    horizon: float = 4.0
    checks: tuple[Any, ...] = ()
    output_weights: Mapping[str, float | None] = field(default_factory=lambda: dict.fromkeys(OUTPUTS))
    mesh: MeshSettings = field(default_factory=MeshSettings)
    smoothing: SmoothingSettings = field(default_factory=SmoothingSettings)
    solver: SolverSettings = field(default_factory=SolverSettings)
    validation: ValidationSettings = field(default_factory=ValidationSettings)
    limits: LimitSettings = field(default_factory=LimitSettings)
    #: How each start of a multistart explores (``--starts N``, :mod:`airspring.car.multistart`).
    multistart: MultistartSettings = field(default_factory=MultistartSettings)
    #: A quarter-car problem file whose identified design starts both air axles (``[start] quarter_car``);
    #: None: the ``[design]`` initial guesses.
    seed_problem: Path | None = None
    #: How the one multistart engine draws, solves and tells apart full-car starts
    #: (:func:`airspring.fit.kinds.fit_kind` imports it where a start runs).
    fit_kind_path: ClassVar[str] = "airspring.car.multistart:FULL_CAR"
    symmetric: bool = True
    static_load: bool = False
    source: str = "<full-car problem>"
    title: str = ""
    kinematics: str = "small_angle"

    def __post_init__(self) -> None:
        if self.kinematics not in KINEMATICS:
            raise ProblemError(f"kinematics in {self.source} must be one of {', '.join(map(repr, KINEMATICS))}; "
                               f"got {self.kinematics!r}")
        for name, cls in _SETTINGS.items():
            object.__setattr__(self, name, coerce(cls, getattr(self, name), source=self.source, error=ProblemError))
        for axle in FULL_CAR_AXLES:
            kind = self.suspensions.get(axle)
            if kind != PASSIVE and kind not in names():
                raise ProblemError(f"air_spring.{axle} in {self.source} must be one of "
                                   f"{', '.join(map(repr, (*names(), PASSIVE)))}; got {kind!r}")
        object.__setattr__(self, "_springs", axle_springs(self.suspensions["front"], self.suspensions["rear"],
                                                          self.constants))
        if not self.air_axles:
            raise ProblemError(f"air_spring in {self.source}: at least one axle must have an air spring "
                               f"(front and rear are both 'passive': nothing to identify)")
        missing = [p for p in self.positions if p not in self.designs]
        if missing:
            raise ProblemError(f"design in {self.source}: no design space for {', '.join(missing)} "
                               f"({'axles' if self.symmetric else 'corners'} with an air spring)")
        for position in self.positions:
            spring = self.spring_at(position)
            if self.designs[position].names != spring.design_parameters:
                raise ProblemError(f"design.{position} in {self.source}: the {spring.name} air spring's design "
                                   f"parameters are {', '.join(spring.design_parameters)}; the box gives "
                                   f"{', '.join(self.designs[position].names)}")
        if self.static_load:
            without = [a for a in self.air_axles if not self._springs[a].has_static_force]
            if without:
                raise ProblemError(f"design.static_load in {self.source}: the {', '.join(without)} axle's "
                                   f"{self._springs[without[0]].name} element has no static force to carry its "
                                   "corner's weight; set static_load = false")
        if not self.roads:
            raise ProblemError(f"[[roads]] in {self.source}: at least one road is needed")
        check_road_names([(f"roads[{i}].name", c.name) for i, c in enumerate(self.roads)]
                         + [(f"checks[{i}].name", getattr(r, "name", None)) for i, r in enumerate(self.checks)],
                         self.source)
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ProblemError(f"horizon in {self.source} must be a finite number > 0 s; got {self.horizon}")
        eps = self.smoothing.eps
        if any(b > a for a, b in zip(eps, eps[1:])):
            raise ProblemError(f"smoothing.eps in {self.source} must not increase; got {list(eps)}")
        unknown = [k for k in self.output_weights if k not in OUTPUTS]
        if unknown:
            raise ProblemError(f"outputs in {self.source}: unknown output {unknown[0]!r}; valid: {', '.join(OUTPUTS)}")

    @property
    def springs(self) -> dict[str, AirSpring | None]:
        """Each axle's air-spring element, None for a passive axle."""
        return dict(self._springs)

    @property
    def air_axles(self) -> tuple[str, ...]:
        """The axles whose design is identified, front first."""
        return tuple(a for a in FULL_CAR_AXLES if self._springs[a] is not None)

    @property
    def positions(self) -> tuple[str, ...]:
        """Where the designs sit, in order: the air axles, or with ``symmetric`` False the air corners
        (:func:`airspring.physics.full_car.design_positions`)."""
        return design_positions(self._springs, self.symmetric)

    def spring_at(self, position: str) -> AirSpring:
        """The element of a design position (an axle or a corner)."""
        return self._springs[axle_of(position)]

    def corners_of(self, position: str) -> tuple[str, ...]:
        """The corners a design position sets: both of an axle's, or the corner itself."""
        return tuple(c for c in CORNERS if position in (c, axle_of(c)))

    def corner_masses(self) -> dict[str, float]:
        """The body mass each corner carries at rest (kg): the lever rule between the axles (the
        centre of gravity ``l_1`` behind the front axle, ``l_2`` ahead of the rear), then half to
        each side (the centre of gravity on the centre line). Pitch and roll inertia play no part
        at rest."""
        l1, l2 = float(self.vehicle.front_axle_distance), float(self.vehicle.rear_axle_distance)
        mass = float(self.vehicle.sprung_mass)
        share = {"front": l2 / (l1 + l2) / 2, "rear": l1 / (l1 + l2) / 2}
        return {c: mass * share[axle_of(c)] for c in CORNERS}

    def position_mass(self, position: str) -> float:
        """The body mass one corner of a design position carries at rest (each of an axle's two corners
        carries the same)."""
        return self.corner_masses()[self.corners_of(position)[0]]

    @property
    def design_names(self) -> tuple[str, ...]:
        """``initial_pressure_front, ..., pipe_diameter_rear`` (or ``..._front_left, ...`` per corner):
        the NLP's design, in order."""
        return tuple(f"{n}_{p}" for p in self.positions for n in self.spring_at(p).design_parameters)

    @property
    def eps_schedule(self) -> tuple[float, ...]:
        return self.smoothing.eps

    @property
    def initial_designs(self) -> dict[str, dict[str, float]]:
        """The problem's own start, per design position."""
        return {p: dict(self.designs[p].initial) for p in self.positions}

    @property
    def wheelbase(self) -> float:
        return float(self.vehicle.front_axle_distance + self.vehicle.rear_axle_distance)

    def with_options(self, **changes: Any) -> FullCarProblem:
        """A copy with some fields replaced; a settings group given as a mapping changes only its keys."""
        if "eps_schedule" in changes:
            changes["smoothing"] = {"eps": tuple(changes.pop("eps_schedule"))}
        if changes.get("symmetric", self.symmetric) != self.symmetric and "designs" not in changes:
            # the same boxes, per axle (one of its corners') or per corner (its axle's)
            by_axle = {axle_of(p): space for p, space in self.designs.items()}
            changes["designs"] = by_axle if changes["symmetric"] else corner_spaces(by_axle)
        for name in _SETTINGS:
            value = changes.get(name)
            if isinstance(value, Mapping):
                changes[name] = replace(getattr(self, name), **{k: tuple(v) if isinstance(v, list) else v
                                                                 for k, v in value.items()})
        return replace(self, **changes)


# -- the file's schema ---------------------------------------------------------


def _design_section(axle: str, spring: type[AirSpring]) -> Section:
    return Section(axle, f"The {axle} axle's air spring (both corners): bounds and initial guess, the registry's box "
                   "(Table 1) by default.", (), tuple(design_parameter_section(n) for n in spring.design_parameters))


def full_car_section(front: type[AirSpring], rear: type[AirSpring]) -> Section:
    """The schema of a full-car problem whose axles carry ``front`` and ``rear`` (their ``[design]``)."""
    return Section(
        "problem",
        "A full-car identification problem (problems/full_car.toml).",
        (
            Field("model", "", "Marks the file as a full-car problem.", kind=str, choices=("full_car",)),
            Field("title", "", "One line saying what the problem is.", kind=str, default=""),
            Field("horizon", "s", "Duration of every road.", default=4.0, minimum=0.0, maximum=3600.0,
                  exclusive_minimum=True),
            Field("kinematics", "", "The body's pitch and roll in both cars: 'small_angle' (linear corner heights; a "
                  "problem whose passive car leaves that range by more than validation.max_gap is refused) or "
                  "'exact' (rotations; uses the vehicle's yaw_inertia).", kind=str, default="small_angle",
                  choices=KINEMATICS),
        ),
        (
            Section("vehicle", "The full car whose passive body response is the target.", (
                Field("file", "", "Built-in vehicle name or a path relative to the problem file.", kind=str,
                      default="article_vehicle"),
            )),
            Section("air_spring", "The air spring of each axle and its constants.", (
                Field("constants", "", "Built-in constants name or a path relative to the problem file.", kind=str,
                      default="air_spring_constants"),
                Field("front", "", "The front axle's suspension in the air car: an air-spring element's name "
                      "(`airspring models`) or 'passive'.", kind=str, default=DEFAULT),
                Field("rear", "", "The rear axle's suspension in the air car: an air-spring element's name or "
                      "'passive'.", kind=str, default=DEFAULT),
            )),
            Section("design", "The design of each air axle (left equals right), or of each corner.", (
                Field("scaling", "", "Map of each box onto [0, 1] in the NLP.", kind=str, default="log", choices=SCALINGS),
                Field("symmetric", "", "Left equals right: one design per air axle; false: each corner its own design "
                      "(four per car, each in its axle's box and from its axle's initial guess).", kind=bool,
                      default=True),
                Field("static_load", "", "Enforce that every air corner's spring carries its corner weight at rest "
                      "((p_i - p_atm) A_e = m_corner g for a bag; the body's weight shared by the lever rule between "
                      "the axles, then half to each side).", kind=bool, default=False),
            ), tuple(_design_section(a, s) for a, s in (("front", front), ("rear", rear)))),
            Section("track", "Road settings the [[roads]] and [[checks]] entries get unless they give their own "
                    "(right and right_phase: periodic roads only).", (
                Field("speed", "m/s", "Driving speed: the rear wheels see the front road (l_1 + l_2) / speed later.",
                      default=None, minimum=0.0, maximum=100.0, exclusive_minimum=True),
                Field("right", "", "The right track: equal to the left (no roll) or shifted by right_phase.", kind=str,
                      default=None, choices=("equal", "phase")),
                Field("right_phase", "degrees", "Phase of the right track ahead of the left (with right = 'phase').",
                      default=None, minimum=-360.0, maximum=360.0),
            )),
            Section("start", "Where the identification starts.", (
                Field("quarter_car", "", "A quarter-car problem (built-in name or a path relative to the problem "
                      "file) identified first: its design starts both axles (its wall time is the full car's too); "
                      "empty: the [design] initial guesses.", kind=str, default=""),
            )),
            Section("outputs", "Weight of each body output in the objective (absent: inverse passive mean square).", tuple(
                Field(name, "1/m^2" if name == "body_heave" else "1/rad^2",
                      f"Weight of {name.replace('_', ' ')}; absent: 1 / its passive mean square on each road.",
                      default=None, minimum=0.0, maximum=1e12) for name in OUTPUTS)),
            *(section(cls, name) for name, cls in _SETTINGS.items()),
        ),
    )


#: The schema of a full-car problem with the default element on both axles, for the docs.
FULL_CAR_SECTION = full_car_section(element_class(DEFAULT), element_class(DEFAULT))

#: Keys of a ``[[roads]]`` entry that are the fit's, not the road's.
_CASE_KEYS = ("weight",)


def _defaults_for(spec: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    """The ``[track]`` settings an entry takes: the speed always, the right track for a periodic road
    that does not say how its right track is made."""
    taken = {k: v for k, v in defaults.items() if k == "speed"}
    if spec.get("kind") in _PERIODIC and "right" not in spec and "right_phase" not in spec:
        taken.update({k: v for k, v in defaults.items() if k in ("right", "right_phase")})
        if taken.get("right") != "phase":
            taken.pop("right_phase", None)
    return taken


def _roads(entries: Any, key: str, defaults: Mapping[str, Any], wheelbase: float, source: str,
           *, fitted: bool) -> list[Any]:
    if entries is None:
        return []
    if not isinstance(entries, list) or not all(isinstance(e, Mapping) for e in entries):
        raise ProblemError(f"{key} in {source} must be an array of tables ([[{key}]]); got {type(entries).__name__}")
    result = []
    for index, entry in enumerate(entries):
        where = f"{key}[{index}] in {source}"
        weight = 1.0
        if "weight" in entry:
            if not fitted:
                raise ProblemError(f"unknown key 'weight' in [[{key}]] entry {index} of {source}: checks are not fitted")
            weight = entry["weight"]
            if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not 0 <= weight <= 1e6:
                raise ProblemError(f"{key}[{index}].weight in {source} must be a number within [0, 1e+06]; "
                                   f"got {weight!r}")
        spec = {k: v for k, v in entry.items() if k not in _CASE_KEYS}
        spec = {**_defaults_for(spec, defaults), **spec}
        try:
            road = car_road(spec, wheelbase=wheelbase, where=where)
        except AirspringError as error:
            raise ProblemError(str(error)) from error
        result.append(CarRoadCase(road.name, road, float(weight)) if fitted else road)
    return result


def corner_spaces(axle_spaces: Mapping[str, DesignSpace]) -> dict[str, DesignSpace]:
    """Four corner designs from one per air axle: each corner starts from, and is bounded by, its axle's."""
    return {c: axle_spaces[axle_of(c)] for c in CORNERS if axle_of(c) in axle_spaces}


def _design_space(table: Mapping[str, Any], axle: str, scaling: str, source: str,
                  spring: type[AirSpring]) -> DesignSpace:
    return DesignSpace.from_table(table, scaling=scaling, source=source, prefix=f"design.{axle}",
                                  names=tuple(k for k, v in table.items() if isinstance(v, Mapping)),
                                  start=spring.start_design)


def _axle_classes(raw: Mapping[str, Any], source: str) -> tuple[type[AirSpring], type[AirSpring]]:
    """The element class of each axle a raw file names (the default element for a passive axle,
    whose [design] table is then ignored)."""
    section = raw.get("air_spring", {})
    classes = []
    for axle in FULL_CAR_AXLES:
        given = section.get(axle, DEFAULT) if isinstance(section, Mapping) else DEFAULT
        if given == PASSIVE:
            classes.append(element_class(DEFAULT))
            continue
        try:
            classes.append(element_class(given))
        except AirspringError:
            raise ProblemError(f"air_spring.{axle} in {source} must be one of "
                               f"{', '.join(map(repr, (*names(), PASSIVE)))}; got {given!r}") from None
    return classes[0], classes[1]


def load_full_car_problem(path: str | Path | None = None) -> FullCarProblem:
    """Load and validate a full-car problem file; None gives ``problems/full_car.toml``.

    Every error names the file, the key, what is allowed and the value given.
    Before anything is built the NLP's size is estimated and a problem that
    would need more than ``limits.max_memory`` is refused
    (:func:`airspring.car.transcription.check_full_car_size`).
    """
    file = data_path("problems", "full_car") if path is None else Path(path)
    source = display_path(file)
    raw = load_toml(file, error=ProblemError)
    if not is_full_car_problem(raw):
        raise ProblemError(f"model in {source} must be 'full_car' for a full-car problem; got {raw.get('model')!r}")
    base = file.parent
    roads_raw, checks_raw = raw.pop("roads", None), raw.pop("checks", None)
    classes = dict(zip(FULL_CAR_AXLES, _axle_classes(raw, source)))
    values = validate(raw, full_car_section(*classes.values()), source=source, error=ProblemError)
    try:
        vehicle = load_vehicle(resolve_data(values["vehicle"]["file"], "models", base))
    except AirspringError as error:
        raise ProblemError(f"vehicle.file = {values['vehicle']['file']!r} in {source}: {error}") from error
    try:
        constants = load_air_spring_constants(resolve_data(values["air_spring"]["constants"], "models", base))
    except AirspringError as error:
        raise ProblemError(f"air_spring.constants = {values['air_spring']['constants']!r} in {source}: {error}") from error
    if roads_raw is None or (isinstance(roads_raw, list) and not roads_raw):
        raise ProblemError(f"missing [[roads]] in {source}: at least one road must be fitted")
    defaults = {k: v for k, v in values["track"].items() if v is not None}
    wheelbase = float(vehicle.front_axle_distance + vehicle.rear_axle_distance)
    roads = _roads(roads_raw, "roads", defaults, wheelbase, source, fitted=True)
    if not any(case.weight > 0 for case in roads):
        raise ProblemError(f"roads[].weight in {source}: at least one fitted road must have a weight > 0; got "
                           f"{', '.join(f'{case.weight:g}' for case in roads)} (with every weight 0 the objective is 0 "
                           "whatever the design: nothing would be fitted)")
    checks = _roads(checks_raw, "checks", defaults, wheelbase, source, fitted=False)
    seed_problem = None
    if values["start"]["quarter_car"]:
        given = values["start"]["quarter_car"]
        advice = ("give a built-in problem name (e.g. 'paper'), a path relative to the problem file, or '' for the "
                  "[design] initial guesses")
        try:
            seed_problem = resolve_data(given, "problems", base)
        except AirspringError as error:
            raise ProblemError(f"start.quarter_car = {given!r} in {source}: no such problem file ({error}); "
                               f"{advice}") from error
        if not seed_problem.is_file():
            raise ProblemError(f"start.quarter_car = {given!r} in {source}: no such problem file "
                               f"({display_path(seed_problem)}); {advice}")
    suspensions = {a: values["air_spring"][a] for a in FULL_CAR_AXLES}
    symmetric = values["design"]["symmetric"]
    axle_designs = {a: _design_space(values["design"][a], a, values["design"]["scaling"], source, classes[a])
                    for a in FULL_CAR_AXLES if suspensions[a] != PASSIVE}
    designs = axle_designs if symmetric else corner_spaces(axle_designs)
    problem = FullCarProblem(
        vehicle=vehicle,
        constants=constants,
        suspensions=suspensions,
        designs=designs,
        roads=tuple(roads),
        horizon=values["horizon"],
        checks=tuple(checks),
        output_weights=dict(values["outputs"]),
        seed_problem=seed_problem,
        symmetric=symmetric,
        static_load=values["design"]["static_load"],
        source=source,
        title=values["title"],
        kinematics=values["kinematics"],
        **{name: from_table(cls, values[name]) for name, cls in _SETTINGS.items()},
    )
    sample_step = problem.validation.sample_step
    if problem.horizon < 2 * sample_step:
        raise ProblemError(f"horizon in {source} must be at least 2 validation.sample_step = {2 * sample_step:g} s; "
                           f"got {problem.horizon!r}")
    check_full_car_size(problem)
    return problem

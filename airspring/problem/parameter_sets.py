"""Parameter sets: vehicles, air-spring constants and air-spring designs.

The numbers live in TOML files under ``models/`` (one file per source, with
comments citing it); this module defines their schemas, loads and validates
them, and derives the quarter-car parameters of the passive model.

Names and units shared with the other modules:

* :data:`PASSIVE_NAMES` -- parameters of the passive quarter-car model, as
  returned by :func:`quarter_car_parameters`;
* :data:`DESIGN_NAMES` -- air-spring design variables (``[design]`` table);
* :data:`CONSTANT_NAMES` -- air-spring constants (:func:`load_air_spring_constants`);
* :data:`UNITS` -- the SI unit of each of them (``"1"`` for dimensionless).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from types import MappingProxyType
from typing import Final

from airspring.errors import ParameterError
from airspring.problem.data import data_path
from airspring.problem.schema import REQUIRED, Field, Section, check_value, display_path, load_toml, validate
from airspring.registry import CONSTANTS, DESIGN_PARAMETERS, PASSIVE_PARAMETERS, field, quantity, units

__all__ = [
    "AIR_SPRING_CONSTANTS_SECTION",
    "AIR_SPRING_DESIGN_FILE_SECTION",
    "AIR_SPRING_DESIGN_SECTION",
    "CONSTANT_NAMES",
    "CORNER_NAMES",
    "CORNER_SECTION",
    "Corner",
    "DEFAULT_AIR_SPRING_CONSTANTS",
    "DESIGN_NAMES",
    "MASS_SHARES",
    "NONLINEARITY_SECTION",
    "NONLINEARITY_TERMS",
    "PASSIVE_NAMES",
    "UNITS",
    "VEHICLE_SECTION",
    "Vehicle",
    "load_air_spring_constants",
    "load_air_spring_design",
    "load_vehicle",
    "quarter_car_parameters",
    "yaw_inertia_of",
]

# -- schemas -----------------------------------------------------------------

CORNER_NAMES: Final = ("front_left", "front_right", "rear_left", "rear_right")
"""Corners of a full car, as TOML tables ``[corners.<name>]``."""

MASS_SHARES: Final = ("quarter", "axle")
"""Ways to share the sprung mass among corners in :func:`quarter_car_parameters`."""

NONLINEARITY_TERMS: Final = ("spring", "damper", "tyre_spring", "tyre_damper")
"""Terms the nonlinearity coefficient multiplies (per-term overrides of ``zeta``)."""

CORNER_SECTION: Final = Section(
    "corner",
    "Suspension and tyre of one corner.",
    tuple(
        field(n, default=REQUIRED)
        for n in ("spring_stiffness", "damping_coefficient", "tyre_stiffness", "tyre_damping_coefficient", "unsprung_mass")
    ),
)

NONLINEARITY_SECTION: Final = Section(
    "nonlinearity",
    "Empirical nonlinearity coefficient zeta and optional per-term overrides: the "
    "forces gain zeta k_s d^3, zeta c_s d'|d'|, zeta k_t e^3 and zeta c_t e'|e'|.",
    (
        Field(
            "zeta",
            "1/m^2 or s/m",
            "Nonlinearity coefficient of every term (1/m^2 on springs, s/m on dampers).",
            minimum=quantity("spring_nonlinearity").minimum,
            maximum=quantity("spring_nonlinearity").maximum,
        ),
        *(
            field(f"{term}_nonlinearity", f"Override of zeta for the {term.replace('_', ' ')} term", key=term, default=None)
            for term in NONLINEARITY_TERMS
        ),
    ),
)

_VEHICLE_FIELDS: Final = tuple(
    field(n, "Sprung (body) mass M" if n == "sprung_mass" else None, default=REQUIRED)
    for n in ("sprung_mass", "roll_inertia", "pitch_inertia", "front_axle_distance", "rear_axle_distance", "track_width")
)

#: Optional: the body's yaw inertia, used by the exact body kinematics only (not in Table 2).
_YAW_INERTIA: Final = field("yaw_inertia", "Yaw moment of inertia J_z of the sprung mass, used only by the exact body "
                            "kinematics (not in Table 2); absent: J_x + J_y, an ASSUMPTION (the perpendicular-axis "
                            "value of a flat body, an upper bound for any body)", default=None)

VEHICLE_SECTION: Final = Section(
    "vehicle",
    "A full-car parameter set (models/*_vehicle.toml).",
    (*_VEHICLE_FIELDS, _YAW_INERTIA),
    (
        Section(
            "corners",
            "The four corners.",
            (),
            tuple(
                Section(name, f"Corner {name}.", CORNER_SECTION.fields, ()) for name in CORNER_NAMES
            ),
        ),
        NONLINEARITY_SECTION,
    ),
)

AIR_SPRING_CONSTANTS_SECTION: Final = Section(
    "constants",
    "Air-spring constants: gas, flow and pipe-loss coefficients. The defaults are "
    "assumptions of the project (the article gives none).",
    tuple(field(n) for n in CONSTANTS),
)

AIR_SPRING_DESIGN_SECTION: Final = Section(
    "design",
    "Air-spring design variables (physical positivity only; the search box of an "
    "identification belongs to its problem file).",
    tuple(field(n, default=REQUIRED) for n in DESIGN_PARAMETERS),
)

AIR_SPRING_DESIGN_FILE_SECTION: Final = Section(
    "air_spring_design",
    "An air-spring design file (e.g. models/vector_a.toml): [design] and optional "
    "[constants] overrides.",
    (),
    (AIR_SPRING_DESIGN_SECTION, AIR_SPRING_CONSTANTS_SECTION),
)

# -- shared names and units --------------------------------------------------

PASSIVE_NAMES: Final = PASSIVE_PARAMETERS
"""Parameters of the passive quarter-car model, in model order."""

DESIGN_NAMES: Final = tuple(item.name for item in AIR_SPRING_DESIGN_SECTION.fields)
"""Air-spring design variables, in file order."""

CONSTANT_NAMES: Final = tuple(item.name for item in AIR_SPRING_CONSTANTS_SECTION.fields)
"""Air-spring constants, in file order."""


UNITS: Final[Mapping[str, str]] = MappingProxyType(units((*PASSIVE_NAMES, *DESIGN_NAMES, *CONSTANT_NAMES)))
"""SI unit of every name in PASSIVE_NAMES, DESIGN_NAMES and CONSTANT_NAMES
(``"1"`` for dimensionless). Read-only."""

DEFAULT_AIR_SPRING_CONSTANTS: Final[Mapping[str, float]] = MappingProxyType(
    {item.name: item.default for item in AIR_SPRING_CONSTANTS_SECTION.fields}
)
"""The project's assumed air-spring constants (equal to
``models/air_spring_constants.toml``). Read-only; copy with ``dict(...)``."""

# -- dataclasses -------------------------------------------------------------


@dataclass(frozen=True)
class Corner:
    """Suspension and tyre of one corner of a vehicle.

    Parameters
    ----------
    spring_stiffness : float
        Suspension spring stiffness k_s [N/m].
    damping_coefficient : float
        Suspension damping coefficient c_s [N s/m].
    tyre_stiffness : float
        Tyre stiffness k_t [N/m].
    tyre_damping_coefficient : float
        Tyre damping coefficient c_t [N s/m].
    unsprung_mass : float
        Unsprung mass m_u [kg].

    Raises
    ------
    ParameterError
        If a value is not a finite number within the range of
        :data:`CORNER_SECTION`.
    """

    spring_stiffness: float
    damping_coefficient: float
    tyre_stiffness: float
    tyre_damping_coefficient: float
    unsprung_mass: float

    def __post_init__(self) -> None:
        for item in CORNER_SECTION.fields:
            value = check_value(item, getattr(self, item.name), source="Corner arguments")
            object.__setattr__(self, item.name, value)


@dataclass(frozen=True)
class Vehicle:
    """A full-car parameter set.

    Parameters
    ----------
    sprung_mass : float
        Sprung mass M [kg].
    roll_inertia : float
        Roll inertia J_x [kg m^2].
    pitch_inertia : float
        Pitch inertia J_y [kg m^2].
    front_axle_distance : float
        Distance l_1 from the centre of gravity to the front axle [m].
    rear_axle_distance : float
        Distance l_2 from the centre of gravity to the rear axle [m].
    track_width : float
        Track width b [m].
    corners : Mapping of str to Corner
        Exactly the corners of :data:`CORNER_NAMES`; stored read-only.
    nonlinearity : Mapping of str to float
        Resolved nonlinearity coefficient of every term of
        :data:`NONLINEARITY_TERMS` (``spring`` [1/m^2], ``damper`` [s/m],
        ``tyre_spring`` [1/m^2], ``tyre_damper`` [s/m]) and optionally the
        common ``zeta``; stored read-only.
    source : str
        Where the set comes from (the file, as shown in messages).
    yaw_inertia : float, optional
        Yaw inertia J_z [kg m^2], used by the exact body kinematics only (its
        effect is of order roll^2); None (default): :func:`yaw_inertia_of` gives
        J_x + J_y (ASSUMPTION: not in Table 2).

    Raises
    ------
    ParameterError
        If a value is out of range, a corner is missing or unknown, or a
        nonlinearity term is missing or unknown.
    """

    sprung_mass: float
    roll_inertia: float
    pitch_inertia: float
    front_axle_distance: float
    rear_axle_distance: float
    track_width: float
    corners: Mapping[str, Corner]
    nonlinearity: Mapping[str, float]
    source: str = "Vehicle arguments"
    yaw_inertia: float | None = None

    def __post_init__(self) -> None:
        source = str(self.source)
        object.__setattr__(self, "source", source)
        for item in _VEHICLE_FIELDS:
            object.__setattr__(self, item.name, check_value(item, getattr(self, item.name), source=source))
        if self.yaw_inertia is not None:
            object.__setattr__(self, "yaw_inertia", check_value(_YAW_INERTIA, self.yaw_inertia, source=source))
        if not isinstance(self.corners, Mapping):
            raise ParameterError(f"corners of {source} must be a mapping of corner name to Corner")
        if set(self.corners) != set(CORNER_NAMES):
            raise ParameterError(
                f"corners of {source} must be exactly {', '.join(CORNER_NAMES)}; "
                f"got {', '.join(map(str, self.corners)) or 'none'}"
            )
        for name, corner in self.corners.items():
            if not isinstance(corner, Corner):
                raise ParameterError(f"corner {name} of {source} must be a Corner; got {type(corner).__name__}")
        ordered = {name: self.corners[name] for name in CORNER_NAMES}
        object.__setattr__(self, "corners", MappingProxyType(ordered))
        if not isinstance(self.nonlinearity, Mapping):
            raise ParameterError(f"nonlinearity of {source} must be a mapping of term name to coefficient")
        valid = ("zeta",) + NONLINEARITY_TERMS
        unknown = [str(name) for name in self.nonlinearity if name not in valid]
        missing = [name for name in NONLINEARITY_TERMS if name not in self.nonlinearity]
        if unknown or missing:
            raise ParameterError(
                f"nonlinearity of {source} must define {', '.join(NONLINEARITY_TERMS)} "
                f"(and optionally zeta); missing: {', '.join(missing) or 'none'}; "
                f"unknown: {', '.join(unknown) or 'none'}"
            )
        nonlinearity = {}
        for name in valid:
            if name in self.nonlinearity:
                item = NONLINEARITY_SECTION.field(name)
                nonlinearity[name] = check_value(
                    item, self.nonlinearity[name], key=f"nonlinearity.{name}", source=source
                )
        object.__setattr__(self, "nonlinearity", MappingProxyType(nonlinearity))

    def __reduce__(self) -> tuple[type, tuple]:
        """Pickled by its fields (the read-only mappings as plain dicts, checked again when
        unpickled): a full-car problem travels to a multistart's worker processes."""
        return type(self), tuple(dict(value) if isinstance(value, MappingProxyType) else value
                                 for value in (getattr(self, item.name) for item in fields(self)))


# -- loaders -----------------------------------------------------------------


def _resolve(path: str | Path | None, default_name: str) -> Path:
    return data_path("models", default_name) if path is None else Path(path)


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load and validate a full-car parameter set.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file laid out as ``models/article_vehicle.toml``; ``None``
        (default) loads that built-in file (the article's Table 2).

    Returns
    -------
    Vehicle
        The parameter set; ``nonlinearity`` holds ``zeta`` and the coefficient
        of every term (``zeta`` unless overridden in ``[nonlinearity]``).

    Raises
    ------
    ParameterError
        If the file is missing, is not valid TOML, or any value is unknown,
        missing, of the wrong type or out of range (all problems are listed).
    """
    path = _resolve(path, "article_vehicle")
    source = display_path(path)
    values = validate(load_toml(path), VEHICLE_SECTION, source=source)
    corners = {name: Corner(**values["corners"][name]) for name in CORNER_NAMES}
    table = values["nonlinearity"]
    nonlinearity = {"zeta": table["zeta"]}
    for term in NONLINEARITY_TERMS:
        nonlinearity[term] = table["zeta"] if table[term] is None else table[term]
    scalars = {item.name: values[item.name] for item in (*_VEHICLE_FIELDS, _YAW_INERTIA)}
    return Vehicle(**scalars, corners=corners, nonlinearity=nonlinearity, source=source)


def yaw_inertia_of(vehicle: Vehicle) -> float:
    """The body's yaw inertia J_z [kg m^2]: the vehicle's ``yaw_inertia``, or J_x + J_y when it gives none.

    ASSUMPTION (Table 2 has no J_z): J_x + J_y is the perpendicular-axis value of
    a flat body and an upper bound for any body (principal moments satisfy
    J_z <= J_x + J_y). Only the exact body kinematics uses it, through
    ``J_y cos^2 roll + J_z sin^2 roll``, so its effect is of order roll^2.
    """
    given = vehicle.yaw_inertia
    return float(vehicle.roll_inertia + vehicle.pitch_inertia) if given is None else float(given)


def quarter_car_parameters(
    vehicle: Vehicle,
    *,
    corner: str = "front_left",
    mass_share: str = "quarter",
) -> dict[str, float]:
    """Parameters of the passive quarter-car model for one corner of a vehicle.

    Parameters
    ----------
    vehicle : Vehicle
        The full-car parameter set.
    corner : str, optional
        One of :data:`CORNER_NAMES` (default ``"front_left"``).
    mass_share : {"quarter", "axle"}, optional
        ``"quarter"`` (default) gives every corner M/4; ``"axle"`` gives the
        static axle load shared by its two corners: M l_2 / (l_1 + l_2) / 2 at
        the front, M l_1 / (l_1 + l_2) / 2 at the rear.

    Returns
    -------
    dict of str to float
        Exactly the keys of :data:`PASSIVE_NAMES`, in that order.

    Raises
    ------
    ParameterError
        If ``vehicle`` is not a Vehicle, or ``corner`` or ``mass_share`` is
        unknown (the message lists the valid values).
    """
    if not isinstance(vehicle, Vehicle):
        raise ParameterError(f"vehicle must be a Vehicle (see load_vehicle); got {type(vehicle).__name__}")
    if corner not in CORNER_NAMES:
        raise ParameterError(f"corner must be one of {', '.join(CORNER_NAMES)}; got {corner!r}")
    if mass_share not in MASS_SHARES:
        raise ParameterError(f"mass_share must be one of {', '.join(MASS_SHARES)}; got {mass_share!r}")
    if mass_share == "quarter":
        sprung_mass = vehicle.sprung_mass / 4.0
    else:
        wheelbase = vehicle.front_axle_distance + vehicle.rear_axle_distance
        opposite_distance = vehicle.rear_axle_distance if corner.startswith("front") else vehicle.front_axle_distance
        sprung_mass = vehicle.sprung_mass * opposite_distance / wheelbase / 2.0
    chosen = vehicle.corners[corner]
    nonlinearity = vehicle.nonlinearity
    return {
        "sprung_mass": sprung_mass,
        "unsprung_mass": chosen.unsprung_mass,
        "spring_stiffness": chosen.spring_stiffness,
        "damping_coefficient": chosen.damping_coefficient,
        "tyre_stiffness": chosen.tyre_stiffness,
        "tyre_damping_coefficient": chosen.tyre_damping_coefficient,
        "spring_nonlinearity": nonlinearity["spring"],
        "damper_nonlinearity": nonlinearity["damper"],
        "tyre_spring_nonlinearity": nonlinearity["tyre_spring"],
        "tyre_damper_nonlinearity": nonlinearity["tyre_damper"],
    }


def load_air_spring_constants(path: str | Path | None = None) -> dict[str, float]:
    """Load and validate air-spring constants.

    Parameters
    ----------
    path : str or Path, optional
        A TOML file with the keys of :data:`CONSTANT_NAMES` at its top level
        (absent keys take the defaults of :data:`DEFAULT_AIR_SPRING_CONSTANTS`);
        ``None`` (default) loads ``models/air_spring_constants.toml``.

    Returns
    -------
    dict of str to float
        Exactly the keys of :data:`CONSTANT_NAMES`; ``bend_count`` is an int.

    Raises
    ------
    ParameterError
        If the file is missing, is not valid TOML, or any value is unknown, of
        the wrong type or out of range.
    """
    path = _resolve(path, "air_spring_constants")
    return validate(load_toml(path), AIR_SPRING_CONSTANTS_SECTION, source=display_path(path))


def load_air_spring_design(path: str | Path) -> tuple[dict[str, float], dict[str, float]]:
    """Load and validate an air-spring design file such as ``models/vector_a.toml``.

    Parameters
    ----------
    path : str or Path
        A TOML file with a ``[design]`` table (every key of
        :data:`DESIGN_NAMES`) and an optional ``[constants]`` table overriding
        some of :data:`DEFAULT_AIR_SPRING_CONSTANTS`.

    Returns
    -------
    design : dict of str to float
        Exactly the keys of :data:`DESIGN_NAMES`.
    constants : dict of str to float
        Exactly the keys of :data:`CONSTANT_NAMES`, defaults filled in.

    Raises
    ------
    ParameterError
        If the file is missing, is not valid TOML, or any value is unknown,
        missing, of the wrong type or out of range.
    """
    path = Path(path)
    values = validate(load_toml(path), AIR_SPRING_DESIGN_FILE_SECTION, source=display_path(path))
    return values["design"], values["constants"]


def _field_names(cls: type) -> tuple[str, ...]:
    return tuple(item.name for item in fields(cls))


def _check_consistency() -> None:
    """Guard against the schema and the dataclasses drifting apart."""
    corner_names = tuple(item.name for item in CORNER_SECTION.fields)
    vehicle_names = tuple(item.name for item in _VEHICLE_FIELDS)
    if _field_names(Corner) != corner_names or _field_names(Vehicle)[: len(vehicle_names)] != vehicle_names:
        raise RuntimeError("airspring.problem.parameter_sets: dataclass fields and schema disagree")  # pragma: no cover
    missing_units = [name for name in PASSIVE_NAMES + DESIGN_NAMES + CONSTANT_NAMES if name not in UNITS]
    if missing_units:
        raise RuntimeError(f"airspring.problem.parameter_sets: no unit for {missing_units}")  # pragma: no cover


_check_consistency()


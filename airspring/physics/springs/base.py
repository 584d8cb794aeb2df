"""The air-spring element: one fixed interface that every car, rig and FMU connects the same way.

An element is a force element in the sense of Modelica's compliant elements: it
sees the suspension deflection ``d = z_s - z_u`` (m, extension positive) and its
rate, carries its own internal states ``s`` (the surge pipe's air column, a
friction state, ...) and returns the force ``F_a`` it adds to the suspension
(N, dynamic part, positive when the spring is extended from rest: it pulls the
body down) and the rates ``s'``::

    F_a, s' = element.equations(d, d', s, q, eps)            # inputs=u_e for an element with inputs

``q`` are the element's *parameters*: what its equations take. They are its
*design parameters* (the hardware an engineer chooses and the identification
finds, in a box) or fewer numbers computed from them (GENSYS's four response
coefficients): :meth:`AirSpring.parameters_of` maps a design to them, with
numbers or CasADi symbols. Everything else a car, a rig, an FMU or an analysis
needs is asked of the element, never decided by its name:

* :attr:`~AirSpring.design_parameters`, :attr:`~AirSpring.parameters`,
  :attr:`~AirSpring.states`, :attr:`~AirSpring.outputs` (names of the
  registry, :mod:`airspring.registry`, which holds their units, meanings and
  boxes);
* :meth:`~AirSpring.rest_state`, the internal state at rest at a constant
  deflection, and :meth:`~AirSpring.static_force`, the force the spring carries
  at rest (the static load);
* :attr:`~AirSpring.domain`, the outputs that must stay positive for the
  model to be defined (empty when it is defined everywhere), and
  :meth:`~AirSpring.relaxed`, a copy that is finite outside it, for locating
  where a trajectory leaves it;
* :meth:`~AirSpring.coefficients`, derived numbers for the reports, and
  :attr:`~AirSpring.reduced`, whether the response sees the design only
  through fewer parameters (then a family of designs responds alike).

The cars are composed in :mod:`airspring.physics.quarter_car`,
:mod:`airspring.physics.full_car` and :mod:`airspring.physics.rig`; a new model
is one class in one module, registered in :mod:`airspring.physics.springs`
(docs/extending.md).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar

from airspring.errors import ParameterError
from airspring.memo import number_key
from airspring.registry import CONSTANTS, GRAVITY, QUANTITIES, TABLE1_BOX

__all__ = ["AirSpring", "GasSpring", "OUTSIDE", "SpringEquations", "default_constants", "checked_constants", "carried_load",
           "carried_load_residual"]


def default_constants() -> dict[str, float]:
    """The ten constants of model.md section 2 at their defaults (the registry's; they are also
    the values of ``models/air_spring_constants.toml``, which a test keeps equal)."""
    return {n: QUANTITIES[n].kind(QUANTITIES[n].default) for n in CONSTANTS}


def checked_constants(constants: Mapping[str, Any] | None) -> dict[str, float]:
    """The ten constants as numbers, every name once and each a finite number (the defaults when
    ``constants`` is None). The ranges a model needs are its own (:meth:`AirSpring.check_constants`);
    a parameter file's allowed ranges are the loader's."""
    if constants is None:
        return default_constants()
    missing = [n for n in CONSTANTS if n not in constants]
    extra = sorted(set(constants) - set(CONSTANTS))
    if missing or extra:
        parts = ([f"missing {', '.join(missing)}"] if missing else []) + ([f"unknown {', '.join(extra)}"] if extra else [])
        raise ParameterError(f"air-spring constants: {'; '.join(parts)}; expected exactly: {', '.join(CONSTANTS)}")
    values = {}
    for name in CONSTANTS:
        value = constants[name]
        if not isinstance(value, numbers.Real) or isinstance(value, bool) or not math.isfinite(float(value)):
            raise ParameterError(f"air-spring constant {name} ({QUANTITIES[name].symbol}) must be a finite number; "
                                 f"got {value!r}")
        values[name] = int(value) if QUANTITIES[name].kind is int else float(value)
    if not 1 <= values["flow_exponent"] <= 3:
        raise ParameterError(f"flow_exponent (beta) must be within [1, 3]; got {values['flow_exponent']!r}")
    for name in ("gas_constant", "temperature"):
        if not values[name] > 0:
            raise ParameterError(f"{name} ({QUANTITIES[name].symbol}) must be > 0 {QUANTITIES[name].unit}; "
                                 f"got {values[name]!r}")
    return values


@dataclass(frozen=True)
class SpringEquations:
    """What an element's equations give: the force ``F_a`` (N), the rates of its internal
    states in the order of :attr:`AirSpring.states`, and its outputs by name (those of
    :attr:`AirSpring.outputs`)."""

    force: Any
    rates: tuple[Any, ...]
    outputs: Mapping[str, Any] = field(default_factory=dict)


class AirSpring:
    """An air-spring force element (module notes); subclasses are the models.

    A subclass sets the class attributes below and implements :meth:`equations`,
    :meth:`parameters_of` and :meth:`rest_state`; :class:`~airspring.physics.springs.bag.BagAndReservoir`
    adds what every spring with the article's six design parameters shares
    (their box, the static force, the GENSYS coefficients of the design).

    Parameters
    ----------
    constants : mapping, optional
        The ten constants of model.md section 2 (gas, flow and loss constants);
        their defaults when omitted.
    """

    #: The name the registry knows the element by (``[air_spring] model`` in a problem file).
    name: ClassVar[str] = ""
    #: One line: what the model is.
    title: ClassVar[str] = ""
    #: Where the equations come from (docs/model.md gives them).
    source: ClassVar[str] = ""
    #: The hardware an identification finds, in the order of its scaled coordinates.
    design_parameters: ClassVar[tuple[str, ...]] = tuple(TABLE1_BOX)
    #: What :meth:`equations` takes, computed from a design by :meth:`parameters_of`.
    parameters: ClassVar[tuple[str, ...]] = tuple(TABLE1_BOX)
    #: The element's internal states.
    states: ClassVar[tuple[str, ...]] = ()
    #: The element's outputs besides its force (registry names).
    outputs: ClassVar[tuple[str, ...]] = ()
    #: The element's own inputs (registry names; a valve command): a car appends them to its inputs
    #: after the road's and passes them to :meth:`equations` as ``inputs``. Empty for a passive element.
    inputs: ClassVar[tuple[str, ...]] = ()
    #: Outputs that must stay > 0 for the model to be defined, with what each one is.
    domain: ClassVar[Mapping[str, str]] = MappingProxyType({})
    #: Coefficients (of :meth:`coefficient_expressions`) a fit reports with confidence intervals
    #: and profiles: what the response is summarised by (GENSYS's four).
    response_coefficients: ClassVar[tuple[str, ...]] = ()
    #: What the reports call :meth:`coefficient_expressions`, and the exported map's name (None:
    #: ``<name>_coefficients``).
    coefficients_title: ClassVar[str] = "coefficients"
    coefficients_function: ClassVar[str | None] = None
    #: The formula of :meth:`static_force`, for the reports.
    static_force_text: ClassVar[str] = "the static force"
    #: The invariants as formulas of the design, for the reports (empty: their names).
    invariant_formulas: ClassVar[tuple[str, ...]] = ()
    #: One paragraph for the reports: what the response sees of the design (None: said from
    #: :meth:`invariants`).
    response_note: ClassVar[str | None] = None
    #: A typical design, the initial guess of a design parameter where a problem gives none and the
    #: value lies in the box (else the box's geometric mean): for an element whose box's middle is
    #: no spring a car could ride on.
    start_design: ClassVar[Mapping[str, float]] = MappingProxyType({})
    #: Constants that enter :meth:`parameters_of` only, so an FMU may take them at run time as
    #: parameters; the others are built into the equations (the FMU fixes them).
    runtime_constants: ClassVar[tuple[str, ...]] = ()

    def __init__(self, constants: Mapping[str, Any] | None = None) -> None:
        self.constants = self.check_constants(checked_constants(constants))

    # -- what a car, a rig or an FMU asks -------------------------------------------------

    def equations(self, deflection: Any, deflection_rate: Any, state: Mapping[str, Any],
                  parameters: Mapping[str, Any], eps: Any | None, inputs: Mapping[str, Any] | None = None
                  ) -> SpringEquations:
        """Force, state rates and outputs at a deflection ``d`` (m) and rate ``d'`` (m/s).

        ``state`` maps the names of :attr:`states` and ``parameters`` those of
        :attr:`parameters` to CasADi symbols or expressions; ``eps`` is the smoothing
        width (m/s) of the stand-ins for the sign and power terms
        (:mod:`airspring.physics.smooth`), or None for the exact terms. ``inputs`` maps the
        names of :attr:`inputs` to symbols; a car passes it only to an element that has inputs
        (an element without any may leave the argument out of its signature).
        """
        raise NotImplementedError(f"{type(self).__name__}.equations")

    def parameters_of(self, design: Mapping[str, Any], constants: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The element's :attr:`parameters` of a design (numbers or symbols); ``constants``
        replaces the element's own (symbols for the FMU's :attr:`runtime_constants`)."""
        return {n: design[n] for n in self.parameters}

    def rest_state(self, deflection: Any, parameters: Mapping[str, Any]) -> list[Any]:
        """The internal state at rest at a constant deflection ``d_0`` (numbers or symbols).

        At ``d_0 = 0`` it is zero: an element measures its states from its rest, as the
        cars measure their displacements from static equilibrium.
        """
        raise NotImplementedError(f"{type(self).__name__}.rest_state")

    def static_force(self, design: Mapping[str, Any]) -> Any:
        """The force the spring carries at rest (N), which must equal the corner's weight
        for the spring to carry the body (model.md section 2's static load)."""
        raise NotImplementedError(f"{self.name} has no static force")

    def carrying_design(self, design: Mapping[str, float], sprung_mass: float, lower: Mapping[str, float],
                        upper: Mapping[str, float]) -> dict[str, float]:
        """A design in the box ``[lower, upper]`` near ``design`` whose :meth:`static_force`
        carries ``sprung_mass`` (kg): the start of a solve with the static load enforced."""
        raise NotImplementedError(f"{self.name} cannot be moved onto the static load")

    def coefficient_expressions(self, design: Mapping[str, Any],
                                constants: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Derived quantities of a design for the reports, numbers or symbols (none by
        default); :attr:`response_coefficients` are among them. ``constants`` replaces the
        element's own (symbols, for an exported coefficient map)."""
        return {}

    def coefficients(self, design: Mapping[str, float]) -> dict[str, float]:
        """:meth:`coefficient_expressions` of a numeric design, as floats."""
        return {n: float(v) for n, v in self.coefficient_expressions(self.check_design(design)).items()}

    def invariants(self, design: Mapping[str, Any]) -> dict[str, Any]:
        """The combinations of the design the response depends on (numbers or symbols, all
        positive): designs with equal invariants respond alike, so a multistart tells its
        optima apart by them. By default the element's :attr:`parameters`."""
        return self.parameters_of(design)

    def loss_velocity(self, state: Mapping[str, Any], parameters: Mapping[str, Any]) -> Any | None:
        """The velocity (m/s, deflection-equivalent) of the element's main nonlinear loss, the
        argument its smooth stand-in's width ``eps`` applies to; None for an element
        without one. An analysis linearises about it (the periodic response's first guess,
        :mod:`airspring.analysis.periodic`)."""
        return None

    def relaxed(self) -> AirSpring:
        """A copy of the element that is finite outside its :attr:`domain` (itself when it
        has none): only for locating where a trajectory leaves the domain."""
        return self

    def check_constants(self, constants: dict[str, float]) -> dict[str, float]:
        """The constants this model accepts (all of :func:`checked_constants` by default);
        raise :class:`~airspring.errors.ParameterError` for a value the model cannot take."""
        return constants

    # -- derived -----------------------------------------------------------------------

    @property
    def reduced(self) -> bool:
        """Whether the response sees the design only through fewer :attr:`parameters` than
        there are design parameters: then designs with equal parameters respond alike."""
        return len(self.parameters) < len(self.design_parameters)

    @property
    def has_static_force(self) -> bool:
        """Whether the element says what it carries at rest (:meth:`static_force`)."""
        return type(self).static_force is not AirSpring.static_force

    @property
    def beta(self) -> float:
        """The flow exponent ``beta`` of the constants."""
        return float(self.constants["flow_exponent"])

    def check_design(self, design: Mapping[str, Any], what: str = "design") -> dict[str, float]:
        """The design as floats in the order of :attr:`design_parameters`; an error naming
        missing, unknown and non-finite entries."""
        missing = [n for n in self.design_parameters if n not in design]
        if missing:
            raise ParameterError(f"{what} is missing {', '.join(missing)}; the {self.name} air spring's design "
                                 f"parameters are {', '.join(self.design_parameters)}")
        values = {n: float(design[n]) for n in self.design_parameters}
        bad = [n for n, v in values.items() if not math.isfinite(v)]
        if bad:
            raise ParameterError(f"{what} of the {self.name} air spring: {bad[0]} must be a finite number; got "
                                 f"{design[bad[0]]!r}")
        return values

    def key(self) -> tuple:
        """What makes two elements the same model: the class and the constants (for caches)."""
        return (type(self).__module__, type(self).__qualname__, number_key(self.constants), self._options())

    def _options(self) -> tuple:
        """Options beyond the constants that change the equations (for :meth:`key`)."""
        return ()

    def __eq__(self, other: object) -> bool:
        return isinstance(other, AirSpring) and self.key() == other.key()

    def __hash__(self) -> int:
        return hash(self.key())

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


#: What a gas spring's pressure ratios ``p / p_i`` are outside its domain: NaN (the model), or 1
#: (the relaxed copy, with which a simulation finds where a trajectory leaves the domain).
OUTSIDE = MappingProxyType({"nan": math.nan, "rest": 1.0})


class GasSpring(AirSpring):
    """An element of gas volumes, defined where its volumes are positive (its :attr:`domain`),
    with the polytropic index ``n >= 1`` of the constants.

    ``outside="rest"`` builds the relaxed copy (:meth:`relaxed`): pressures ``p_i``
    outside the domain instead of NaN (:data:`OUTSIDE`).
    """

    def __init__(self, constants: Mapping[str, Any] | None = None, *, outside: str = "nan") -> None:
        if outside not in OUTSIDE:
            raise ParameterError(f"outside must be one of {', '.join(OUTSIDE)}; got {outside!r}")
        self.outside = outside
        super().__init__(constants)

    def relaxed(self) -> GasSpring:
        return type(self)(self.constants, outside="rest")

    def check_constants(self, constants: dict[str, float]) -> dict[str, float]:
        if not constants["polytropic_index"] >= 1:
            raise ParameterError(f"polytropic_index (n) must be >= 1; got {constants['polytropic_index']}")
        return constants

    def _options(self) -> tuple:
        return (self.outside,)

    def __repr__(self) -> str:
        name = type(self).__name__
        return f"{name}()" if self.outside == "nan" else f"{name}(outside={self.outside!r})"


def carried_load(spring: AirSpring, design: Mapping[str, float], sprung_mass: float) -> dict[str, float]:
    """What a design carries at rest against what it must carry (model.md section 2).

    ``carried_force`` the spring's :meth:`~AirSpring.static_force` (N), ``corner_weight
    = m_s g`` (N) and their ``ratio``: 1 when the spring carries the body, above 1 when
    it would lift it (a levelling valve would lower the pressure), below 1 when it
    cannot carry it.
    """
    carried = float(spring.static_force(spring.check_design(design)))
    weight = float(sprung_mass) * GRAVITY
    return {"carried_force": carried, "corner_weight": weight, "ratio": carried / weight}


def carried_load_residual(spring: AirSpring, design: Mapping[str, Any], sprung_mass: Any) -> Any:
    """``F_static / (m_s g) - 1``: zero when the spring carries the body (numbers or symbols;
    relative, so 1e-9 means 1e-9 of the load)."""
    return spring.static_force(design) / (sprung_mass * GRAVITY) - 1


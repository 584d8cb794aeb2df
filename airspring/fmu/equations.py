"""The equations of the ready-made FMUs, taken from the package's own models.

Nothing here writes physics: every right-hand side and output is the package's,

* the quarter cars are the :class:`~airspring.physics.model.Model` objects of
  :func:`~airspring.physics.quarter_car.build_passive_quarter_car`,
  :func:`~airspring.physics.gensys.build_air_quarter_car` and
  :func:`~airspring.physics.polytropic.build_polytropic_quarter_car`, through
  ``Model.rhs`` and ``Model.output_function``;
* the GENSYS force element is the air spring of the coefficient-parametrised
  GENSYS car (``build_air_quarter_car(parametrisation="coefficients")``): its
  ``air_spring_force`` output and the ``internal_velocity`` row of its
  right-hand side, which depend on the deflection, the internal coordinate and
  the four coefficients only (checked when the equations are built);
* the GENSYS coefficients are :func:`~airspring.physics.gensys.coefficient_expressions`
  of the design and constants as symbols, evaluated inside the FMU;
* the polytropic force element is :func:`~airspring.physics.polytropic.force_element`.

So the FMU's equations are the package's by construction (all exact, none smoothed).

Which constants an FMU can change at run time. The FMI parameters of an FMU with
an air spring are the six design parameters, the ten constants of
``models/air_spring_constants.toml`` and, for a car, the vehicle's. A constant
the package's equation builder takes as a number (it chooses the form of an
expression, as ``flow_exponent`` does: ``v |v|`` for beta = 2) is built into the C;
so are all constants of the polytropic models, whose builders take numbers only,
and constants a model does not use (``atmospheric_pressure``: the static force is
taken as balanced). Such a constant is still listed, with its value, but
declared with ``min = max = value``, so that the FMU refuses another value
(``fmi2Error``, with the reason in the log) rather than silently ignore it; build
the FMU again with other constants to change it. :attr:`FmuEquations.fixed`
names them: every constant the two functions do not depend on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from airspring.fmu.variables import FmuError, scalar
from airspring.physics.gensys import build_air_quarter_car, coefficient_expressions
from airspring.physics.polytropic import build_polytropic_quarter_car, force_element
from airspring.physics.quarter_car import build_passive_quarter_car
from airspring.registry import CONSTANTS, DESIGN_PARAMETERS, PASSIVE_PARAMETERS, RESPONSE_COEFFICIENTS, VEHICLE_PARAMETERS

__all__ = [
    "ELEMENT_INPUTS",
    "FmuEquations",
    "element_equations",
    "car_equations",
    "gensys_coefficients",
    "gensys_force_element_equations",
    "gensys_quarter_car_equations",
    "passive_quarter_car_equations",
    "polytropic_force_element_equations",
    "polytropic_quarter_car_equations",
]

#: The inputs of a force element: the deflection d = z_s - z_u (m) and its rate (m/s).
ELEMENT_INPUTS = ("deflection", "deflection_rate")
#: The states of each force element and the package outputs published besides ``force``.
_ELEMENT_STATES = {
    "gensys": ("internal_displacement", "internal_velocity"),
    "polytropic": ("pipe_air_displacement", "pipe_air_velocity"),
}
_POLYTROPIC_ELEMENT_OUTPUTS = ("bag_pressure", "reservoir_pressure", "bag_volume_ratio", "bag_mass_ratio",
                               "reservoir_mass_ratio")
#: The air-spring models with a force element and a quarter car.
AIR_SPRING_MODELS = ("gensys", "polytropic")
#: The quarter cars.
CARS = ("passive", *AIR_SPRING_MODELS)


@dataclass(frozen=True)
class FmuEquations:
    """The two functions :func:`airspring.fmu.write_fmu` takes, and the names of their elements.

    ``derivatives(x, u, p) -> xdot`` and ``outputs(x, u, p) -> y`` (SX, dense columns);
    ``states``, ``inputs``, ``parameters`` and ``output_names`` name the elements of
    ``x``, ``u``, ``p`` and ``y``. ``published_states`` are states that are also outputs
    of the package's model (the FMU publishes the state itself). ``fixed`` are the
    constants built into the C (module notes).
    """

    derivatives: Any
    outputs: Any
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    parameters: tuple[str, ...]
    output_names: tuple[str, ...]
    published_states: tuple[str, ...] = ()
    fixed: tuple[str, ...] = field(default=())

    def __iter__(self):  # (derivatives, outputs, parameter names), as the functions of airspring 0.x returned
        return iter((self.derivatives, self.outputs, self.parameters))


def gensys_coefficients(design: Mapping[str, Any], constants: Mapping[str, Any]) -> dict[str, Any]:
    """The GENSYS coefficients of model.md section 2, on numbers or CasADi symbols.

    :func:`airspring.physics.gensys.coefficient_expressions` itself: ``C_z1, C_z2``
    (N/m), ``M`` (kg), ``b_z`` (N (s/m)^beta), ``k``, ``rho`` (kg/m^3), ``K_tot`` and the
    auxiliary ``A_e, V_b, A_s, b_s``.
    """
    return coefficient_expressions(design, constants)


def _constants(constants: Mapping[str, Any] | None) -> dict[str, float]:
    """The ten constants as floats (the built-in file's when None), every name once."""
    if constants is None:
        from airspring.problem.parameter_sets import load_air_spring_constants

        return {n: float(v) for n, v in load_air_spring_constants().items()}
    return checked_names(constants, CONSTANTS, "constants")


def checked_names(values: Any, expected: Sequence[str], what: str) -> dict[str, float]:
    """``values`` as floats in the order of ``expected``; an error naming missing and unknown names."""
    if not isinstance(values, Mapping):
        raise FmuError(f"{what} must be a mapping of name -> value, not {type(values).__name__}")
    missing = [n for n in expected if n not in values]
    unknown = sorted(set(values) - set(expected))
    if missing or unknown:
        parts = [f"missing {', '.join(missing)}"] if missing else []
        parts += [f"unknown {', '.join(unknown)}"] if unknown else []
        raise FmuError(f"{what}: " + "; ".join(parts) + f" (expected exactly: {', '.join(expected)})")
    return {n: scalar(values[n], f"{what} {n}") for n in expected}


def _symbols(names: Sequence[str]) -> tuple[Any, dict[str, Any]]:
    elements = [ca.SX.sym(n) for n in names]
    return ca.vertcat(*elements), dict(zip(names, elements))


def _gensys_coefficient_values(ps: Mapping[str, Any], constants: Mapping[str, float]) -> dict[str, Any]:
    """``C_z1, C_z2, M, b_z`` from the FMI parameter symbols; ``flow_exponent`` from the build
    (the car's ``sgnpow`` takes beta as a number, so ``b_z`` must use the same one)."""
    symbolic = {n: (constants[n] if n == "flow_exponent" else ps[n]) for n in CONSTANTS}
    values = coefficient_expressions({n: ps[n] for n in DESIGN_PARAMETERS}, symbolic)
    return {n: values[n] for n in RESPONSE_COEFFICIENTS}


def _finish(name: str, x: Any, u: Any, p: Any, xdot: Any, outputs: Mapping[str, Any], *, states: Sequence[str],
            inputs: Sequence[str], parameters: Sequence[str], published: Sequence[str] = ()) -> FmuEquations:
    y = ca.vertcat(*outputs.values()) if outputs else ca.SX(0, 1)
    fixed = tuple(n for i, n in enumerate(parameters)
                  if n in CONSTANTS and not ca.depends_on(ca.vertcat(xdot, y), p[i]))
    return FmuEquations(
        derivatives=ca.Function(f"{name}_derivatives", [x, u, p], [xdot], ["x", "u", "p"], ["xdot"]),
        outputs=ca.Function(f"{name}_outputs", [x, u, p], [y], ["x", "u", "p"], ["y"]),
        states=tuple(states), inputs=tuple(inputs), parameters=tuple(parameters), output_names=tuple(outputs),
        published_states=tuple(published), fixed=fixed,
    )


def element_equations(model: str = "gensys", constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """An air spring as a force element: states inside, input the deflection, output the force.

    Inputs ``deflection`` (``d = z_s - z_u``, m, extension positive) and
    ``deflection_rate`` (m/s; neither model's force depends on it: GENSYS sees the
    rate only through its internal state, the polytropic gas is quasi-static);
    parameters the six design parameters then the ten constants; outputs ``force``
    (``F_a``, N, positive when the spring is extended from rest) and, for the
    polytropic model, its pressures and volume ratios.

    ``"gensys"``: states ``internal_displacement`` ``w`` and ``internal_velocity``
    ``w'``; ``F_a = C_z1 d + C_z2 (d - w)``, ``M w'' = C_z2 (d - w) - b_z sgnpow(w', beta)``
    (the spring of the GENSYS car). ``"polytropic"``: states
    ``pipe_air_displacement`` ``x_p`` and ``pipe_air_velocity`` ``x_p'``;
    ``F_a = -(p_b - p_i) A_e`` (:func:`~airspring.physics.polytropic.force_element`).
    """
    if model not in AIR_SPRING_MODELS:
        raise FmuError(f"model {model!r} is not available; the force element supports: "
                       + ", ".join(repr(m) for m in AIR_SPRING_MODELS))
    values = _constants(constants)
    states = _ELEMENT_STATES[model]
    names = (*DESIGN_PARAMETERS, *CONSTANTS)
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    p, ps = _symbols(names)
    design = [ps[n] for n in DESIGN_PARAMETERS]
    if model == "polytropic":
        element = force_element(values)  # (d, d', x_p, x_p', design...) -> F_a, x_p'', ratios, pressures
        result = element.call(dict(zip(element.name_in(), [u[0], u[1], x[0], x[1], *design])))
        outputs = {"force": result["air_spring_force"], **{n: result[n] for n in _POLYTROPIC_ELEMENT_OUTPUTS}}
        xdot = ca.vertcat(x[1], result["pipe_air_acceleration"])
    else:
        car = build_air_quarter_car(values, parametrisation="coefficients")
        # the car with the wheel held at 0: its suspension deflection is the element's input
        car_x = {**dict.fromkeys(car.states, ca.SX(0)), "body_displacement": u[0], "body_velocity": u[1],
                 "internal_displacement": x[0], "internal_velocity": x[1]}
        vehicle = {n: ca.SX.sym(n) for n in VEHICLE_PARAMETERS}
        car_p = {**_gensys_coefficient_values(ps, values), **vehicle}
        arguments = (ca.vertcat(*[car_x[n] for n in car.states]), ca.SX.zeros(len(car.inputs)),
                     ca.vertcat(*[car_p[n] for n in car.parameters]))
        internal_acceleration = car.rhs(*arguments)[car.states.index("internal_velocity")]
        force = car.output_function(*arguments)[car.outputs.index("air_spring_force")]
        spring = ca.vertcat(force, internal_acceleration)
        if ca.depends_on(spring, ca.vertcat(*vehicle.values())):  # the spring must not see the car
            raise FmuError("the GENSYS car's air spring depends on the vehicle parameters: it is no force element")
        outputs = {"force": force}
        xdot = ca.vertcat(x[1], internal_acceleration)
    return _finish(f"air_spring_{model}", x, u, p, xdot, outputs, states=states, inputs=ELEMENT_INPUTS,
                   parameters=names)


def car_equations(car: str, constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """A quarter car driven by the road: the package's :class:`~airspring.physics.model.Model`.

    States, inputs (``road_displacement``, ``road_rate``) and outputs are the
    model's; an output that is a state of the same name (``body_displacement``,
    GENSYS's ``internal_displacement``) is published as that state. Parameters: the
    passive car's, or the six design parameters, the ten constants and the
    vehicle's (the GENSYS car's coefficients are computed from the design inside the
    FMU).
    """
    if car == "passive":
        model = build_passive_quarter_car()
        names = PASSIVE_PARAMETERS
    elif car in AIR_SPRING_MODELS:
        values = _constants(constants)
        model = (build_air_quarter_car(values, parametrisation="coefficients") if car == "gensys"
                 else build_polytropic_quarter_car(values))
        names = (*DESIGN_PARAMETERS, *CONSTANTS, *VEHICLE_PARAMETERS)
    else:
        raise FmuError(f"car {car!r} is not available; choose " + ", ".join(repr(c) for c in CARS))
    x, u = ca.SX.sym("x", model.n_states), ca.SX.sym("u", len(model.inputs))
    p, ps = _symbols(names)
    if car == "gensys":
        ps = {**ps, **_gensys_coefficient_values(ps, values)}
    model_p = ca.vertcat(*[ps[n] for n in model.parameters])
    xdot = model.rhs(x, u, model_p)
    evaluated = dict(zip(model.outputs, model.output_function(x, u, model_p)))
    published = tuple(n for i, n in enumerate(model.states)
                      if n in evaluated and ca.is_equal(model.output_expressions[n], model.x[i]))
    outputs = {n: e for n, e in evaluated.items() if n not in published}
    return _finish(f"quarter_car_{car}", x, u, p, xdot, outputs, states=model.states, inputs=model.inputs,
                   parameters=names, published=published)


def gensys_force_element_equations(constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """:func:`element_equations` of ``"gensys"``; iterates as ``(derivatives, outputs, parameter names)``."""
    return element_equations("gensys", constants)


def polytropic_force_element_equations(constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """:func:`element_equations` of ``"polytropic"``."""
    return element_equations("polytropic", constants)


def passive_quarter_car_equations() -> FmuEquations:
    """:func:`car_equations` of ``"passive"``; iterates as ``(derivatives, outputs, parameter names)``."""
    return car_equations("passive")


def gensys_quarter_car_equations(constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """:func:`car_equations` of ``"gensys"``."""
    return car_equations("gensys", constants)


def polytropic_quarter_car_equations(constants: Mapping[str, Any] | None = None) -> FmuEquations:
    """:func:`car_equations` of ``"polytropic"``."""
    return car_equations("polytropic", constants)

"""Build the exported CasADi functions and their C code (used by :mod:`airspring.export`).

Four groups, each a named-I/O ``casadi.Function`` with an :class:`Exported`
record of what every input and output means (names, units and meanings from
:mod:`airspring.registry`):

* model functions of the passive car, the air car on the problem's air-spring
  element and the same car in the element's own parameters (GENSYS's
  coefficients): right-hand side, outputs (exact, and smooth with ``eps`` as an
  input) and the jump map; all SX, so CasADi generates C for them;
* the element's coefficient map ``design, constants -> C_z1, ..., K_tot`` (GENSYS's,
  for a bag-and-reservoir element);
* one-road simulators: :func:`airspring.analysis.simulation.simulator_function`,
  the function :func:`~airspring.analysis.simulation.simulate` itself calls,
  with the road's amplitude and offset as inputs;
* the identification, ``passive parameters, initial design -> design,
  objective``: the package's own :class:`~airspring.fit.transcription.Transcription`
  and continuation (:func:`~airspring.fit.identification.continuation`), with
  symbols where :func:`~airspring.fit.identification.identify` has numbers:
  the passive target and each mesh's start are marched symbolically
  (:func:`~airspring.fit.collocation.march_function`) and Ipopt is called
  symbolically.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from airspring.analysis.chain import RoadShape, simulator_function
from airspring.errors import ProblemError
from airspring.fit.continuation import WARM_START_OPTIONS
from airspring.fit.continuation import solver_options as plant_solver_options
from airspring.fit.identification import continuation, models
from airspring.fit.quarter_car import QuarterCarPlant, symbolic_targets
from airspring.fit.transcription import Transcription
from airspring.physics.quarter_car import build_passive_quarter_car, build_quarter_car
from airspring.physics.springs.base import AirSpring
from airspring.problem.problem import Problem
from airspring.registry import CONSTANTS, PASSIVE_PARAMETERS, QUANTITIES, VEHICLE_PARAMETERS
from airspring.settings import SolverSettings

__all__ = [
    "Exported",
    "model_functions",
    "coefficient_map",
    "simulators",
    "identification_function",
    "symbolic_continuation",
    "identification_settings",
    "identification",
    "generate_c",
    "describe",
    "element",
]

_NAN = math.nan


def element(name: str, unit: str | None = None, meaning: str | None = None) -> dict:
    """Name, unit and meaning of one scalar (or of one element of a vector)."""
    return {
        "name": name,
        "unit": (QUANTITIES[name].unit if name in QUANTITIES else "1") if unit is None else unit,
        "meaning": meaning or (QUANTITIES[name].meaning if name in QUANTITIES else name),
    }


def describe(name: str, meaning: str | None = None, unit: str | None = None, elements: Sequence[dict] = ()) -> dict:
    """Metadata of one input or output; a vector's unit is its elements' when they share one."""
    if unit is None and elements:
        units = {e["unit"] for e in elements}
        unit = units.pop() if len(units) == 1 else "see elements"
    record = element(name, unit, meaning)
    if elements:
        record["elements"] = list(elements)
    return record


@dataclass(eq=False)
class Exported:
    """One exported function and what its inputs and outputs mean (by name)."""

    function: ca.Function
    kind: str
    description: str
    inputs: dict[str, dict]
    outputs: dict[str, dict]
    settings: dict[str, Any] = field(default_factory=dict)
    c_code: bool = False

    @property
    def name(self) -> str:
        return self.function.name()


def _renamed(function: ca.Function, name: str, defaults: Mapping[str, float]) -> ca.Function:
    """``function`` under another name, as an SX function, with default inputs (NaN if none)."""
    symbols = function.sx_in()
    values = [float(defaults.get(n, _NAN)) for n in function.name_in()]
    options = {"default_in": values}
    return ca.Function(name, symbols, function.call(symbols), function.name_in(), function.name_out(), options)


def _titles(spring: AirSpring) -> dict[str, str]:
    return {"passive": "passive quarter car",
            "air": f"air-spring quarter car on the {spring.name} spring (design parameters)",
            "air_coefficients": f"air-spring quarter car on the {spring.name} spring (its parameters: "
                                f"{', '.join(spring.parameters)})"}


def model_functions(spring: AirSpring, *, eps: float) -> list[Exported]:
    """Right-hand side, outputs and jump map of the three cars, exact and smooth.

    ``<car>_rhs(x, u, p) -> xdot`` and ``<car>_outputs(x, u, p) -> ...`` use the
    exact sign and power terms; ``<car>_rhs_smooth`` and ``<car>_outputs_smooth``
    take the smoothing width ``eps`` (default: ``eps``) as a fourth input;
    ``<car>_jump(x, jump_size, p) -> x_plus`` is the state just after a road jump.
    Cars: ``passive``, ``air`` (the car on the element ``spring``, ``p`` = its design
    then the vehicle) and ``air_coefficients`` (``p`` = the element's parameters,
    GENSYS's ``C_z1, C_z2, M, b_z``, then the vehicle); the air cars use the
    element's constants as fixed numbers.
    """
    builders = {
        "passive": lambda s: build_passive_quarter_car(smoothing=s, eps=eps),
        "air": lambda s: build_quarter_car(spring, smoothing=s, eps=eps),
        "air_coefficients": lambda s: build_quarter_car(spring, smoothing=s, eps=eps, parametrisation="coefficients"),
    }
    titles = _titles(spring)
    result = []
    for car, build in builders.items():
        exact, smooth = build("exact"), build("smooth")
        settings = {} if car == "passive" else {"constants": dict(spring.constants), "air_spring": spring.name}
        result += car_functions(car, titles[car], exact, smooth, eps=eps, settings=settings, group="model")
    return result


def _rate_unit(unit: str) -> str:
    """The unit of a state's time derivative."""
    return {"m": "m/s", "m/s": "m/s^2", "rad": "rad/s", "rad/s": "rad/s^2"}.get(unit, f"({unit})/s")


def car_functions(
    car: str,
    title: str,
    exact: Any,
    smooth: Any,
    *,
    eps: float,
    settings: Mapping[str, Any],
    group: str,
    road_text: str = "Road input vector",
    jump_size: Any = None,
    jump_text: str = "State just after a road jump (the wheel-velocity kick)",
    x_plus_text: str = "State just after the jump",
) -> list[Exported]:
    """``<car>_rhs``, ``_rhs_smooth``, ``_outputs``, ``_outputs_smooth`` and ``_jump`` of one
    car (exact and smooth builds of one model), with their named inputs and outputs.

    Shared by the quarter cars and the full cars (:mod:`airspring.export.full_car`),
    which differ in the road input's description and the jump's size (one road,
    or four corners).
    """
    states = [element(n) for n in exact.states]
    x = describe("x", "State vector", elements=states)
    u = describe("u", road_text, elements=[element(n) for n in exact.inputs])
    p = describe("p", "Parameter vector", elements=[element(n) for n in exact.parameters])
    rates = [element(n, _rate_unit(exact.units[n]), f"d/dt {n}") for n in exact.states]
    xdot = {"xdot": describe("xdot", "Time derivative of the state", elements=rates)}
    outputs = {n: describe(n) for n in exact.outputs}
    plain = {"x": x, "u": u, "p": p}
    with_eps = {**plain, "eps": describe("eps")}
    smooth_settings = {**settings, "eps_default": eps}
    jump_io = {"x": x, "jump_size": jump_size if jump_size is not None else describe("jump_size"), "p": p}
    x_plus = {"x_plus": describe("x_plus", x_plus_text, elements=states)}
    table = [
        ("rhs", exact.rhs, {}, "Right-hand side, exact", plain, xdot, settings),
        ("rhs_smooth", smooth.rhs_eps, {"eps": eps}, "Right-hand side, smooth stand-ins of width eps",
         with_eps, xdot, smooth_settings),
        ("outputs", exact.output_function, {}, "Outputs, exact", plain, outputs, settings),
        ("outputs_smooth", smooth.output_function_eps, {"eps": eps}, "Outputs, smooth stand-ins of width eps",
         with_eps, outputs, smooth_settings),
        ("jump", exact.jump_function, {}, jump_text, jump_io, x_plus, settings),
    ]
    result = []
    for what, function, defaults, text, inputs, outs, where in table:
        renamed = _renamed(function, f"{car}_{what}", defaults)
        result.append(Exported(renamed, group, f"{title}: {text}", inputs, outs, where, c_code=True))
    return result


def coefficient_map(spring: AirSpring) -> Exported | None:
    """``<spring>_coefficients(design..., constants...) -> ...``: the element's coefficients
    (:meth:`~airspring.physics.springs.base.AirSpring.coefficient_expressions`; GENSYS's
    ``C_z1, C_z2, M, b_z, k, rho, K_tot`` for a bag-and-reservoir element), or None for an
    element without any.

    The ten constants of model.md section 2 are inputs with the element's as
    defaults; the design inputs default to NaN (so a forgotten one shows).
    """
    design = {n: ca.SX.sym(n) for n in spring.design_parameters}
    constants = {n: ca.SX.sym(n) for n in CONSTANTS}
    values = spring.coefficient_expressions(design, constants)
    if not values:
        return None
    name = spring.coefficients_function or f"{spring.name}_coefficients"
    inputs = [*design.values(), *constants.values()]
    function = ca.Function(name, inputs, list(values.values()), [*design, *constants], list(values))
    function = _renamed(function, name, spring.constants)
    return Exported(
        function,
        "coefficients",
        f"{spring.coefficients_title} of a design of the {spring.name} air spring; the constants default to the problem's",
        {n: describe(n) for n in (*spring.design_parameters, *CONSTANTS)},
        {n: describe(n) for n in values},
        {"constants_default": dict(spring.constants)},
        c_code=True,
    )


def safe_name(text: str) -> str:
    """A road name as part of a C identifier and a file name."""
    return re.sub(r"\W", "_", text).strip("_") or "road"


def simulators(problem: Problem, times: np.ndarray) -> list[Exported]:
    """``<car>_simulate_sine`` and ``<car>_simulate_<road>`` for every other road of the problem.

    Both cars exact; parameters default to the problem's (the design to NaN),
    the road's amplitude and offset to the road's, the sine's phase and offset
    to 0; tolerances those of the problem's ``[validation]``.
    """
    tolerances = problem.validation.tolerances
    cars = {
        "passive": (build_passive_quarter_car(smoothing="exact"), dict(problem.passive_parameters)),
        "air": (build_quarter_car(problem.spring, smoothing="exact"), dict(problem.vehicle_parameters)),
    }
    titles = _titles(problem.spring)
    roads = [(None, "sine")]
    roads += [(r, safe_name(r.name)) for r in (*(c.road for c in problem.roads), *problem.checks) if r.kind != "sine"]
    labels = [label for _, label in roads]
    if len(set(labels)) != len(labels):
        raise ProblemError(f"road names of {problem.source} must give distinct function names; got {', '.join(labels)}")
    settings = {"times": {"start": float(times[0]), "stop": float(times[-1]), "count": int(times.size)},
                "integrator": "cvodes", **tolerances}
    result = []
    for car, (model, defaults) in cars.items():
        for road, label in roads:
            shape = RoadShape(road)
            road_defaults = {"phase": 0.0, "offset": 0.0} if road is None else {
                n: float(getattr(road, n)) for n in shape.names
            }
            name = f"{car}_simulate_{label}"
            function = simulator_function(model, road, times, name=name, defaults={**defaults, **road_defaults},
                                          tolerances=tolerances)
            what = "the sine with amplitude, frequency, phase and offset as inputs" if road is None else (
                f"road {road.name!r} of the problem ({road.kind}{', exact jumps' if road.exact else ''})"
            )
            inputs = {n: describe(n) for n in (*model.parameters, *shape.names)}
            outputs = {
                "time": describe("time"),
                "road_displacement": describe("road_displacement", "Road displacement on the grid"),
                "road_rate": describe("road_rate", "Road rate on the grid (left limit at the last time)"),
                "x": describe("x", "States on the grid, one column per time", elements=[element(s) for s in model.states]),
                **{o: describe(o, f"{QUANTITIES[o].meaning}, on the grid") for o in model.outputs},
            }
            extra = {} if road is None else {
                "road": {k: v for k, v in vars(road).items() if isinstance(v, (int, float, str, type(None)))}
            }
            if car == "air":
                extra["constants"] = dict(problem.constants)
            result.append(Exported(function, "simulator", f"{titles[car].capitalize()} on {what}, CVODES on a fixed grid",
                                   inputs, outputs, {**settings, **extra}))
    return result


def symbolic_continuation(stages: Sequence[Any], level_of: Callable[[Any], Transcription],
                          start_of: Callable[[Transcription, Mapping[str, Any], Any], dict[str, Any]],
                          solver: SolverSettings, design: Mapping[str, Any], name: str) -> dict[str, Any]:
    """The continuation of :func:`airspring.fit.continuation.run_plan` with symbols: every stage's
    transcription (``level_of(stage)``) started at the design so far (``start_of(level, design,
    stage)``: :meth:`~airspring.fit.transcription.Transcription.start` with symbols), Ipopt called
    symbolically at the stage's first width, then warm-started (primal and dual) at each further
    width, the next stage from the last one's design. A failed solve raises when the Function is
    called (``error_on_fail``). Shared by the quarter car's and the full car's exported identification.

    Returns the last ``solution`` (nlpsol's outputs), its ``parameters`` (``[eps, fixed]``), the
    ``design`` found (by the plant's design names), the ``levels``, and per stage the marches'
    ``residuals`` and the start's ``infeasibilities``.
    """
    residuals, infeasibilities, levels = [], [], []
    solution, final_parameters = None, None
    for stage in stages:
        level = level_of(stage)
        levels.append(level)
        start = start_of(level, design, stage)
        residuals.append(start["residual"])
        infeasibilities.append(ca.norm_inf(level.constraint_function(start["x0"], start["p"])))
        bounds = {"lbx": start["lbx"], "ubx": start["ubx"], "lbg": ca.DM(level.lbg), "ubg": ca.DM(level.ubg)}
        options = plant_solver_options(solver, level, error_on_fail=True)
        label = f"{name}_{stage.label}"
        solution = ca.nlpsol(f"{label}_ipopt", "ipopt", level.nlp, options)(x0=start["x0"], p=start["p"], **bounds)
        if len(stage.widths) > 1:
            warm_options = {**options, "ipopt": {**options["ipopt"], **WARM_START_OPTIONS}}
            warm = ca.nlpsol(f"{label}_ipopt_warm", "ipopt", level.nlp, warm_options)
            for width in stage.widths[1:]:
                previous = {"x0": solution["x"], "lam_x0": solution["lam_x"], "lam_g0": solution["lam_g"]}
                solution = warm(**previous, p=ca.vertcat(width, start["fixed"]), **bounds)
        # clipped into the box, as the package reads a solution (Ipopt may relax a bound by bound_relax_factor)
        design = level.plant.design_of(ca.fmin(ca.fmax(solution["x"][: level.n_theta], 0), 1))
        final_parameters = ca.vertcat(stage.widths[-1], start["fixed"])
    return {"solution": solution, "parameters": final_parameters, "design": design, "levels": levels,
            "residuals": residuals, "infeasibilities": infeasibilities}


def identification_settings(problem: Any, plan: Sequence[Any], level: Transcription) -> dict[str, Any]:
    """What the manifest records of an exported identification, any plant: roads, weights, horizon,
    stages, the final mesh's scheme and the NLP's size."""
    return {
        "roads": [c.name for c in problem.roads],
        "weights": [c.weight for c in problem.roads],
        "horizon": problem.horizon,
        "stages": [{"mesh": s.label, "intervals_per_second": s.intervals_per_second, "eps": list(s.widths)} for s in plan],
        "degree": level.degree,
        "scheme": level.segments[0].mesh.scheme.name,
        "n_variables": level.n_x_nlp,
        "n_constraints": level.n_g,
    }


def identification_function(problem: Problem, *, name: str = "identify") -> tuple[ca.Function, dict]:
    """The identification of ``problem`` as one CasADi Function.

    ``(passive_parameters[10], initial_design[n]) -> (design[n], objective,
    coefficients[k], road_mean_squares[n_roads], infeasibility,
    initial_infeasibility, march_residual)`` (``n`` design parameters of the
    problem's element, ``k`` its coefficients: 6 and 7 for GENSYS).

    The continuation of :func:`airspring.fit.identification.identify` (without
    ``static_load``'s free pre-solve, and without the first-horizon solve, whose
    failure :func:`identify` tolerates: a failed solve here raises) on the same
    :class:`~airspring.fit.transcription.Transcription`: each mesh is started
    from the air car marched at the design so far and scaled from that march,
    and the passive target is marched from the ``passive_parameters`` input,
    all symbolically (:meth:`Transcription.start`). The objective's scaling is
    the package's for the problem's own passive car. A failed Ipopt solve raises
    when the function is called (``error_on_fail``).
    """
    cars = models(problem)
    plan = [stage for stage in continuation(problem) if stage.required]  # no first-horizon solve (docstring)
    names = problem.design.names
    passive_parameters = ca.MX.sym("passive_parameters", len(PASSIVE_PARAMETERS))
    initial_design = ca.MX.sym("initial_design", len(names))
    vehicle = ca.vertcat(*[passive_parameters[PASSIVE_PARAMETERS.index(v)] for v in VEHICLE_PARAMETERS])

    def level_of(stage: Any) -> Transcription:
        return Transcription(QuarterCarPlant(problem, *cars), intervals_per_second=stage.intervals_per_second)

    def start_of(level: Transcription, design: Mapping[str, Any], stage: Any) -> dict[str, Any]:
        targets = symbolic_targets(level.plant, level.segments, passive_parameters, stage.widths[0])
        return level.start(design, eps=stage.widths[0], fixed=vehicle, targets=targets)

    solved = symbolic_continuation(plan, level_of, start_of, problem.solver,
                                   {d: initial_design[i] for i, d in enumerate(names)}, name)
    design, solution, levels = solved["design"], solved["solution"], solved["levels"]
    final_parameters, residuals, infeasibilities = solved["parameters"], solved["residuals"], solved["infeasibilities"]
    final_level, final = levels[-1], solution["x"]
    result_coefficients = problem.spring.coefficient_expressions(design)
    outputs = {
        "design": ca.vertcat(*[design[d] for d in names]),
        "objective": solution["f"],
        "coefficients": ca.vertcat(*result_coefficients.values()),
        "road_mean_squares": final_level.mean_squares(final, final_parameters),  # one term per road: the body's
        "infeasibility": ca.norm_inf(final_level.constraint_function(final, final_parameters)),
        "initial_infeasibility": ca.mmax(ca.vertcat(*infeasibilities)),
        "march_residual": ca.mmax(ca.vertcat(*residuals)),
    }
    function = ca.Function(
        name, [passive_parameters, initial_design], list(outputs.values()), ["passive_parameters", "initial_design"],
        list(outputs), {"default_in": [_NAN, _NAN]},
    )
    settings = {
        **identification_settings(problem, plan, final_level),
        "bounds": {d: [problem.design.lower[d], problem.design.upper[d]] for d in names},
        "air_spring": problem.spring.name,
        "coefficient_names": list(result_coefficients),
        "design_scaling": problem.design.scaling,
        "static_load": bool(problem.static_load),
        "constants": dict(problem.constants),
        "passive_parameters_default": {n: float(problem.passive_parameters[n]) for n in PASSIVE_PARAMETERS},
        "initial_design_default": {d: float(problem.design.initial[d]) for d in names},
    }
    return function, {"settings": settings, "levels": levels}


def identification(problem: Problem, horizon: float) -> Exported:
    """:func:`identification_function` on the first ``horizon`` seconds of ``problem``, described."""
    function, info = identification_function(problem.with_options(horizon=min(float(horizon), problem.horizon)))
    settings = info["settings"]
    passive = [element(n) for n in PASSIVE_PARAMETERS]
    design = [element(n) for n in problem.design.names]
    per_road = [element(r, "m^2", f"(1/T) int (z_s,passive - z_s,air)^2 dt on road {r}") for r in settings["roads"]]
    inputs = {
        "passive_parameters": describe("passive_parameters", "The passive quarter car (the target)", elements=passive),
        "initial_design": describe("initial_design", "Initial guess of the design, within the bounds", elements=design),
    }
    outputs = {
        "design": describe("design", "Identified design (pressure absolute)", elements=design),
        "objective": describe("objective", "sum_r w_r (1/T) int (z_s,passive - z_s,air)^2 dt (model.md section 5)", "m^2"),
        "coefficients": describe("coefficients", f"{problem.spring.coefficients_title} of the identified design",
                                 elements=[element(c) for c in settings["coefficient_names"]]),
        "road_mean_squares": describe("road_mean_squares", "Mean squared error per road", elements=per_road),
        "infeasibility": describe("infeasibility", "Largest constraint violation of the scaled NLP at the solution", "1"),
        "initial_infeasibility": describe(
            "initial_infeasibility", "The same at the marched starts of the meshes (model.md section 7)", "1"
        ),
        "march_residual": describe("march_residual", "Largest residual left by the symbolic marches (target, start)", "1"),
    }
    text = "The identification on the problem's roads: Ipopt on the coarse mesh, then the final mesh at every eps"
    return Exported(function, "identification", text, inputs, outputs, settings)


def generate_c(functions: Sequence[ca.Function], folder: Path, basename: str) -> tuple[Path, Path]:
    """C source and header of ``functions`` (CasADi's code generator) in ``folder``."""
    generator = ca.CodeGenerator(f"{basename}.c", {"with_header": True})
    for function in functions:
        generator.add(function)
    generator.generate(f"{Path(folder)}/")
    return Path(folder) / f"{basename}.c", Path(folder) / f"{basename}.h"

"""The full car's one-road simulators for the export (a full-car problem's export folder).

``full_car_passive_simulate_<road>`` and ``full_car_air_simulate_<road>`` for
every fitted and checked road of a full-car problem
(:func:`airspring.car.problem.load_full_car_problem`): ``(model parameters...)
-> time, road_displacement, road_rate, x, <outputs>`` on a fixed grid, each
parameter a named scalar input. They are the package's own CVODES chain of
:func:`airspring.car.simulate.simulate_full_car` built as one ``casadi.Function``
(:func:`~airspring.car.simulate.chain_states` with symbols): the horizon split
at the car road's edges (every corner's jumps, the rear start a wheelbase delay
after the front), each smooth stretch integrated by CVODES with every corner's
road as an expression of time, the full car's jump map (each wheel kicked by
``c_t jump / m_u``) applied at a jump. The car starts at rest: on equal corner
heights on them, else in its static equilibrium on them, found by Newton's
method inside the Function from the parameters given
(:func:`~airspring.car.simulate.rest_function`).

The road is fixed at export (kind, amplitude, frequency, phase, both tracks,
speed): a full-car road's four corner inputs and its edges depend on all of
them, and the quarter car's sine with its parameters as inputs has no
single natural full-car counterpart (which right track, which speed). The
parameters default to the problem's vehicle; the air car's design to NaN (the
problem's initial design is in the manifest's settings).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from airspring.car.identification import full_car_models
from airspring.car.plant import air_parameters, passive_parameters
from airspring.car.roads import CORNERS, CarRoad
from airspring.car.simulate import chain_states, grid_inputs, integration_options, outputs_on_grid, rest_function
from airspring.errors import ProblemError
from airspring.export.functions import Exported, describe, element, safe_name
from airspring.physics.model import Model
from airspring.registry import QUANTITIES

__all__ = ["full_car_simulator_function", "full_car_simulators", "CARS"]

#: The exported full cars of a problem and what they are.
CARS = {"passive": "passive full car (Table 2 springs and dampers)",
        "air": "air-spring full car of the problem (its element on every air axle, design parameters)"}


def full_car_simulator_function(model: Model, road: CarRoad, times: np.ndarray, *, name: str,
                                defaults: Mapping[str, float] | None = None,
                                tolerances: Mapping[str, float] | None = None) -> ca.Function:
    """``(model parameters...) -> time, road_displacement, road_rate, x, <outputs>`` on ``times`` (module notes).

    ``road_displacement`` and ``road_rate`` are ``(4, n_times)`` in corner order, ``x`` is
    ``(n_x, n_times)``, every output a row; at a grid time that is a jump the state just after
    it, the road's left limit at the last time (as :func:`~airspring.car.simulate.simulate_full_car`).
    ``tolerances``: CVODES's ``reltol`` and ``abstol`` (default 1e-10 and 1e-12). Inputs default
    to ``defaults`` (NaN where none is given).
    """
    grid = np.asarray(times, dtype=float)
    given = dict(tolerances or {})
    options = integration_options(road, given.get("reltol", 1e-10), given.get("abstol", 1e-12))
    symbols = [ca.MX.sym(n) for n in model.parameters]
    p = ca.vertcat(*symbols)
    start = rest_function(model, road.displacement(grid[0]).ravel())(p)
    samples = chain_states(model, road, grid, p, start, options)
    u, z, v = grid_inputs(model, road, grid)
    outputs = [ca.MX(ca.DM(grid).T), ca.MX(ca.DM(z)), ca.MX(ca.DM(v)), samples, *outputs_on_grid(model, samples, u, p)]
    values = [float((defaults or {}).get(n, math.nan)) for n in model.parameters]
    return ca.Function(name, symbols, outputs, list(model.parameters),
                       ["time", "road_displacement", "road_rate", "x", *model.outputs], {"default_in": values})


def _road_record(road: CarRoad) -> dict[str, Any]:
    """What the manifest says of a car road: its tracks' plain settings, speed, delay, right track."""
    def plain(track: Any) -> dict[str, Any]:
        return {k: v for k, v in vars(track).items() if isinstance(v, (int, float, str, type(None)))}
    return {"name": road.name, "left": plain(road.left), "right": plain(road.right), "speed": road.speed,
            "wheelbase": road.wheelbase, "delay": road.delay, "right_track": road.right_track}


def _corner_rows(name: str, unit: str, meaning: str) -> list[dict]:
    return [element(f"{name}_{c}", unit, f"{meaning} under the {c.replace('_', '-')} wheel") for c in CORNERS]


def full_car_simulators(problem: Any, times: np.ndarray) -> list[Exported]:
    """``full_car_passive_simulate_<road>`` and ``full_car_air_simulate_<road>`` for every fitted and
    checked road of the full-car ``problem`` on ``times``, CVODES at the tolerances of its ``[validation]``."""
    passive_model, air_model = full_car_models(problem, smoothing="exact")
    design_defaults = dict.fromkeys(problem.design_names, math.nan)
    cars = {"passive": (passive_model, passive_parameters(problem)),
            "air": (air_model, {**air_parameters(problem, problem.initial_designs), **design_defaults})}
    roads = [(c.road, safe_name(c.name)) for c in problem.roads] + [(r, safe_name(r.name)) for r in problem.checks]
    labels = [label for _, label in roads]
    if len(set(labels)) != len(labels):
        raise ProblemError(f"road names of {problem.source} must give distinct function names; got {', '.join(labels)}")
    tolerances = problem.validation.tolerances
    settings = {"times": {"start": float(times[0]), "stop": float(times[-1]), "count": int(times.size)},
                "integrator": "cvodes", **tolerances, "corners": list(CORNERS)}
    result = []
    for car, (model, defaults) in cars.items():
        extra: dict[str, Any] = {"suspensions": dict(problem.suspensions)}
        if car == "air":
            extra["constants"] = dict(problem.constants)
            extra["initial_design_default"] = {d: float(v) for d, v in problem_design(problem).items()}
        for road, label in roads:
            name = f"full_car_{car}_simulate_{label}"
            function = full_car_simulator_function(model, road, times, name=name, defaults=defaults,
                                                   tolerances=tolerances)
            fitted = any(c.road is road for c in problem.roads)
            what = (f"{'fitted' if fitted else 'checked'} road {road.name!r} of the problem "
                    f"({road.left.kind}{', exact jumps' if road.exact else ''}, {road.speed:g} m/s, right track "
                    f"{road.right_track})")
            outputs = {
                "time": describe("time"),
                "road_displacement": describe("road_displacement", "Road displacement under each wheel on the grid "
                                              "(corner order)", elements=_corner_rows("road_displacement", "m",
                                                                                      "Road displacement")),
                "road_rate": describe("road_rate", "Road rate under each wheel on the grid (left limit at the last "
                                      "time)", elements=_corner_rows("road_rate", "m/s", "Road rate")),
                "x": describe("x", "States on the grid, one column per time",
                              elements=[element(s) for s in model.states]),
                **{o: describe(o, f"{QUANTITIES[o].meaning}, on the grid") for o in model.outputs},
            }
            inputs = {n: describe(n) for n in model.parameters}
            text = f"{CARS[car].capitalize()} on {what}, CVODES on a fixed grid"
            result.append(Exported(function, "simulator", text, inputs, outputs,
                                   {**settings, **extra, "road": _road_record(road)}))
    return result


def problem_design(problem: Any) -> dict[str, float]:
    """The problem's initial design, flat by :attr:`design_names` (``<parameter>_<position>``)."""
    flat = {f"{n}_{position}": float(v) for position, design in problem.initial_designs.items() for n, v in design.items()}
    return {d: flat[d] for d in problem.design_names}

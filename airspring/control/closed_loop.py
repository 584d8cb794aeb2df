"""A controller of :mod:`.controllers` driving the valve of the nonlinear quarter car on a road, by
CVODES, and the ride metrics of a run.

:func:`simulate_closed_loop` integrates the car ``x' = f(x, [z_r(t), v_r(t), u], p)`` with the
controller ``xc' = A xc + B y(x, t)``, ``u = min(max(C xc + D y, -1), 1)``, in one ODE (the
controller continuous, no sampling). The measurements ``y`` are the car's own (nonlinear) values:
the relative states (the tyre deflection from the road's height: full state measured), the body
acceleration and the bag pressure's deviation from rest. The road must be smooth in time (one
piece: the sine, an ISO 8608 road; not the square or sawtooth with their jumps).

:func:`ride_metrics_of` gives the metrics of issue 26: the ISO 2631-1 W_k weighted RMS body
acceleration (:func:`airspring.ride.weighted_rms`), RMS and peak suspension travel, the RMS
dynamic tyre load ratio (tyre force's deviation from rest over the static wheel load
``(m_s + m_u) g``), the air mass used (supply air let in, ``int max(q, 0) dt``, trapezoidal; the
vented air is ``int max(-q, 0) dt``) and the peak valve flow ``max |q|``, all over the whole record.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from airspring.control.controllers import RELATIVE_STATES, LinearController
from airspring.errors import ParameterError, SolveError
from airspring.ride import weighted_rms

__all__ = ["simulate_closed_loop", "ride_metrics_of", "METRICS"]

#: The keys of :func:`ride_metrics_of`.
METRICS = ("weighted_rms_acceleration", "rms_suspension_travel", "peak_suspension_travel",
           "rms_dynamic_tyre_load_ratio", "air_mass_used", "air_mass_vented", "peak_valve_flow")


def _measurements(model: Any, x: Any, z_r: Any, outputs: Mapping[str, Any], p_rest: float) -> dict[str, Any]:
    state = {n: x[model.state_index(n)] for n in model.states}
    values = {"suspension_deflection": state["body_displacement"] - state["wheel_displacement"],
              "tyre_deflection": state["wheel_displacement"] - z_r,
              **{n: state[n] for n in RELATIVE_STATES[2:]},
              "body_acceleration": outputs["body_acceleration"],
              "bag_pressure_deviation": outputs["bag_pressure"] - p_rest}
    return values


def simulate_closed_loop(model: Any, parameters: Mapping[str, float], road: Any, controller: LinearController,
                         times: Sequence[float], *, reltol: float = 1e-10, abstol: float = 1e-12
                         ) -> dict[str, np.ndarray]:
    """The closed loop on ``road`` at ``times`` (s, increasing; from rest on the road at the first):
    ``{"time", "road_displacement", "road_rate", the model's states and outputs, "controller_states"}``
    (module notes); the outputs include ``valve_command`` and ``valve_mass_flow``."""
    grid = np.asarray(times, dtype=float)
    if grid.ndim != 1 or grid.size < 2 or not np.all(np.diff(grid) > 0):
        raise ParameterError(f"times must be at least two increasing times (s); got {times!r}")
    if "valve_command" not in model.inputs:
        raise ParameterError(f"simulate_closed_loop needs the input valve_command; {model.name} has "
                             f"{', '.join(model.inputs)}")
    if getattr(road, "exact", False) and road.jump_count(grid[0], grid[-1]):
        raise ParameterError(f"road {road.name!r} jumps within [{grid[0]:g}, {grid[-1]:g}] s; the closed loop "
                             "needs a smooth road (sine, iso8608)")
    p = model.parameter_vector(parameters)
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", model.n_states)
    xc = ca.SX.sym("xc", controller.n_states)
    z_r, v_r = road.symbolic(t, piece=0 if getattr(road, "exact", False) else None)
    shut = ca.vertcat(z_r, v_r, 0)  # the outputs measured do not depend on the command
    outputs = dict(zip(model.outputs, model.output_function(x, shut, p)))
    measured = _measurements(model, x, z_r, outputs, float(parameters["initial_pressure"]))
    y = ca.vertcat(*[measured[m] for m in controller.measurements])
    command = ca.mtimes(ca.DM(controller.c), xc) + ca.mtimes(ca.DM(controller.d), y)
    u = ca.fmin(ca.fmax(command, -1.0), 1.0)
    xdot = model.rhs(x, ca.vertcat(z_r, v_r, u), p)
    xcdot = ca.mtimes(ca.DM(controller.a), xc) + ca.mtimes(ca.DM(controller.b), y)
    ode = {"t": t, "x": ca.vertcat(x, xc), "ode": ca.vertcat(xdot, xcdot)}
    options = {"reltol": reltol, "abstol": abstol, "max_num_steps": 500000}
    if getattr(road, "integration_step_limit", None):  # a short feature the steps must not stride over
        options["max_step_size"] = float(road.integration_step_limit)
    integrator = ca.integrator(f"{model.name}_{controller.name}", "cvodes", ode, grid[0], grid[1:], options)
    x0 = np.concatenate([model.initial_state(float(road.displacement(grid[0]))), np.zeros(controller.n_states)])
    try:
        final = np.array(integrator(x0=x0)["xf"])
    except RuntimeError as error:
        raise SolveError(f"CVODES failed for {model.name} with {controller.name} on road {road.name!r}: {error}") from error
    trajectory = np.hstack([x0[:, None], final])
    inputs = ca.Function("inputs", [t, x, xc], [z_r, v_r, u]).map(grid.size)
    z_values, v_values, u_values = (np.asarray(v).ravel() for v in
                                    inputs(grid, trajectory[: model.n_states], trajectory[model.n_states:]))
    columns = np.vstack([z_values, v_values, u_values])
    values = model.outputs_of(trajectory[: model.n_states], columns, p, float(model.settings.get("eps", 1e-3)))
    result = {"time": grid, "road_displacement": z_values, "road_rate": v_values,
              **{n: trajectory[i] for i, n in enumerate(model.states)},
              "controller_states": trajectory[model.n_states:]}
    result.update({n: np.asarray(v).ravel() for n, v in zip(model.outputs, values)})
    return result


def _trapezoid(values: np.ndarray, time: np.ndarray) -> float:
    return float(np.sum((values[1:] + values[:-1]) * np.diff(time)) / 2)


def ride_metrics_of(time: Sequence[float], body_acceleration: Sequence[float], suspension_travel: Sequence[float],
                    tyre_force: Sequence[float], static_load: float,
                    valve_mass_flow: Sequence[float] | None = None) -> dict[str, float]:
    """The metrics of a run (module notes), :data:`METRICS`; ``tyre_force`` is the deviation from
    rest (N), ``static_load`` the static wheel load (N, > 0); without a valve the air terms are 0."""
    grid = np.asarray(time, dtype=float)
    if not (np.isfinite(static_load) and static_load > 0):
        raise ParameterError(f"static_load must be finite and > 0 N; got {static_load!r}")
    signals = {"body_acceleration": body_acceleration, "suspension_travel": suspension_travel,
               "tyre_force": tyre_force}
    if valve_mass_flow is not None:
        signals["valve_mass_flow"] = valve_mass_flow
    arrays = {}
    for name, values in signals.items():
        array = np.asarray(values, dtype=float).ravel()
        if array.shape != grid.shape or not np.all(np.isfinite(array)):
            raise ParameterError(f"{name} must be {grid.size} finite values, one per time; got shape {array.shape}")
        arrays[name] = array
    travel = arrays["suspension_travel"]
    flow = arrays.get("valve_mass_flow", np.zeros_like(grid))
    return {
        "weighted_rms_acceleration": float(weighted_rms(grid, arrays["body_acceleration"], "Wk")),
        "rms_suspension_travel": float(np.sqrt(np.mean(travel**2))),
        "peak_suspension_travel": float(np.max(np.abs(travel))),
        "rms_dynamic_tyre_load_ratio": float(np.sqrt(np.mean((arrays["tyre_force"] / static_load) ** 2))),
        "air_mass_used": _trapezoid(np.maximum(flow, 0.0), grid),
        "air_mass_vented": _trapezoid(np.maximum(-flow, 0.0), grid),
        "peak_valve_flow": float(np.max(np.abs(flow))),
    }

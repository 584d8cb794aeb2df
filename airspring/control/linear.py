"""The quarter car linearised at rest as a python-control ``StateSpace``, and its transmissibility.

From CasADi's Jacobians of the right-hand side and the outputs
(:func:`airspring.physics.linear.linearise`) at rest, ``x' = A x + B u``, ``y = C x + D u``,
with ``u = [z_r, v_r, u_e]`` (the road's displacement and rate, then an element's own
inputs, the valve command). The road enters through the tyre as both its displacement and
its rate ``v_r = z_r'``, so the ``StateSpace`` takes one of the two as its input
(``road_input``):

* ``"rate"`` (default): the input ``road_rate`` and the road displacement a state (``z_r' = v_r``):
  exact for every output, the tyre force's ``-c_t v_r`` included;
* ``"displacement"``: the input ``road_displacement``, with the state ``x~ = x - B_1 z_r``
  (``B_1`` the road rate's column): ``x~' = A x~ + (A B_1 + B_0) z_r`` and
  ``y = C x~ + (C B_1 + D_0) z_r``, exact for the outputs without a road-rate feedthrough
  (body displacement and acceleration, suspension travel; not the tyre force, whose
  ``-c_t z_r'`` term is improper: such an output is refused).

A valve command enters as it is (``valve_command``). Outputs by default: body acceleration,
suspension travel (``suspension_deflection``), tyre load (``tyre_force``) and body displacement.
Requires python-control (``pip install airspring[control]``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError
from airspring.physics.linear import linearise
from airspring.physics.model import Model

__all__ = ["state_space", "transmissibility_data", "bode_plot", "ROAD_INPUTS", "OUTPUTS"]

#: How the road enters the ``StateSpace`` (module notes).
ROAD_INPUTS = ("rate", "displacement")
#: The outputs of :func:`state_space` by default.
OUTPUTS = ("body_acceleration", "suspension_deflection", "tyre_force", "body_displacement")


def _output_jacobians(model: Model, parameters: Mapping[str, float], x: np.ndarray, u: np.ndarray,
                      outputs: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    unknown = [n for n in outputs if n not in model.outputs]
    if unknown:
        raise ParameterError(f"{model.name} has no output {', '.join(unknown)}; outputs: {', '.join(model.outputs)}")
    p = ca.DM(model.parameter_vector(parameters))
    xs, us = ca.SX.sym("x", model.n_states), ca.SX.sym("u", len(model.inputs))
    values = model.output_function(xs, us, p)
    y = ca.vertcat(*[values[model.outputs.index(n)] for n in outputs])
    jacobians = ca.Function("output_jacobians", [xs, us], [ca.jacobian(y, xs), ca.jacobian(y, us)])
    c_matrix, d_matrix = jacobians(x, u)
    return np.array(c_matrix, dtype=float), np.array(d_matrix, dtype=float)


def state_space(model: Model, parameters: Mapping[str, float], *, road_input: str = "rate",
                outputs: Sequence[str] = OUTPUTS, state: Sequence[float] | None = None) -> Any:
    """The car linearised at rest (or at ``state``) as a ``control.StateSpace`` (module notes),
    its inputs, outputs and states named."""
    import control

    if road_input not in ROAD_INPUTS:
        raise ParameterError(f"road_input must be one of {', '.join(ROAD_INPUTS)}; got {road_input!r}")
    outputs = tuple(outputs)
    a, b = linearise(model, parameters, state=state)
    x = model.initial_state() if state is None else np.asarray(state, dtype=float).ravel()
    c, d = _output_jacobians(model, parameters, x, np.zeros(len(model.inputs)), outputs)
    road, rate, own = b[:, [0]], b[:, [1]], b[:, 2:]  # B_0, B_1, the element's inputs
    d_road, d_rate, d_own = d[:, [0]], d[:, [1]], d[:, 2:]
    extra = list(model.inputs[2:])
    if road_input == "rate":
        n = model.n_states
        a_full = np.block([[a, road], [np.zeros((1, n)), np.zeros((1, 1))]])  # z_r' = v_r
        b_full = np.block([[rate, own], [np.ones((1, 1)), np.zeros((1, len(extra)))]])
        c_full, d_full = np.hstack([c, d_road]), np.hstack([d_rate, d_own])
        states = [*model.states, "road_displacement"]
        inputs = ["road_rate", *extra]
    else:
        improper = [n for n, value in zip(outputs, d_rate.ravel()) if value != 0]
        if improper:
            raise ParameterError(f"with road_input='displacement' the outputs {', '.join(improper)} feed the road rate "
                                 "through (an improper term); take road_input='rate'")
        a_full, b_full = a, np.hstack([a @ rate + road, own])
        c_full, d_full = c, np.hstack([c @ rate + d_road, d_own])
        states = list(model.states)
        inputs = ["road_displacement", *extra]
    return control.ss(a_full, b_full, c_full, d_full, inputs=inputs, outputs=list(outputs), states=states,
                      name=model.name)


def transmissibility_data(model: Model, parameters: Mapping[str, float],
                          frequencies_hz: Sequence[float] | np.ndarray) -> dict[str, np.ndarray]:
    """Road displacement to body displacement and to body acceleration (per metre of road) of the
    car linearised at rest: ``{"frequency", "body_displacement", "body_acceleration"}``, complex
    ratios (``|.|`` and ``angle`` give the Bode data)."""
    frequencies = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    if frequencies.ndim != 1 or not np.all(np.isfinite(frequencies) & (frequencies >= 0)):
        raise ParameterError(f"frequencies_hz must be finite and >= 0 Hz; got {frequencies_hz!r}")
    system = state_space(model, parameters, road_input="displacement",
                         outputs=("body_displacement", "body_acceleration"))
    a, b, c, d = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    # a state the linearised car holds still (a zero row of A and of the road's B: the valve's air nu
    # with the valve shut) stays at its rest value 0: drop it, else it makes the 0 Hz problem singular
    moving = ~(np.all(a == 0, axis=1) & (b[:, 0] == 0))
    a, b, c = a[np.ix_(moving, moving)], b[moving], c[:, moving]
    response = np.empty((2, frequencies.size), dtype=complex)
    for i, frequency in enumerate(frequencies):
        matrix = 2j * math.pi * frequency * np.eye(a.shape[0]) - a
        response[:, i] = c @ np.linalg.solve(matrix, b[:, 0]) + d[:, 0]
    return {"frequency": frequencies, "body_displacement": response[0], "body_acceleration": response[1]}


def bode_plot(curves: Mapping[str, Mapping[str, np.ndarray]], path: Any = None) -> Any:
    """A Bode figure of :func:`transmissibility_data` results by label: the magnitudes of body
    displacement (1) and acceleration ((m/s^2)/m) over road displacement and their phases;
    saved to ``path`` when given. Returns the matplotlib Figure."""
    from matplotlib.figure import Figure

    figure = Figure(figsize=(10, 6), constrained_layout=True)
    axes = figure.subplots(2, 2, sharex=True)
    for label, data in curves.items():
        for column, name in enumerate(("body_displacement", "body_acceleration")):
            axes[0, column].loglog(data["frequency"], np.abs(data[name]), label=label)
            axes[1, column].semilogx(data["frequency"], np.degrees(np.unwrap(np.angle(data[name]))), label=label)
    axes[0, 0].set_ylabel("|z_s / z_r|")
    axes[0, 1].set_ylabel("|a_s / z_r| (1/s^2)")
    for column in range(2):
        axes[1, column].set_ylabel("phase (deg)")
        axes[1, column].set_xlabel("frequency (Hz)")
        axes[0, column].grid(True, which="both", alpha=0.3)
        axes[1, column].grid(True, which="both", alpha=0.3)
    axes[0, 0].legend()
    if path is not None:
        figure.savefig(path, dpi=120)
    return figure

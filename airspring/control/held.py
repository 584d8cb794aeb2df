"""A quarter car's response to inputs held constant, by CVODES (the checks of docs/control.md).

:func:`simulate_held` integrates ``x' = f(x, u, p) + e_v F / m_s`` with every input held at a
value (the road at rest, a valve command) from a state, and an optional constant force ``F``
(N, upward positive) on the body: a payload of ``m`` kg is the sprung mass ``m_s + m`` with
``F = -m g`` (displacements are from the unloaded equilibrium, gravity cancels only for the
unloaded car). It is what the road-driven :func:`airspring.simulate` cannot give: an element's
own inputs and a load step.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import numpy as np

from airspring.errors import ParameterError
from airspring.physics.model import Model

__all__ = ["simulate_held"]


def simulate_held(model: Model, parameters: Mapping[str, float], times: Sequence[float], *,
                  state: Sequence[float] | None = None, inputs: Mapping[str, float] | None = None,
                  body_force: float = 0.0, reltol: float = 1e-10, abstol: float = 1e-12) -> dict[str, np.ndarray]:
    """States and outputs of ``model`` at ``times`` (s, increasing, from the first) with the inputs
    held (module notes): ``{"time", state and output names}``, one array each."""
    grid = np.asarray(times, dtype=float)
    if grid.ndim != 1 or grid.size < 2 or not np.all(np.diff(grid) > 0):
        raise ParameterError(f"times must be at least two increasing times (s); got {times!r}")
    held = dict(inputs or {})
    unknown = sorted(set(held) - set(model.inputs))
    if unknown:
        raise ParameterError(f"{model.name} has no input {', '.join(unknown)}; inputs: {', '.join(model.inputs)}")
    u = np.array([float(held.get(n, 0.0)) for n in model.inputs])
    p = model.parameter_vector(parameters)
    x0 = model.initial_state() if state is None else np.asarray(state, dtype=float).ravel()
    force = ca.SX.zeros(model.n_states)
    force[model.state_index("body_velocity")] = float(body_force) / model.p[model.parameters.index("sprung_mass")]
    xdot = model._fixed_eps(model.xdot) + force
    ode = {"x": model.x, "p": ca.vertcat(model.u, model.p), "ode": xdot}
    integrator = ca.integrator(f"{model.name}_held", "cvodes", ode, grid[0], grid[1:],
                               {"reltol": reltol, "abstol": abstol, "max_num_steps": 200000})
    x = np.hstack([x0[:, None], np.array(integrator(x0=x0, p=np.concatenate([u, p]))["xf"])])
    columns = np.repeat(u[:, None], grid.size, axis=1)
    values = model.outputs_of(x, columns, p, float(model.settings.get("eps", 1e-3)))
    result = {"time": grid, **{n: x[i] for i, n in enumerate(model.states)}}
    result.update({n: np.asarray(v).ravel() for n, v in zip(model.outputs, values)})
    return result

"""The air spring alone on a rig: the imposed deflection is the input, the force the output.

A rig drives the spring's deflection ``d(t)`` (m, extension positive) and
measures the force ``F_a`` (N, positive when the spring is extended from rest,
model.md section 2). The spring's own state is its internal branch:

GENSYS (model.md section 2), states ``x = [w, w']``, parameters the four
response coefficients ``(C_z1, C_z2, M, b_z)``::

    F_a   = C_z1 d + C_z2 (d - w)
    M w'' = C_z2 (d - w) - b_z sgnpow(w', beta)

Polytropic two-volume spring (model.md section 8), states ``x = [x_p, x_p']``,
parameters the six design parameters (it sees more of the design than the four
coefficients)::

    F_a = -(p_b - p_i) A_e,   rho l_s x_p'' = (p_b - p_r) - (rho K_tot / 2) sgnpow(x_p', beta)

Both are :class:`~airspring.physics.model.Model` objects whose two inputs are
the deflection and its rate (in the slots the cars use for the road's), so the
collocation (:mod:`airspring.fit.collocation`) and the CVODES simulation
(:func:`airspring.analysis.simulation.simulate`, with the deflection as a
:class:`~airspring.roads.Road`) take them unchanged. Neither force depends on
the rate (the gas is quasi-static, the bag has no damper of its own); the rate
is an input so that the element has a spring-damper's interface.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError
from airspring.physics.gensys import coefficient_expressions
from airspring.physics.model import Model, check_smoothing, symbols
from airspring.physics.polytropic import _checked_constants, air_spring_expressions
from airspring.physics.smooth import sgnpow
from airspring.registry import DESIGN_PARAMETERS, RESPONSE_COEFFICIENTS, units

__all__ = ["RIG_MODELS", "RIG_INPUTS", "build_rig_model", "rest_state", "model_parameters"]

#: The air-spring models a rig can fit.
RIG_MODELS = ("gensys", "polytropic")
#: The rig model's inputs: the imposed deflection (m) and its rate (m/s).
RIG_INPUTS = ("deflection", "deflection_rate")
_STATES = {
    "gensys": ("internal_displacement", "internal_velocity"),
    "polytropic": ("pipe_air_displacement", "pipe_air_velocity"),
}
_PARAMETERS = {"gensys": RESPONSE_COEFFICIENTS, "polytropic": DESIGN_PARAMETERS}


def build_rig_model(
    air_spring: str, constants: Mapping[str, float], *, smoothing: str = "smooth", eps: float = 1e-4
) -> Model:
    """The air spring driven by its deflection, as a :class:`Model` (module notes).

    Parameters
    ----------
    air_spring : {"gensys", "polytropic"}
        Which model.
    constants : mapping
        The ten constants of model.md section 2.
    smoothing : {"exact", "smooth"}
        ``sgnpow`` exact or its smooth stand-in of width ``eps`` (m/s of ``w'``).
    eps : float
        Smoothing width (m/s).

    Examples
    --------
    >>> from airspring.problem.parameter_sets import load_air_spring_constants
    >>> model = build_rig_model("gensys", load_air_spring_constants())
    >>> model.states, model.parameters
    (('internal_displacement', 'internal_velocity'), ('C_z1', 'C_z2', 'M', 'b_z'))
    """
    if air_spring not in RIG_MODELS:
        raise ParameterError(f"air-spring model must be one of {', '.join(RIG_MODELS)}; got {air_spring!r}")
    check_smoothing(smoothing, eps)
    values = _checked_constants(constants)
    beta = values["flow_exponent"]
    states, names = _STATES[air_spring], _PARAMETERS[air_spring]
    x, xs = symbols(states)
    u, us = symbols(RIG_INPUTS)
    p, ps = symbols(names)
    width = ca.SX.sym("eps")
    used_width = width if smoothing == "smooth" else None
    deflection = us["deflection"]
    if air_spring == "gensys":
        branch = deflection - xs["internal_displacement"]  # d - w
        force = ps["C_z1"] * deflection + ps["C_z2"] * branch  # F_a = C_z1 d + C_z2 (d - w)
        acceleration = (ps["C_z2"] * branch - ps["b_z"] * sgnpow(xs["internal_velocity"], beta, used_width)) / ps["M"]
        xdot = ca.vertcat(xs["internal_velocity"], acceleration)
        outputs = {"air_spring_force": force, "internal_displacement": xs["internal_displacement"]}
    else:
        spring = air_spring_expressions(deflection, xs["pipe_air_displacement"], xs["pipe_air_velocity"], ps, values,
                                        used_width)
        xdot = ca.vertcat(xs["pipe_air_velocity"], spring["pipe_air_acceleration"])
        outputs = {
            "air_spring_force": spring["air_spring_force"],
            "internal_displacement": spring["internal_displacement"],
            "bag_volume_ratio": spring["bag_volume_ratio"],
        }
    jump = ca.SX.sym("jump_size")
    quantity_units = units((*names, *states))
    quantity_units.update({"deflection": "m", "deflection_rate": "m/s", "air_spring_force": "N",
                           "internal_displacement": "m", "bag_volume_ratio": "1"})
    return Model(
        name=f"{air_spring}_rig",
        states=states,
        inputs=RIG_INPUTS,
        parameters=names,
        outputs=tuple(outputs),
        x=x,
        u=u,
        p=p,
        eps=width,
        xdot=xdot,
        output_expressions=outputs,
        jump_size=jump,
        x_after_jump=x,  # the deflection is continuous: no jump map
        settings={"smoothing": smoothing, "eps": float(eps), "beta": beta, "air_spring": air_spring,
                  "constants": values, "parametrisation": "coefficients" if air_spring == "gensys" else "design"},
        units=quantity_units,
    )


def model_parameters(air_spring: str, design: Mapping[str, Any], constants: Mapping[str, float]) -> dict[str, Any]:
    """The rig model's parameters of a design (numbers or symbols): the four coefficients or the design."""
    if air_spring == "gensys":
        values = coefficient_expressions(design, constants)
        return {name: values[name] for name in RESPONSE_COEFFICIENTS}
    return {name: design[name] for name in DESIGN_PARAMETERS}


def rest_state(air_spring: str, deflection: float, design: Mapping[str, Any], constants: Mapping[str, float]) -> Any:
    """The spring at rest at a constant deflection ``d_0``: a NumPy pair, or a CasADi column for a symbolic design.

    GENSYS: the branch relaxed, ``w = d_0``, ``w' = 0``. Polytropic: bag and
    reservoir at one pressure, ``p_b = p_r``, which gives
    ``x_p = -V_r A_e d_0 / (A_s (V_r + V_b + A_e d_0))``, ``x_p' = 0``.
    """
    if air_spring == "gensys":
        return np.array([float(deflection), 0.0])
    geometry = coefficient_expressions(design, constants)
    area, volume, pipe = geometry["A_e"], geometry["V_b"], geometry["A_s"]
    reservoir = design["reservoir_volume"]
    pipe_air = -reservoir * area * deflection / (pipe * (reservoir + volume + area * deflection))
    if isinstance(pipe_air, (ca.SX, ca.MX)):
        return ca.vertcat(pipe_air, 0.0)
    if not math.isfinite(float(pipe_air)):
        raise ParameterError(f"rest state of the polytropic spring at deflection {deflection!r} m is not finite")
    return np.array([float(pipe_air), 0.0])

"""The GENSYS / Nishimura air spring and its quarter car (article eq. 1-6; model.md section 2).

Six design parameters (article Table 1) map onto the GENSYS coefficients::

    A_e  = pi D_b^2 / 4                      effective bag area
    V_b  = A_e h_b                           bag volume
    A_s  = pi d_s^2 / 4                      surge-pipe cross-section
    rho  = p_i / (R T)                       air density at the working pressure
    C_z1 = n p_i A_e^2 / (V_b + V_r)         low-frequency stiffness        (eq. 2)
    C_z2 = C_z1 V_r / V_b                    series stiffness (eq. 2 prints C_z2 on both sides)
    k    = (A_e / A_s) V_r / (V_b + V_r)     pipe-air to deflection lever   (eq. 2, 5)
    M    = rho l_s A_s k^2                   equivalent mass of the pipe air (eq. 2)
    K_tot = f l_s / d_s + K_c + K_en + n_b K_b   total loss coefficient     (eq. 6)
    b_s  = rho K_tot A_s / 2                 (eq. 6, garbled in the article)
    b_z  = b_s k^(1 + beta)                  (eq. 5)

and the quarter car, states ``x = [z_s, z_u, w, v_s, v_u, v_w]``::

    d = z_s - z_u
    F_a = C_z1 d + C_z2 (d - w)
    M w'' = C_z2 (d - w) - b_z sgnpow(w', beta)                             (eq. 4)
    m_s z_s'' = -F_a
    m_u z_u'' =  F_a - F_t                      (F_t as in the passive car)

The response depends on the design only through ``(C_z1, C_z2, M, b_z)``: build
the model with ``parametrisation="coefficients"`` to work in those directly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca

from airspring.errors import ParameterError
from airspring.physics.model import Model, check_smoothing, make_model, symbols
from airspring.physics.quarter_car import tyre_force, tyre_kick
from airspring.physics.smooth import sgnpow
from airspring.registry import (
    COEFFICIENTS,
    CONSTANTS,
    DESIGN_PARAMETERS,
    GENSYS_OUTPUTS,
    GENSYS_STATES,
    GRAVITY,
    INPUTS,
    PASSIVE_PARAMETERS,
    RESPONSE_COEFFICIENTS,
    VEHICLE_PARAMETERS,
    symbol,
    units,
)

__all__ = [
    "DESIGN_PARAMETERS",
    "COEFFICIENTS",
    "CONSTANTS",
    "AIR_STATES",
    "coefficient_expressions",
    "coefficient_function",
    "coefficients",
    "build_air_quarter_car",
    "static_load_residual",
    "GRAVITY",
    "static_load",
]

AIR_STATES = GENSYS_STATES
OUTPUTS = GENSYS_OUTPUTS
#: The article's symbol of each design parameter.
DESIGN_SYMBOLS = {n: symbol(n) for n in DESIGN_PARAMETERS}
#: Units of every state, input, parameter, constant, coefficient and output (from the registry).
UNITS = units((*GENSYS_STATES, *INPUTS, *PASSIVE_PARAMETERS, *DESIGN_PARAMETERS, *CONSTANTS, *COEFFICIENTS, *GENSYS_OUTPUTS))


def coefficient_expressions(design: Mapping[str, Any], constants: Mapping[str, Any]) -> dict[str, Any]:
    """The GENSYS coefficients of eq. 2, 5 and 6 from a design (numbers or symbols).

    Returns a dict with ``C_z1, C_z2, M, b_z, k, rho, K_tot`` and the auxiliary
    areas and volumes ``A_e, V_b, A_s, b_s``.
    """
    p_i = design["initial_pressure"]
    bag_area = math.pi * design["bag_diameter"] ** 2 / 4  # A_e
    bag_volume = bag_area * design["bag_height"]  # V_b
    reservoir_volume = design["reservoir_volume"]  # V_r
    pipe_area = math.pi * design["pipe_diameter"] ** 2 / 4  # A_s
    density = p_i / (constants["gas_constant"] * constants["temperature"])  # rho
    c_z1 = constants["polytropic_index"] * p_i * bag_area**2 / (bag_volume + reservoir_volume)
    c_z2 = c_z1 * reservoir_volume / bag_volume
    lever = (bag_area / pipe_area) * reservoir_volume / (bag_volume + reservoir_volume)  # k
    pipe_air_mass = density * design["pipe_length"] * pipe_area * lever**2  # M
    loss = (
        constants["friction_factor"] * design["pipe_length"] / design["pipe_diameter"]
        + constants["contraction_loss"]
        + constants["enlargement_loss"]
        + constants["bend_count"] * constants["bend_loss"]
    )  # K_tot
    pipe_damping = density * loss * pipe_area / 2  # b_s
    damping = pipe_damping * lever ** (1 + constants["flow_exponent"])  # b_z
    return {
        "C_z1": c_z1,
        "C_z2": c_z2,
        "M": pipe_air_mass,
        "b_z": damping,
        "k": lever,
        "rho": density,
        "K_tot": loss,
        "A_e": bag_area,
        "V_b": bag_volume,
        "A_s": pipe_area,
        "b_s": pipe_damping,
    }


def static_load(design: Mapping[str, float], constants: Mapping[str, float], sprung_mass: float) -> dict[str, float]:
    """What the design carries at rest against what it must carry (model.md section 2).

    ``carried_force = (p_i - p_atm) A_e`` (N), ``corner_weight = m_s g`` (N) and their
    ``ratio``: 1 when the bag carries the body, above 1 when it would lift it (a
    levelling valve would lower the pressure), below 1 when it cannot carry it.
    """
    bag_area = math.pi * design["bag_diameter"] ** 2 / 4
    carried = (design["initial_pressure"] - constants["atmospheric_pressure"]) * bag_area
    weight = sprung_mass * GRAVITY
    return {"carried_force": float(carried), "corner_weight": float(weight), "ratio": float(carried / weight)}


def static_load_residual(design: Mapping[str, Any], constants: Mapping[str, Any], sprung_mass: float) -> Any:
    """``(p_i - p_atm) A_e / (m_s g) - 1``: zero when the bag carries the body (model.md section 2).

    Works on numbers and CasADi symbols; relative, so 1e-9 means 1e-9 of the load.
    """
    bag_area = math.pi * design["bag_diameter"] ** 2 / 4
    gauge = design["initial_pressure"] - constants["atmospheric_pressure"]
    return gauge * bag_area / (sprung_mass * GRAVITY) - 1


def _resolve_constants(constants: Mapping[str, float] | None) -> dict[str, float]:
    if constants is None:
        from airspring.problem.parameter_sets import load_air_spring_constants

        return dict(load_air_spring_constants())
    missing = [n for n in CONSTANTS if n not in constants]
    extra = sorted(set(constants) - set(CONSTANTS))
    if missing or extra:
        raise ParameterError(
            "air-spring constants: "
            + "; ".join(
                part
                for part in (
                    f"missing {', '.join(missing)}" if missing else "",
                    f"unknown {', '.join(extra)}" if extra else "",
                )
                if part
            )
            + f"; expected exactly: {', '.join(CONSTANTS)}"
        )
    return {n: float(constants[n]) for n in CONSTANTS}


def coefficient_function(
    constants: Mapping[str, float] | None = None, *, constants_as_inputs: bool = False
) -> ca.Function:
    """The map ``design -> (C_z1, C_z2, M, b_z, k, rho, K_tot)`` as a CasADi Function.

    Inputs are the six design parameters by name (and, with
    ``constants_as_inputs=True``, the ten constants of model.md section 2 after
    them); outputs are the seven coefficients by name.

    Examples
    --------
    >>> from airspring.problem.parameter_sets import load_air_spring_constants
    >>> f = coefficient_function(load_air_spring_constants())
    >>> f.name_out()
    ['C_z1', 'C_z2', 'M', 'b_z', 'k', 'rho', 'K_tot']
    """
    design = {n: ca.SX.sym(n) for n in DESIGN_PARAMETERS}
    if constants_as_inputs:
        values: Mapping[str, Any] = {n: ca.SX.sym(n) for n in CONSTANTS}
        inputs = [*design.values(), *values.values()]
        input_names = [*DESIGN_PARAMETERS, *CONSTANTS]
    else:
        values = _resolve_constants(constants)
        inputs = list(design.values())
        input_names = list(DESIGN_PARAMETERS)
    result = coefficient_expressions(design, values)
    return ca.Function(
        "gensys_coefficients", inputs, [result[n] for n in COEFFICIENTS], input_names, list(COEFFICIENTS)
    )


def coefficients(design: Mapping[str, float], constants: Mapping[str, float] | None = None) -> dict[str, float]:
    """The GENSYS coefficients of a numeric design, as floats."""
    missing = [n for n in DESIGN_PARAMETERS if n not in design]
    if missing:
        raise ParameterError(f"design is missing {', '.join(missing)}; expected {', '.join(DESIGN_PARAMETERS)}")
    result = coefficient_expressions({n: float(design[n]) for n in DESIGN_PARAMETERS}, _resolve_constants(constants))
    return {n: float(result[n]) for n in COEFFICIENTS}


def build_air_quarter_car(
    constants: Mapping[str, float] | None = None,
    *,
    smoothing: str = "exact",
    eps: float = 1e-3,
    parametrisation: str = "design",
) -> Model:
    """Build the air-spring quarter car as CasADi symbols.

    Parameters
    ----------
    constants : mapping, optional
        The constants of model.md section 2 (``polytropic_index``, ...,
        ``flow_exponent`` = beta); the built-in ``models/air_spring_constants.toml``
        when omitted. ``flow_exponent = 1`` gives the linear-damper Nishimura form.
    smoothing : {"exact", "smooth"}
        ``sgnpow`` and ``sgnsq`` exact, or their smooth stand-ins of width ``eps``.
    eps : float
        Smoothing width in m/s.
    parametrisation : {"design", "coefficients"}
        Parameters ``p`` are the six design parameters followed by the vehicle's
        (sprung mass and tyre), or ``C_z1, C_z2, M, b_z`` followed by the vehicle's.
    """
    check_smoothing(smoothing, eps)
    values = _resolve_constants(constants)
    beta = values["flow_exponent"]
    if not 1 <= beta <= 3:
        raise ParameterError(f"flow_exponent (beta) must be within [1, 3]; got {beta}")
    if parametrisation == "design":
        own = DESIGN_PARAMETERS
    elif parametrisation == "coefficients":
        own = RESPONSE_COEFFICIENTS
    else:
        raise ParameterError(f"parametrisation must be 'design' or 'coefficients'; got {parametrisation!r}")
    names = (*own, *VEHICLE_PARAMETERS)
    x, xs = symbols(AIR_STATES)
    u, us = symbols(INPUTS)
    p, ps = symbols(names)
    width = ca.SX.sym("eps")
    used_width = width if smoothing == "smooth" else None

    coeff = coefficient_expressions(ps, values) if parametrisation == "design" else ps
    deflection = xs["body_displacement"] - xs["wheel_displacement"]
    branch_deflection = deflection - xs["internal_displacement"]
    air_force = coeff["C_z1"] * deflection + coeff["C_z2"] * branch_deflection
    internal_acceleration = (
        coeff["C_z2"] * branch_deflection - coeff["b_z"] * sgnpow(xs["internal_velocity"], beta, used_width)
    ) / coeff["M"]
    f_tyre = tyre_force(
        xs["wheel_displacement"] - us["road_displacement"],
        xs["wheel_velocity"] - us["road_rate"],
        ps,
        used_width,
    )
    body_acceleration = -air_force / ps["sprung_mass"]
    wheel_acceleration = (air_force - f_tyre) / ps["unsprung_mass"]
    xdot = ca.vertcat(
        xs["body_velocity"],
        xs["wheel_velocity"],
        xs["internal_velocity"],
        body_acceleration,
        wheel_acceleration,
        internal_acceleration,
    )
    jump, x_after_jump = tyre_kick(x, AIR_STATES, ps)
    outputs = {
        "body_displacement": xs["body_displacement"],
        "body_acceleration": body_acceleration,
        "suspension_deflection": deflection,
        "tyre_force": f_tyre,
        "internal_displacement": xs["internal_displacement"],
        "air_spring_force": air_force,
    }
    return make_model(
        "air_quarter_car",
        states=AIR_STATES,
        inputs=INPUTS,
        parameters=names,
        x=x,
        u=u,
        p=p,
        eps=width,
        xdot=xdot,
        outputs=outputs,
        jump_size=jump,
        x_after_jump=x_after_jump,
        settings={
            "smoothing": smoothing,
            "eps": float(eps),
            "beta": beta,
            "parametrisation": parametrisation,
            "constants": values,
        },
    )

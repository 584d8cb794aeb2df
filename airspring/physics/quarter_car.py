"""The quarter cars: the passive car of the article (eq. 7-8; model.md section 1), and the
car on any air-spring element (:mod:`airspring.physics.springs`).

States ``x = [z_s, z_u, v_s, v_u]``; inputs ``u = [z_r, v_r]``. With suspension
deflection ``d = z_s - z_u`` and tyre deflection ``e = z_u - z_r``::

    F_s = k_s (d + zeta_s d^3) + c_s (d' + zeta_c sgnsq(d'))
    F_t = k_t (e + zeta_t e^3) + c_t (e' + zeta_tc sgnsq(e'))
    m_s z_s'' = -F_s
    m_u z_u'' =  F_s - F_t

The article uses one ``zeta`` for all four nonlinear terms although its unit
differs per term (1/m^2 on the springs, s/m on the dampers); here each term has
its own parameter, and the parameter sets fill all four from one ``zeta`` unless
a term is overridden.

The air car (:func:`build_quarter_car`) is the same frame with the spring and
damper replaced by an element of :mod:`airspring.physics.springs`, whose force
``F_a`` of the deflection ``d`` and its rate, and whose internal states ``s``,
come from the element::

    F_a, s' = element(d, d', s, q)
    m_s z_s'' = -F_a
    m_u z_u'' =  F_a - F_t

Inputs ``u = [z_r, v_r, u_e]``: the road's two, then the element's own
(:attr:`~airspring.physics.springs.base.AirSpring.inputs`, a valve command; none
for a passive element). States ``x = [z_s, z_u, v_s, v_u, s]``: the passive car's four, then the
element's own (:attr:`~airspring.physics.springs.base.AirSpring.states`).
Parameters: the element's design parameters (or, in the ``"coefficients"``
parametrisation, its :attr:`~airspring.physics.springs.base.AirSpring.parameters`,
GENSYS's four coefficients), then the vehicle's (sprung mass, wheel, tyre).
"""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca

from airspring.errors import ParameterError
from airspring.physics.model import Model, check_smoothing, make_model, symbols
from airspring.physics.smooth import sgnsq
from airspring.physics.springs.base import AirSpring
from airspring.physics.springs.passive import SpringDamper
from airspring.registry import (
    INPUTS,
    PASSIVE_OUTPUTS,
    PASSIVE_PARAMETERS,
    PASSIVE_STATES,
    TYRE_PARAMETERS,
    VEHICLE_PARAMETERS,
    units,
)

__all__ = ["build_passive_quarter_car", "build_quarter_car", "car_parameter_names", "tyre_force", "tyre_kick",
           "PASSIVE_STATES", "PASSIVE_PARAMETERS", "TYRE_PARAMETERS", "PARAMETRISATIONS", "UNITS"]

#: How an air car takes its spring: the element's design parameters, or its (fewer) parameters.
PARAMETRISATIONS = ("design", "coefficients")

#: Units of every state, input, parameter and output of the car (from the registry).
UNITS = units((*PASSIVE_STATES, *INPUTS, *PASSIVE_PARAMETERS, *PASSIVE_OUTPUTS))


def tyre_force(
    tyre_deflection: Any, tyre_deflection_rate: Any, values: dict[str, Any], eps: Any | None
) -> Any:
    """``F_t = k_t (e + zeta_t e^3) + c_t (e' + zeta_tc sgnsq(e'))`` (eq. 8).

    Positive when the tyre is stretched (``e = z_u - z_r > 0``); dynamic part only
    (displacements are measured from static equilibrium). Shared by both cars.
    """
    e, e_rate = tyre_deflection, tyre_deflection_rate
    return values["tyre_stiffness"] * (e + values["tyre_spring_nonlinearity"] * e**3) + values[
        "tyre_damping_coefficient"
    ] * (e_rate + values["tyre_damper_nonlinearity"] * sgnsq(e_rate, eps))


def tyre_kick(x: ca.SX, states: tuple[str, ...], values: dict[str, Any]) -> tuple[ca.SX, ca.SX]:
    """The road's jump symbol and the state just after a jump of that size.

    The Dirac impulse of the road rate through the tyre damper kicks the wheel
    velocity by ``c_t * jump / m_u`` (model.md section 4); positions do not
    jump. Shared by every car with a tyre.
    """
    jump = ca.SX.sym("jump_size")
    kick = ca.SX.zeros(x.numel())
    kick[states.index("wheel_velocity")] = values["tyre_damping_coefficient"] * jump / values["unsprung_mass"]
    return jump, x + kick


def build_passive_quarter_car(*, smoothing: str = "exact", eps: float = 1e-3) -> Model:
    """Build the passive quarter car as CasADi symbols.

    Parameters
    ----------
    smoothing : {"exact", "smooth"}
        ``"exact"`` uses ``v |v|``; ``"smooth"`` its stand-in ``v sqrt(v^2 + eps^2)``.
    eps : float
        Smoothing width in m/s (used when ``smoothing="smooth"``; also the value the
        ``rhs`` function fixes, while ``rhs_eps`` takes it as an input).

    Examples
    --------
    >>> model = build_passive_quarter_car()
    >>> model.states
    ('body_displacement', 'wheel_displacement', 'body_velocity', 'wheel_velocity')
    >>> model.rhs.size1_out(0)
    4
    """
    return _car(SpringDamper(), "passive_quarter_car", PASSIVE_PARAMETERS, smoothing, eps,
                settings={"smoothing": smoothing, "eps": float(eps)}, force_output=None, builder=None)


def car_parameter_names(spring: AirSpring, parametrisation: str = "design") -> tuple[str, ...]:
    """The air car's parameters: the spring's design parameters (or its parameters, in the
    ``"coefficients"`` parametrisation), then the vehicle's."""
    if parametrisation not in PARAMETRISATIONS:
        raise ParameterError(f"parametrisation must be {' or '.join(map(repr, PARAMETRISATIONS))}; got {parametrisation!r}")
    own = spring.design_parameters if parametrisation == "design" else spring.parameters
    return (*own, *VEHICLE_PARAMETERS)


def build_quarter_car(spring: AirSpring, *, smoothing: str = "exact", eps: float = 1e-3,
                      parametrisation: str = "design") -> Model:
    """The quarter car on an air-spring element, as CasADi symbols (module notes).

    Parameters
    ----------
    spring : AirSpring
        The element (:func:`airspring.physics.springs.element`).
    smoothing : {"exact", "smooth"}
        The sign and power terms exact, or their smooth stand-ins of width ``eps``.
    eps : float
        Smoothing width in m/s.
    parametrisation : {"design", "coefficients"}
        The car's parameters: the element's design parameters, or its own
        parameters (for GENSYS its four response coefficients), then the vehicle's.

    Examples
    --------
    >>> from airspring.physics.springs import element
    >>> model = build_quarter_car(element("gensys"))
    >>> model.states
    ('body_displacement', 'wheel_displacement', 'body_velocity', 'wheel_velocity', 'internal_displacement', 'internal_velocity')
    """
    return _car(spring, f"{spring.name}_quarter_car", car_parameter_names(spring, parametrisation), smoothing, eps,
                parametrisation=parametrisation,
                settings={"smoothing": smoothing, "eps": float(eps), "beta": spring.beta,
                          "parametrisation": parametrisation, "air_spring": spring.name,
                          "constants": dict(spring.constants)},
                force_output="air_spring_force",
                builder=functools.partial(build_quarter_car, smoothing=smoothing, eps=eps,
                                          parametrisation=parametrisation))


def _car(spring: AirSpring, name: str, names: tuple[str, ...], smoothing: str, eps: float, *,
         settings: dict[str, Any], force_output: str | None, builder: Any, parametrisation: str = "design") -> Model:
    """The quarter car's frame (module notes) around a force element, parameters in the order ``names``."""
    check_smoothing(smoothing, eps)
    states = (*PASSIVE_STATES, *spring.states)
    x, xs = symbols(states)
    inputs = (*INPUTS, *spring.inputs)  # the road's, then the element's own (a valve command)
    u, us = symbols(inputs)
    p, ps = symbols(names)
    width = ca.SX.sym("eps")
    used_width = width if smoothing == "smooth" else None

    own = {n: ps[n] for n in (spring.design_parameters if parametrisation == "design" else spring.parameters)}
    parameters = spring.parameters_of(own) if parametrisation == "design" else own
    deflection = xs["body_displacement"] - xs["wheel_displacement"]  # d = z_s - z_u
    deflection_rate = xs["body_velocity"] - xs["wheel_velocity"]
    own_inputs = {"inputs": {n: us[n] for n in spring.inputs}} if spring.inputs else {}
    equations = spring.equations(deflection, deflection_rate, {n: xs[n] for n in spring.states}, parameters, used_width,
                                 **own_inputs)
    f_tyre = tyre_force(xs["wheel_displacement"] - us["road_displacement"], xs["wheel_velocity"] - us["road_rate"], ps,
                        used_width)
    body_acceleration = -equations.force / ps["sprung_mass"]  # m_s z_s'' = -F
    wheel_acceleration = (equations.force - f_tyre) / ps["unsprung_mass"]  # m_u z_u'' = F - F_t
    xdot = ca.vertcat(xs["body_velocity"], xs["wheel_velocity"], body_acceleration, wheel_acceleration, *equations.rates)
    jump, x_after_jump = tyre_kick(x, states, ps)
    outputs = {
        "body_displacement": xs["body_displacement"],
        "body_acceleration": body_acceleration,
        "suspension_deflection": deflection,
        "tyre_force": f_tyre,
        **({force_output: equations.force} if force_output else {}),
        **{n: equations.outputs[n] for n in spring.outputs},
    }
    return make_model(name, states=states, inputs=inputs, parameters=names, x=x, u=u, p=p, eps=width, xdot=xdot,
                      outputs=outputs, jump_size=jump, x_after_jump=x_after_jump, settings=settings,
                      spring=spring if force_output else None, builder=builder)

"""The ready-made FMUs: the air springs as force elements and the quarter cars driven by the road.

Their equations come from the package's models (:mod:`airspring.fmu.equations`);
the names, units, meanings and allowed ranges of their variables from the
registry (:mod:`airspring.registry`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from airspring.fmu.equations import (
    AIR_SPRING_MODELS,
    CARS,
    FmuEquations,
    car_equations,
    checked_names,
    element_equations,
)
from airspring.fmu.variables import DEFAULT_MAX_STEP, FmuError, FmuVariable
from airspring.fmu.writer import write_fmu
from airspring.registry import CONSTANTS, DESIGN_PARAMETERS, PASSIVE_PARAMETERS, VEHICLE_PARAMETERS, quantity

__all__ = [
    "AIR_SPRING_CONSTANTS",
    "DEFAULT_DESIGN",
    "DESIGN_PARAMETERS",
    "GENSYS_CAR_VEHICLE_PARAMETERS",
    "PASSIVE_CAR_PARAMETERS",
    "air_spring_force_element_fmu",
    "quarter_car_fmu",
    "write_fmus",
]

#: The ten air-spring constants, named as in ``models/air_spring_constants.toml`` (the registry's).
AIR_SPRING_CONSTANTS = CONSTANTS
#: The ten parameters of the passive quarter car (model.md section 1), in FMI order: the registry's.
PASSIVE_CAR_PARAMETERS = PASSIVE_PARAMETERS
#: The vehicle parameters of an air-spring quarter car (besides design and constants), in FMI order.
GENSYS_CAR_VEHICLE_PARAMETERS = VEHICLE_PARAMETERS

#: Default design of :func:`air_spring_force_element_fmu`: vector A of ``models/vector_a.toml``
#: (model.md section 6).
DEFAULT_DESIGN = {
    "initial_pressure": 5.0e5,
    "bag_diameter": 0.15,
    "bag_height": 0.2,
    "reservoir_volume": 0.02,
    "pipe_length": 2.0,
    "pipe_diameter": 0.01,
}

#: Nominal magnitudes of the states by unit (m, m/s): the scale of a Model Exchange
#: importer's absolute tolerance (FMPy uses relative tolerance x nominal).
_NOMINAL = {"m": 0.01, "m/s": 0.1}

_FORCE = ("F_a: air-spring force, dynamic part (about rest), positive when the spring is extended from rest "
          "(it then pulls the body down and the wheel up); add the static load (p_i - p_atm) A_e yourself")
_ELEMENT_INPUTS = {
    "deflection": ("m", "d = z_s - z_u: deflection of the spring from rest, extension positive"),
    "deflection_rate": ("m/s", "d': accepted for tools that connect it, not used (the force depends on the rate "
                               "only through the internal states)"),
}
_FIXED = ("; fixed when this FMU was built (min = max = its value; build the FMU again to change it), "
          "since these equations take it as a number or do not use it")


def _unit(name: str) -> str:
    """The registry's unit of ``name`` as a Modelica unit string (``m/s^2`` -> ``m/s2``, ``N s/m`` -> ``N.s/m``)."""
    return quantity(name).unit.replace("^", "").replace(" ", ".")


def _description(name: str) -> str:
    q = quantity(name)
    return f"{q.symbol}: {q.meaning}" if q.symbol else q.meaning


def _parameter_records(equations: FmuEquations, values: Mapping[str, float]) -> list[FmuVariable]:
    records = []
    for name in equations.parameters:
        q = quantity(name)
        value = values[name]
        if name in equations.fixed:
            records.append(FmuVariable(name, _unit(name), _description(name) + _FIXED, start=value, min=value,
                                       max=value))
        else:
            records.append(FmuVariable(name, _unit(name), _description(name), start=value, min=q.minimum,
                                       max=q.maximum))
    return records


def _state_records(equations: FmuEquations) -> list[FmuVariable]:
    return [
        FmuVariable(name, _unit(name), _description(name), nominal=_NOMINAL.get(_unit(name)),
                    causality="output" if name in equations.published_states else None)
        for name in equations.states
    ]


def _write(path: Any, equations: FmuEquations, values: Mapping[str, float], *, model_identifier: str,
           description: str, inputs: Sequence[FmuVariable], outputs: Sequence[FmuVariable],
           compiler: Any, max_step: float) -> Path:
    return write_fmu(
        path,
        model_identifier=model_identifier,
        description=description,
        derivatives=equations.derivatives,
        outputs=equations.outputs,
        states=_state_records(equations),
        inputs=inputs,
        parameters=_parameter_records(equations, values),
        output_variables=outputs,
        compiler=compiler,
        max_step=max_step,
    )


def air_spring_force_element_fmu(
    path: str | os.PathLike[str],
    *,
    constants: Mapping[str, float],
    design: Mapping[str, float] | None = None,
    model: str = "gensys",
    model_identifier: str | None = None,
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Path:
    """Write an air spring as a force-element FMU (model.md section 2 or 8).

    Connect it between body and wheel: input ``deflection`` ``d = z_s - z_u`` (m,
    extension positive), output ``force`` ``F_a`` (N), positive when the spring is
    extended from rest (``-F_a`` acts on the body, ``+F_a`` on the wheel). It is the
    dynamic force about static equilibrium: add the static load yourself. The
    input ``deflection_rate`` (m/s) is accepted for tools that connect both and is
    not used by either model. The internal states start at 0 (spring at rest).

    ``model="gensys"``: states ``internal_displacement`` (``w``, m) and
    ``internal_velocity`` (``w'``, m/s)::

        F_a   = C_z1 d + C_z2 (d - w)
        M w'' = C_z2 (d - w) - b_z |w'|^beta sign(w')      (exact, not smoothed)

    with ``C_z1, C_z2, M, b_z`` computed inside the FMU from the FMI parameters.
    ``model="polytropic"``: states ``pipe_air_displacement`` (``x_p``, m) and
    ``pipe_air_velocity`` (``x_p'``, m/s), ``F_a = -(p_b - p_i) A_e`` (section 8), and
    the outputs ``bag_pressure``, ``reservoir_pressure`` (Pa absolute) and the three
    volume ratios that must stay positive (NaN outside the model's domain, which
    the FMU reports as an error).

    The FMI parameters are the six design parameters (``initial_pressure`` Pa
    absolute, ``bag_diameter`` m, ``bag_height`` m, ``reservoir_volume`` m^3,
    ``pipe_length`` m, ``pipe_diameter`` m), the ten constants (names as in
    ``models/air_spring_constants.toml``) and ``max_step``. Constants the model
    builds into the C (:mod:`airspring.fmu.equations`) have ``min = max``.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (or an existing directory).
    constants : mapping
        The ten :data:`AIR_SPRING_CONSTANTS`, e.g. the values of
        ``models/air_spring_constants.toml``.
    design : mapping, optional
        The six design parameters (defaults of the FMI parameters); default
        :data:`DEFAULT_DESIGN` (vector A).
    model : {"gensys", "polytropic"}
        The air-spring model.
    model_identifier : str, optional
        Name of the shared library and prefix of the C symbols; default
        ``air_spring_<model>``.
    compiler : str, path or sequence of str, optional
        The C compiler (see :func:`airspring.fmu.find_c_compiler`).
    max_step : float
        Default of the FMI parameter ``max_step`` (s), the RK4 substep of Co-Simulation.

    Raises
    ------
    FmuError
        An unknown model, missing or unknown names in ``constants`` or ``design``,
        a value out of range, no C compiler or a failed build.
    """
    if model not in AIR_SPRING_MODELS:
        raise FmuError(f"model {model!r} is not available; the force element supports: "
                       + ", ".join(repr(m) for m in AIR_SPRING_MODELS))
    constant_values = checked_names(constants, CONSTANTS, "constants")
    design_values = checked_names(DEFAULT_DESIGN if design is None else design, DESIGN_PARAMETERS, "design")
    equations = element_equations(model, constant_values)
    title = {"gensys": "GENSYS (Nishimura) air spring (model.md section 2)",
             "polytropic": "polytropic two-volume air spring (model.md section 8)"}[model]
    outputs = [FmuVariable("force", "N", _FORCE)]
    outputs += [FmuVariable(n, _unit(n), _description(n)) for n in equations.output_names[1:]]
    return _write(
        path, equations, {**design_values, **constant_values},
        model_identifier=model_identifier or f"air_spring_{model}",
        description=(f"The {title} as a force element: bag, surge pipe and reservoir (airspring). Input the "
                     "deflection d = z_s - z_u (extension positive); output the dynamic force F_a, positive in "
                     "extension."),
        inputs=[FmuVariable(n, unit, text) for n, (unit, text) in _ELEMENT_INPUTS.items()],
        outputs=outputs, compiler=compiler, max_step=max_step,
    )


def quarter_car_fmu(
    path: str | os.PathLike[str],
    *,
    car: str,
    parameters: Mapping[str, float],
    model_identifier: str | None = None,
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> Path:
    """Write a quarter car driven by the road as an FMU (the package's model of that car).

    Inputs ``road_displacement`` (m) and ``road_rate`` (m/s); outputs the model's:
    ``body_displacement`` (m, the state ``z_s`` itself), ``body_acceleration``
    (m/s^2), ``suspension_deflection`` (m, ``z_s - z_u``), ``tyre_force`` (N, ``F_t``,
    positive when the tyre is stretched) and, for the air cars, ``air_spring_force``
    and the GENSYS ``internal_displacement`` (a state) or the polytropic car's
    ``internal_displacement``, ``suspension_travel``, volume ratios and pressures.
    Displacements are from static equilibrium, upward positive; all states start at 0.

    Parameters
    ----------
    path : str or path-like
        The ``.fmu`` file (or an existing directory).
    car : {"passive", "gensys", "polytropic"}
        ``"passive"``: model.md section 1, parameters :data:`PASSIVE_CAR_PARAMETERS`.
        ``"gensys"`` (section 2) or ``"polytropic"`` (section 8): parameters the six
        design parameters, the ten air-spring constants and
        :data:`GENSYS_CAR_VEHICLE_PARAMETERS`.
    parameters : mapping
        Exactly the parameters of that car: the defaults of the FMI parameters.
    model_identifier : str, optional
        Default ``quarter_car_<car>``.
    compiler : str, path or sequence of str, optional
        The C compiler (see :func:`airspring.fmu.find_c_compiler`).
    max_step : float
        Default of the FMI parameter ``max_step`` (s), the RK4 substep of Co-Simulation.

    Raises
    ------
    FmuError
        An unknown car, missing or unknown parameter names, no C compiler or a failed build.
    """
    if car not in CARS:
        raise FmuError(f"car {car!r} is not available; choose " + ", ".join(repr(c) for c in CARS))
    names = PASSIVE_PARAMETERS if car == "passive" else (*DESIGN_PARAMETERS, *CONSTANTS, *VEHICLE_PARAMETERS)
    values = checked_names(parameters, names, f"{car} quarter-car parameters")
    equations = car_equations(car, None if car == "passive" else {n: values[n] for n in CONSTANTS})
    section = {"passive": "section 1", "gensys": "section 2, GENSYS air spring",
               "polytropic": "section 8, polytropic air spring"}[car]
    return _write(
        path, equations, values,
        model_identifier=model_identifier or f"quarter_car_{car}",
        description=f"Quarter car of airspring (model.md {section}), driven by the road.",
        inputs=[FmuVariable(n, _unit(n), _description(n)) for n in equations.inputs],
        outputs=[FmuVariable(n, _unit(n), _description(n)) for n in equations.output_names],
        compiler=compiler, max_step=max_step,
    )


def write_fmus(
    folder: str | os.PathLike[str],
    *,
    design: Mapping[str, float],
    constants: Mapping[str, float],
    passive_parameters: Mapping[str, float],
    compiler: str | os.PathLike[str] | Sequence[str] | None = None,
    max_step: float = DEFAULT_MAX_STEP,
) -> dict[str, Path]:
    """Write the five ready-made FMUs of one design into ``folder`` (``airspring export --fmu``).

    ``air_spring_gensys.fmu`` and ``air_spring_polytropic.fmu`` (the force elements),
    ``quarter_car_passive.fmu``, ``quarter_car_gensys.fmu`` and
    ``quarter_car_polytropic.fmu``; the air cars take their vehicle (masses and tyre)
    from ``passive_parameters``. Returns file stem -> path, in that order.
    """
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    passive = checked_names(passive_parameters, PASSIVE_PARAMETERS, "passive parameters")
    air_car = {**design, **constants, **{n: passive[n] for n in VEHICLE_PARAMETERS}}
    written = {}
    for model in AIR_SPRING_MODELS:
        written[f"air_spring_{model}"] = air_spring_force_element_fmu(
            target / f"air_spring_{model}.fmu", constants=constants, design=design, model=model,
            compiler=compiler, max_step=max_step)
    for car in CARS:
        written[f"quarter_car_{car}"] = quarter_car_fmu(
            target / f"quarter_car_{car}.fmu", car=car, parameters=passive if car == "passive" else air_car,
            compiler=compiler, max_step=max_step)
    return written

"""The ``modelDescription.xml`` of an FMI 2.0 FMU (Model Exchange and Co-Simulation).

Variable layout (also the value references, in this order): the states, their
derivatives ``der(<state>)``, the inputs, the parameters, ``max_step``, the
computed outputs. ``ModelStructure`` lists the exact dependencies of each output
and derivative on the states and inputs, from the CasADi sparsity.
"""

from __future__ import annotations

import datetime
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from importlib import metadata
from typing import Any

import casadi as ca

from airspring.fmu.variables import FMI_VERSION, FmuVariable

__all__ = ["model_description"]

# SI base-unit exponents of the units the built-in FMUs use (Modelica unit strings).
_BASE_UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "m3": {"m": 3},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "kg": {"kg": 1},
    "K": {"K": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "J/(kg.K)": {"m": 2, "s": -2, "K": -1},
    "1/m2": {"m": -2},
    "s/m": {"m": -1, "s": 1},
}



def _add_real(parent: Any, *, name: str, vr: int, description: str, causality: str, variability: str,
              initial: str | None, unit: str | None = None, start: float | None = None,
              derivative: int | None = None, nominal: float | None = None, minimum: float | None = None,
              maximum: float | None = None) -> None:
    attributes = {"name": name, "valueReference": str(vr)}
    if description:
        attributes["description"] = description
    attributes["causality"] = causality
    attributes["variability"] = variability
    if initial is not None:
        attributes["initial"] = initial
    element = ET.SubElement(parent, "ScalarVariable", attributes)
    real = {}
    if unit is not None:
        real["unit"] = unit
    if derivative is not None:
        real["derivative"] = str(derivative)
    if minimum is not None:
        real["min"] = repr(float(minimum))
    if maximum is not None:
        real["max"] = repr(float(maximum))
    if nominal is not None:
        real["nominal"] = repr(float(nominal))
    if start is not None:
        real["start"] = repr(float(start))
    ET.SubElement(element, "Real", real)



def model_description(
    *,
    model_identifier: str,
    description: str,
    guid: str,
    states: Sequence[FmuVariable],
    state_starts: Sequence[float],
    inputs: Sequence[FmuVariable],
    parameters: Sequence[FmuVariable],
    outputs: Sequence[FmuVariable],
    max_step: float,
    derivative_dependencies: Sequence[Sequence[int]],
    output_dependencies: Sequence[Sequence[int]],
    source_files: Sequence[str],
) -> bytes:
    """The ``modelDescription.xml`` of :func:`write_fmu`, as UTF-8 bytes."""
    try:
        airspring_version = metadata.version("airspring")
    except metadata.PackageNotFoundError:  # a source checkout: the description still names the tool
        airspring_version = "unknown version"
    nx, nu, n_parameters = len(states), len(inputs), len(parameters)
    cs_note = (
        f"CoSimulation: fmi2DoStep integrates with the classical fixed-step 4th-order Runge-Kutta method "
        f"in substeps no longer than the parameter max_step (default {max_step:g} s); inputs are held "
        "over a step or extrapolated linearly from fmi2SetRealInputDerivatives."
    )
    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": FMI_VERSION,
            "modelName": model_identifier,
            "guid": guid,
            "description": f"{description.strip()} {cs_note}".strip(),
            "generationTool": f"airspring {airspring_version} (airspring.fmu) with CasADi {ca.__version__}",
            "generationDateAndTime": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "variableNamingConvention": "flat",
            "numberOfEventIndicators": "0",
        },
    )
    common = {"modelIdentifier": model_identifier, "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
              "providesDirectionalDerivative": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
              "canNotUseMemoryManagementFunctions": "false", "needsExecutionTool": "false"}
    model_exchange = ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    co_simulation = ET.SubElement(
        root,
        "CoSimulation",
        {**common, "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "true",
         "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false"},
    )
    for element in (model_exchange, co_simulation):
        files = ET.SubElement(element, "SourceFiles")
        for name in source_files:
            ET.SubElement(files, "File", {"name": name})

    units = sorted({v.unit for v in (*states, *inputs, *parameters, *outputs)} | {"s"})
    unit_definitions = ET.SubElement(root, "UnitDefinitions")
    for unit in units:
        element = ET.SubElement(unit_definitions, "Unit", {"name": unit})
        if unit in _BASE_UNITS:
            ET.SubElement(element, "BaseUnit", {k: str(e) for k, e in _BASE_UNITS[unit].items()})

    categories = ET.SubElement(root, "LogCategories")
    for name, text in (
        ("logStatusError", "Errors (always reported)"),
        ("logStatusWarning", "Warnings"),
        ("logCalls", "Every FMI function call"),
    ):
        ET.SubElement(categories, "Category", {"name": name, "description": text})
    ET.SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": "1.0", "tolerance": "1e-06",
                                               "stepSize": "0.001"})

    variables = ET.SubElement(root, "ModelVariables")
    vr = 0
    for v, start in zip(states, state_starts):
        _add_real(variables, name=v.name, vr=vr, description=v.description,
                  causality="output" if v.causality == "output" else "local", variability="continuous",
                  initial="exact", unit=v.unit, start=start, nominal=v.nominal, minimum=v.min, maximum=v.max)
        vr += 1
    for i, v in enumerate(states):
        _add_real(variables, name=f"der({v.name})", vr=vr, description=f"time derivative of {v.name}",
                  causality="local", variability="continuous", initial=None, unit=_derivative_unit(v.unit),
                  derivative=i + 1)
        vr += 1
    for v in inputs:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="input",
                  variability="continuous", initial=None, unit=v.unit,
                  start=float(v.start) if v.start is not None else 0.0, minimum=v.min, maximum=v.max)
        vr += 1
    for v in parameters:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="parameter",
                  variability=v.variability or "fixed", initial="exact", unit=v.unit, start=float(v.start),
                  minimum=v.min, maximum=v.max)
        vr += 1
    _add_real(variables, name="max_step", vr=vr, description=(
        "CoSimulation only: longest substep of the fixed-step RK4 integration inside fmi2DoStep"),
        causality="parameter", variability="fixed", initial="exact", unit="s", start=max_step,
        minimum=0.0)
    vr += 1
    for v in outputs:
        _add_real(variables, name=v.name, vr=vr, description=v.description, causality="output",
                  variability="continuous", initial=None, unit=v.unit, minimum=v.min, maximum=v.max)
        vr += 1
    # the unit of a derivative is not always in the unit list: declare what was used
    used = {element.get("unit") for element in root.iter("Real")} - {None}
    for unit in sorted(used - set(units)):
        element = ET.SubElement(unit_definitions, "Unit", {"name": unit})
        if unit in _BASE_UNITS:
            ET.SubElement(element, "BaseUnit", {k: str(e) for k, e in _BASE_UNITS[unit].items()})
    _sort_children(unit_definitions)

    structure = ET.SubElement(root, "ModelStructure")
    first_output = 2 * nx + nu + n_parameters + 2  # FMI index of the first computed output
    output_entries = [(i + 1, [i + 1]) for i, v in enumerate(states) if v.causality == "output"]
    output_entries += [(first_output + i, deps) for i, deps in enumerate(output_dependencies)]
    outputs_element = ET.SubElement(structure, "Outputs")
    for index, deps in output_entries:
        ET.SubElement(outputs_element, "Unknown", {"index": str(index), "dependencies": " ".join(map(str, deps))})
    if nx:
        derivatives_element = ET.SubElement(structure, "Derivatives")
        for i, deps in enumerate(derivative_dependencies):
            ET.SubElement(derivatives_element, "Unknown",
                          {"index": str(nx + i + 1), "dependencies": " ".join(map(str, deps))})
    # initial unknowns: the derivatives and the computed outputs (initial="calculated"), by index
    initial_element = ET.SubElement(structure, "InitialUnknowns")
    for index in [nx + i + 1 for i in range(nx)] + [first_output + i for i in range(len(outputs))]:
        ET.SubElement(initial_element, "Unknown", {"index": str(index)})

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _derivative_unit(unit: str) -> str:
    """The unit of the time derivative of a quantity in ``unit`` (Modelica style)."""
    table = {"m": "m/s", "m/s": "m/s2", "1": "1/s", "rad": "rad/s", "rad/s": "rad/s2"}
    if unit in table:
        return table[unit]
    return f"({unit})/s"


def _sort_children(element: Any) -> None:
    children = sorted(element, key=lambda child: child.get("name"))
    for child in list(element):
        element.remove(child)
    element.extend(children)

"""airspring: identify air-spring suspension parameters by collocation and Ipopt.

The pipeline, one module a step::

    parameter sets (params) ─┐
    problem spec (problem)  ─┼─> models (quarter_car, air_spring) ─> collocation ─> Ipopt
    roads (roads) ───────────┘                                            │
                                                  validation by integrator (simulate)
                                                  report: JSON, CSV, plots
                                                  exported CasADi functions (export)

Submodules are imported on first use, so ``import airspring`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_SUBMODULES = (
    "errors",
    "schema",
    "data",
    "params",
    "smooth",
    "roads",
    "model",
    "quarter_car",
    "air_spring",
    "linear",
    "simulate",
    "collocation",
    "problem",
    "problem_file",
    "transcription",
    "identification",
    "validation",
    "report",
    "plots",
    "multistart",
    "identifiability",
    "equivalent",
    "codegen",
    "export",
)

#: The everyday API, importable from the top level: ``from airspring import load_problem``.
#: ``identify`` and ``simulate`` are not among them: ``airspring.identify`` is the
#: command-line module and ``airspring.simulate`` a module, and importing either
#: binds that name on the package, so a shortcut would sometimes give the module.
#: Import them from ``airspring.identification`` and ``airspring.simulate``.
_SHORTCUTS = {
    "load_problem": "problem_file",
    "validate_result": "validation",
    "build_passive_quarter_car": "quarter_car",
    "build_air_quarter_car": "air_spring",
    "coefficients": "air_spring",
    "coefficient_function": "air_spring",
    "load_vehicle": "params",
    "quarter_car_parameters": "params",
    "load_air_spring_constants": "params",
    "Sine": "roads",
    "Square": "roads",
    "Sawtooth": "roads",
    "ISO8608Road": "roads",
    "CsvRoad": "roads",
    "AirspringError": "errors",
    "identifiability_report": "identifiability",
    "equivalent_designs": "equivalent",
    "load_function": "export",
}

__all__ = [*_SHORTCUTS, "__version__"]


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"airspring.{name}")
    if name in _SHORTCUTS:
        return getattr(importlib.import_module(f"airspring.{_SHORTCUTS[name]}"), name)
    raise AttributeError(f"module 'airspring' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_SUBMODULES, *_SHORTCUTS])

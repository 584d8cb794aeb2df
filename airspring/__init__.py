"""airspring: identify air-spring suspension parameters by collocation and Ipopt.

The pipeline, one module a step::

    parameter sets (params) ─┐
    problem spec (problem)  ─┼─> models (quarter_car, air_spring) ─> collocation ─> Ipopt
    roads (roads) ───────────┘                                            │
                                                  validation by integrator (simulate)
                                                  report: JSON, CSV, plots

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
    "simulate",
)


def __getattr__(name: str) -> Any:
    if name in _SUBMODULES:
        return importlib.import_module(f"airspring.{name}")
    raise AttributeError(f"module 'airspring' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_SUBMODULES])

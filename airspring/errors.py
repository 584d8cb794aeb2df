"""Exceptions raised by airspring.

Every error the package raises on purpose derives from :class:`AirspringError`,
and each also derives from the built-in exception a Python user would expect
(``ValueError`` for bad input, ``RuntimeError`` for a failed solve), so that
``except ValueError`` keeps working in user code.
"""

from __future__ import annotations

__all__ = [
    "AirspringError",
    "ParameterError",
    "ProblemError",
    "RoadError",
    "SolveError",
    "ExportError",
]


class AirspringError(Exception):
    """Base class of every error raised on purpose by airspring."""


class ParameterError(AirspringError, ValueError):
    """A parameter set (``models/*.toml``) or a parameter value is invalid."""


class ProblemError(AirspringError, ValueError):
    """An identification problem (``problems/*.toml``) is invalid."""


class RoadError(AirspringError, ValueError):
    """A road profile is invalid (bad settings, bad CSV file)."""


class SolveError(AirspringError, RuntimeError):
    """A solver (Ipopt, a rootfinder, an integrator) did not succeed."""


class ExportError(AirspringError, ValueError):
    """An exported function or its manifest is missing, corrupt or from another CasADi version."""

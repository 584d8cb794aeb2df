"""What a multistart fits: a problem's *kind* (:func:`fit_kind`).

A kind says how a start is drawn from the problem's box, solved from a design, and told apart
from other starts; :mod:`airspring.fit.multistart` runs every kind alike (exploration,
accounting, clustering, refinement, files, resume). The quarter car's is :data:`QUARTER_CAR`;
a problem class names another with ``fit_kind_path = "module:object"`` (the full car's:
``airspring.car.multistart:FULL_CAR``), imported on first use in whichever process runs a start.
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np

from airspring.errors import AirspringError
from airspring.fit.identification import IdentificationResult, identify
from airspring.problem.problem import Problem

__all__ = ["FitKind", "QuarterCarFit", "QUARTER_CAR", "fit_kind"]


class FitKind:
    """What a multistart fits and how it describes a start: the problem's box (a flat design,
    ``name -> value``), one solve from a design, and what a result is told apart by. Subclasses
    are stateless and defined at module level, so that they travel to worker processes."""

    #: Recorded nowhere the quarter car's files would change; names the kind in messages.
    name = "problem"

    def initial(self, problem: Any) -> dict[str, float]:
        """The problem's own start."""
        raise NotImplementedError

    def dimension(self, problem: Any) -> int:
        """Design parameters in the box."""
        raise NotImplementedError

    def from_unit(self, problem: Any, point: np.ndarray) -> dict[str, float]:
        """The design at a point of the scaled box ``[0, 1]^dimension``."""
        raise NotImplementedError

    def to_unit(self, problem: Any, design: dict[str, float]) -> np.ndarray:
        """A design's point in the scaled box."""
        raise NotImplementedError

    def solve(self, problem: Any, design: dict[str, float]) -> Any:
        """One identification of ``problem`` from ``design`` (a :class:`~airspring.fit.result.FitResult`)."""
        raise NotImplementedError

    def design(self, result: Any) -> dict[str, float]:
        """A result's design, with the names of :meth:`initial`."""
        raise NotImplementedError

    def coefficients(self, result: Any) -> dict[str, float]:
        """What the response sees of a result's design (positive numbers): starts are clustered by their logs."""
        raise NotImplementedError

    def nrmse(self, result: Any) -> dict[str, float]:
        """The NRMSE of a result, per road (and output)."""
        return {fit.name: fit.nrmse for fit in result.roads}


class QuarterCarFit(FitKind):
    """The quarter car's multistart: its six design parameters, :func:`airspring.fit.identification.identify`,
    the element's invariants (GENSYS's four coefficients)."""

    name = "quarter_car"

    def initial(self, problem: Problem) -> dict[str, float]:
        return dict(problem.design.initial)

    def dimension(self, problem: Problem) -> int:
        return len(problem.design.names)

    def from_unit(self, problem: Problem, point: np.ndarray) -> dict[str, float]:
        return {n: float(v) for n, v in problem.design.from_unit(point).items()}

    def to_unit(self, problem: Problem, design: dict[str, float]) -> np.ndarray:
        return np.asarray(problem.design.to_unit(design), dtype=float)

    def solve(self, problem: Problem, design: dict[str, float]) -> IdentificationResult:
        return identify(problem, initial_design=design)

    def design(self, result: IdentificationResult) -> dict[str, float]:
        return dict(result.design)

    def coefficients(self, result: IdentificationResult) -> dict[str, float]:
        return {n: float(v) for n, v in result.problem.spring.invariants(result.design).items()}


QUARTER_CAR = QuarterCarFit()


def fit_kind(problem: Any) -> FitKind:
    """The kind of ``problem``: the one its class names in ``fit_kind_path`` (``"module:object"``, as an
    entry point names an element: the full car's ``airspring.car.multistart:FULL_CAR``), imported on
    first use in whichever process runs a start, else the quarter car's."""
    path = getattr(type(problem), "fit_kind_path", None)
    if path is None:
        return QUARTER_CAR
    module, _, name = path.partition(":")
    kind = getattr(importlib.import_module(module), name)
    if not isinstance(kind, FitKind):
        raise AirspringError(f"{type(problem).__name__}.fit_kind_path = {path!r} must name a FitKind; "
                             f"got {type(kind).__name__}")
    return kind

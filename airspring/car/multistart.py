"""The full car's multistart: what :mod:`airspring.fit.multistart` fits for a full-car problem.

The one multistart engine (:func:`airspring.fit.multistart.multistart`) runs
the full car as it runs the quarter car; this module is the full car's
:class:`~airspring.fit.kinds.FitKind`. Its box is every design
position's box (``problem.designs``, in their order), so a start is a flat
design named ``<param>_<position>`` (``problem.design_names``) and a point of
the scaled box ``[0, 1]^n`` is cut into the positions' coordinates; a start is
solved by :func:`airspring.car.identification.identify_full_car` seeded with
its design per position; and starts are told apart by their objective and the
invariants each position's element shows the response (GENSYS's four
coefficients per position, ``C_z1_<position>`` ...), not by the design, which
the response does not determine.

:func:`multistart_full_car` is the engine's call with this kind; the run's
answer is the best refined optimum, a :class:`~airspring.fit.result.FitResult`
of the full problem.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from airspring.errors import ProblemError
from airspring.fit.kinds import FitKind

if TYPE_CHECKING:
    from airspring.car.problem import FullCarProblem

__all__ = ["FullCarFit", "FULL_CAR", "position_springs", "flat_design", "designs_per_position"]


def position_springs(problem: FullCarProblem) -> dict[str, Any]:
    """The air-spring element of every design position (an air axle, or an air corner with four corner
    designs: :attr:`~airspring.car.problem.FullCarProblem.positions`)."""
    return {p: problem.spring_at(p) for p in problem.positions}


def flat_design(designs: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """``{position: design}`` as one mapping ``<param>_<position> -> value`` (every position's name
    suffixed, even when there is one: the names of ``problem.design_names``)."""
    return {f"{n}_{p}": float(v) for p, design in designs.items() for n, v in design.items()}


def designs_per_position(problem: FullCarProblem, design: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """A flat design (:func:`flat_design`) cut into ``{position: design}`` by ``problem.designs``."""
    result = {}
    for position, space in problem.designs.items():
        missing = [f"{n}_{position}" for n in space.names if f"{n}_{position}" not in design]
        if missing:
            raise ProblemError(f"a design of {problem.source} is missing {', '.join(missing)}")
        result[position] = {n: float(design[f"{n}_{position}"]) for n in space.names}
    return result


class FullCarFit(FitKind):
    """The full car's kind (module notes)."""

    name = "full_car"

    def initial(self, problem: FullCarProblem) -> dict[str, float]:
        return flat_design({p: dict(space.initial) for p, space in problem.designs.items()})

    def dimension(self, problem: FullCarProblem) -> int:
        return sum(len(space.names) for space in problem.designs.values())

    def from_unit(self, problem: FullCarProblem, point: np.ndarray) -> dict[str, float]:
        point = np.asarray(point, dtype=float).ravel()
        designs, k = {}, 0
        for position, space in problem.designs.items():
            size = len(space.names)
            designs[position] = {n: float(v) for n, v in space.from_unit(point[k:k + size]).items()}
            k += size
        return flat_design(designs)

    def to_unit(self, problem: FullCarProblem, design: dict[str, float]) -> np.ndarray:
        per_position = designs_per_position(problem, design)
        return np.concatenate([np.asarray(problem.designs[p].to_unit(d), dtype=float) for p, d in per_position.items()])

    def solve(self, problem: FullCarProblem, design: dict[str, float]) -> Any:
        from airspring.car.identification import identify_full_car

        return identify_full_car(problem, seed=designs_per_position(problem, design))

    def design(self, result: Any) -> dict[str, float]:
        return flat_design(result.designs)

    def coefficients(self, result: Any) -> dict[str, float]:
        springs = position_springs(result.problem)
        return {f"{n}_{p}": float(v) for p, design in result.designs.items()
                for n, v in springs[p].invariants(design).items()}

    def nrmse(self, result: Any) -> dict[str, float]:
        return {f"{fit.name}.{output}": term.nrmse for fit in result.roads for output, term in fit.terms.items()}


FULL_CAR = FullCarFit()

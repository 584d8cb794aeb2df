"""The full car as a plant of the one transcription (:mod:`airspring.fit.plant`).

Segments are the problem's roads, each on a mesh with an edge at every edge of
its four corner inputs (:meth:`airspring.car.roads.CarRoad.edges`: the jumps of
the front and, a wheelbase delay later, of the rear wheels, and the rear
start), so no interval straddles a jump or a kink; the full car's jump map (a
kick of each wheel's velocity by ``c_ti jump_i / m_ui``) joins the intervals at
a jump, one jump row per corner. The passive car has no free parameter, so it
is marched once and its heave, pitch and roll at every collocation point are
the NLP's targets; each output's weight is the problem's, or the inverse of
the passive car's mean square of that output on the road (0 for an output the
road does not excite: roll on equal tracks).

The design is each air axle's (left equals right), scaled to ``[0, 1]`` in its
box; carried per interval are, for an axle whose element sees its design
through fewer parameters (GENSYS's four response coefficients), those
parameters over their starting values (the air car built with
``parametrisation="coefficients"``, as the quarter car's), and for any other
axle its scaled design coordinates themselves. The coefficients cut the KKT
system by 4 rows per interval and the iterations from 25 to 21 on the
article's roads (docs/full_car.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from airspring.car.mesh import car_mesh
from airspring.car.problem import OUTPUTS, FullCarProblem
from airspring.car.simulate import static_equilibrium
from airspring.fit.collocation import Mesh, march, road_inputs
from airspring.fit.plant import Constraint, Plant, Segment, Term
from airspring.fit.transcription import gram_mean_square
from airspring.physics.full_car import full_car_parameters
from airspring.physics.model import Model
from airspring.physics.springs.base import carried_load_residual

__all__ = ["FullCarPlant", "car_inputs", "start_inputs", "passive_parameters", "air_parameters",
           "NOT_EXCITED"]

#: A passive output whose mean square on a road is below this (m^2 or rad^2) is not excited there
#: (roll on equal tracks): its automatic weight is 0, not 1 / 0.
NOT_EXCITED = 1e-18


class _CornerRoad:
    """One corner's input of a car road, as a quarter-car road for :func:`~airspring.fit.collocation.road_inputs`."""

    def __init__(self, road: Any, corner: int) -> None:
        self.road, self.corner = road, corner

    def displacement(self, t: Any, side: str = "right") -> np.ndarray:
        return self.road.displacement(t, side=side)[self.corner]

    def rate(self, t: Any, side: str = "right") -> np.ndarray:
        return self.road.rate(t, side=side)[self.corner]


def car_inputs(road: Any, mesh: Mesh) -> np.ndarray:
    """The full car's inputs at the collocation points, ``(8, N d)`` in the model's input order
    (displacement and rate per corner), a point at an interval's end taking the left limit."""
    return np.vstack([road_inputs(_CornerRoad(road, k), mesh) for k in range(4)])


def start_inputs(road: Any) -> np.ndarray:
    """The corner inputs at ``t = 0`` (displacement, rate per corner), rates set to zero: at rest."""
    values = np.zeros(8)
    values[0::2] = road.displacement(0.0)[:, 0]
    return values


def passive_parameters(problem: FullCarProblem) -> dict[str, float]:
    """The passive full car's parameters (Table 2)."""
    return full_car_parameters(problem.vehicle, kinematics=problem.kinematics)


def air_parameters(problem: FullCarProblem, designs: Mapping[str, Mapping[str, float]], *,
                   parametrisation: str = "design") -> dict[str, float]:
    """The air car's parameters at ``designs`` (one per design position; an element's own parameters,
    GENSYS's coefficients, with ``parametrisation="coefficients"``)."""
    return full_car_parameters(problem.vehicle, front=problem.springs["front"], rear=problem.springs["rear"],
                               designs=designs, parametrisation=parametrisation, symmetric=problem.symmetric,
                               kinematics=problem.kinematics)


def _rest(model: Model, parameters: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """The state at rest on a road held at ``inputs`` (displacement and rate per corner; the rates
    are ignored): the CVODES check's own start (:func:`airspring.car.simulate.static_equilibrium`)."""
    values = dict(zip(model.parameters, np.asarray(parameters, dtype=float).ravel()))
    return static_equilibrium(model, values, np.asarray(inputs, dtype=float).ravel()[0::2])


class FullCarPlant(Plant):
    """The full car's identification as a plant (module notes)."""

    chained = False  # measured on problems/full_car.toml (4 s): 27 Gauss-Newton iterations chained against 15
    state_floor = 1e-3

    def __init__(self, problem: FullCarProblem, passive_model: Model, air_model: Model) -> None:
        self.problem = problem
        self.passive_model, self.model = passive_model, air_model
        self.horizon = float(problem.horizon)
        self.design_names = problem.design_names
        #: the element of each design position (an air axle, or an air corner with four corner designs)
        self.springs = {position: problem.spring_at(position) for position in problem.positions}
        coefficients = air_model.settings.get("parametrisation") == "coefficients"
        #: the positions whose element's parameters are carried (GENSYS's coefficients), the others carry their design
        self.coefficient_positions = tuple(p for p, spring in self.springs.items() if spring.reduced and coefficients)
        carried = [(p, n) for p in problem.positions for n in self._own_names(p)]
        self.carried_names = tuple(f"{n}_{p}" for p, n in carried)
        self._coefficient_rows = [i for i, (p, _) in enumerate(carried) if p in self.coefficient_positions]
        self.fixed_names = tuple(n for n in air_model.parameters if n not in self.carried_names)

    def _own_names(self, position: str) -> tuple[str, ...]:
        spring = self.springs[position]
        return spring.parameters if position in self.coefficient_positions else spring.design_parameters

    # -- the design ---------------------------------------------------------------------------

    def _slices(self) -> list[tuple[str, int, int]]:
        result, k = [], 0
        for position, spring in self.springs.items():
            size = len(spring.design_parameters)
            result.append((position, k, k + size))
            k += size
        return result

    def designs_of(self, theta: Any) -> dict[str, dict[str, Any]]:
        """Each design position's physical design of scaled coordinates."""
        return {position: self.problem.designs[position].from_unit([theta[i] for i in range(a, b)])
                for position, a, b in self._slices()}

    def design_of(self, theta: Any) -> dict[str, Any]:
        return {f"{n}_{position}": v for position, design in self.designs_of(theta).items() for n, v in design.items()}

    def theta_of(self, design: Mapping[str, float]) -> np.ndarray:
        parts = []
        for position in self.problem.positions:
            space = self.problem.designs[position]
            own = design[position] if position in design else {n: design[f"{n}_{position}"] for n in space.names}
            parts.append(space.to_unit(own))
        return np.concatenate(parts)

    def carried(self, theta: Any) -> Any:
        rows = []
        for position, a, b in self._slices():
            part = [theta[i] for i in range(a, b)]
            if position in self.coefficient_positions:
                spring = self.springs[position]
                values = spring.parameters_of(self.problem.designs[position].from_unit(part))
                rows += [values[c] for c in spring.parameters]
            else:
                rows += part
        return ca.vertcat(*rows)

    def carried_scale(self, theta: np.ndarray) -> np.ndarray:
        """A coefficient position's coefficients by their starting values, a design position's scaled
        coordinates by 1."""
        values = np.array(self.carried(ca.DM(theta)), dtype=float).ravel()
        scale = np.ones(values.size)
        scale[self._coefficient_rows] = values[self._coefficient_rows]
        return scale

    def model_parameters(self, carried: Any, fixed: Any, n: int) -> Any:
        values, k = {}, 0
        for position in self.problem.positions:
            names = self._own_names(position)
            rows = [carried[k + i, :] for i in range(len(names))]
            if position not in self.coefficient_positions:
                rows = list(self.problem.designs[position].from_unit(rows).values())
            values.update({f"{name}_{position}": row for name, row in zip(names, rows)})
            k += len(names)
        return ca.vertcat(*[values[name] if name in values else ca.repmat(fixed[self.fixed_names.index(name)], 1, n)
                            for name in self.model.parameters])

    def constraints(self, theta: Any, fixed: Any) -> Sequence[Constraint]:
        """With ``static_load``: every design position's spring carries one corner's weight at rest
        (``F_static / (m_corner g) - 1 = 0``, :meth:`FullCarProblem.corner_masses`)."""
        if not self.problem.static_load:
            return ()
        return tuple(Constraint(f"static_load_{position}",
                                carried_load_residual(spring, design, self.problem.position_mass(position)))
                     for (position, spring), design in zip(self.springs.items(), self.designs_of(theta).values()))

    def fixed_values(self) -> np.ndarray:
        values = air_parameters(self.problem, self.problem.initial_designs,
                                parametrisation=self.model.settings.get("parametrisation", "design"))
        return np.array([values[n] for n in self.fixed_names], dtype=float)

    def rest_state(self, segment: Segment, parameters: Any) -> Any:
        return _rest(self.model, np.array(ca.DM(parameters), dtype=float), start_inputs(segment.case.road))

    # -- the data -------------------------------------------------------------------------------

    def segments(self, intervals_per_second: float) -> list[Segment]:
        problem, passive = self.problem, self.passive_model
        settings = problem.mesh
        p = passive.parameter_vector(passive_parameters(problem))
        result = []
        for case in problem.roads:
            mesh, jumps = car_mesh(case.road, problem.horizon, intervals_per_second=intervals_per_second,
                                   smooth_intervals_per_second=settings.smooth_intervals_per_second,
                                   degree=settings.degree, scheme=settings.scheme, grading=settings.grading)
            inputs = car_inputs(case.road, mesh)
            initial = _rest(passive, p, start_inputs(case.road))
            target = march(passive, mesh, inputs, p, initial, eps=1e-3, jumps=jumps.T)
            terms = []
            for output in OUTPUTS:
                points = target.values(output).T
                square = gram_mean_square(points, mesh, problem.horizon)
                given = problem.output_weights.get(output)
                if given is not None:
                    weight = case.weight * float(given)
                else:
                    weight = case.weight / square if square > NOT_EXCITED else 0.0
                terms.append(Term(output, weight, combination={output: 1.0}, points=points, mean_square=square,
                                  trajectory=target))
            result.append(Segment(case.name, case.weight, mesh, inputs, jumps.T, terms, case))
        return result

"""The full car's identification as one CasADi Function (``full_car_identify``, a full-car problem's export).

``initial_design[n] -> design[n], objective, road_mean_squares[roads x outputs],
infeasibility, initial_infeasibility, march_residual``, ``n`` the problem's
design parameters in :attr:`~airspring.car.problem.FullCarProblem.design_names`
order (pressure absolute). The continuation of
:func:`airspring.car.identification.identify_full_car` on the same
:class:`~airspring.car.plant.FullCarPlant` and
:class:`~airspring.fit.transcription.Transcription`, with symbols where it has
numbers (:func:`airspring.export.functions.symbolic_continuation`, shared with
the quarter car's ``identify``):

* the passive target is marched **numerically, once**, at export (the passive
  full car has no free parameter, and the inputs are the design only): its
  heave, pitch and roll at every collocation point and the output weights are
  numbers in the Function, the package's own;
* every mesh starts from the air car marched symbolically at the design so far
  (:func:`~airspring.fit.collocation.march_function`), from its static
  equilibrium on the road's start heights found by Newton's method inside the
  Function (:func:`airspring.car.simulate.rest_function`), and is scaled by that
  march, as the package does with numbers;
* Ipopt runs on the coarse mesh when the problem has one, then on the final
  mesh at every smoothing width, warm-started; a failed solve raises.

Left out: the ``[start] quarter_car`` seed (the input is the start), and the
exact-Hessian retry of a Gauss-Newton solve that does not converge within
``solver.gauss_newton_max_iter`` (here one Gauss-Newton solve with
``solver.max_iter``; where the package's Gauss-Newton attempt converges the two
take the same iterates).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import casadi as ca

from airspring.car.identification import full_car_models
from airspring.car.plant import FullCarPlant, start_inputs
from airspring.car.simulate import rest_function
from airspring.export.full_car_simulators import problem_design
from airspring.export.functions import Exported, describe, element, identification_settings, symbolic_continuation
from airspring.fit.continuation import mesh_plan
from airspring.fit.plant import Segment
from airspring.fit.transcription import Transcription

__all__ = ["ExportPlant", "full_car_identification_function", "full_car_identification"]


class ExportPlant(FullCarPlant):
    """The full car's plant with a symbolic design: its scaled coordinates, carried scale and rest state
    as expressions (what :meth:`Transcription.start` needs with symbols); with numbers, the plant's own."""

    def theta_of_symbolic(self, design: Mapping[str, Any]) -> Any:
        parts = []
        for position in self.problem.positions:
            space = self.problem.designs[position]
            parts.append(space.to_unit_symbolic({n: design[f"{n}_{position}"] for n in space.names}))
        return ca.vertcat(*parts)

    def symbolic_carried_scale(self, carried: Any) -> Any:
        """As :meth:`FullCarPlant.carried_scale`: a coefficient's magnitude, a scaled design coordinate 1."""
        rows = set(self._coefficient_rows)
        return ca.vertcat(*[ca.fabs(carried[i]) if i in rows else 1.0 for i in range(carried.shape[0])])

    def rest_state(self, segment: Segment, parameters: Any) -> Any:
        heights = start_inputs(segment.case.road)[0::2]
        if isinstance(parameters, ca.MX):
            return rest_function(self.model, heights)(parameters)
        return super().rest_state(segment, parameters)


def full_car_identification_function(problem: Any, *, name: str = "full_car_identify") -> tuple[ca.Function, dict]:
    """The identification of the full-car ``problem`` as one CasADi Function (module notes)."""
    cars = full_car_models(problem, parametrisation="coefficients")
    plan = mesh_plan(problem.eps_schedule, problem.mesh.intervals_per_second, problem.mesh.coarse_intervals_per_second)
    names = problem.design_names
    initial_design = ca.MX.sym("initial_design", len(names))

    def level_of(stage: Any) -> Transcription:
        return Transcription(ExportPlant(problem, *cars), intervals_per_second=stage.intervals_per_second)

    def start_of(level: Transcription, design: Mapping[str, Any], stage: Any) -> dict[str, Any]:
        targets = [ca.DM(term.points) for segment in level.segments for term in segment.terms]
        return level.start(design, eps=stage.widths[0], fixed=ca.DM(level.plant.fixed_values()), targets=targets)

    solved = symbolic_continuation(plan, level_of, start_of, problem.solver,
                                   {d: initial_design[i] for i, d in enumerate(names)}, name)
    design, solution, final_level = solved["design"], solved["solution"], solved["levels"][-1]
    parameters = solved["parameters"]
    outputs = {
        "design": ca.vertcat(*[design[d] for d in names]),
        "objective": solution["f"],
        "road_mean_squares": final_level.mean_squares(solution["x"], parameters),
        "infeasibility": ca.norm_inf(final_level.constraint_function(solution["x"], parameters)),
        "initial_infeasibility": ca.mmax(ca.vertcat(*solved["infeasibilities"])),
        "march_residual": ca.mmax(ca.vertcat(*solved["residuals"])),
    }
    function = ca.Function(name, [initial_design], list(outputs.values()), ["initial_design"], list(outputs),
                           {"default_in": [math.nan]})
    terms = [(segment.name, term) for segment in final_level.segments for term in segment.terms]
    settings = {
        **identification_settings(problem, plan, final_level),
        "terms": [{"road": road, "output": term.name, "weight": term.weight, "passive_mean_square": term.mean_square}
                  for road, term in terms],
        "hessian": problem.solver.hessian,
        "max_iter": problem.solver.max_iter,
        "tol": problem.solver.tol,
        "bounds": {f"{n}_{p}": [problem.designs[p].lower[n], problem.designs[p].upper[n]]
                   for p in problem.positions for n in problem.designs[p].names},
        "design_scaling": {p: problem.designs[p].scaling for p in problem.positions},
        "suspensions": dict(problem.suspensions),
        "symmetric": problem.symmetric,
        "static_load": problem.static_load,
        "kinematics": problem.kinematics,
        "constants": dict(problem.constants),
        "passive_target": "marched numerically once at export (the passive full car of the problem's vehicle)",
        "initial_design_default": problem_design(problem),
    }
    return function, {"settings": settings, "levels": solved["levels"], "terms": terms}


def full_car_identification(problem: Any, horizon: float) -> Exported:
    """:func:`full_car_identification_function` on the first ``horizon`` seconds of ``problem``, described."""
    function, info = full_car_identification_function(problem.with_options(horizon=min(float(horizon), problem.horizon)))
    design = [element(n) for n in problem.design_names]
    squares = [element(f"{term.name}_{road}", "m^2" if term.name == "body_heave" else "rad^2",
                       f"(1/T) int ({term.name},passive - {term.name},air)^2 dt on road {road}")
               for road, term in info["terms"]]
    inputs = {"initial_design": describe("initial_design", "Initial guess of the design, within the bounds "
                                         "(pressure absolute)", elements=design)}
    outputs = {
        "design": describe("design", "Identified design (pressure absolute)", elements=design),
        "objective": describe("objective", "sum over roads and outputs of w (1/T) int (y_passive - y_air)^2 dt, "
                              "y heave, pitch and roll (w: 1 / the passive mean square unless [outputs] gives it)", "1"),
        "road_mean_squares": describe("road_mean_squares", "Mean squared error of each road's heave, pitch and roll",
                                      elements=squares),
        "infeasibility": describe("infeasibility", "Largest constraint violation of the scaled NLP at the solution", "1"),
        "initial_infeasibility": describe("initial_infeasibility", "The same at the marched starts of the meshes", "1"),
        "march_residual": describe("march_residual", "Largest residual left by the symbolic marches of the air car", "1"),
    }
    text = ("The full car's identification on the problem's roads: Ipopt on every mesh and eps of the continuation; "
            "the passive target marched numerically at export, the air car's start marched symbolically")
    return Exported(function, "identification", text, inputs, outputs, info["settings"])

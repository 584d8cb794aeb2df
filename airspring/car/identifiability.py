"""Identifiability of the full car at a design: what its body heave, pitch and roll determine.

Two measurements, as the quarter car's report (:mod:`airspring.analysis.identifiability`):

* **The analytic kernel, per design position.** Each position's element sees
  its design only through its invariants
  (:meth:`~airspring.physics.springs.base.AirSpring.invariants`: GENSYS's four
  coefficients for six design parameters); the kernel of
  ``d log invariants / d log design`` at the position's design
  (:func:`airspring.analysis.identifiability.analytic_kernel`, CasADi) is the
  family of designs that respond alike: 2-dimensional per GENSYS position. It
  is re-based on free coordinates (pressure and bag diameter when they serve,
  :func:`~airspring.analysis.identifiability.canonical_basis`).
* **The sensitivity of the fitted outputs to the design** (all positions at
  once, scaled coordinates ``theta``), by central finite differences of the
  air car marched on the identification's final mesh (the collocation
  equations solved forward, :func:`airspring.fit.collocation.march`, to 1e-12),
  the air car built in its design parametrisation, so that the rank is
  measured, not imposed by the coefficients. Its rows are weighted so that
  ``S_w^T S_w`` is the Gauss-Newton matrix of the objective (the Gram
  quadrature the NLP uses: on every interval ``sqrt(w h_k / T) L^T`` with
  ``L L^T`` the Gram matrix), and its SVD gives the numerical rank at a
  relative threshold, the gap there, the null directions (log-design
  coordinates) and their principal angles to the block-diagonal analytic kernel.

Left out against the quarter car's report: the implicit-function (exact)
sensitivity, the correlations of the response coefficients, the static-load
direction and ``free_in_box``; neither report gives 95 % intervals (a fit to
measured roads has them, :mod:`airspring.analysis.car_uncertainty`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from airspring.analysis.identifiability import analytic_kernel, canonical_basis, principal_angles
from airspring.analysis.sensitivity import log_invariant_jacobian
from airspring.car.multistart import designs_per_position, flat_design, position_springs
from airspring.errors import ProblemError
from airspring.numerics import at_bounds

__all__ = ["FullCarIdentifiability", "full_car_identifiability", "output_sensitivity", "position_kernels",
           "DEFAULT_TOLERANCE", "DEFAULT_STEP"]

#: Relative singular-value threshold of the numerical rank of the finite-difference sensitivity
#: (``s_i > tol * s_1``): above its noise (central differences at :data:`DEFAULT_STEP`, the march to 1e-12).
DEFAULT_TOLERANCE = 1e-6
#: Step of the central differences in the scaled design coordinates.
DEFAULT_STEP = 1e-5


def position_kernels(problem: Any, designs: Mapping[str, Mapping[str, float]]) -> dict[str, dict[str, Any]]:
    """Per design position: the analytic kernel of its element's invariants (log-design columns),
    its dimension, the singular values of ``d log invariants / d log design`` and the free coordinates."""
    springs = position_springs(problem)
    result = {}
    for position, design in designs.items():
        spring = springs[position]
        kernel = analytic_kernel(spring, design)
        names = tuple(problem.designs[position].names)
        free, free_names = canonical_basis(kernel, names)
        result[position] = {
            "spring": spring.name,
            "design_parameters": names,
            "invariants": tuple(spring.invariants(dict(design))),
            "kernel": kernel,
            "kernel_dimension": int(kernel.shape[1]),
            "jacobian_singular_values": np.linalg.svd(log_invariant_jacobian(spring, design), compute_uv=False),
            "free_coordinates": free_names,
            "free_directions": free,
        }
    return result


@dataclass(frozen=True, eq=False)
class _Model:
    """The air car in its design parametrisation and the fitted segments on one mesh."""

    problem: Any
    plant: Any
    segments: list[Any]
    eps: float

    def residuals(self, theta: np.ndarray) -> np.ndarray:
        """The weighted errors of every fitted term at ``theta``: their squares sum to the objective."""
        from airspring.car.plant import air_parameters
        from airspring.fit.collocation import march

        plant, air = self.plant, self.plant.model
        p = air.parameter_vector(air_parameters(self.problem, plant.designs_of(theta), parametrisation="design"))
        rows = []
        for segment in self.segments:
            initial = plant.rest_state(segment, p)
            trajectory = march(air, segment.mesh, segment.inputs, p, initial, eps=self.eps, jumps=segment.jumps)
            root = np.linalg.cholesky(segment.mesh.scheme.gram).T  # gram = root^T root
            for term in segment.terms:
                if term.weight <= 0:
                    continue
                error = trajectory.values(term.name).T - term.points  # (d + 1, N)
                scale = np.sqrt(term.weight * segment.mesh.length / self.problem.horizon)
                rows.append(((root @ error) * scale).ravel(order="F"))
        return np.concatenate(rows)


def _model(problem: Any, intervals_per_second: float | None) -> _Model:
    from airspring.car.identification import full_car_models
    from airspring.car.plant import FullCarPlant

    plant = FullCarPlant(problem, *full_car_models(problem, parametrisation="design"))
    ips = problem.mesh.intervals_per_second if intervals_per_second is None else float(intervals_per_second)
    return _Model(problem, plant, plant.segments(ips), float(problem.eps_schedule[-1]))


def output_sensitivity(problem: Any, designs: Mapping[str, Mapping[str, float]], *, step: float = DEFAULT_STEP,
                       intervals_per_second: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """``(S_w, theta, objective)``: the weighted sensitivity of the fitted outputs to the scaled design
    (rows x design parameters, central differences of ``step``), the design's scaled coordinates and
    the objective of the marched air car there (module notes)."""
    if not (math.isfinite(step) and 0 < step <= 0.1):
        raise ProblemError(f"step must be within (0, 0.1] (scaled design coordinates); got {step!r}")
    model = _model(problem, intervals_per_second)
    theta = np.asarray(model.plant.theta_of(designs), dtype=float)
    base = model.residuals(theta)
    columns = []
    for i in range(theta.size):
        shift = np.zeros(theta.size)
        shift[i] = step
        columns.append((model.residuals(theta + shift) - model.residuals(theta - shift)) / (2 * step))
    return np.column_stack(columns), theta, float(base @ base)


def _log_design_per_theta(problem: Any, theta: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """``d log x / d theta`` of every design parameter (the box's scaling, log or linear)."""
    from airspring.car.multistart import FULL_CAR

    delta = 1e-6
    rates = np.empty(theta.size)
    for i in range(theta.size):
        shift = np.zeros(theta.size)
        shift[i] = delta
        up, down = FULL_CAR.from_unit(problem, theta + shift), FULL_CAR.from_unit(problem, theta - shift)
        rates[i] = (math.log(up[names[i]]) - math.log(down[names[i]])) / (2 * delta)
    return rates


@dataclass(frozen=True, eq=False)
class FullCarIdentifiability:
    """What the full car's response determines of its design (module notes).

    ``parameters`` are the flat design names (``<param>_<position>``) in the order of
    ``theta`` and of the rows of the direction matrices; ``singular_values`` of ``S_w``
    (descending), ``rank`` those above ``tolerance * s_1``, ``gap`` = ``s_rank / s_(rank+1)``;
    ``expected_rank`` the design parameters less every position's kernel dimension;
    ``null_directions`` an orthonormal basis of the numerical null space in log-design
    coordinates; ``analytic_kernel`` the block-diagonal one of the positions' kernels;
    ``principal_angles`` between the two (rad); ``correlation`` of the scaled design from
    ``(S_w^T S_w)^+`` truncated at the rank (the identifiable subspace only);
    ``objective`` that of the marched air car at the design (close to the NLP's).
    """

    parameters: tuple[str, ...]
    design: dict[str, float]
    theta: np.ndarray
    at_bounds: dict[str, str]
    roads: tuple[str, ...]
    singular_values: np.ndarray
    tolerance: float
    rank: int
    gap: float
    expected_rank: int
    null_directions: np.ndarray
    analytic_kernel: np.ndarray
    principal_angles: np.ndarray
    correlation: np.ndarray
    positions: dict[str, dict[str, Any]]
    objective: float
    step: float
    intervals_per_second: float
    eps: float
    sensitivity: np.ndarray

    @property
    def determined(self) -> bool:
        """Whether the response determines exactly what the elements' invariants say it can."""
        return self.rank == self.expected_rank

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready numbers for ``result.json``'s ``identifiability``."""
        s = self.singular_values
        return {
            "parameters": list(self.parameters),
            "design": self.design,
            "at_bounds": self.at_bounds,
            "roads": list(self.roads),
            "singular_values": s.tolist(),
            "relative_singular_values": (s / s[0]).tolist() if s.size and s[0] > 0 else [],
            "rank_tolerance_relative": self.tolerance,
            "rank": self.rank,
            "gap": self.gap,
            "expected_rank": self.expected_rank,
            "determined": self.determined,
            "null_directions_log_design": {n: self.null_directions[i].tolist() for i, n in enumerate(self.parameters)},
            "principal_angles_to_analytic_kernel_rad": self.principal_angles.tolist(),
            "correlation": {"parameters": list(self.parameters),
                            "matrix": np.nan_to_num(self.correlation, nan=0.0).tolist()},
            "positions": {
                position: {
                    "spring": part["spring"],
                    "design_parameters": list(part["design_parameters"]),
                    "invariants": list(part["invariants"]),
                    "kernel_dimension": part["kernel_dimension"],
                    "jacobian_singular_values": part["jacobian_singular_values"].tolist(),
                    "free_coordinates": list(part["free_coordinates"]),
                    "free_directions_log_design": {
                        n: part["free_directions"][i].tolist() for i, n in enumerate(part["design_parameters"])},
                }
                for position, part in self.positions.items()
            },
            "objective_marched": self.objective,
            "method": f"central finite differences (step {self.step:g} in the scaled design) of the air car marched "
                      "on the final mesh (design parametrisation), rows weighted by the Gram quadrature of the "
                      "objective; analytic kernels of d log invariants / d log design (CasADi)",
            "method_short": "finite differences",
            "intervals_per_second": self.intervals_per_second,
            "eps": self.eps,
        }


def _correlation(covariance: np.ndarray) -> np.ndarray:
    diagonal = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    outer = np.outer(diagonal, diagonal)
    with np.errstate(divide="ignore", invalid="ignore"):
        result = covariance / outer
    result[outer == 0] = np.nan
    return result


def full_car_identifiability(source: Any, designs: Mapping[str, Mapping[str, float]] | None = None, *,
                             tolerance: float = DEFAULT_TOLERANCE, step: float = DEFAULT_STEP,
                             intervals_per_second: float | None = None) -> FullCarIdentifiability:
    """The identifiability report of a full-car result (its problem and design), or of a problem at
    ``designs`` (``{position: design}``, default its own start). Module notes."""
    if not (math.isfinite(tolerance) and 0 < tolerance < 1):
        raise ProblemError(f"tolerance must be within (0, 1); got {tolerance!r}")
    if hasattr(source, "problem") and hasattr(source, "coefficients_by_position"):
        problem = source.problem
        designs = source.designs if designs is None else designs
    else:
        problem = source
        designs = {p: dict(space.initial) for p, space in problem.designs.items()} if designs is None else designs
    designs = designs_per_position(problem, flat_design(designs))
    matrix, theta, objective = output_sensitivity(problem, designs, step=step, intervals_per_second=intervals_per_second)
    _, s, vt = np.linalg.svd(matrix, full_matrices=False)
    rank = int(np.sum(s > tolerance * s[0])) if s.size and s[0] > 0 else 0
    gap = float(s[rank - 1] / s[rank]) if 0 < rank < s.size and s[rank] > 0 else math.inf
    parameters = tuple(flat_design(designs))
    per_theta = _log_design_per_theta(problem, theta, parameters)
    null_theta = vt[rank:].T
    null_log = null_theta * per_theta[:, None]
    if null_log.shape[1]:
        null_log, _ = np.linalg.qr(null_log)
        null_log *= np.sign(null_log[np.argmax(np.abs(null_log), axis=0), np.arange(null_log.shape[1])])
    positions = position_kernels(problem, designs)
    blocks, row = [], 0
    kernel_log = np.zeros((len(parameters), sum(part["kernel_dimension"] for part in positions.values())))
    column = 0
    for part in positions.values():
        size, k = len(part["design_parameters"]), part["kernel_dimension"]
        kernel_log[row:row + size, column:column + k] = part["kernel"]
        row, column = row + size, column + k
        blocks.append(k)
    kernel_theta = kernel_log / per_theta[:, None]
    angles = (principal_angles(null_theta, kernel_theta) if null_theta.shape[1] and kernel_theta.shape[1]
              else np.array([]))
    inverse = vt[:rank].T @ np.diag(1.0 / s[:rank] ** 2) @ vt[:rank]
    model_ips = problem.mesh.intervals_per_second if intervals_per_second is None else float(intervals_per_second)
    return FullCarIdentifiability(
        parameters=parameters,
        design=flat_design(designs),
        theta=theta,
        at_bounds=at_bounds(theta, parameters),
        roads=tuple(case.name for case in problem.roads),
        singular_values=s,
        tolerance=float(tolerance),
        rank=rank,
        gap=gap,
        expected_rank=len(parameters) - sum(blocks),
        null_directions=null_log,
        analytic_kernel=kernel_log,
        principal_angles=angles,
        correlation=_correlation(inverse),
        positions=positions,
        objective=objective,
        step=float(step),
        intervals_per_second=model_ips,
        eps=float(problem.eps_schedule[-1]),
        sensitivity=matrix,
    )

"""How big a full-car problem's NLP is, from its meshes alone, and the refusal of one too big.

The same layout as :class:`~airspring.fit.transcription.Transcription` builds for
:class:`~airspring.car.plant.FullCarPlant`; memory by :mod:`airspring.problem.size`'s
calibration per Jacobian nonzero.
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from airspring.car.mesh import car_mesh
from airspring.errors import ProblemError
from airspring.fit.constraints import chains_starts
from airspring.physics.full_car import build_full_car
from airspring.problem.size import BASE_MEMORY, BYTES_PER_NONZERO, BYTES_PER_SAMPLE, format_bytes, memory_limit

__all__ = ["estimate_full_car_size", "check_full_car_size"]


def estimate_full_car_size(problem: Any, *, parametrisation: str = "coefficients", chained: bool = False) -> dict[str, float]:
    """Variables, constraints and peak memory of the full car's NLP, from the meshes alone.

    Memory follows :mod:`airspring.problem.size`'s calibration per Jacobian
    nonzero; the nonzeros are counted from the air car's right-hand side
    (``nnz(df/dx) + nnz(df/dp)`` per point, ``(d + 1)`` per residual row for
    the polynomial, ``d + 2`` per continuity row), for the air car in ``parametrisation``
    (:func:`~airspring.car.identification.identify_full_car`'s default: the coefficients).
    """
    model = build_full_car(front=problem.springs["front"], rear=problem.springs["rear"],
                           constants=problem.constants, smoothing="smooth", parametrisation=parametrisation,
                           symmetric=problem.symmetric, kinematics=problem.kinematics)
    n_x, degree, n_theta = model.n_states, problem.mesh.degree, len(problem.design_names)
    # carried per interval: a reduced element's parameters (GENSYS's four coefficients, in the coefficient
    # parametrisation), else its design
    springs = {p: problem.spring_at(p) for p in problem.positions}
    n_carried = sum(len(s.parameters) if s.reduced and parametrisation == "coefficients"
                    else len(s.design_parameters) for s in springs.values())
    jacobian = ca.jacobian(model.xdot, ca.vertcat(model.x, model.p))
    per_point = int(jacobian.nnz()) + n_x * (degree + 1)
    variables = constraints = nonzeros = 0
    for case in problem.roads:
        mesh, _ = car_mesh(case.road, problem.horizon, intervals_per_second=problem.mesh.intervals_per_second,
                           smooth_intervals_per_second=problem.mesh.smooth_intervals_per_second,
                           degree=degree, scheme=problem.mesh.scheme, grading=problem.mesh.grading)
        n = mesh.n_intervals
        # chained starts (Radau): only the first start is a variable, no continuity rows
        starts, continuity = (1, 0) if chained and chains_starts(mesh.scheme) else (n, n - 1)
        variables += n * (n_x * degree + n_carried) + starts * n_x
        constraints += n * (n_x * degree + n_carried) + continuity * n_x
        nonzeros += n * (degree * per_point + 2 * n_carried) + continuity * n_x * (degree + 2)
    samples = problem.horizon / problem.validation.sample_step + 1
    simulations = 3 * len(problem.roads) + 2 * len(problem.checks)
    memory = BASE_MEMORY + BYTES_PER_NONZERO * nonzeros + BYTES_PER_SAMPLE * samples * simulations * n_x / 6
    return {"variables": variables + n_theta, "constraints": constraints, "nonzeros": nonzeros, "memory": memory}


def check_full_car_size(problem: Any) -> dict[str, float]:
    """The size estimate, or a :class:`ProblemError` if the solve would need more than ``limits.max_memory``."""
    estimate = estimate_full_car_size(problem)
    limit, how = memory_limit(problem)
    if estimate["memory"] > limit:
        raise ProblemError(
            f"{problem.source}: the problem is too big to solve here: {estimate['variables']:,} variables, "
            f"{estimate['nonzeros']:,} Jacobian nonzeros, about {format_bytes(estimate['memory'])}; at most "
            f"{format_bytes(limit)} is allowed ({how}). Shorten the horizon, coarsen the mesh "
            f"(mesh.intervals_per_second, mesh.degree) or raise limits.max_memory")
    return estimate

"""Whether the small-angle body kinematics is good enough for a full-car problem (issue 27, item 3).

The small-angle full car puts the body point above corner ``i`` at
``z - x_i theta + y_i phi``; the exact rotation puts it at
``z - x_i sin(theta) + y_i sin(phi) cos(theta)``
(:func:`airspring.physics.full_car.corner_height`). Their difference is, to
leading order, :func:`~airspring.physics.full_car.small_angle_error`::

    |x_i| theta^3 / 6 + |y_i| (phi^3 / 6 + phi theta^2 / 2)

The validation holds the collocated car to ``validation.max_gap`` of CVODES's
above every corner, so a model whose own corner heights err by more than that
cannot be confirmed by it. A problem with ``kinematics = "small_angle"`` is
therefore refused before the solve (:func:`check_small_angles`) when that error
at the passive car's largest pitch and roll on a fitted road (CVODES, the
passive target's own model) exceeds ``validation.max_gap``; the validation
(:mod:`airspring.car.validation`) applies the same test to the identified air
car's angles (:func:`small_angle_reason`). ``kinematics = "exact"`` is the remedy.

The error of the largest angles bounds the error along the run: it grows
with either angle, and taking both at their largest is the worst case.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from airspring.car.simulate import simulate_full_car
from airspring.errors import ProblemError
from airspring.numerics import sample_grid
from airspring.physics.full_car import CORNERS, build_full_car, corner_geometry, full_car_parameters, small_angle_error

__all__ = ["angle_error", "angle_limits", "small_angle_reason", "passive_angles", "check_small_angles"]

#: CVODES tolerances of the passive run that measures the angles: the angles are
#: needed to a few digits, not to the validation's 1e-10.
_TOLERANCES = {"reltol": 1e-7, "abstol": 1e-10}


def _geometry(parameters: Any) -> list[tuple[float, float]]:
    return [tuple(float(v) for v in corner_geometry(parameters, c)) for c in CORNERS]


def angle_error(parameters: Any, pitch: float, roll: float) -> float:
    """The small-angle model's largest corner-height error (m) at pitch and roll (rad), over the corners."""
    return max(small_angle_error(pitch, roll, x, y) for x, y in _geometry(parameters))


def angle_limits(parameters: Any, gap: float) -> dict[str, float]:
    """The pitch alone and the roll alone (rad) at which :func:`angle_error` reaches ``gap`` (m):
    ``(6 gap / max |x_i|)^(1/3)`` and ``(6 gap / max |y_i|)^(1/3)``."""
    corners = _geometry(parameters)
    return {"pitch": (6 * gap / max(abs(x) for x, _ in corners)) ** (1 / 3),
            "roll": (6 * gap / max(abs(y) for _, y in corners)) ** (1 / 3)}


def _parameters_of(problem: Any) -> dict[str, float]:
    vehicle = problem.vehicle
    return {"front_axle_distance": vehicle.front_axle_distance, "rear_axle_distance": vehicle.rear_axle_distance,
            "track_width": vehicle.track_width}


def small_angle_reason(problem: Any, what: str, road: str, pitch: float, roll: float) -> str | None:
    """Why the small-angle model does not hold for ``what`` (e.g. "the passive car") on ``road`` at its
    largest pitch and roll (rad), or None when its corner-height error is within ``validation.max_gap``."""
    gap = problem.validation.max_gap
    parameters = _parameters_of(problem)
    error = angle_error(parameters, pitch, roll)
    if error <= gap:
        return None
    limits = angle_limits(parameters, gap)
    return (f"{problem.source}: kinematics = 'small_angle', but {what} on road {road!r} pitches to {pitch:.3g} rad "
            f"and rolls to {roll:.3g} rad, where the small-angle corner heights err by up to {error * 1e3:.3g} mm "
            f"(|x| theta^3/6 + |y| (phi^3/6 + phi theta^2/2)), more than validation.max_gap = {gap * 1e3:g} mm: "
            f"the small-angle range of this car ends at pitch {limits['pitch']:.3g} rad or roll "
            f"{limits['roll']:.3g} rad (either alone). Set kinematics = \"exact\" in the problem file")


def passive_angles(problem: Any) -> dict[str, tuple[float, float]]:
    """The passive small-angle car's largest ``(|pitch|, |roll|)`` (rad) on each fitted road, by CVODES
    on the validation's grid (:func:`airspring.car.simulate.simulate_full_car`)."""
    model = build_full_car(problem.vehicle, smoothing="exact", kinematics="small_angle")
    values = full_car_parameters(problem.vehicle)
    times = sample_grid(problem.horizon, problem.validation.sample_step)
    result = {}
    for case in problem.roads:
        run = simulate_full_car(model, values, case.road, times=times, **_TOLERANCES)
        result[case.name] = (float(np.max(np.abs(run["body_pitch"]))), float(np.max(np.abs(run["body_roll"]))))
    return result


def check_small_angles(problem: Any) -> dict[str, tuple[float, float]]:
    """Refuse a small-angle problem whose passive car leaves the small-angle range (module notes).

    Returns the passive car's largest ``(pitch, roll)`` per fitted road ({} for an exact problem,
    which is not checked); raises :class:`ProblemError` naming the road, the angles, the limit
    and the remedy otherwise.
    """
    if problem.kinematics != "small_angle":
        return {}
    angles = passive_angles(problem)
    for road, (pitch, roll) in angles.items():
        reason = small_angle_reason(problem, "the passive car", road, pitch, roll)
        if reason is not None:
            raise ProblemError(reason)
    return angles

"""Ride metrics of a full-car simulation, per corner (:mod:`airspring.ride` for the metrics).

For each corner ``i`` at ``(x_i, y_i)`` (front ``x = l_1``, rear ``-l_2``; left
``y = b/2``, right ``-b/2``) :func:`airspring.ride.ride_metrics` is given

* the vertical acceleration of the body point above the corner,
  ``z_bi'' = z'' - x_i theta'' + y_i phi''`` (the model's heave, pitch and roll
  accelerations, small angles, model.md section 9), which ISO 2631-1 weights;
* the corner's suspension travel ``d_i`` and its tyre force (both from the
  static equilibrium: the model has no gravity, its forces are the dynamic parts);
* the corner's static tyre load, the weight resting on the tyre,
  ``(M l_other / (2 (l_1 + l_2)) + m_ui) g`` with ``l_other = l_2`` at the
  front and ``l_1`` at the rear (the body's weight shared by the axles by the
  lever rule, then equally by left and right).

:func:`full_car_ride` returns those five metrics per corner and the body's own:
the ISO 2631-1 weighted RMS heave acceleration and the RMS pitch and roll
accelerations (rad/s^2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from airspring.errors import ParameterError
from airspring.physics.full_car import CORNERS, corner_geometry
from airspring.registry import GRAVITY
from airspring.ride import ride_metrics, weighted_rms

__all__ = ["static_tyre_loads", "corner_body_acceleration", "full_car_ride"]


def static_tyre_loads(parameters: Mapping[str, float]) -> dict[str, float]:
    """The static load (N) on each corner's tyre (module notes), by corner."""
    l1, l2 = float(parameters["front_axle_distance"]), float(parameters["rear_axle_distance"])
    mass = float(parameters["sprung_mass"])
    loads = {}
    for corner in CORNERS:
        share = (l2 if corner.startswith("front") else l1) / (2 * (l1 + l2))
        loads[corner] = (mass * share + float(parameters[f"unsprung_mass_{corner}"])) * GRAVITY
    return loads


def corner_body_acceleration(trajectory: Any, parameters: Mapping[str, float], corner: str) -> np.ndarray:
    """``z'' - x_i theta'' + y_i phi''`` (m/s^2): the body's vertical acceleration above ``corner``."""
    if corner not in CORNERS:
        raise ParameterError(f"corner must be one of {', '.join(CORNERS)}; got {corner!r}")
    x, y = corner_geometry({k: float(parameters[k]) for k in
                            ("front_axle_distance", "rear_axle_distance", "track_width")}, corner)
    return (np.asarray(trajectory["body_heave_acceleration"], dtype=float)
            - x * np.asarray(trajectory["body_pitch_acceleration"], dtype=float)
            + y * np.asarray(trajectory["body_roll_acceleration"], dtype=float))


def _rms(values: np.ndarray) -> float:
    return math.sqrt(float(np.mean(np.square(values))))


def full_car_ride(trajectory: Any, parameters: Mapping[str, float], *, weighting: str = "Wk") -> dict[str, Any]:
    """Ride metrics of a full-car trajectory (:func:`airspring.car.simulate.simulate_full_car`).

    Parameters
    ----------
    trajectory : FullCarTrajectory
        On a uniform time grid of at least four samples.
    parameters : mapping
        The model's parameters (for the geometry and the static loads).
    weighting : {"Wk", "Wd", "Wf"}
        The ISO 2631-1 weighting of the body accelerations.

    Returns
    -------
    dict
        ``{"corners": {corner: ride_metrics(...)}, "body": {...}}``; ``body`` has
        ``weighted_rms_heave_acceleration`` (m/s^2), ``rms_pitch_acceleration``
        and ``rms_roll_acceleration`` (rad/s^2).
    """
    loads = static_tyre_loads(parameters)
    corners = {}
    for corner in CORNERS:
        corners[corner] = ride_metrics(
            trajectory.time,
            corner_body_acceleration(trajectory, parameters, corner),
            trajectory[f"suspension_travel_{corner}"],
            trajectory[f"tyre_force_{corner}"],
            loads[corner],
            weighting=weighting,
        )
    body = {
        "weighted_rms_heave_acceleration": weighted_rms(trajectory.time, trajectory["body_heave_acceleration"],
                                                        weighting),
        "rms_pitch_acceleration": _rms(np.asarray(trajectory["body_pitch_acceleration"], dtype=float)),
        "rms_roll_acceleration": _rms(np.asarray(trajectory["body_roll_acceleration"], dtype=float)),
    }
    return {"corners": corners, "body": body, "static_tyre_loads": loads}

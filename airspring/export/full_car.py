"""The full car's model functions for the export (the ``full_car/`` group of an export folder).

Full cars of :func:`airspring.physics.full_car.build_full_car`, both axles
alike: ``full_car_passive`` (the Table 2 springs and dampers) and
``full_car_<element>`` for each air-spring element asked for (every built-in
one by default: ``full_car_gensys``, a GENSYS air spring per corner, the design
per axle, and ``full_car_polytropic``, the two-volume air spring of model.md
section 8). For each, as for the quarter cars
(:func:`airspring.export.functions.model_functions`):

* ``<car>_rhs(x, u, p) -> xdot`` and ``<car>_outputs(x, u, p) -> ...``, exact;
* ``<car>_rhs_smooth`` and ``<car>_outputs_smooth`` with the smoothing width
  ``eps`` as a fourth input (default: the problem's final width);
* ``<car>_jump(x, jump_size, p) -> x_plus``, ``jump_size`` the four corners'
  road jumps in corner order (front_left, front_right, rear_left, rear_right).

The body kinematics are a full-car problem's own (``kinematics = "exact"``: the names end in
``_exact_kinematics``, and ``p`` ends with ``yaw_inertia``); a quarter-car problem's export has
the small-angle cars.

``u`` is each corner's road displacement and rate; ``p`` the model's parameters
(:func:`~airspring.physics.full_car.full_car_parameters` orders them); the
elements of ``x``, ``u``, ``p`` and every output are named, with units and
meanings from :mod:`airspring.registry`. All SX, so CasADi generates C for them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from airspring.export.functions import Exported, car_functions, describe, element
from airspring.physics.full_car import CORNERS, PASSIVE, build_full_car
from airspring.physics.springs.registry import BUILT_IN, element_class

__all__ = ["full_car_kinds", "full_car_functions"]


def full_car_kinds(springs: Sequence[str] = BUILT_IN, kinematics: str = "small_angle") -> dict[str, tuple[str, str]]:
    """The exported full cars: name -> (suspension of both axles, description). With exact
    kinematics the names end in ``_exact_kinematics`` (as the models' names do)."""
    suffix, body = ("_exact_kinematics", "; pitch and roll as exact rotations") if kinematics == "exact" else ("", "")
    kinds = {f"full_car_{PASSIVE}{suffix}": (PASSIVE, f"passive full car (Table 2 springs and dampers{body})")}
    for name in dict.fromkeys((*BUILT_IN, *springs)):
        kinds[f"full_car_{name}{suffix}"] = (name, f"full car with a {name} air spring per corner "
                                                   f"({element_class(name).title}; design per axle{body})")
    return kinds


def full_car_functions(constants: Mapping[str, float], *, eps: float, springs: Sequence[str] = BUILT_IN,
                       kinematics: str = "small_angle") -> list[Exported]:
    """Right-hand side, outputs (exact and smooth) and jump map of the passive full car and of the
    full car on each element of ``springs`` (and on every built-in one; module notes), in the body
    ``kinematics`` (:func:`airspring.physics.full_car.build_full_car`; "exact" adds the parameter
    ``yaw_inertia``)."""
    result = []
    for car, (kind, title) in full_car_kinds(springs, kinematics).items():
        exact = build_full_car(front=kind, rear=kind, constants=constants, smoothing="exact", eps=eps,
                               kinematics=kinematics)
        smooth = build_full_car(front=kind, rear=kind, constants=constants, smoothing="smooth", eps=eps,
                                kinematics=kinematics)
        jumps = [element(f"jump_size_{c}", "m", f"Road jump z_r(t+) - z_r(t-) under the {c.replace('_', '-')} wheel")
                 for c in CORNERS]
        settings = {"front": kind, "rear": kind, "corners": list(CORNERS), "kinematics": kinematics}
        if kind != PASSIVE:
            settings["constants"] = dict(constants)
        result += car_functions(
            car, title.capitalize(), exact, smooth, eps=eps, settings=settings, group="full_car_model",
            road_text="Road input vector, each corner's road displacement and rate",
            jump_size=describe("jump_size", "Road jump under each wheel (corner order)", elements=jumps),
            jump_text="State just after road jumps (the wheel-velocity kicks)",
            x_plus_text="State just after the jump (each wheel's velocity kicked by c_t jump / m_u)",
        )
    return result

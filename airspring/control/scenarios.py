"""The controllers of :mod:`.controllers` beside the passive and the valve-shut air car on the
scenario roads, with the metrics of :func:`.closed_loop.ride_metrics_of` (docs/control.md).

:func:`compare` runs, on each road: ``passive`` (the article's passive quarter car, Table 2, by
:func:`airspring.simulate`), ``air`` (the identified spring with the valve shut: the polytropic
element, by :func:`airspring.simulate`) and every controller on the ``controlled`` element
(:func:`.closed_loop.simulate_closed_loop`), all from rest on the same time grid.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from airspring.control.closed_loop import ride_metrics_of, simulate_closed_loop
from airspring.control.controllers import GRAVITY, LinearController

__all__ = ["default_roads", "compare", "GaussianBump"]


def _road_base() -> type:
    from airspring.roads.base import Road

    return Road


@dataclass(frozen=True)
class GaussianBump(_road_base()):
    """A smooth bump ``z = h exp(-((t - t_0) / w)^2)`` (one piece, so the closed loop can run it):
    ``height`` h (m), ``centre`` t_0 (s), ``width`` w (s). Not a problem-file road kind."""

    kind: ClassVar[str] = "gaussian_bump"
    height: float = 0.05
    centre: float = 1.0
    width: float = 0.1
    name: str = "bump"

    def __post_init__(self) -> None:
        for key in ("height", "centre", "width"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value)) or (key != "height" and value <= 0):
                raise ValueError(f"GaussianBump.{key} must be finite{'' if key == 'height' else ' and > 0'}; "
                                 f"got {value!r}")

    @property
    def integration_step_limit(self) -> float:
        """A fifth of the width: an adaptive step from rest must not stride over the bump."""
        return self.width / 5

    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray:
        return self.height * np.exp(-(((t - self.centre) / self.width) ** 2))

    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray:
        return -2 * (t - self.centre) / self.width**2 * self._displacement(t, left)

    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]:
        z = self.height * ca.exp(-(((t - self.centre) / self.width) ** 2))
        return z, -2 * (t - self.centre) / self.width**2 * z


def default_roads(duration: float = 20.0) -> dict[str, Any]:
    """The article's sine road (0.1 m, 1 Hz), the ISO 8608 class C road at 20 m/s of
    ``problems/paper.toml``'s check (seed 2026, up to 0.5 cycle/m: 10 Hz) and a 50 mm bump
    (:class:`GaussianBump`, width 0.1 s: about 2 m long at 20 m/s) at 1 s."""
    from airspring.roads import ISO8608Road, Sine

    return {"sine": Sine(amplitude=0.1, frequency=1.0),
            "iso8608_C_20": ISO8608Road(road_class="C", speed=20.0, seed=2026, max_wavenumber=0.5,
                                        duration=duration, name="iso8608_C_20"),
            "bump": GaussianBump()}


def compare(parameters: Mapping[str, float], passive_parameters: Mapping[str, float],
            controllers: Sequence[LinearController], roads: Mapping[str, Any], times: Sequence[float],
            *, model: Any = None) -> dict[str, dict[str, dict[str, float]]]:
    """``{road: {car or controller: metrics}}`` (module notes); ``model`` the controlled car
    (default: the ``controlled`` element with its default valve)."""
    from airspring.analysis.simulation import simulate
    from airspring.physics.quarter_car import build_passive_quarter_car, build_quarter_car
    from airspring.physics.springs import element

    grid = np.asarray(times, dtype=float)
    controlled = build_quarter_car(element("controlled")) if model is None else model
    shut = build_quarter_car(element("polytropic"))
    passive = build_passive_quarter_car()
    results: dict[str, dict[str, dict[str, float]]] = {}
    for name, road in roads.items():
        rows = {}
        for label, model, values in (("passive", passive, passive_parameters), ("air", shut, parameters)):
            run = simulate(model, values, road, times=grid)
            load = (values["sprung_mass"] + values["unsprung_mass"]) * GRAVITY
            rows[label] = ride_metrics_of(grid, run["body_acceleration"], run["suspension_deflection"],
                                          run["tyre_force"], load)
        load = (parameters["sprung_mass"] + parameters["unsprung_mass"]) * GRAVITY
        for controller in controllers:
            run = simulate_closed_loop(controlled, parameters, road, controller, grid)
            metrics = ride_metrics_of(grid, run["body_acceleration"], run["suspension_deflection"],
                                      run["tyre_force"], load, run["valve_mass_flow"])
            metrics["valve_saturated_fraction"] = float(np.mean(np.abs(run["valve_command"]) >= 1.0 - 1e-9))
            rows[controller.name] = metrics
        results[name] = rows
    return results

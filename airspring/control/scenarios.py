"""The controllers of :mod:`.controllers` beside the passive and the valve-shut air car on the
scenario roads, with the metrics of :func:`.closed_loop.ride_metrics_of` (docs/control.md).

:func:`compare` runs, on each road: ``passive`` (the article's passive quarter car, Table 2, by
:func:`airspring.simulate`), ``air`` (the identified spring with the valve shut: the polytropic
element, by :func:`airspring.simulate`) and every controller on the ``controlled`` element
(:func:`.closed_loop.simulate_closed_loop`), all from rest on the same time grid.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from airspring.control.closed_loop import ride_metrics_of, simulate_closed_loop
from airspring.control.controllers import GRAVITY, LinearController

__all__ = ["default_roads", "compare"]


def default_roads(duration: float = 20.0) -> dict[str, Any]:
    """The article's sine road (0.1 m, 1 Hz) and the ISO 8608 class C road at 20 m/s of
    ``problems/paper.toml``'s check (seed 2026, up to 0.5 cycle/m: 10 Hz)."""
    from airspring.roads import ISO8608Road, Sine

    return {"sine": Sine(amplitude=0.1, frequency=1.0),
            "iso8608_C_20": ISO8608Road(road_class="C", speed=20.0, seed=2026, max_wavenumber=0.5,
                                        duration=duration, name="iso8608_C_20")}


def compare(parameters: Mapping[str, float], passive_parameters: Mapping[str, float],
            controllers: Sequence[LinearController], roads: Mapping[str, Any], times: Sequence[float]
            ) -> dict[str, dict[str, dict[str, float]]]:
    """``{road: {car or controller: metrics}}`` (module notes)."""
    from airspring.analysis.simulation import simulate
    from airspring.physics.quarter_car import build_passive_quarter_car, build_quarter_car
    from airspring.physics.springs import element

    grid = np.asarray(times, dtype=float)
    controlled = build_quarter_car(element("controlled"))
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

"""Four corner designs and the static load per corner (issue 27, items 1, 2 and 7).

Independent numbers: the corner weights from the body's moment balance (the lever rule is
checked by summing forces and moments, not by re-deriving it); a car with four corner designs
set to its axles' designs has the symmetric car's right-hand side; the static force of every
identified corner from the element's own static force against ``m_corner g``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from airspring.car.problem import load_full_car_problem
from airspring.errors import ProblemError
from airspring.physics.full_car import CORNERS, build_full_car, corner_geometry, full_car_parameters
from airspring.pipeline import EXIT_NOT_CONVERGED, EXIT_SUCCESS
from airspring.problem.data import data_path
from airspring.registry import GRAVITY

QUARTER_CAR_DESIGN = {"initial_pressure": 633e3, "bag_diameter": 0.2, "bag_height": 0.75,
                      "reservoir_volume": 0.0272, "pipe_length": 5.0, "pipe_diameter": 0.0188}
BUILDABLE = data_path("problems", "full_car_buildable")


@pytest.fixture(scope="module")
def problem():
    return load_full_car_problem()


def test_corner_masses_balance_the_body(problem):
    """The corner weights carry the body's weight and have no moment about its centre of gravity."""
    masses = problem.corner_masses()
    vehicle = problem.vehicle
    values = {n: float(getattr(vehicle, n)) for n in ("front_axle_distance", "rear_axle_distance", "track_width")}
    assert sum(masses.values()) == pytest.approx(float(vehicle.sprung_mass), rel=1e-14)  # rounding
    pitch = sum(m * corner_geometry(values, c)[0] for c, m in masses.items())
    roll = sum(m * corner_geometry(values, c)[1] for c, m in masses.items())
    assert abs(pitch) < 1e-12 * float(vehicle.sprung_mass) and abs(roll) < 1e-12 * float(vehicle.sprung_mass)
    assert masses["front_left"] == pytest.approx(1460 * 1.803 / (2 * 2.814), rel=1e-14)  # Table 2 by hand


def test_four_corner_designs_in_the_file(problem):
    corners = load_full_car_problem(BUILDABLE)
    assert corners.positions == CORNERS and not corners.symmetric and corners.static_load
    assert len(corners.design_names) == 24 and corners.design_names[0] == "initial_pressure_front_left"
    assert corners.horizon == 20.0 and [c.name for c in corners.roads] == ["sine", "square", "sawtooth"]
    for corner in CORNERS:  # each corner in its axle's box
        assert corners.designs[corner].lower == problem.designs[corner.split("_")[0]].lower
    assert problem.positions == ("front", "rear") and len(problem.design_names) == 12
    # switching on and off keeps the boxes
    back = corners.with_options(symmetric=True)
    assert back.positions == ("front", "rear") and back.designs["rear"].upper == problem.designs["rear"].upper


def test_corner_designs_equal_to_the_axles_are_the_symmetric_car():
    """With every corner given its axle's design the corner car's right-hand side is the
    symmetric car's (the same equations, other parameter names); one corner's own design moves
    only that corner's suspension force."""
    from airspring.problem.parameter_sets import load_vehicle

    vehicle = load_vehicle()
    rear = {**QUARTER_CAR_DESIGN, "initial_pressure": 4.1e5, "pipe_length": 2.5}
    designs = {"front": QUARTER_CAR_DESIGN, "rear": rear}
    rng = np.random.default_rng(3)
    state, inputs = rng.normal(scale=0.05, size=22), rng.normal(scale=0.05, size=8)
    symmetric = build_full_car(front="gensys", rear="gensys", smoothing="smooth")
    corners = build_full_car(front="gensys", rear="gensys", smoothing="smooth", symmetric=False)
    assert corners.parameters[-24:][:6] == tuple(f"{n}_front_left" for n in QUARTER_CAR_DESIGN)
    by_axle = full_car_parameters(vehicle, front="gensys", rear="gensys", designs=designs)
    by_corner = full_car_parameters(vehicle, front="gensys", rear="gensys", designs=designs, symmetric=False)
    first = np.array(symmetric.rhs(state, inputs, symmetric.parameter_vector(by_axle))).ravel()
    second = np.array(corners.rhs(state, inputs, corners.parameter_vector(by_corner))).ravel()
    assert np.max(np.abs(first)) > 1.0
    np.testing.assert_allclose(second, first, rtol=1e-14, atol=1e-12)  # the same expressions: measured 0

    changed = {**by_corner, "initial_pressure_rear_right": 3e5}
    forces = {}
    for name, values in (("base", by_corner), ("changed", changed)):
        outputs = corners.output_function(state, inputs, corners.parameter_vector(values))
        forces[name] = {c: float(outputs[corners.outputs.index(f"suspension_force_{c}")]) for c in CORNERS}
    moved = [c for c in CORNERS if forces["changed"][c] != forces["base"][c]]
    assert moved == ["rear_right"]


def test_seeds_per_axle_and_per_corner(problem):
    from airspring.car.identification import seed_designs

    corners = problem.with_options(symmetric=False)
    rear = {**QUARTER_CAR_DESIGN, "initial_pressure": 4e5}
    seeded = seed_designs(corners, {"front": QUARTER_CAR_DESIGN, "rear": rear})
    assert set(seeded) == set(CORNERS) and seeded["rear_right"]["initial_pressure"] == 4e5
    one = seed_designs(corners, {**{c: QUARTER_CAR_DESIGN for c in CORNERS}, "front_right": rear})
    assert one["front_right"]["initial_pressure"] == 4e5 and one["front_left"]["initial_pressure"] == 633e3
    with pytest.raises(ProblemError, match="no design for the rear left corner"):
        seed_designs(corners, {"front": QUARTER_CAR_DESIGN})


def test_static_load_needs_an_element_with_a_static_force(tmp_path):
    text = (data_path("problems", "full_car")).read_text()
    text = text.replace('front = "gensys"', 'front = "berg"').replace("[design]\n", "[design]\nstatic_load = true\n", 1)
    path = tmp_path / "berg.toml"
    # Berg's element has other design parameters: drop the GENSYS front table's keys
    lines, skip = [], False
    for line in text.splitlines():
        if line.startswith("[design.front."):
            skip = True
        elif line.startswith("["):
            skip = False
        if not skip:
            lines.append(line)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ProblemError, match=r"design.static_load in .*berg.toml: the front axle's berg element has no "
                                           r"static force"):
        load_full_car_problem(path)


@pytest.mark.slow
@pytest.mark.parametrize("symmetric", [True, False])
def test_static_load_is_carried_at_every_corner(problem, symmetric):
    """On 0.5 s from the quarter car's design (moved onto each corner's load): every corner's static
    force equals its corner weight, to Ipopt's constraint tolerance (relative: the residual is
    F / (m g) - 1). From the problem's own guess the four-corner case took 500 iterations and more."""
    from airspring.car.identification import identify_full_car
    from airspring.car.report import corner_designs, static_loads

    short = problem.with_options(horizon=0.5, symmetric=symmetric, static_load=True)
    result = identify_full_car(short, seed=QUARTER_CAR_DESIGN)
    assert result.success, result.message
    loads = static_loads(result)
    assert set(loads) == set(CORNERS) and set(corner_designs(result)) == set(CORNERS)
    masses = short.corner_masses()
    for corner, load in loads.items():
        spring = short.spring_at(corner)
        carried = float(spring.static_force(corner_designs(result)[corner]))
        assert load["carried_force"] == pytest.approx(carried, rel=1e-12)
        # Ipopt's constr_viol_tol (1e-4 by default, tol 1e-7 here): measured below 1e-11
        assert carried == pytest.approx(masses[corner] * GRAVITY, rel=1e-6), corner
    if symmetric:
        assert corner_designs(result)["front_left"] == corner_designs(result)["front_right"]
    # the seed alone carries 4.1 times the front corner's weight: the start's move and the constraint did the work
    start = problem.spring_at("front").static_force(QUARTER_CAR_DESIGN)
    assert abs(start / (masses["front_left"] * GRAVITY) - 1) > 1.0


@pytest.mark.slow
def test_the_pipeline_writes_designs_per_corner(tmp_path):
    from airspring.car.pipeline import run_full_car_problem

    text = data_path("problems", "full_car").read_text()
    text = text.replace("horizon = 4.0", "horizon = 0.5").replace("[design]\n",
                                                                "[design]\nsymmetric = false\nstatic_load = true\n", 1)
    path = tmp_path / "corners.toml"
    path.write_text(text)
    lines = []
    # from the quarter car's design: the start the four corners need on 0.5 s (test above)
    code = run_full_car_problem(path, tmp_path / "out", quiet=True, printer=lines.append, seed=QUARTER_CAR_DESIGN)
    assert code in (EXIT_SUCCESS, EXIT_NOT_CONVERGED), lines
    document = json.loads((tmp_path / "out" / "result.json").read_text())
    assert document["success"], document["message"]
    assert set(document["designs"]) == set(CORNERS) == set(document["design"])
    assert document["problem"]["static_load"] and not document["problem"]["symmetric"]
    for corner, load in document["static_load"].items():
        assert set(load) >= {"carried_force", "corner_weight", "ratio"}
        assert load["ratio"] == pytest.approx(1.0, abs=1e-6), corner
    assert any("(enforced)" in line for line in lines)

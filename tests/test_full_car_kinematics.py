"""The full car's body kinematics: exact rotations against small angles, and the small-angle refusal.

Independent numbers:

* the corner heights of the exact model against the rotation matrix
  ``R_pitch(theta) R_roll(phi)`` built here in numpy;
* for small motions the exact and the small-angle car differ by terms of third
  order in the angles: two CVODES runs from initial angles ``a`` and ``10 a``
  differ by a factor ~1000;
* with every damper (suspension and tyre) at zero and no road, the exact model
  conserves ``T + V`` computed here in numpy from the states (``T`` with
  ``J(phi) = J_y cos^2 phi + J_z sin^2 phi``, ``V`` the springs' and tyres'
  potentials) from 0.3 rad of pitch and roll: a wrong coupling term in Lagrange's
  equations would not;
* the linearisation at rest is the same for both kinematics;
* the refusal's limit from its closed form ``(6 max_gap / (b / 2))^(1/3)``.

Measured on this machine (``pytest -s``): corner heights 2.2e-16 m; the exact
and the small-angle linear car (zeta = 0) differ by 6.35e-8 rad at a = 0.005 rad
and by 6.36e-5 rad at 0.05 rad, a ratio of 1001.1; energy drift 6.2e-10 of the
energy over 3 s at reltol 1e-12 (the inertia J_y instead of J(phi) in T: 6.6e-3;
the model without the coupling terms J'(phi) phi' theta' and -J'(phi) theta'^2 / 2:
1.4e-2); the linearisations equal to the last bit.
"""

from __future__ import annotations

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from airspring.car.kinematics import angle_limits, check_small_angles, small_angle_reason
from airspring.car.problem import load_full_car_problem
from airspring.car.roads import car_road
from airspring.car.simulate import simulate_full_car
from airspring.errors import ParameterError, ProblemError
from airspring.physics.full_car import (
    CORNERS,
    build_full_car,
    corner_geometry,
    full_car_modes,
    full_car_parameters,
    linearise_full_car,
    small_angle_error,
)
from airspring.pipeline import EXIT_BAD_INPUT
from airspring.problem.data import data_path
from airspring.problem.parameter_sets import load_vehicle, yaw_inertia_of

PROBLEM_FILE = data_path("problems", "full_car")
GENSYS_DESIGN = {"initial_pressure": 633e3, "bag_diameter": 0.2, "bag_height": 0.75,
                 "reservoir_volume": 0.0272, "pipe_length": 5.0, "pipe_diameter": 0.0188}


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def _flat_road(vehicle):
    return car_road({"kind": "sine", "amplitude": 0.0, "frequency": 1.0, "speed": 20.0},
                    wheelbase=vehicle.front_axle_distance + vehicle.rear_axle_distance, where="test")


def _outputs(model, parameters, state):
    values = model.output_function(state, np.zeros(model.u.numel()), model.parameter_vector(parameters))
    values = values if isinstance(values, (list, tuple)) else [values]
    return {n: float(np.array(v).ravel()[0]) for n, v in zip(model.outputs, values)}


def _rotation(pitch, roll):
    """``R_pitch(theta) R_roll(phi)``: roll about x (left side up for phi > 0), then pitch about y (nose down)."""
    c, s = np.cos(roll), np.sin(roll)
    roll_matrix = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    c, s = np.cos(pitch), np.sin(pitch)
    pitch_matrix = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return pitch_matrix @ roll_matrix


def test_the_yaw_inertia_defaults_to_the_perpendicular_axis_value(vehicle):
    assert vehicle.yaw_inertia is None  # not in Table 2
    assert yaw_inertia_of(vehicle) == vehicle.roll_inertia + vehicle.pitch_inertia == 2920.0
    assert "yaw_inertia" not in full_car_parameters(vehicle)
    assert full_car_parameters(vehicle, kinematics="exact")["yaw_inertia"] == 2920.0
    assert build_full_car(vehicle, kinematics="exact").settings["kinematics"] == "exact"
    assert build_full_car(vehicle).settings["kinematics"] == "small_angle"
    with pytest.raises(ParameterError, match="kinematics must be one of small_angle, exact; got 'large'"):
        build_full_car(vehicle, kinematics="large")


def test_the_yaw_inertia_key_of_a_vehicle_file(tmp_path):
    text = data_path("models", "article_vehicle").read_text()
    path = tmp_path / "vehicle.toml"
    path.write_text(text.replace("track_width = 1.51", "track_width = 1.51\nyaw_inertia = 2500.0", 1))
    assert yaw_inertia_of(load_vehicle(path)) == 2500.0
    path.write_text(text.replace("track_width = 1.51", "track_width = 1.51\nyaw_inertia = -1.0", 1))
    with pytest.raises(ParameterError, match="yaw_inertia"):
        load_vehicle(path)


def test_corner_heights_against_the_rotation_matrix(vehicle):
    model = build_full_car(vehicle, kinematics="exact")
    parameters = full_car_parameters(vehicle, kinematics="exact")
    rng = np.random.default_rng(27)
    largest = 0.0
    for _ in range(5):
        state = np.zeros(model.n_states)
        heave, pitch, roll = rng.uniform(-0.1, 0.1), rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        state[:3] = heave, pitch, roll
        outputs = _outputs(model, parameters, state)
        for corner in CORNERS:
            x, y = corner_geometry(parameters, corner)
            want = heave + (_rotation(pitch, roll) @ np.array([x, y, 0.0]))[2]
            largest = max(largest, abs(outputs[f"body_displacement_{corner}"] - want))
    print(f"\ncorner heights against the rotation matrix: {largest:.1e} m")
    assert largest < 1e-14  # rounding of a few operations on O(1) numbers: measured 2.2e-16 m


def test_the_small_angle_error_is_the_leading_term(vehicle):
    """small_angle_error against the exact difference of the corner heights: third order, so at
    0.01 rad it holds the difference to a share of order angle^2 (measured 1e-5), at 0.2 rad to ~1%."""
    parameters = full_car_parameters(vehicle)
    x, y = corner_geometry(parameters, "rear_left")
    for angle, share in ((0.01, 1e-4), (0.2, 3e-2)):
        exact = -x * np.sin(angle) + y * np.sin(angle) * np.cos(angle)
        small = -x * angle + y * angle
        assert small_angle_error(angle, angle, x, y) == pytest.approx(abs(exact - small), rel=share)


def _free_run(model, parameters, angle, times, **tolerances):
    start = model.initial_state()
    start[model.state_index("body_pitch")] = angle
    start[model.state_index("body_roll")] = angle
    return simulate_full_car(model, parameters, _flat_road_of(parameters), times=times, start=start, **tolerances)


def _flat_road_of(parameters):
    return car_road({"kind": "sine", "amplitude": 0.0, "frequency": 1.0, "speed": 20.0},
                    wheelbase=parameters["front_axle_distance"] + parameters["rear_axle_distance"], where="test")


def test_exact_and_small_angles_agree_to_third_order(vehicle):
    small, exact = build_full_car(vehicle), build_full_car(vehicle, kinematics="exact")
    small_values, exact_values = full_car_parameters(vehicle), full_car_parameters(vehicle, kinematics="exact")
    for values in (small_values, exact_values):  # the linear car: the models differ by the kinematics alone
        values.update(dict.fromkeys(("spring_nonlinearity", "damper_nonlinearity", "tyre_spring_nonlinearity",
                                     "tyre_damper_nonlinearity"), 0.0))
    times = np.linspace(0.0, 1.0, 201)
    differences = {}
    for angle in (0.005, 0.05):
        one = _free_run(small, small_values, angle, times, reltol=1e-12, abstol=1e-16)
        other = _free_run(exact, exact_values, angle, times, reltol=1e-12, abstol=1e-16)
        differences[angle] = max(float(np.max(np.abs(one[n] - other[n]))) for n in ("body_pitch", "body_roll"))
    ratio = differences[0.05] / differences[0.005]
    print(f"\nexact against small angles: {differences[0.005]:.2e} rad at 0.005 rad, "
          f"{differences[0.05]:.2e} rad at 0.05 rad, ratio {ratio:.1f}")
    # third order: 10^3; the next (fifth-order) terms shift it by a share of order angle^2 = 2.5e-3
    # (with the nonlinear damper zeta c d'|d'| the share would be zeta |d'| ~ 5%: zeta = 0 here), and the
    # small run's difference is ~1e-9 rad against the integrator's 1e-12 reltol: measured 1001.1, allowed 1%
    assert ratio == pytest.approx(1000.0, rel=0.01)


def _energy(model, parameters, run, inertia="exact"):
    """T + V of the undamped car along a run (numpy, from the states): body and wheels' kinetic energy,
    the springs' k (d^2/2 + zeta d^4/4) and the tyres' k_t (e^2/2 + zeta_t e^4/4)."""
    roll = run["body_roll"]
    pitch_axis = parameters["pitch_inertia"] * np.cos(roll) ** 2 + parameters["yaw_inertia"] * np.sin(roll) ** 2
    if inertia == "pitch":
        pitch_axis = parameters["pitch_inertia"] + 0 * roll
    energy = (parameters["sprung_mass"] * run["body_heave_velocity"] ** 2 + parameters["roll_inertia"]
              * run["body_roll_rate"] ** 2 + pitch_axis * run["body_pitch_rate"] ** 2) / 2
    zeta, zeta_t = parameters["spring_nonlinearity"], parameters["tyre_spring_nonlinearity"]
    for corner in CORNERS:
        x, y = corner_geometry(parameters, corner)
        height = run["body_heave"] - x * np.sin(run["body_pitch"]) + y * np.sin(roll) * np.cos(run["body_pitch"])
        d = height - run[f"wheel_displacement_{corner}"]
        e = run[f"wheel_displacement_{corner}"]  # the road is flat at 0
        energy = energy + parameters[f"unsprung_mass_{corner}"] * run[f"wheel_velocity_{corner}"] ** 2 / 2
        energy = energy + parameters[f"spring_stiffness_{corner}"] * (d**2 / 2 + zeta * d**4 / 4)
        energy = energy + parameters[f"tyre_stiffness_{corner}"] * (e**2 / 2 + zeta_t * e**4 / 4)
    return energy


def test_the_undamped_exact_car_conserves_energy(vehicle):
    """From 0.3 rad of pitch and roll, no damping, no road: T + V constant to the integrator's tolerance."""
    model = build_full_car(vehicle, kinematics="exact")
    parameters = full_car_parameters(vehicle, kinematics="exact")
    for corner in CORNERS:
        parameters[f"damping_coefficient_{corner}"] = 0.0
        parameters[f"tyre_damping_coefficient_{corner}"] = 0.0
    times = np.linspace(0.0, 3.0, 3001)
    run = _free_run(model, parameters, 0.3, times, reltol=1e-12, abstol=1e-14)
    assert np.max(np.abs(run["body_roll"])) > 0.25 and np.max(np.abs(run["body_pitch_rate"])) > 1.0  # large motion
    energy = _energy(model, parameters, run)
    drift = float(np.max(np.abs(energy - energy[0])) / energy[0])
    wrong = _energy(model, parameters, run, inertia="pitch")
    wrong_drift = float(np.max(np.abs(wrong - wrong[0])) / wrong[0])
    print(f"\nenergy drift over 3 s: {drift:.1e} of {energy[0]:.4g} J; with J_y for J(phi) in T: {wrong_drift:.1e}")
    # CVODES at reltol 1e-12 over ~4 periods: measured 6.2e-10; the test tells a wrong T apart (6.6e-3)
    assert drift < 1e-8
    assert wrong_drift > 1e3 * drift


@pytest.mark.parametrize("suspension", ["passive", "gensys"])
def test_the_linearisation_at_rest_is_the_same(vehicle, suspension):
    designs = {} if suspension == "passive" else {"front": GENSYS_DESIGN, "rear": GENSYS_DESIGN}
    results = {}
    for kinematics in ("small_angle", "exact"):
        model = build_full_car(vehicle, front=suspension, rear=suspension, kinematics=kinematics)
        parameters = full_car_parameters(vehicle, front=suspension, rear=suspension, designs=designs,
                                         kinematics=kinematics)
        a, b = linearise_full_car(model, parameters)
        jump = ca.Function("jump", [model.x, model.jump_size, model.p], [model.x_after_jump])
        kicked = np.array(jump(np.arange(model.n_states) * 1e-3, [0.01, -0.02, 0.03, 0.0],
                               model.parameter_vector(parameters))).ravel()
        modes = [m["frequency_hz"] for m in full_car_modes(model, parameters)]
        results[kinematics] = (a, b, kicked, modes)
    # the same expressions at rest (the angles' higher terms and the forces' products vanish there):
    # measured equal to the last bit
    for small, exact in zip(results["small_angle"], results["exact"]):
        np.testing.assert_allclose(exact, small, rtol=1e-14, atol=0)


# -- the refusal ------------------------------------------------------------------------------


def _variant(tmp_path: Path, *changes: tuple[str, str]) -> Path:
    text = PROBLEM_FILE.read_text()
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "variant.toml"
    path.write_text(text)
    return path


SMALL = ('kinematics = "exact"', 'kinematics = "small_angle"')
SHORT = ("horizon = 4.0", "horizon = 1.5")


def test_a_rolling_small_angle_problem_is_refused(tmp_path):
    problem = load_full_car_problem(_variant(tmp_path, SMALL, SHORT))
    assert problem.kinematics == "small_angle"
    limit = (6 * 5e-4 / (1.51 / 2)) ** (1 / 3)  # roll alone whose error |y| phi^3 / 6 is max_gap
    assert angle_limits({"front_axle_distance": 1.011, "rear_axle_distance": 1.803, "track_width": 1.51},
                        5e-4)["roll"] == pytest.approx(limit, rel=1e-12)
    with pytest.raises(ProblemError) as error:
        check_small_angles(problem)
    message = str(error.value)
    print(f"\n{message}")
    assert "variant.toml" in message and "road 'square'" in message
    rolled = re.search(r"rolls to ([0-9.]+) rad", message)
    assert rolled and 0.19 < float(rolled.group(1)) < 0.21  # the passive car's 0.20 rad on the square road
    assert f"roll {limit:.3g} rad" in message and "validation.max_gap = 0.5 mm" in message
    assert 'kinematics = "exact"' in message


def test_the_pipeline_refuses_it_with_exit_2(tmp_path):
    from airspring.car.pipeline import run_full_car_problem

    lines = []
    code = run_full_car_problem(_variant(tmp_path, SMALL, SHORT), tmp_path / "out", quiet=True, printer=lines.append)
    assert code == EXIT_BAD_INPUT and len(lines) == 1 and "road 'square'" in lines[0]
    assert not (tmp_path / "out").exists()


def test_the_same_problem_is_accepted_with_exact_kinematics(tmp_path):
    problem = load_full_car_problem(_variant(tmp_path, SHORT))
    assert problem.kinematics == "exact" and check_small_angles(problem) == {}


def test_equal_tracks_are_accepted_with_small_angles(tmp_path):
    problem = load_full_car_problem(_variant(tmp_path, SMALL, SHORT, ('right = "phase"', 'right = "equal"')))
    angles = check_small_angles(problem)
    assert set(angles) == {"sine", "square", "sawtooth"}
    assert all(roll < 1e-12 for _, roll in angles.values())  # no roll on equal tracks (rounding: measured ~1e-17)
    # accepted: the pitch (measured 0.026 to 0.056 rad) is inside the small-angle range of 0.118 rad
    assert all(0.01 < pitch < 0.118 for pitch, _ in angles.values())


def test_the_air_car_is_held_to_the_same_range(tmp_path):
    problem = load_full_car_problem(_variant(tmp_path, SMALL, SHORT))
    assert small_angle_reason(problem, "the identified air car", "square", 0.02, 0.1) is None
    reason = small_angle_reason(problem, "the identified air car", "square", 0.02, 0.2)
    assert reason and "the identified air car on road 'square'" in reason and "rolls to 0.2 rad" in reason


def test_a_bad_kinematics_key_is_refused(tmp_path):
    with pytest.raises(ProblemError) as error:
        load_full_car_problem(_variant(tmp_path, ('kinematics = "exact"', 'kinematics = "large"')))
    message = str(error.value)
    for part in ("variant.toml", "kinematics", "small_angle", "exact", "large"):
        assert part in message, (part, message)

"""The car as a StateSpace (airspring/control/linear.py) against finite differences and closed forms."""

import math

import numpy as np
import pytest
from reference import FRONT_LEFT_QUARTER
from test_controlled_spring import PARAMETERS

from airspring.control.held import simulate_held
from airspring.control.linear import bode_plot, state_space, transmissibility_data
from airspring.physics.linear import linearise
from airspring.physics.quarter_car import build_passive_quarter_car, build_quarter_car
from airspring.physics.springs import element

pytest.importorskip("control")


def test_a_and_b_agree_with_finite_differences_of_the_rhs_and_of_cvodes_runs():
    model = build_quarter_car(element("controlled"), smoothing="smooth")
    a, b = linearise(model, PARAMETERS)
    p = model.parameter_vector(PARAMETERS)
    x0, u0 = model.initial_state(), np.zeros(3)
    h = 1e-7
    f = lambda x, u: np.array(model.rhs(x, u, p)).ravel()  # noqa: E731
    a_fd = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(7)])
    b_fd = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(3)])
    # central differences: error ~ h^2 f''' and rounding ~ 1e-16 |f| / h; 1e-6 of the largest entry
    assert np.allclose(a, a_fd, atol=1e-6 * np.abs(a).max(), rtol=1e-6)
    assert np.allclose(b, b_fd, atol=1e-6 * np.abs(b).max(), rtol=1e-6)
    # CVODES: a short run (tau = 1 ms) from rest with a small input: (x(tau) - x0) / tau = B u + O(tau)
    tau, size = 1e-3, 1e-4
    for column, name in ((2, "valve_command"), (0, "road_displacement")):
        # central in the input: at the shut valve the gain is one-sided (fill, vent), B has their mean
        ends = [simulate_held(model, PARAMETERS, [0.0, tau], inputs={name: sign * size}) for sign in (1, -1)]
        rate = np.array([ends[0][n][-1] - ends[1][n][-1] for n in model.states]) / (2 * tau * size)
        first = b[:, column] + tau / 2 * a @ b[:, column]  # the run to second order in tau
        print(f"{name}: CVODES rate against B (+ tau A B / 2): largest gap {np.abs(rate - first).max():.2e} of "
              f"{np.abs(b[:, column]).max():.2e}")
        assert np.allclose(rate, first, atol=2e-2 * np.abs(b[:, column]).max())  # O(tau^2 A^2 B) left: ~1 %


def test_the_passive_cars_transmissibility_is_1_at_rest_and_peaks_at_the_body_mode():
    model = build_passive_quarter_car()
    frequencies = np.linspace(0.0, 3.0, 3001)
    data = transmissibility_data(model, FRONT_LEFT_QUARTER, frequencies)
    magnitude = np.abs(data["body_displacement"])
    assert magnitude[0] == pytest.approx(1.0, abs=1e-12)
    body_mode = math.sqrt(FRONT_LEFT_QUARTER["spring_stiffness"] / FRONT_LEFT_QUARTER["sprung_mass"]) / (2 * math.pi)
    peak = frequencies[np.argmax(magnitude)]
    print(f"passive peak {peak:.3f} Hz, closed-form body mode {body_mode:.3f} Hz, |T| {magnitude.max():.3f}")
    # the tyre in series (-5 %) and the damping (zeta 0.24) move the peak below sqrt(k_s/m_s): 10 %
    assert peak == pytest.approx(body_mode, rel=0.10)
    acceleration = np.abs(data["body_acceleration"])
    assert np.allclose(acceleration[1:], (2 * math.pi * frequencies[1:]) ** 2 * magnitude[1:], rtol=1e-9)


def test_the_state_space_is_named_and_the_air_car_has_its_valve_input(tmp_path):
    system = state_space(build_quarter_car(element("controlled")), PARAMETERS)
    assert system.input_labels == ["road_rate", "valve_command"]
    assert system.output_labels == ["body_acceleration", "suspension_deflection", "tyre_force", "body_displacement"]
    assert system.B[system.state_labels.index("valve_air_mass_ratio"), 1] > 0
    air = transmissibility_data(build_quarter_car(element("controlled")), PARAMETERS, np.linspace(0, 5, 501))
    assert abs(air["body_displacement"][0]) == pytest.approx(1.0, abs=1e-9)
    figure = bode_plot({"air": air}, tmp_path / "bode.png")
    assert (tmp_path / "bode.png").stat().st_size > 1000 and len(figure.axes) == 4

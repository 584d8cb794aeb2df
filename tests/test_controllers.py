"""The controllers (airspring/control/controllers.py) and their closed loop (closed_loop.py) on
independent numbers: SciPy's Riccati solution, a frequency grid, airspring.simulate, closed forms."""

import math

import numpy as np
import pytest
import scipy.linalg
from test_controlled_spring import PARAMETERS

from airspring.analysis.simulation import simulate
from airspring.control.closed_loop import ride_metrics_of, simulate_closed_loop
from airspring.control.controllers import (
    RELATIVE_STATES,
    LinearController,
    RideWeights,
    design_plant,
    hinfinity,
    lqr,
    skyhook,
    weighted_plant,
)
from airspring.errors import ParameterError
from airspring.physics.quarter_car import build_quarter_car
from airspring.physics.springs import element
from airspring.roads import ISO8608Road, Sine

control = pytest.importorskip("control")

MODEL = build_quarter_car(element("controlled"))
PLANT = design_plant(MODEL, PARAMETERS)


def test_the_lqr_gain_is_scipys_riccati_solution():
    weights = RideWeights()
    _, gain = lqr(PLANT, weights)
    w = weighted_plant(PLANT, weights)
    cz, dz = w["cz"], w["dz_valve"][:, None]
    a, b = w["a"], w["b_valve"][:, None]
    q, r, n = cz.T @ cz, dz.T @ dz, cz.T @ dz
    riccati = scipy.linalg.solve_continuous_are(a, b, q, r, s=n)
    expected = np.linalg.solve(r, b.T @ riccati + n.T)
    residual = a.T @ riccati + riccati @ a - (riccati @ b + n) @ expected + q
    print(f"gain {gain.ravel()[:3]} ..., SciPy {expected.ravel()[:3]} ...; Riccati residual "
          f"{np.abs(residual).max():.1e} of |Q| {np.abs(q).max():.1e}")
    # two Riccati solvers (slycot's/control's and SciPy's Schur method): they agree to ~1e-8 of the gain
    assert np.allclose(gain, expected, rtol=1e-6, atol=1e-8 * np.abs(expected).max())
    closed = a - b @ gain
    assert np.linalg.eigvals(closed).real.max() < 0  # the loop is stable
    with pytest.raises(ParameterError, match="RideWeights.travel must be a finite number > 0; got -1"):
        RideWeights(travel=-1)


def test_the_hinfinity_norm_is_the_peak_of_the_closed_loops_frequency_response():
    pytest.importorskip("slycot")
    controller, gamma, generalized = hinfinity(PLANT)  # gamma: the norm by control.linfnorm (ab13dd)
    # the loop closed by hand, u = K y (hinfsyn's convention, as the closed loop of closed_loop.py):
    # P: x' = A x + B1 w + B2 u, z = C1 x + D11 w + D12 u, y = C2 x + D21 w; K: xc' = Ak xc + Bk y, u = Ck xc + Dk y
    ny = len(controller.measurements)
    pa, pb, pc, pd = (np.asarray(m, dtype=float) for m in (generalized.A, generalized.B, generalized.C, generalized.D))
    b1, b2, c1, c2 = pb[:, :-1], pb[:, -1:], pc[:-ny], pc[-ny:]
    d11, d12, d21 = pd[:-ny, :-1], pd[:-ny, -1:], pd[-ny:, :-1]
    assert np.all(pd[-ny:, -1] == 0)  # no D22
    ak, bk, ck, dk = controller.a, controller.b, controller.c, controller.d
    a = np.block([[pa + b2 @ dk @ c2, b2 @ ck], [bk @ c2, ak]])
    b = np.vstack([b1 + b2 @ dk @ d21, bk @ d21])
    c = np.hstack([c1 + d12 @ dk @ c2, d12 @ ck])
    d = d11 + d12 @ dk @ d21
    assert np.linalg.eigvals(a).real.max() < 0
    # a fine grid: 20000 points from 0.001 to 1000 rad/s, and around every lightly damped pole
    poles = np.linalg.eigvals(a)
    frequencies = np.concatenate([np.logspace(-3, 3, 20000),
                                  *[abs(p.imag) + abs(p.real) * np.linspace(-3, 3, 601) for p in poles if p.imag > 0]])
    frequencies = np.sort(frequencies[frequencies >= 0])
    identity = np.eye(a.shape[0])
    peak = max(np.linalg.svd(c @ np.linalg.solve(1j * w * identity - a, b) + d, compute_uv=False)[0]
               for w in frequencies)
    print(f"H-infinity norm (ab13dd) {gamma:.6f}, grid peak {peak:.6f} ({frequencies.size} frequencies)")
    # a grid peak is below the true peak (ab13dd's tolerance 1e-10 relative), and with the points
    # around every pole within 1e-3 of it
    assert peak <= gamma * (1 + 1e-6)
    assert peak == pytest.approx(gamma, rel=1e-3)


def test_the_closed_loop_with_zero_gain_is_the_valve_shut_air_car():
    road = Sine(amplitude=0.1, frequency=1.0)
    grid = np.linspace(0.0, 3.0, 3001)
    zero = LinearController.static("zero", ("body_velocity",), [0.0])
    loop = simulate_closed_loop(MODEL, PARAMETERS, road, zero, grid)
    shut = simulate(build_quarter_car(element("polytropic")), PARAMETERS, road, times=grid)
    # both by CVODES at reltol 1e-10, abstol 1e-12, different codes (the closed loop's ODE against
    # the road-driven simulator of the polytropic car): the same trajectory to 1e-7 of each state's range
    for name in (*MODEL.states[:6], "body_acceleration", "tyre_force"):
        gap, size = np.abs(loop[name] - shut[name]).max(), np.abs(shut[name]).max()
        assert gap <= 1e-7 * size, f"{name}: {gap:.2e} of {size:.2e}"
    assert np.all(loop["valve_command"] == 0) and np.all(loop["valve_air_mass_ratio"] == 0)


def test_a_controller_moves_the_valve_and_the_air_mass_follows_the_flow():
    road = ISO8608Road(road_class="C", speed=20.0, seed=2026, max_wavenumber=0.5)
    grid = np.linspace(0.0, 2.0, 2001)
    run = simulate_closed_loop(MODEL, PARAMETERS, road, skyhook(PLANT), grid)
    assert np.abs(run["valve_command"]).max() <= 1.0 and np.abs(run["valve_command"]).max() > 0.5
    # nu' = q / m_b0: the valve air against the integral of the valve flow (trapezoidal, 1 ms)
    volume = math.pi / 4 * PARAMETERS["bag_diameter"] ** 2 * PARAMETERS["bag_height"]
    density = PARAMETERS["initial_pressure"] / (287.05 * 293.15)
    flow = run["valve_mass_flow"]
    integral = np.concatenate([[0.0], np.cumsum((flow[1:] + flow[:-1]) / 2 * np.diff(grid))])
    assert np.allclose(run["valve_air_mass_ratio"] * density * volume, integral,
                       atol=2e-3 * np.abs(integral).max() + 1e-9)


def test_the_metrics_of_known_signals():
    time = np.linspace(0.0, 10.0, 100001)[:-1]  # ten whole periods of 1 Hz, uniform
    travel = 0.02 * np.sin(2 * math.pi * time)
    tyre = 500.0 * np.cos(2 * math.pi * 3 * time)
    flow = 0.01 * np.sin(2 * math.pi * time)
    acceleration = 2.0 * np.sin(2 * math.pi * 8 * time)  # W_k at 8 Hz: |W_k| from the standard's form
    from airspring.ride import weighting_magnitude

    metrics = ride_metrics_of(time, acceleration, travel, tyre, 4000.0, flow)
    assert metrics["rms_suspension_travel"] == pytest.approx(0.02 / math.sqrt(2), rel=1e-9)
    assert metrics["peak_suspension_travel"] == pytest.approx(0.02, rel=1e-6)
    assert metrics["rms_dynamic_tyre_load_ratio"] == pytest.approx(500.0 / 4000.0 / math.sqrt(2), rel=1e-9)
    # int max(q, 0) dt over ten periods: 10 * 0.01 / pi; the trapezoid's error ~ (dt)^2: 1e-6
    assert metrics["air_mass_used"] == pytest.approx(10 * 0.01 / math.pi, rel=1e-6)
    assert metrics["air_mass_vented"] == pytest.approx(10 * 0.01 / math.pi, rel=1e-6)
    assert metrics["peak_valve_flow"] == pytest.approx(0.01, rel=1e-6)
    expected = 2.0 / math.sqrt(2) * float(weighting_magnitude(8.0, "Wk"))
    assert metrics["weighted_rms_acceleration"] == pytest.approx(expected, rel=1e-3)
    with pytest.raises(ParameterError, match="static_load must be finite and > 0 N; got -1"):
        ride_metrics_of(time, acceleration, travel, tyre, -1.0, flow)


def test_the_skyhook_gain_follows_from_the_valves_force_rate():
    controller = skyhook(PLANT, sky_damping=4000.0, force_bandwidth=10.0)
    nu = RELATIVE_STATES.index("valve_air_mass_ratio")
    # the force loop: d(m_s a_nu nu)/dt = m_s a_nu b u; with u = g (F* - m_s a_nu nu) its pole is -w_f
    a_nu, b_nu = PLANT.c["body_acceleration"][nu], PLANT.b_valve[nu]
    pole = b_nu * controller.d[0, 1]
    assert pole == pytest.approx(-10.0, rel=1e-12)
    assert controller.d[0, 0] / controller.d[0, 1] == pytest.approx(4000.0 / PLANT.sprung_mass / a_nu, rel=1e-12)
    with pytest.raises(ParameterError, match="sky_damping must be finite and > 0; got -1"):
        skyhook(PLANT, sky_damping=-1.0)


def test_the_closed_loop_refuses_a_road_with_jumps_and_a_controller_of_wrong_shape():
    from airspring.roads import Square

    zero = LinearController.static("zero", ("body_velocity",), [0.0])
    with pytest.raises(ParameterError, match="road 'square' jumps within \\[0, 2\\] s"):
        simulate_closed_loop(MODEL, PARAMETERS, Square(amplitude=0.1, frequency=1.0), zero, np.linspace(0, 2, 11))
    with pytest.raises(ParameterError, match="d must have shape \\(1, 2\\); got \\(1, 1\\)"):
        LinearController("bad", ("body_velocity", "valve_air_mass_ratio"), np.zeros((0, 0)), np.zeros((0, 2)),
                         np.zeros((1, 0)), np.zeros((1, 1)))
    with pytest.raises(ParameterError, match="unknown measurements wheel_force"):
        LinearController.static("bad", ("wheel_force",), [1.0])

"""The controlled air spring (airspring/physics/springs/controlled.py) on independent numbers."""

import math

import casadi as ca
import numpy as np
import pytest
from reference import FRONT_LEFT_QUARTER

from airspring.analysis.equivalence_map import ARTICLE_DESIGN
from airspring.control.held import simulate_held
from airspring.errors import ParameterError
from airspring.physics.quarter_car import build_quarter_car
from airspring.physics.springs import element
from airspring.physics.springs.base import default_constants
from airspring.physics.springs.controlled import Controlled, iso6358_mass_flow, valve_mass_flow

VEHICLE = {n: FRONT_LEFT_QUARTER[n] for n in ("sprung_mass", "unsprung_mass", "tyre_stiffness",
                                               "tyre_damping_coefficient", "tyre_spring_nonlinearity",
                                               "tyre_damper_nonlinearity")}
PARAMETERS = {**ARTICLE_DESIGN, **VEHICLE}
C, B = 1e-8, 0.4
P_I = ARTICLE_DESIGN["initial_pressure"]


def _flow(eps):
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    return ca.Function("q", [a, b], [valve_mass_flow(a, b, C, B, default_constants(), eps, P_I)])


@pytest.mark.parametrize("ratio", [0.1, 0.3, 0.4, 0.5, 0.7, 0.9, 0.99])
def test_the_exact_valve_law_is_iso_6358s_closed_form(ratio):
    # written independently: q = C p_up rho_0 (1, or sqrt(1 - ((r - b)/(1 - b))^2)), rho_0 = 1.185, T = T_0
    upstream = 1e6
    subsonic = 1.0 if ratio <= B else math.sqrt(1 - ((ratio - B) / (1 - B)) ** 2)
    expected = C * upstream * 1.185 * subsonic
    exact = float(_flow(None)(upstream, ratio * upstream))
    assert exact == pytest.approx(expected, rel=1e-12)  # the same law rewritten: rounding only
    assert float(_flow(None)(ratio * upstream, upstream)) == pytest.approx(-expected, rel=1e-12)  # reversed flow
    assert iso6358_mass_flow(upstream, ratio * upstream, C, B) == pytest.approx(expected, rel=1e-14)


def test_the_smooth_stand_in_is_within_its_measured_error():
    smooth, exact = _flow(1e-3), _flow(None)
    ratios = np.linspace(0.05, 0.98, 187)
    errors = [abs(float(smooth(1e6, r * 1e6)) / float(exact(1e6, r * 1e6)) - 1) for r in ratios]
    # the choke's smooth minimum: x_c / 2^(1/32) at the choke point, 2.3e-4 of the flow there
    choke = abs(float(smooth(1e6, B * 1e6)) / float(exact(1e6, B * 1e6)) - 1)
    print(f"smooth stand-in: largest relative error {max(errors):.2e} over r in [0.05, 0.98], at the choke {choke:.2e}")
    assert choke < 5e-4
    assert max(errors) < 5e-4
    # the laminar region: |D| < eps p_i = 633 Pa, where the exact law's slope is infinite
    assert float(smooth(P_I + 1.0, P_I)) / float(exact(P_I + 1.0, P_I)) < 0.1


def test_with_the_valve_shut_it_is_the_polytropic_spring_and_keeps_its_air():
    controlled, polytropic = build_quarter_car(element("controlled")), build_quarter_car(element("polytropic"))
    p = controlled.parameter_vector(PARAMETERS)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(scale=[0.05, 0.01, 0.3, 0.5, 0.01, 0.5])
        u = rng.normal(scale=[0.01, 0.1])
        a = np.array(controlled.rhs(np.append(x, 0.0), np.append(u, 0.0), p)).ravel()
        b = np.array(polytropic.rhs(x, u, p)).ravel()
        assert np.allclose(a[:6], b, rtol=1e-14, atol=0) and a[6] == 0.0
    # CVODES on a 30 mm road step held 3 s: bag + reservoir air constant
    times = np.linspace(0.0, 3.0, 301)
    state = controlled.initial_state()
    run = simulate_held(controlled, PARAMETERS, times, state=state, inputs={"road_displacement": 0.03})
    geometry = element("polytropic").geometry(ARTICLE_DESIGN)
    bag = geometry["V_b"] * (1 + run["valve_air_mass_ratio"]) - geometry["A_s"] * run["pipe_air_displacement"]
    reservoir = geometry["V_r"] + geometry["A_s"] * run["pipe_air_displacement"]
    total = bag + reservoir  # air volumes at the static density: mass / rho_i
    assert np.ptp(run["suspension_deflection"]) > 1e-2  # the car moved
    assert np.max(np.abs(total / total[0] - 1)) < 1e-14


def _held_spring(command, duration):
    """The element alone at its rest deflection (d = 0, d' = 0), the valve held, by CVODES."""
    spring = Controlled()
    x = ca.SX.sym("x", 3)
    names = spring.states
    equations = spring.equations(0.0, 0.0, dict(zip(names, ca.vertsplit(x))), ARTICLE_DESIGN, 1e-3,
                                 {"valve_command": command})
    ode = {"x": x, "ode": ca.vertcat(*equations.rates)}
    grid = np.linspace(0.0, duration, 301)
    run = ca.integrator("held", "cvodes", ode, 0.0, grid[1:], {"reltol": 1e-10, "abstol": 1e-12})
    states = np.hstack([np.zeros((3, 1)), np.array(run(x0=np.zeros(3))["xf"])])
    pressure = ca.Function("p", [x], [equations.outputs["bag_pressure"]]).map(grid.size)
    return spring, np.array(pressure(states)).ravel()


@pytest.mark.parametrize(("command", "target"), [(1.0, "supply_pressure"), (-1.0, "atmospheric_pressure")])
def test_the_open_valve_brings_the_bag_to_the_supply_or_the_atmosphere_and_stops(command, target):
    spring, pressures = _held_spring(command, 120.0)
    expected = spring.options.get(target, spring.constants.get(target))
    print(f"u = {command}: bag pressure {pressures[-1]:.1f} Pa after 120 s, expected {expected:.1f} Pa")
    # closed form: the steady state is where the valve's flow stops, p_b = p_s (or p_atm); the laminar
    # stand-in (633 Pa wide) slows the last approach: 0.1 % of the pressure after 120 s
    assert pressures[-1] == pytest.approx(expected, rel=1e-3)
    assert abs(pressures[-1] - pressures[-2]) < 1e-4 * abs(pressures[-1] - P_I)  # it stops there


def test_options_are_checked_naming_key_range_and_value():
    with pytest.raises(ParameterError, match=r"critical_pressure_ratio .*\[0, 1\).*1\.5"):
        Controlled(critical_pressure_ratio=1.5)
    with pytest.raises(ParameterError, match="supply_pressure"):
        Controlled(supply_pressure=-1.0)
    with pytest.raises(ParameterError, match="valve_command"):
        from airspring.physics.rig import build_rig_model
        build_rig_model(Controlled())

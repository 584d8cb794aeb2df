"""The cubic spline through uniform samples (airspring.numerics.uniform_cubic_spline) against
closed forms and CasADi's own interpolating B-spline."""

import math

import casadi as ca
import numpy as np
import pytest

from airspring.numerics import SPLINE_REACH, uniform_cubic_spline


def _on(function, times):
    values = function.map(times.size)(times.reshape(1, -1))
    return [np.array(v).ravel() for v in values]


def test_a_cubic_polynomial_is_reproduced_with_its_derivative():
    """A cubic spline through samples of a cubic is the cubic (the prefilter truncated at
    weights below 1e-16): value and slope to rounding between the knots (measured 5e-15
    and 5e-13)."""
    start, step = -0.3, 0.01
    knots = start + step * np.arange(200)
    cubic = np.polynomial.Polynomial([0.2, -1.0, 0.5, 3.0])
    spline = uniform_cubic_spline("cubic", start, step, cubic(knots))
    inside = np.linspace(knots[SPLINE_REACH], knots[-SPLINE_REACH - 1], 777)  # its domain
    value, slope = _on(spline, inside)
    assert np.max(np.abs(value - cubic(inside))) < 1e-13
    assert np.max(np.abs(slope - cubic.deriv()(inside))) < 1e-11


def test_a_cosine_is_interpolated_like_casadi_interpolant_and_within_the_error_bound():
    """Between the knots a cosine's error stays under the cubic spline's bounds
    ``(5/384) (omega h)^4`` of its amplitude and ``(1/24) omega (omega h)^3`` on the slope
    (measured 4.1e-8 against 2.0e-7, 1.2e-4 against 6.5e-4); at the knots it is the sample
    (9e-15); and away from the ends it is CasADi's interpolating B-spline
    (``casadi.interpolant``, not-a-knot ends) to 1e-13 of the amplitude (measured 2e-14)."""
    omega, step = 2 * math.pi * 10.0, 1e-3
    start = -SPLINE_REACH * step
    knots = start + step * np.arange(2001 + 2 * SPLINE_REACH)
    spline = uniform_cubic_spline("cosine", start, step, np.cos(omega * knots))
    inner = knots[SPLINE_REACH:-SPLINE_REACH]
    fine = np.linspace(inner[0], inner[-1], 40001)
    value, slope = _on(spline, fine)
    bound = 5 / 384 * (omega * step) ** 4
    assert np.max(np.abs(value - np.cos(omega * fine))) < bound
    assert np.max(np.abs(slope + omega * np.sin(omega * fine))) < omega * (omega * step) ** 3 / 24
    assert np.max(np.abs(_on(spline, inner)[0] - np.cos(omega * inner))) < 1e-14
    theirs = ca.interpolant("theirs", "bspline", [inner], np.cos(omega * inner))
    middle = fine[(fine > inner[0] + 0.05) & (fine < inner[-1] - 0.05)]
    assert np.max(np.abs(_on(spline, middle)[0] - np.array(theirs(middle.reshape(1, -1))).ravel())) < 1e-13


def test_too_few_samples_are_refused():
    with pytest.raises(ValueError, match="needs at least 60 samples; got 59"):
        uniform_cubic_spline("short", 0.0, 1.0, np.zeros(59))

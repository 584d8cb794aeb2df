"""Tests of airspring.roads against independent numbers (hand values, closed forms)."""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from numpy.testing import assert_allclose

from airspring.errors import RoadError
from airspring.roads import (
    ISO8608_CLASSES,
    CsvRoad,
    ISO8608Road,
    Jump,
    Road,
    Sawtooth,
    Sine,
    Square,
    road_from_spec,
)

A = 0.1  # article amplitude (m)
TAU_PER_RISE = 1.0 / (2.0 * math.log(3.0))  # tanh time constant per 10-90 % rise time


def evaluate(road: Road, times: np.ndarray, symbol_type: type, piece: int | None = None) -> tuple[np.ndarray, ...]:
    """z, v and dz/dt (ca.jacobian) of road.symbolic on a grid."""
    t = symbol_type.sym("t")
    z, v = road.symbolic(t, piece=piece)
    function = ca.Function("f", [t], [z, v, ca.jacobian(z, t)])
    outputs = function.map(times.size)(times.reshape(1, -1))
    return tuple(np.array(output).ravel() for output in outputs)


def crossing(times: np.ndarray, values: np.ndarray, level: float) -> float:
    """Time of the single crossing of ``level`` by a sampled monotone stretch (linear interpolation)."""
    above = values - level
    index = np.nonzero(np.sign(above[:-1]) != np.sign(above[1:]))[0]
    assert index.size == 1
    i = index[0]
    return float(times[i] + (times[i + 1] - times[i]) * above[i] / (above[i] - above[i + 1]))


def write(tmp_path: Path, text: str, name: str = "road.csv") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------------------
# sine
# ---------------------------------------------------------------------------


def test_sine_known_values() -> None:
    road = Sine()
    assert road.name == "sine" and road.kind == "sine" and not road.exact
    assert_allclose(road.displacement([0.0, 0.25, 0.5, 0.75]), [0.0, A, 0.0, -A], atol=1e-15)
    assert_allclose(road.rate([0.0, 0.25, 0.5]), [2 * math.pi * A, 0.0, -2 * math.pi * A], atol=1e-14)
    shifted = Sine(amplitude=0.2, frequency=2.0, phase=math.pi / 2, offset=0.05)
    assert_allclose(shifted.displacement(0.0), 0.25, rtol=1e-15)  # cos(0) = 1
    assert_allclose(shifted.displacement(0.25), 0.05 - 0.2, rtol=1e-14)  # cos(pi) = -1
    assert road.jumps(0.0, 20.0) == ()
    assert road.pieces(0.0, 20.0) == ((0.0, 20.0, 0),)


def test_scalar_in_gives_0d_array_and_shape_is_kept() -> None:
    road = Square()
    assert np.ndim(road.displacement(0.25)) == 0
    assert road.displacement(np.zeros((3, 4))).shape == (3, 4)
    assert road.rate(np.zeros((2, 5))).shape == (2, 5)


# ---------------------------------------------------------------------------
# exact square
# ---------------------------------------------------------------------------


def test_square_known_values_and_limits() -> None:
    road = Square()
    assert road.exact and road.name == "square"
    assert_allclose(road.displacement([0.0, 0.25, 0.75, 1.0, 1.25]), [A, A, -A, A, A], rtol=0)
    assert_allclose(road.displacement(0.5), -A, rtol=0)  # right-continuous
    assert_allclose(road.displacement(0.5, side="right"), -A, rtol=0)
    assert_allclose(road.displacement(0.5, side="left"), A, rtol=0)
    assert_allclose(road.displacement(1.0, side="left"), -A, rtol=0)
    assert_allclose(road.displacement(0.25, side="left"), A, rtol=0)  # away from jumps sides agree
    assert_allclose(road.rate([0.25, 0.5, 0.75]), 0.0, atol=0)
    assert_allclose(road.rate(0.5, side="left"), 0.0, atol=0)


def test_square_jump_times_recognised_in_floating_point() -> None:
    road = Square(frequency=3.0)
    jump = 1 / 6
    for t in (1 / 6, 0.5 / 3.0, (1 / 3) * 0.5, jump * (1 + 1e-12), jump * (1 - 1e-12)):
        assert_allclose(road.displacement(t, side="left"), A, rtol=0)
        assert_allclose(road.displacement(t, side="right"), -A, rtol=0)
    # 0.1 * 5 = 0.5 to the ulp for the 1 Hz road; 1e-6 s off is not a jump time
    assert road is not None
    unit = Square()
    assert_allclose(unit.displacement(0.1 * 5, side="left"), A, rtol=0)
    assert_allclose(unit.displacement(0.5 - 1e-6, side="right"), A, rtol=0)
    assert_allclose(unit.displacement(0.5 + 1e-6, side="left"), -A, rtol=0)


def test_square_jumps_over_article_run() -> None:
    jumps = Square().jumps(0.0, 20.0)
    assert len(jumps) == 39  # at 0.5, 1.0, ..., 19.5; none at 0 or 20
    assert all(isinstance(jump, Jump) for jump in jumps)
    assert_allclose([jump.time for jump in jumps], 0.5 * np.arange(1, 40), rtol=1e-15)
    sizes = np.array([jump.size for jump in jumps])
    assert_allclose(sizes[0::2], -2 * A, rtol=1e-15)  # falling at 0.5, 1.5, ...
    assert_allclose(sizes[1::2], 2 * A, rtol=1e-15)  # rising at 1.0, 2.0, ...


def test_jump_sizes_match_the_limits() -> None:
    for road in (Square(frequency=1.7, phase=0.3, offset=0.02), Sawtooth(amplitude=0.05, frequency=2.3, phase=-1.0)):
        for jump in road.jumps(0.0, 5.0):
            left = road.displacement(jump.time, side="left")
            right = road.displacement(jump.time, side="right")
            assert_allclose(jump.size, right - left, rtol=1e-12)


def test_square_with_phase() -> None:
    road = Square(phase=math.pi / 2)  # sign(cos(2 pi t))
    assert_allclose(road.displacement([0.0, 0.2, 0.3, 0.8]), [A, A, -A, A], rtol=0)
    jumps = road.jumps(0.0, 2.0)
    assert_allclose([jump.time for jump in jumps], [0.25, 0.75, 1.25, 1.75], rtol=1e-14)
    assert_allclose([jump.size for jump in jumps], [-2 * A, 2 * A, -2 * A, 2 * A], rtol=1e-14)


def test_jump_at_interval_start_and_end_is_not_listed() -> None:
    road = Square()
    # t_start = 0.5 and t_end = 2.0 are jump times: neither is listed
    assert [jump.time for jump in road.jumps(0.5, 2.0)] == [1.0, 1.5]
    # within the tolerance band of the ends too
    assert [jump.time for jump in road.jumps(0.5 + 1e-12, 2.0 - 1e-12)] == [1.0, 1.5]
    assert [jump.time for jump in road.jumps(0.5 - 1e-6, 2.0 + 1e-6)] == [0.5, 1.0, 1.5, 2.0]
    assert road.jumps(0.1, 0.4) == ()


def test_jump_at_zero_is_never_listed() -> None:
    road = Sawtooth(phase=math.pi)  # s = t + 1/2: a drop at t = 0 and at t = 1
    assert_allclose(road.displacement(0.0), -A, rtol=1e-15)  # right limit at t = 0
    jumps = road.jumps(0.0, 1.5)
    assert len(jumps) == 1
    assert_allclose(jumps[0].time, 1.0, rtol=1e-15)
    assert_allclose(jumps[0].size, -2 * A, rtol=1e-15)


# ---------------------------------------------------------------------------
# exact sawtooth
# ---------------------------------------------------------------------------


def test_sawtooth_known_values_and_limits() -> None:
    road = Sawtooth()
    assert road.exact and road.name == "sawtooth"
    assert_allclose(road.displacement([0.0, 0.25, 0.75, 1.0, 1.25]), [0.0, 0.05, -0.05, 0.0, 0.05], atol=1e-15)
    assert_allclose(road.displacement(0.5, side="left"), 0.1, rtol=1e-15)
    assert_allclose(road.displacement(0.5, side="right"), -0.1, rtol=1e-15)
    assert_allclose(road.displacement(0.5), -0.1, rtol=1e-15)
    assert_allclose(road.rate([0.1, 0.5, 0.9]), 2 * A * 1.0, rtol=1e-15)
    assert_allclose(road.rate(0.5, side="left"), 2 * A, rtol=1e-15)
    offset = Sawtooth(amplitude=0.2, frequency=2.0, offset=1.0)
    assert_allclose(offset.displacement(0.125), 1.0 + 0.2 * 2 * 0.25, rtol=1e-15)


def test_sawtooth_jumps_over_article_run() -> None:
    jumps = Sawtooth().jumps(0.0, 20.0)
    assert len(jumps) == 20  # at 0.5, 1.5, ..., 19.5
    assert_allclose([jump.time for jump in jumps], np.arange(20) + 0.5, rtol=1e-15)
    assert_allclose([jump.size for jump in jumps], -2 * A, rtol=1e-15)


# ---------------------------------------------------------------------------
# pieces
# ---------------------------------------------------------------------------

ROADS_FOR_PIECES = [
    Sine(),
    Square(),
    Square(frequency=1.3, phase=0.7),
    Sawtooth(),
    Sawtooth(frequency=0.8, phase=-2.0),
    Square(rise_time=0.01),
    Sawtooth(rise_time=0.01),
    ISO8608Road(n_waves=20),
]


@pytest.mark.parametrize("road", ROADS_FOR_PIECES, ids=lambda road: repr(road)[:40])
@pytest.mark.parametrize("interval", [(0.0, 20.0), (0.5, 3.0), (0.2, 0.3), (1.0 / 3.0, 7.77)])
def test_pieces_cover_the_interval(road: Road, interval: tuple[float, float]) -> None:
    t_start, t_end = interval
    pieces = road.pieces(t_start, t_end)
    jumps = road.jumps(t_start, t_end)
    assert len(pieces) == len(jumps) + 1
    assert pieces[0][0] == t_start and pieces[-1][1] == t_end
    for (_, b, index), (a, _, next_index) in zip(pieces[:-1], pieces[1:]):
        assert b == a  # contiguous, same float
        assert next_index == index + 1
    assert [piece[1] for piece in pieces[:-1]] == [jump.time for jump in jumps]
    assert all(a < b for a, b, _ in pieces)
    if not road.exact:
        assert jumps == () and pieces == ((t_start, t_end, 0),)


def test_square_and_sawtooth_piece_indices() -> None:
    assert Square().pieces(0.0, 2.0) == ((0.0, 0.5, 0), (0.5, 1.0, 1), (1.0, 1.5, 2), (1.5, 2.0, 3))
    assert Sawtooth().pieces(0.0, 2.0) == ((0.0, 0.5, 0), (0.5, 1.5, 1), (1.5, 2.0, 2))
    assert Square().pieces(0.5, 1.2) == ((0.5, 1.0, 1), (1.0, 1.2, 2))  # absolute index


@pytest.mark.parametrize("symbol_type", [ca.SX, ca.MX])
def test_piece_expressions_extend_past_the_piece(symbol_type: type) -> None:
    square, sawtooth = Square(), Sawtooth()
    times = np.array([0.4, 0.5, 0.6, 0.9])
    z, v, dzdt = evaluate(square, times, symbol_type, piece=0)
    assert_allclose(z, A, rtol=1e-15)  # the plateau of piece 0, extended
    assert_allclose(v, 0.0, atol=0)
    z, v, dzdt = evaluate(square, times, symbol_type, piece=1)
    assert_allclose(z, -A, rtol=1e-15)
    z, v, dzdt = evaluate(sawtooth, times, symbol_type, piece=0)
    assert_allclose(z, 0.2 * times, rtol=1e-14)  # the ramp 2 A f t, extended past 0.5
    assert_allclose(v, 0.2, rtol=1e-15)
    assert_allclose(dzdt, 0.2, rtol=1e-14)
    z, v, dzdt = evaluate(sawtooth, times, symbol_type, piece=1)
    assert_allclose(z, 0.2 * (times - 1.0), rtol=1e-14)


@pytest.mark.parametrize("road", [Square(), Square(frequency=2.5, phase=1.0, offset=0.1), Sawtooth(phase=0.4)])
def test_piece_expressions_match_numeric_road_on_their_piece(road: Road) -> None:
    for t_a, t_b, index in road.pieces(0.0, 3.0):
        times = np.linspace(t_a, t_b, 9)
        z, v, dzdt = evaluate(road, times, ca.SX, piece=index)
        assert_allclose(z[1:], road.displacement(times[1:], side="left"), rtol=1e-12, atol=1e-15)
        assert_allclose(z[:-1], road.displacement(times[:-1], side="right"), rtol=1e-12, atol=1e-15)
        assert_allclose(v, road.rate(times[4]), rtol=1e-12, atol=1e-15)
        assert_allclose(dzdt, v, rtol=1e-12, atol=1e-15)


# ---------------------------------------------------------------------------
# symbolic versus numeric, every kind
# ---------------------------------------------------------------------------


def csv_road() -> CsvRoad:
    times = np.linspace(0.0, 3.0, 31)
    return CsvRoad(times, 0.05 * np.sin(3.0 * times) + 0.01 * times, name="sampled")


SYMBOLIC_ROADS = [
    Sine(amplitude=0.07, frequency=1.3, phase=0.2, offset=0.01),
    Square(),
    Square(frequency=1.7, phase=0.3, offset=-0.02),
    Sawtooth(),
    Sawtooth(frequency=0.9, phase=2.0),
    Square(rise_time=0.01),
    Square(rise_time=0.2, frequency=1.2),
    Sawtooth(rise_time=0.01),
    Sawtooth(rise_time=0.1, phase=1.0),
    ISO8608Road(n_waves=50, seed=3),
    csv_road(),
]


@pytest.mark.parametrize("symbol_type", [ca.SX, ca.MX])
@pytest.mark.parametrize("road", SYMBOLIC_ROADS, ids=lambda road: f"{road.kind}-{id(road) % 1000}")
def test_symbolic_global_matches_numeric(road: Road, symbol_type: type) -> None:
    # a grid that avoids the jump times of the exact roads (0.0137 s steps from 0.0011)
    times = 0.0011 + 0.0137 * np.arange(210)
    z, v, dzdt = evaluate(road, times, symbol_type)
    scale = max(float(np.max(np.abs(road.displacement(times)))), 1e-3)
    assert_allclose(z, road.displacement(times), rtol=0, atol=1e-13 * scale)
    assert_allclose(v, road.rate(times), rtol=1e-11, atol=1e-12 * scale)
    assert_allclose(dzdt, v, rtol=1e-11, atol=1e-12 * scale)


def test_symbolic_works_on_expressions_and_returns_the_symbol_type() -> None:
    t = ca.MX.sym("t")
    for road in (Sine(), Square(), ISO8608Road(n_waves=5), csv_road()):
        z, v = road.symbolic(2.0 * t + 0.1)
        assert isinstance(z, ca.MX) and isinstance(v, ca.MX)
        value = float(ca.Function("f", [t], [z])(0.3))
        assert_allclose(value, float(road.displacement(0.7)), rtol=1e-13, atol=1e-15)
    s = ca.SX.sym("s")
    z, v = Square().symbolic(s, piece=2)
    assert isinstance(z, ca.SX) and isinstance(v, ca.SX)


# ---------------------------------------------------------------------------
# smoothed square and sawtooth
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("rise_time", [0.01, 0.05])
def test_smoothed_square_rise_time(rise_time: float) -> None:
    road = Square(rise_time=rise_time)
    assert not road.exact and road.jumps(0.0, 20.0) == () and road.pieces(0.0, 20.0) == ((0.0, 20.0, 0),)
    times = np.linspace(1.0 - rise_time, 1.0 + rise_time, 200_001)  # the rising edge at t = 1
    z = road.displacement(times)
    low, high = -A + 0.1 * 2 * A, -A + 0.9 * 2 * A
    measured = crossing(times, z, high) - crossing(times, z, low)
    assert_allclose(measured, rise_time, rtol=1e-6)
    assert_allclose(road.displacement([0.5, 1.0]), 0.0, atol=1e-15)  # mid-step at each edge


@pytest.mark.parametrize("rise_time", [0.01, 0.05])
def test_smoothed_sawtooth_rise_time(rise_time: float) -> None:
    road = Sawtooth(rise_time=rise_time)
    times = np.linspace(0.5 - rise_time, 0.5 + rise_time, 200_001)  # the drop at t = 0.5
    step = road.displacement(times) - 2 * A * times  # remove the ramp of piece 0 (unchanged by smoothing)
    measured = crossing(times, step, -0.9 * 2 * A) - crossing(times, step, -0.1 * 2 * A)
    assert_allclose(measured, rise_time, rtol=1e-6)
    assert_allclose(road.displacement(0.5), 0.0, atol=1e-15)  # mid-drop between +A and -A
    assert_allclose(road.displacement(0.0), 0.0, atol=1e-15)


@pytest.mark.parametrize("exact, smooth", [(Square(), Square), (Sawtooth(phase=0.5, frequency=1.5), Sawtooth)])
def test_smoothed_road_converges_to_exact_away_from_edges(exact: Road, smooth: type) -> None:
    edges = np.array([jump.time for jump in exact.jumps(0.0, 5.0)])  # edges at t <= 0 stay sharp
    times = np.linspace(0.0, 4.0, 4001)
    distances = np.abs(times[:, None] - edges[None, :])
    far = np.min(distances, axis=1) >= 0.05
    errors = []
    for rise_time in (0.04, 0.02, 0.01):
        road = smooth(amplitude=exact.amplitude, frequency=exact.frequency, phase=exact.phase, rise_time=rise_time)
        tau = rise_time * TAU_PER_RISE
        error = np.abs(road.displacement(times[far]) - exact.displacement(times[far]))
        # each edge's tanh tail is |D| e / (1 + e) < 2 A e with e = exp(-2 |t - t_j| / tau)
        bound = np.sum(2 * A * np.exp(-2 * distances[far] / tau), axis=1)
        assert np.all(error <= bound * (1 + 1e-9) + 1e-17)
        errors.append(np.max(error))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-9


@pytest.mark.parametrize("road", [Square(rise_time=0.05), Sawtooth(rise_time=0.03, phase=0.2)])
def test_smoothed_rate_is_the_derivative(road: Road) -> None:
    times = np.linspace(0.3, 1.7, 701)
    step = 1e-6
    central = (road.displacement(times + step) - road.displacement(times - step)) / (2 * step)
    assert_allclose(road.rate(times), central, rtol=1e-6, atol=1e-6)


def test_smoothed_road_ignores_side() -> None:
    road = Square(rise_time=0.01)
    assert_allclose(road.displacement(0.5, side="left"), road.displacement(0.5, side="right"), atol=0)


def test_zero_rise_time_is_exact() -> None:
    road = Square(rise_time=0)
    assert road.exact
    assert len(road.jumps(0.0, 20.0)) == 39


# ---------------------------------------------------------------------------
# ISO 8608
# ---------------------------------------------------------------------------


def closed_form_variance(road_class: str, n1: float, n2: float) -> float:
    g0 = {"A": 16, "B": 64, "C": 256, "D": 1024, "E": 4096, "F": 16384, "G": 65536, "H": 262144}[road_class] * 1e-6
    return g0 * 0.1**2 * (1.0 / n1 - 1.0 / n2)


@pytest.mark.parametrize("road_class", list("ABCDEFGH"))
@pytest.mark.parametrize("spacing", ["log", "linear"])
def test_iso_variance_equals_closed_form(road_class: str, spacing: str) -> None:
    road = ISO8608Road(road_class=road_class, spacing=spacing, n_waves=137)
    assert_allclose(road.variance, closed_form_variance(road_class, 0.011, 2.83), rtol=1e-12)
    assert_allclose(0.5 * np.sum(road.amplitudes**2), road.variance, rtol=1e-14)


def test_iso_class_c_rms_is_15_2_mm() -> None:
    road = ISO8608Road()
    assert road.name == "iso8608" and road.kind == "iso8608" and not road.exact
    assert round(road.rms * 1000, 1) == 15.2
    assert_allclose(road.rms, 0.015226, rtol=5e-5)  # sqrt(256e-6 0.01 (1/0.011 - 1/2.83))
    assert ISO8608_CLASSES["C"] == 256e-6


def test_iso_single_wave_and_frequencies() -> None:
    road = ISO8608Road(n_waves=1, min_wavenumber=0.05, max_wavenumber=0.2, speed=10.0)
    assert_allclose(road.amplitudes, [math.sqrt(2 * 256e-6 * 0.01 * (1 / 0.05 - 1 / 0.2))], rtol=1e-14)
    assert_allclose(road.wavenumbers, [0.1], rtol=1e-14)  # geometric mean of 0.05 and 0.2
    assert_allclose(road.temporal_frequencies, [1.0], rtol=1e-14)  # 0.1 cycle/m at 10 m/s
    linear = ISO8608Road(n_waves=2, spacing="linear", min_wavenumber=0.1, max_wavenumber=0.3, speed=20.0)
    assert_allclose(linear.wavenumbers, [0.15, 0.25], rtol=1e-14)
    assert_allclose(linear.temporal_frequencies, [3.0, 5.0], rtol=1e-14)
    assert_allclose(road.displacement_psd(0.2), 256e-6 / 4, rtol=1e-14)


def test_iso_displacement_is_the_cosine_sum() -> None:
    road = ISO8608Road(n_waves=7, seed=11)
    t = np.linspace(0.0, 5.0, 57)
    expected = sum(
        a * np.cos(2 * math.pi * f * t + phi)
        for a, f, phi in zip(road.amplitudes, road.temporal_frequencies, road.phases)
    )
    rate = sum(
        -a * 2 * math.pi * f * np.sin(2 * math.pi * f * t + phi)
        for a, f, phi in zip(road.amplitudes, road.temporal_frequencies, road.phases)
    )
    assert_allclose(road.displacement(t), expected, rtol=1e-12, atol=1e-16)
    assert_allclose(road.rate(t), rate, rtol=1e-12, atol=1e-14)
    assert np.all((road.phases >= 0) & (road.phases < 2 * math.pi))


@pytest.mark.parametrize("times", [np.linspace(0.0, 20.0, 20001), np.linspace(-3.0, 7.0, 1001),
                                   np.arange(0.0, 5.0, 1e-3) + 2.5e-4])
def test_iso_sum_on_a_uniform_grid_matches_the_sum_in_extended_precision(times) -> None:
    """A uniform grid is summed in blocks of phasors (``_sum_uniform``), another grid cosine by
    cosine: both within a few roundings of the sum in extended precision (``numpy.longdouble``),
    1e-15 m and 1e-13 m/s for the check road (10 Hz, 45 mm); measured 1.4e-15 m and 4.3e-14 m/s
    on 20,001 samples, the direct sum 7.7e-16 m and 2.4e-14 m/s."""
    road = ISO8608Road(seed=2026, max_wavenumber=0.5)
    omega = 2 * np.longdouble(math.pi) * road.temporal_frequencies.astype(np.longdouble)
    angle = np.outer(times.astype(np.longdouble), omega) + road.phases.astype(np.longdouble)
    exact_z = np.cos(angle) @ road.amplitudes.astype(np.longdouble)
    exact_v = -np.sin(angle) @ (road.amplitudes * omega)
    assert float(np.max(np.abs(road.displacement(times) - exact_z))) < 3e-15
    assert float(np.max(np.abs(road.rate(times) - exact_v))) < 1e-13
    nudged = times + 1e-9 * np.sin(np.arange(times.size))  # not uniform: the direct sum
    angle = np.outer(nudged.astype(np.longdouble), omega) + road.phases.astype(np.longdouble)
    assert float(np.max(np.abs(road.displacement(nudged) - np.cos(angle) @ road.amplitudes.astype(np.longdouble)))) < 3e-15


def test_iso_realised_rms_of_a_long_run() -> None:
    # 1000 s at 100 Hz, 200 waves: the time average of each cos^2 is 1/2 up to
    # terms of order 1 / (2 pi f_low T); seeds 0-9 land within 0.5 %, 2 % allowed.
    road = ISO8608Road(seed=0)
    z = road.displacement(np.arange(0.0, 1000.0, 0.01))
    assert_allclose(np.sqrt(np.mean(z**2)), road.rms, rtol=0.02)
    assert abs(np.mean(z)) < 0.1 * road.rms


def test_iso_seeds() -> None:
    first, again, other = ISO8608Road(seed=1), ISO8608Road(seed=1), ISO8608Road(seed=2)
    assert np.array_equal(first.phases, again.phases)
    assert np.array_equal(first.displacement([0.3, 7.0]), again.displacement([0.3, 7.0]))
    assert first == again and first != other
    assert not np.allclose(first.phases, other.phases)
    assert_allclose(first.amplitudes, other.amplitudes, rtol=0)  # only the phases are random
    with pytest.raises(ValueError):
        first.phases[0] = 0.0  # read-only


# ---------------------------------------------------------------------------
# CSV
# ---------------------------------------------------------------------------


def test_csv_round_trip_and_interpolation(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "# road measured on the test track\n"
        "\n"
        "time,displacement,note\n"
        "0.0,0.0,start   # inline comment\n"
        "1.0,0.1,\n"
        "\n"
        "2.0,0.3,x\n"
        "4.0,-0.1,end\n",
    )
    road = CsvRoad.from_file(path)
    assert road.kind == "csv" and road.name == "csv" and road.source == str(path) and not road.exact
    assert_allclose(road.times, [0.0, 1.0, 2.0, 4.0], rtol=0)
    assert_allclose(road.displacements, [0.0, 0.1, 0.3, -0.1], rtol=0)
    assert_allclose(road.displacement([0.0, 0.5, 1.0, 1.5, 3.0, 4.0]), [0.0, 0.05, 0.1, 0.2, 0.1, -0.1], rtol=1e-14)
    assert_allclose(road.rate([0.5, 1.5, 3.0]), [0.1, 0.2, -0.2], rtol=1e-14)
    assert_allclose(road.rate(1.0), 0.2, rtol=1e-14)  # right segment at a sample
    assert_allclose(road.rate(1.0, side="left"), 0.1, rtol=1e-14)
    assert_allclose(road.rate(2.0, side="left"), 0.2, rtol=1e-14)
    assert_allclose(road.rate(2.0 * (1 - 1e-13)), -0.2, rtol=1e-14)  # within tolerance of a sample
    assert_allclose(road.rate([0.0, 4.0], side="left"), [0.1, -0.2], rtol=1e-14)  # ends: only segment
    assert_allclose(road.rate([0.0, 4.0], side="right"), [0.1, -0.2], rtol=1e-14)
    assert road.jumps(0.0, 4.0) == () and road.pieces(1.0, 3.0) == ((1.0, 3.0, 0),)
    assert road.start_time == 0.0 and road.end_time == 4.0


def test_csv_other_columns_and_name(tmp_path: Path) -> None:
    path = write(tmp_path, "z,t\n1.0,0.0\n2.0,0.5\n3.0,1.5\n")
    road = CsvRoad.from_file(path, time_column="t", displacement_column="z", name="track")
    assert road.name == "track"
    assert_allclose(road.displacement(1.0), 2.5, rtol=1e-14)


@pytest.mark.parametrize("symbol_type", [ca.SX, ca.MX])
def test_csv_symbolic(symbol_type: type) -> None:
    road = CsvRoad([0.0, 1.0, 2.0, 4.0], [0.0, 0.1, 0.3, -0.1])
    times = np.array([0.25, 0.5, 1.5, 2.5, 3.9])
    z, v, dzdt = evaluate(road, times, symbol_type)
    assert_allclose(z, [0.025, 0.05, 0.2, 0.2, -0.08], rtol=1e-13)
    assert_allclose(v, [0.1, 0.1, 0.2, -0.2, -0.2], rtol=1e-13)
    assert_allclose(dzdt, v, rtol=1e-13)


def test_csv_outside_data_range() -> None:
    road = CsvRoad([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], name="short")
    with pytest.raises(RoadError, match=r"time 2\.5 s is outside the data range \[0\.0, 2\.0\] s"):
        road.displacement([1.0, 2.5])
    with pytest.raises(RoadError, match=r"time -0\.1 s is outside the data range"):
        road.rate(-0.1)
    with pytest.raises(RoadError, match=r"'short'.*time 3\.0 s is outside"):
        road.pieces(0.0, 3.0)
    assert_allclose(road.displacement(2.0 + 1e-12), 0.0, atol=1e-11)  # within tolerance: clamped


@pytest.mark.parametrize(
    "text, message",
    [
        ("time,height\n0,0\n1,1\n", r"line 1: no column 'displacement' in the header; columns found: 'time', 'height'"),
        ("# c\nt,displacement\n0,0\n", r"line 2: no column 'time' in the header; columns found: 't', 'displacement'"),
        ("time,displacement\n0,0\n1,abc\n", r"line 3: column 'displacement' holds 'abc', which is not a number"),
        ("time,displacement\n0,0\n\n,1\n", r"line 4: column 'time' holds '', which is not a number"),
        ("time,displacement\n0,0\n1,nan\n", r"line 3: column 'displacement' holds 'nan', which is not finite"),
        ("time,displacement\n0,0\ninf,1\n", r"line 3: column 'time' holds 'inf', which is not finite"),
        (
            "time,displacement\n0,0\n# gap\n0.5,1\n0.5,2\n",
            r"line 5: time 0\.5 is not greater than the previous time 0\.5 \(line 4\)",
        ),
        (
            "time,displacement\n0,0\n2,1\n1,2\n",
            r"line 4: time 1\.0 is not greater than the previous time 2\.0 \(line 3\)",
        ),
        ("time,displacement\n0,0\n", r"1 data row\(s\) after the header \(line 1\); at least 2 are needed"),
        ("time,displacement\n", r"0 data row\(s\) after the header \(line 1\)"),
        ("# only a comment\n\n", r"no header row"),
        ("", r"no header row"),
        ("time,displacement\n0,0\n1,1,5\n", r"line 3: 3 cell\(s\), but the header \(line 1\) names 2 column\(s\)"),
        ("time,displacement\n0\n", r"line 2: 1 cell\(s\), but the header \(line 1\) names 2"),
        ("time,time,displacement\n0,0,0\n", r"line 1: column 'time' appears twice"),
        ("time,,displacement\n0,0,0\n", r"line 1: empty column name"),
    ],
)
def test_csv_bad_files(tmp_path: Path, text: str, message: str) -> None:
    path = write(tmp_path, text, name="bad_road.csv")
    with pytest.raises(RoadError, match=r"bad_road\.csv.*" + message):
        CsvRoad.from_file(path)


def test_csv_missing_file(tmp_path: Path) -> None:
    with pytest.raises(RoadError, match=r"nowhere\.csv'?: file not found"):
        CsvRoad.from_file(tmp_path / "nowhere.csv")
    with pytest.raises(RoadError, match=r"is a folder; a regular file is needed"):
        CsvRoad.from_file(tmp_path)  # a directory


@pytest.mark.parametrize(
    "times, displacements, message",
    [
        ([0.0, 1.0], [0.0], r"same length; got 2 and 1"),
        ([0.0], [0.0], r"at least 2 samples are needed; got 1"),
        ([[0.0, 1.0]], [[0.0, 1.0]], r"times must be 1-D; got shape \(1, 2\)"),
        ([0.0, np.nan], [0.0, 1.0], r"times must be finite; got nan at index 1"),
        ([0.0, 1.0], [0.0, np.inf], r"displacements must be finite; got inf at index 1"),
        ([0.0, 1.0, 1.0], [0.0, 1.0, 2.0], r"strictly increasing; got 1\.0 at index 2 after 1\.0 at index 1"),
        (["a", "b"], [0.0, 1.0], r"times must be a 1-D array of real numbers"),
    ],
)
def test_csv_bad_arrays(times: object, displacements: object, message: str) -> None:
    with pytest.raises(RoadError, match=message):
        CsvRoad(times, displacements)


def test_csv_bad_name() -> None:
    with pytest.raises(RoadError, match=r"CsvRoad: name must be a non-empty string; got ''"):
        CsvRoad([0.0, 1.0], [0.0, 1.0], name="")


# ---------------------------------------------------------------------------
# validation of settings and arguments
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("cls", [Sine, Square, Sawtooth])
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"frequency": -1.0}, r"frequency must be within \(0, 1000\] Hz; got -1\.0"),
        ({"frequency": 0}, r"frequency must be within \(0, 1000\] Hz; got 0"),
        ({"frequency": 1e300}, r"frequency must be within \(0, 1000\] Hz; got 1e\+300"),
        ({"frequency": math.inf}, r"frequency must be a finite real number \(Hz\); got inf"),
        ({"amplitude": -0.1}, r"amplitude must be within \[0, 1\] m; got -0\.1"),
        ({"amplitude": 1e9}, r"amplitude must be within \[0, 1\] m; got 1000000000\.0"),
        ({"phase": 1e300}, r"phase must be within \[-1000, 1000\] rad; got 1e\+300"),
        ({"offset": -11}, r"offset must be within \[-10, 10\] m; got -11"),
        ({"amplitude": math.nan}, r"amplitude must be a finite real number \(m\); got nan"),
        ({"amplitude": "0.1"}, r"amplitude must be a finite real number \(m\); got '0\.1'"),
        ({"amplitude": True}, r"amplitude must be a finite real number \(m\); got True"),
        ({"phase": math.inf}, r"phase must be a finite real number \(rad\); got inf"),
        ({"offset": None}, r"offset must be a finite real number \(m\); got None"),
        ({"name": ""}, r"name must be a non-empty string; got ''"),
        ({"name": 3}, r"name must be a non-empty string; got 3"),
    ],
)
def test_periodic_bad_settings(cls: type, kwargs: dict, message: str) -> None:
    with pytest.raises(RoadError, match=rf"^{cls.__name__}: {message}"):
        cls(**kwargs)


@pytest.mark.parametrize("cls", [Square, Sawtooth])
@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"rise_time": -0.01}, r"rise_time must be None or in \[0, 0\.25\) s \(less than a quarter period.*got -0\.01"),
        ({"rise_time": 0.25}, r"rise_time must be None or in \[0, 0\.25\) s.*got 0\.25"),
        ({"rise_time": 0.2, "frequency": 2.0}, r"rise_time must be None or in \[0, 0\.125\) s.*got 0\.2"),
        ({"rise_time": "fast"}, r"rise_time must be None or in \[0, 0\.25\) s.*got 'fast'"),
        ({"rise_time": math.nan}, r"rise_time must be None or in .*got nan"),
    ],
)
def test_rise_time_validation(cls: type, kwargs: dict, message: str) -> None:
    with pytest.raises(RoadError, match=rf"^{cls.__name__}: {message}"):
        cls(**kwargs)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"road_class": "Z"}, r"road_class must be one of A, B, C, D, E, F, G, H; got 'Z'"),
        ({"road_class": 3}, r"road_class must be one of A, B, C, D, E, F, G, H; got 3"),
        ({"speed": 0.0}, r"speed must be within \(0, 100\] m/s; got 0\.0"),
        ({"speed": -20}, r"speed must be within \(0, 100\] m/s; got -20"),
        ({"speed": 1e6}, r"speed must be within \(0, 100\] m/s; got 1000000\.0"),
        ({"seed": -1}, r"seed must be an integer >= 0; got -1"),
        ({"seed": 1.5}, r"seed must be an integer >= 0; got 1\.5"),
        ({"duration": 0}, r"duration must be within \(0, 86400\] s; got 0"),
        ({"min_wavenumber": 0.0}, r"min_wavenumber must be within \[0\.001, 10\] cycle/m; got 0\.0"),
        ({"max_wavenumber": 1e9}, r"max_wavenumber must be within \[0\.001, 10\] cycle/m; got 1000000000\.0"),
        ({"min_wavenumber": 3.0}, r"max_wavenumber must be > min_wavenumber = 3\.0 cycle/m; got 2\.83"),
        ({"max_wavenumber": math.inf}, r"max_wavenumber must be a finite real number \(cycle/m\); got inf"),
        ({"n_waves": 0}, r"n_waves must be an integer within \[1, 10000\]; got 0"),
        ({"n_waves": 10.0}, r"n_waves must be an integer within \[1, 10000\]; got 10\.0"),
        ({"n_waves": 1000000000}, r"n_waves must be an integer within \[1, 10000\]; got 1000000000"),
        ({"spacing": "octave"}, r"spacing must be 'log' or 'linear'; got 'octave'"),
        ({"name": ""}, r"name must be a non-empty string; got ''"),
    ],
)
def test_iso_bad_settings(kwargs: dict, message: str) -> None:
    with pytest.raises(RoadError, match=rf"^ISO8608Road: {message}"):
        ISO8608Road(**kwargs)


def test_iso_lower_case_class_and_bad_psd_argument() -> None:
    assert ISO8608Road(road_class="d").road_class == "D"
    with pytest.raises(RoadError, match=r"wavenumber must be finite and > 0 cycle/m; got -1"):
        ISO8608Road().displacement_psd(-1)


@pytest.mark.parametrize("road", [Sine(), Square(), Sawtooth(rise_time=0.01), ISO8608Road(n_waves=3), csv_road()])
def test_argument_validation(road: Road) -> None:
    with pytest.raises(RoadError, match=r"side must be 'right' or 'left'; got 'up'"):
        road.displacement(0.5, side="up")
    with pytest.raises(RoadError, match=r"side must be 'right' or 'left'; got 'middle'"):
        road.rate(0.5, side="middle")
    with pytest.raises(RoadError, match=r"t must be finite \(s\); got nan"):
        road.displacement([0.1, np.nan])
    with pytest.raises(RoadError, match=r"t must be a real number or an array of real numbers"):
        road.rate("soon")
    with pytest.raises(RoadError, match=r"t_start must be >= 0 s; got -1\.0"):
        road.jumps(-1.0, 1.0)
    with pytest.raises(RoadError, match=r"t_end must be > t_start = 1\.0 s; got 1\.0"):
        road.pieces(1.0, 1.0)
    with pytest.raises(RoadError, match=r"t_end must be a finite real number \(s\); got nan"):
        road.jumps(0.0, math.nan)
    with pytest.raises(RoadError, match=r"symbolic\(\) needs a scalar casadi\.SX or casadi\.MX time; got float"):
        road.symbolic(0.5)
    with pytest.raises(RoadError, match=r"needs a scalar casadi\.SX or casadi\.MX time; got SX of shape \(2, 1\)"):
        road.symbolic(ca.SX.sym("t", 2))
    with pytest.raises(RoadError, match=r"piece must be None or an integer; got True"):
        road.symbolic(ca.SX.sym("t"), piece=True)
    with pytest.raises(RoadError, match=r"piece must be None or an integer; got 1\.0"):
        road.symbolic(ca.SX.sym("t"), piece=1.0)
    if not road.exact:
        with pytest.raises(RoadError, match=r"piece must be None or 0 for a road without jumps .*; got 1"):
            road.symbolic(ca.SX.sym("t"), piece=1)
        road.symbolic(ca.MX.sym("t"), piece=0)  # accepted


def test_roads_are_frozen_and_comparable() -> None:
    road = Square(rise_time=0.01)
    with pytest.raises(AttributeError):
        road.amplitude = 0.2  # type: ignore[misc]
    assert road == Square(rise_time=0.01) and road != Square()
    assert Square(amplitude=1, frequency=2).amplitude == 1.0 and isinstance(Square(amplitude=1).amplitude, float)
    assert hash(Sine()) == hash(Sine())


def test_road_error_is_a_value_error() -> None:
    with pytest.raises(ValueError):
        Square(frequency=-1.0)


# ---------------------------------------------------------------------------
# road_from_spec
# ---------------------------------------------------------------------------


def test_spec_builds_each_kind(tmp_path: Path) -> None:
    square = road_from_spec({"kind": "square", "amplitude": 0.1, "frequency": 1.0, "rise_time": 0.01, "name": "square"})
    assert square == Square(rise_time=0.01)
    assert road_from_spec({"kind": "sine", "phase": 0.5}) == Sine(phase=0.5)
    assert road_from_spec({"kind": "sawtooth"}) == Sawtooth()
    iso = road_from_spec({"kind": "iso8608", "road_class": "B", "seed": 4, "n_waves": 10, "spacing": "linear"})
    assert iso == ISO8608Road(road_class="B", seed=4, n_waves=10, spacing="linear")
    (tmp_path / "data").mkdir()
    write(tmp_path / "data", "t,z\n0,0\n1,0.2\n", name="track.csv")
    csv_spec = {"kind": "csv", "file": "data/track.csv", "time_column": "t", "displacement_column": "z", "name": "trk"}
    road = road_from_spec(csv_spec, base_dir=tmp_path)
    assert isinstance(road, CsvRoad) and road.name == "trk"
    assert_allclose(road.displacement(0.5), 0.1, rtol=1e-14)
    absolute = road_from_spec({"kind": "csv", "file": str(tmp_path / "data" / "track.csv"), "time_column": "t",
                               "displacement_column": "z"}, base_dir="/nonexistent")
    assert absolute.name == "csv"


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"amplitude": 0.1}, r"^problem\.toml: road spec has no 'kind'; valid kinds: 'sine', 'square', 'sawtooth', "
         r"'iso8608', 'csv'$"),
        ({"kind": "triangle"}, r"^problem\.toml: unknown road kind 'triangle'; valid kinds: 'sine', 'square'"),
        ({"kind": 3}, r"^problem\.toml: unknown road kind 3; valid kinds"),
        (
            {"kind": "sine", "rise_time": 0.01},
            r"^problem\.toml: unknown key 'rise_time' for a 'sine' road; valid keys: 'kind', 'name', 'amplitude', "
            r"'frequency', 'phase', 'offset'$",
        ),
        ({"kind": "square", "amplitud": 0.1}, r"unknown key 'amplitud' for a 'square' road; valid keys: .*'rise_time'"),
        ({"kind": "iso8608", "file": "x"}, r"unknown key 'file' for a 'iso8608' road; valid keys: .*'n_waves'"),
        ({"kind": "square", "frequency": -1.0},
         r"^problem\.toml: Square: frequency must be within \(0, 1000\] Hz; got -1\.0$"),
        ({"kind": "square", "amplitude": "big"}, r"^problem\.toml: Square: amplitude must be a finite real number"),
        ({"kind": "iso8608", "road_class": "X"}, r"^problem\.toml: ISO8608Road: road_class must be one of"),
        ({"kind": "csv"}, r"^problem\.toml: road spec of kind 'csv' has no 'file'; valid keys: 'kind', 'name', 'file'"),
        ({"kind": "csv", "file": 3}, r"^problem\.toml: file must be a path string; got 3"),
        ({"kind": "csv", "file": "x.csv", "time_column": ""}, r"CsvRoad: time_column must be a non-empty string"),
        ({"kind": "csv", "file": "missing.csv"}, r"^problem\.toml: CsvRoad: '.*missing\.csv': file not found$"),
    ],
)
def test_spec_errors(spec: dict, message: str, tmp_path: Path) -> None:
    with pytest.raises(RoadError, match=message):
        road_from_spec(spec, source="problem.toml", base_dir=tmp_path)


def test_spec_must_be_a_mapping() -> None:
    with pytest.raises(RoadError, match=r"^<spec>: a road spec must be a table \(mapping\); got list$"):
        road_from_spec(["square"])  # type: ignore[arg-type]


def test_spec_csv_error_names_file_and_line(tmp_path: Path) -> None:
    write(tmp_path, "time,displacement\n0,0\n1,oops\n", name="bad.csv")
    with pytest.raises(RoadError, match=r"^p\.toml: CsvRoad: '.*bad\.csv', line 3: column 'displacement' holds 'oops'"):
        road_from_spec({"kind": "csv", "file": "bad.csv"}, source="p.toml", base_dir=tmp_path)


def test_smoothed_road_starts_at_the_exact_value() -> None:
    # the edge at t = 0 stays sharp: no half step at the start of a run
    assert_allclose(Square(rise_time=0.01).displacement(0.0), A, rtol=1e-15)
    assert_allclose(Square(rise_time=0.01).rate(0.0), 0.0, atol=1e-15)
    assert_allclose(Sawtooth(rise_time=0.01, phase=math.pi).displacement(0.0), -A, rtol=1e-15)
    # an edge just after t = 0 is smoothed: half-way at the edge time
    road = Square(phase=-2 * math.pi * 0.02, rise_time=0.01)  # edge (rising) at t = 0.02
    assert_allclose(road.displacement(0.02), 0.0, atol=1e-15)
    tau = 0.01 * TAU_PER_RISE
    expected = -A + 2 * A * 0.5 * (1 + math.tanh(-0.02 / tau))  # the tanh step, 0.02 s before its edge
    assert_allclose(road.displacement(0.0), expected, rtol=1e-12)


@pytest.mark.parametrize("symbol_type", [ca.SX, ca.MX])
@pytest.mark.parametrize("road", [Square(rise_time=0.01), Sawtooth(rise_time=0.02, phase=0.3, frequency=2.0)])
def test_smoothed_symbolic_through_the_edges(road: Road, symbol_type: type) -> None:
    times = np.linspace(0.0, 2.0, 2001)  # hits the edges themselves
    for piece in (None, 0):
        z, v, dzdt = evaluate(road, times, symbol_type, piece=piece)
        assert_allclose(z, road.displacement(times), rtol=0, atol=1e-15)
        assert_allclose(v, road.rate(times), rtol=1e-12, atol=1e-12)
        assert_allclose(dzdt, v, rtol=1e-12, atol=1e-12)


def test_csv_arrays_are_read_only_copies() -> None:
    times = np.array([0.0, 1.0])
    road = CsvRoad(times, [0.0, 1.0])
    times[1] = 5.0
    assert road.end_time == 1.0
    with pytest.raises(ValueError):
        road.displacements[0] = 1.0

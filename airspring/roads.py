"""Road profiles: the article's sine, square and sawtooth roads, ISO 8608, CSV.

Every road is a function of time ``t`` (s) giving the road displacement ``z``
(m, upward positive) and its rate ``v = dz/dt`` (m/s). The article drives the
quarter car with a sine, a square and a sawtooth road (amplitude 0.1 m, 1 Hz,
20 s); an ISO 8608 random road and a road read from a CSV file complete the set.

Common interface (:class:`Road`)
--------------------------------
``displacement(t, side=...)``, ``rate(t, side=...)``
    Numeric values, vectorised over an array ``t``.
``jumps(t_start, t_end)``
    The jumps of an exact road strictly inside ``(t_start, t_end)``.
``pieces(t_start, t_end)``
    The smooth stretches between those jumps, ``(t_a, t_b, piece_index)``.
``symbolic(t, piece=...)``
    CasADi expressions ``(z, v)`` in a CasADi time symbol ``t``.
``exact``
    True when the road has jumps (an exact square or sawtooth).

Jumps and limits
----------------
The exact square and sawtooth roads jump. Their value at a jump time is the right
limit (the road is right-continuous), so the value at ``t = 0`` is the right limit
there too; ``side="left"`` asks for the left limit instead, which collocation
needs at the right end of an interval that ends exactly at a jump. ``rate`` is the
ordinary derivative: it has no Dirac part at a jump.

Jump times are recognised in floating point with a tolerance of
:data:`JUMP_TOLERANCE` (``1e-9``) of the period: a time within ``1e-9 / frequency``
seconds of a jump time counts as that jump time. So ``t = 0.5`` computed as
``k / (2 f)`` or as ``0.1 * 5`` is the square's jump time either way.

Convention for :meth:`Road.jumps`: only jumps strictly inside ``(t_start, t_end)``
(outside the tolerance band of either end) are listed. A jump at ``t_start`` is not
listed, whether ``t_start`` is 0 or not: the road's value at ``t_start`` is its
right limit, so a state started at ``t_start`` already sees the road after that
jump. A jump at ``t_end`` is not listed either: the interval ends at the road's
left limit there. A caller that chains windows ``[t0, t1]``, ``[t1, t2]`` with a
jump exactly at ``t1`` must apply that jump itself (it is listed by
``jumps(t0, t2)``). ``jumps`` and ``pieces`` take ``0 <= t_start < t_end``.

Piece indices are absolute, not counted from ``t_start``: piece ``k`` of a square
is its ``k``-th half period (``k = floor(2 s)`` with ``s = f t + phase / (2 pi)``),
piece ``k`` of a sawtooth is its ``k``-th ramp (``k = round(s)``), so
``symbolic(t, piece=k)`` needs nothing but ``k``. Continuous and smoothed roads
have one piece, index 0.
"""

from __future__ import annotations

import csv
import math
import numbers
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, ClassVar

import casadi as ca
import numpy as np

from airspring.errors import RoadError

__all__ = [
    "CsvRoad",
    "ISO8608Road",
    "ISO8608_CLASSES",
    "ISO8608_REFERENCE_WAVENUMBER",
    "JUMP_TOLERANCE",
    "Jump",
    "ROAD_KINDS",
    "Road",
    "Sawtooth",
    "Sine",
    "Square",
    "road_from_spec",
]

JUMP_TOLERANCE = 1e-9
"""Tolerance, as a fraction of the period, within which a time is a jump time."""

ISO8608_REFERENCE_WAVENUMBER = 0.1
"""``n0`` of ISO 8608 (cycle/m)."""

ISO8608_CLASSES: Mapping[str, float] = MappingProxyType(
    {
        "A": 16e-6,
        "B": 64e-6,
        "C": 256e-6,
        "D": 1024e-6,
        "E": 4096e-6,
        "F": 16384e-6,
        "G": 65536e-6,
        "H": 262144e-6,
    }
)
"""Class midpoints ``G_d(n0)`` of the ISO 8608 displacement PSD (m^3)."""

_SIDES = ("right", "left")
_TWO_PI = 2.0 * math.pi
# 10 %-90 % rise time of (1 + tanh(x / tau)) / 2 is 2 tau atanh(0.8) = 2 tau ln 3.
_RISE_PER_TAU = 2.0 * math.log(3.0)


# ---------------------------------------------------------------------------
# validation helpers
# ---------------------------------------------------------------------------


def _real(owner: str, name: str, value: Any, unit: str) -> float:
    """``value`` as a finite float, or a RoadError naming ``owner.name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise RoadError(f"{owner}: {name} must be a finite real number ({unit}); got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise RoadError(f"{owner}: {name} must be a finite real number ({unit}); got {value!r}")
    return number


def _positive(owner: str, name: str, value: Any, unit: str) -> float:
    number = _real(owner, name, value, unit)
    if number <= 0.0:
        raise RoadError(f"{owner}: {name} must be > 0 {unit}; got {value!r}")
    return number


def _non_negative(owner: str, name: str, value: Any, unit: str) -> float:
    number = _real(owner, name, value, unit)
    if number < 0.0:
        raise RoadError(f"{owner}: {name} must be >= 0 {unit}; got {value!r}")
    return number


def _integer(owner: str, name: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise RoadError(f"{owner}: {name} must be an integer >= {minimum}; got {value!r}")
    if int(value) < minimum:
        raise RoadError(f"{owner}: {name} must be an integer >= {minimum}; got {value!r}")
    return int(value)


def _text(owner: str, name: str, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise RoadError(f"{owner}: {name} must be a non-empty string; got {value!r}")
    return value


def _set(instance: object, name: str, value: Any) -> None:
    """Normalise a field of a frozen dataclass in ``__post_init__``."""
    object.__setattr__(instance, name, value)


def _is_left(owner: str, side: Any) -> bool:
    if side not in _SIDES:
        raise RoadError(f"{owner}: side must be 'right' or 'left'; got {side!r}")
    return side == "left"


def _time_array(owner: str, t: Any) -> np.ndarray:
    try:
        times = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as error:
        raise RoadError(f"{owner}: t must be a real number or an array of real numbers (s); got {t!r}") from error
    if not np.all(np.isfinite(times)):
        bad = float(times[~np.isfinite(times)].ravel()[0])
        raise RoadError(f"{owner}: t must be finite (s); got {bad!r}")
    return times


def _readonly(values: np.ndarray) -> np.ndarray:
    values.setflags(write=False)
    return values


def _logistic_tail(x: Any, tau: float, ops: Any, before: bool) -> tuple[Any, Any]:
    """``e / (1 + e)`` and ``e / (1 + e)^2`` for ``e = exp(-2 |x| / tau)``.

    ``before`` says the edge lies before ``t`` (``x >= 0``); the sign of the
    exponent is chosen from it rather than with ``abs`` so that the CasADi
    expression stays smooth. Neither exponent is positive inside the window, so
    nothing overflows.
    """
    e = ops.exp(-2.0 * x / tau) if before else ops.exp(2.0 * x / tau)
    return e / (1.0 + e), e / (1.0 + e) ** 2


# ---------------------------------------------------------------------------
# base classes
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Jump:
    """A jump of an exact road.

    Attributes
    ----------
    time : float
        Jump time (s).
    size : float
        ``z(t+) - z(t-)`` (m).
    """

    time: float
    size: float


class Road(ABC):
    """A road profile ``z(t)`` (m, upward positive) with rate ``v = dz/dt`` (m/s).

    Concrete roads are frozen dataclasses with a ``name`` field (default: the
    kind) and a class-level ``kind``.
    """

    kind: ClassVar[str]
    name: str

    # -- public interface -------------------------------------------------

    @property
    def exact(self) -> bool:
        """True when the road has jumps (an exact square or sawtooth)."""
        return False

    @property
    def integration_step_limit(self) -> float | None:
        """Largest step an adaptive integrator may take on this road (None: no limit)."""
        return None

    def displacement(self, t: Any, *, side: str = "right") -> np.ndarray:
        """Road displacement ``z(t)`` (m).

        Parameters
        ----------
        t : float or array_like
            Time(s) (s).
        side : {"right", "left"}
            At a jump time, the right limit (the road's value) or the left limit.
            Away from jumps, and for roads without jumps, both agree.

        Returns
        -------
        numpy.ndarray
            Same shape as ``t`` (0-d for a scalar).
        """
        left = _is_left(self._owner, side)
        return self._displacement(_time_array(self._owner, t), left)

    def rate(self, t: Any, *, side: str = "right") -> np.ndarray:
        """Road rate ``v(t) = dz/dt`` (m/s), the ordinary derivative.

        At a jump time, ``side`` picks the rate of the piece after ("right") or
        before ("left") the jump; a jump has no Dirac part here.

        Parameters
        ----------
        t : float or array_like
            Time(s) (s).
        side : {"right", "left"}
            As for :meth:`displacement`.

        Returns
        -------
        numpy.ndarray
            Same shape as ``t`` (0-d for a scalar).
        """
        left = _is_left(self._owner, side)
        return self._rate(_time_array(self._owner, t), left)

    def jumps(self, t_start: float, t_end: float) -> tuple[Jump, ...]:
        """Jumps strictly inside ``(t_start, t_end)``, in time order.

        A jump within the jump tolerance of ``t_start`` or ``t_end`` is not
        listed (see the module notes). Roads without jumps return ``()``.

        Parameters
        ----------
        t_start, t_end : float
            ``0 <= t_start < t_end`` (s).

        Returns
        -------
        tuple of Jump
        """
        start, end = self._interval(t_start, t_end)
        return self._jumps(start, end)

    def pieces(self, t_start: float, t_end: float) -> tuple[tuple[float, float, int], ...]:
        """The smooth stretches of ``[t_start, t_end]`` between jumps.

        Parameters
        ----------
        t_start, t_end : float
            ``0 <= t_start < t_end`` (s).

        Returns
        -------
        tuple of (float, float, int)
            ``(t_a, t_b, piece_index)`` in time order; the first ``t_a`` is
            ``t_start``, each ``t_b`` is the next ``t_a`` (a jump time, the same
            float as the :class:`Jump`'s ``time``), the last ``t_b`` is ``t_end``.
            Roads without jumps have one piece with index 0.
        """
        start, end = self._interval(t_start, t_end)
        return self._pieces(start, end)

    def symbolic(self, t: Any, *, piece: int | None = None) -> tuple[Any, Any]:
        """CasADi expressions ``(z, v)`` of the road in the time ``t``.

        Parameters
        ----------
        t : casadi.SX or casadi.MX
            A scalar time symbol or expression (s).
        piece : int or None
            For an exact road, ``k`` gives the smooth expression of piece ``k``
            (see :meth:`pieces`), extended analytically past the piece's ends.
            ``None`` gives a global expression; for an exact road it uses
            ``floor`` and is not smooth at the jumps (for plotting and evaluation,
            not for an integrator that must not see a jump). Roads without jumps
            accept ``None`` or 0 and return the same smooth expression.

        Returns
        -------
        tuple
            ``(z, v)`` of the type of ``t``; ``v`` is ``dz/dt``.
        """
        if not isinstance(t, (ca.SX, ca.MX)) or t.shape != (1, 1):
            raise RoadError(
                f"{self._owner}: symbolic() needs a scalar casadi.SX or casadi.MX time; got {type(t).__name__}"
                + (f" of shape {t.shape}" if isinstance(t, (ca.SX, ca.MX)) else "")
            )
        if piece is not None:
            if isinstance(piece, bool) or not isinstance(piece, numbers.Integral):
                raise RoadError(f"{self._owner}: piece must be None or an integer; got {piece!r}")
            piece = int(piece)
            if not self.exact and piece != 0:
                raise RoadError(
                    f"{self._owner}: piece must be None or 0 for a road without jumps (it has one piece); got {piece!r}"
                )
        z, v = self._symbolic(t, piece)
        kind = type(t)
        return (z if isinstance(z, kind) else kind(z)), (v if isinstance(v, kind) else kind(v))

    # -- hooks --------------------------------------------------------------

    @property
    def _owner(self) -> str:
        return f"{type(self).__name__} {self.name!r}"

    def _interval(self, t_start: Any, t_end: Any) -> tuple[float, float]:
        start = _real(self._owner, "t_start", t_start, "s")
        end = _real(self._owner, "t_end", t_end, "s")
        if start < 0.0:
            raise RoadError(f"{self._owner}: t_start must be >= 0 s; got {t_start!r}")
        if end <= start:
            raise RoadError(f"{self._owner}: t_end must be > t_start = {start!r} s; got {t_end!r}")
        return start, end

    def _jumps(self, start: float, end: float) -> tuple[Jump, ...]:
        return ()

    def _pieces(self, start: float, end: float) -> tuple[tuple[float, float, int], ...]:
        return ((start, end, 0),)

    @abstractmethod
    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray: ...

    @abstractmethod
    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray: ...

    @abstractmethod
    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]: ...


def _check_periodic(road: Any) -> None:
    """Validate and normalise amplitude, frequency, phase, offset (and rise_time)."""
    owner = type(road).__name__
    _set(road, "amplitude", _non_negative(owner, "amplitude", road.amplitude, "m"))
    _set(road, "frequency", _positive(owner, "frequency", road.frequency, "Hz"))
    _set(road, "phase", _real(owner, "phase", road.phase, "rad"))
    _set(road, "offset", _real(owner, "offset", road.offset, "m"))
    if hasattr(road, "rise_time") and road.rise_time is not None:
        limit = 0.25 / road.frequency
        allowed = f"None or in [0, {limit!r}) s (less than a quarter period, 1 / (4 frequency))"
        if isinstance(road.rise_time, bool) or not isinstance(road.rise_time, numbers.Real):
            raise RoadError(f"{owner}: rise_time must be {allowed}; got {road.rise_time!r}")
        rise = float(road.rise_time)
        if not (0.0 <= rise < limit):
            raise RoadError(f"{owner}: rise_time must be {allowed}; got {road.rise_time!r}")
        _set(road, "rise_time", rise)
    _set(road, "name", _text(owner, "name", road.name))


class _EdgedRoad(Road):
    """A periodic road with jumps ("edges") at integer values of the edge coordinate.

    The edge coordinate is ``u = EDGES_PER_CYCLE * s + EDGE_SHIFT`` with
    ``s = f t + phase / (2 pi)``; edge ``j`` is at ``u = j`` and starts piece
    ``j``. Subclasses give each piece's value and rate and each edge's size, in
    an ``ops`` namespace that is either ``numpy`` or ``casadi``.

    With ``rise_time > 0`` the road is smoothed: with ``H(x) = (1 + tanh(x / tau)) / 2``
    and ``tau = rise_time / (2 ln 3)``,
    ``z_smooth(t) = z_exact(t) + sum_{t_j > 0} size_j (H(t - t_j) - step(t - t_j))``,
    i.e. each jump after ``t = 0`` becomes a tanh step of the same size whose
    10 %-90 % rise time is ``rise_time``; the sum is taken over the edges within
    about ``20 tau`` of ``t`` (the others change ``z`` by less than ``1e-17 |size|``).
    Edges at or before ``t = 0`` (within the jump tolerance) stay sharp, so that
    the smoothed road starts, like the exact one, at the exact road's right limit
    rather than half-way up a step at ``t = 0``.
    """

    _EDGES_PER_CYCLE: ClassVar[float]
    _EDGE_SHIFT: ClassVar[float]

    amplitude: float
    frequency: float
    phase: float
    offset: float
    rise_time: float | None

    @property
    def integration_step_limit(self) -> float | None:
        """Largest step an adaptive integrator may take: a quarter of the rise time.

        An integrator at loose steps can step over a narrow smoothed edge and
        interpolate back as if it were not there; exact roads need no limit (the
        integration is split at their jumps).
        """
        return float(self.rise_time) / 4 if self.rise_time else None

    @property
    def exact(self) -> bool:
        """True when ``rise_time`` is None or 0 (the road jumps)."""
        return not self.rise_time

    @property
    def period(self) -> float:
        """``1 / frequency`` (s)."""
        return 1.0 / self.frequency

    # -- geometry of the edges -------------------------------------------

    @property
    def _edge_tolerance(self) -> float:
        return JUMP_TOLERANCE * self._EDGES_PER_CYCLE

    def _edge_coordinate(self, t: Any) -> Any:
        return self._EDGES_PER_CYCLE * (self.frequency * t + self.phase / _TWO_PI) + self._EDGE_SHIFT

    def _edge_time(self, j: Any) -> Any:
        return ((j - self._EDGE_SHIFT) / self._EDGES_PER_CYCLE - self.phase / _TWO_PI) / self.frequency

    def _piece_index(self, t: np.ndarray, left: bool) -> np.ndarray:
        u = self._edge_coordinate(t)
        nearest = np.rint(u)
        at_edge = np.abs(u - nearest) <= self._edge_tolerance
        return np.where(at_edge, nearest - (1.0 if left else 0.0), np.floor(u))

    @property
    def _tau(self) -> float:
        return float(self.rise_time) / _RISE_PER_TAU

    @property
    def _window(self) -> int:
        spacing = 1.0 / (self._EDGES_PER_CYCLE * self.frequency)
        return max(1, math.ceil(20.0 * self._tau / spacing))

    @staticmethod
    def _parity_sign(index: Any, ops: Any) -> Any:
        """``(-1)^index`` for an integer-valued ``index`` (NumPy or CasADi)."""
        return 1.0 - 2.0 * ops.fabs(ops.fmod(index, 2.0))

    @abstractmethod
    def _piece_value(self, index: Any, t: Any, ops: Any) -> Any: ...

    @abstractmethod
    def _piece_rate(self, index: Any, t: Any, ops: Any) -> Any: ...

    @abstractmethod
    def _jump_size(self, index: Any, ops: Any) -> Any: ...

    def _smoothing(self, index: Any, t: Any, ops: Any) -> tuple[Any, Any]:
        """``z_smooth - z_exact`` and its rate, with ``index`` the piece at ``t``."""
        tau = self._tau
        window = self._window
        correction = 0.0
        correction_rate = 0.0
        last_sharp = self._last_sharp_edge
        for offset in range(-window, window + 2):
            j = index + offset
            x = t - self._edge_time(j)
            # edges at or before t = 0 stay sharp: 1 for a smoothed edge, else 0
            size = self._jump_size(j, ops) * (j > last_sharp)
            before = offset <= 0
            value, slope = _logistic_tail(x, tau, ops, before)
            correction = correction + (-size * value if before else size * value)
            correction_rate = correction_rate + size * (2.0 / tau) * slope
        return correction, correction_rate

    @property
    def _last_sharp_edge(self) -> int:
        """Index of the last edge at or before t = 0 (within the tolerance)."""
        return math.floor(self._edge_coordinate(0.0) + self._edge_tolerance)

    # -- numeric ----------------------------------------------------------

    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray:
        index = self._piece_index(t, left and self.exact)
        z = self._piece_value(index, t, np) + np.zeros_like(t)
        if not self.exact:
            z = z + self._smoothing(index, t, np)[0]
        return z

    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray:
        index = self._piece_index(t, left and self.exact)
        v = self._piece_rate(index, t, np) + np.zeros_like(t)
        if not self.exact:
            v = v + self._smoothing(index, t, np)[1]
        return v

    def _jumps(self, start: float, end: float) -> tuple[Jump, ...]:
        if not self.exact:
            return ()
        tolerance = self._edge_tolerance
        first = math.floor(self._edge_coordinate(start) + tolerance) + 1
        last = math.ceil(self._edge_coordinate(end) - tolerance) - 1
        return tuple(
            Jump(time=float(self._edge_time(j)), size=float(self._jump_size(float(j), np)))
            for j in range(first, last + 1)
        )

    def _pieces(self, start: float, end: float) -> tuple[tuple[float, float, int], ...]:
        if not self.exact:
            return ((start, end, 0),)
        first_index = int(self._piece_index(np.asarray(start), left=False))
        starts = [(start, first_index)]
        tolerance = self._edge_tolerance
        first = math.floor(self._edge_coordinate(start) + tolerance) + 1
        last = math.ceil(self._edge_coordinate(end) - tolerance) - 1
        starts += [(float(self._edge_time(j)), j) for j in range(first, last + 1)]
        ends = [t_a for t_a, _ in starts[1:]] + [end]
        return tuple((t_a, t_b, index) for (t_a, index), t_b in zip(starts, ends))

    # -- symbolic ---------------------------------------------------------

    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]:
        index = ca.floor(self._edge_coordinate(t)) if piece is None or not self.exact else float(piece)
        z = self._piece_value(index, t, ca)
        v = self._piece_rate(index, t, ca)
        if not self.exact:
            correction, correction_rate = self._smoothing(index, t, ca)
            z = z + correction
            v = v + correction_rate
        return z, v


# ---------------------------------------------------------------------------
# concrete roads
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Sine(Road):
    """``z = offset + amplitude sin(2 pi frequency t + phase)``.

    Parameters
    ----------
    amplitude : float
        ``>= 0`` (m).
    frequency : float
        ``> 0`` (Hz).
    phase : float
        (rad).
    offset : float
        (m).
    name : str
        Default ``"sine"``.
    """

    kind: ClassVar[str] = "sine"

    amplitude: float = 0.1
    frequency: float = 1.0
    phase: float = 0.0
    offset: float = 0.0
    name: str = "sine"

    def __post_init__(self) -> None:
        _check_periodic(self)

    @property
    def period(self) -> float:
        """``1 / frequency`` (s)."""
        return 1.0 / self.frequency

    def _angle(self, t: Any) -> Any:
        return _TWO_PI * self.frequency * t + self.phase

    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self._angle(t))

    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray:
        return self.amplitude * _TWO_PI * self.frequency * np.cos(self._angle(t))

    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]:
        angle = self._angle(t)
        return (
            self.offset + self.amplitude * ca.sin(angle),
            self.amplitude * _TWO_PI * self.frequency * ca.cos(angle),
        )


@dataclass(frozen=True)
class Square(_EdgedRoad):
    """Square road ``z = offset + amplitude sign(sin(2 pi frequency t + phase))``.

    Exact (``rise_time`` None or 0): right-continuous, so with phase 0 it is
    ``+amplitude`` on ``[0, 0.5 / f)``, jumps by ``-2 amplitude`` at ``0.5 / f``,
    by ``+2 amplitude`` at ``1 / f``, and so on. Piece ``k`` is the half period
    ``k = floor(2 s)``, ``s = f t + phase / (2 pi)``, on which
    ``z = offset + amplitude (-1)^k``.

    Smoothed (``rise_time > 0``): every edge ``t_j > 0`` of size ``D_j`` becomes
    the step ``D_j (1 + tanh((t - t_j) / tau)) / 2`` with
    ``tau = rise_time / (2 ln 3)``, whose 10 %-90 % rise time is exactly
    ``rise_time`` (``atanh(0.8) = ln 3``). The error against the exact road decays
    like ``2 amplitude exp(-2 |t - t_j| / tau)`` away from the edges (neighbouring
    edges change the measured rise time by a relative amount of order
    ``exp(-1 / (2 frequency tau))``, i.e. not at all for the project's 10 ms at
    1 Hz). An edge at or before ``t = 0`` stays sharp, so the smoothed road starts
    at the exact road's value ``z(0)`` (its right limit), not half-way up a step.
    The smoothed road has no jumps and one piece.

    Parameters
    ----------
    amplitude : float
        ``>= 0`` (m).
    frequency : float
        ``> 0`` (Hz).
    phase : float
        (rad).
    offset : float
        (m).
    rise_time : float or None
        None or 0 for the exact road, else in ``(0, 1 / (4 frequency))`` (s).
    name : str
        Default ``"square"``.
    """

    kind: ClassVar[str] = "square"
    _EDGES_PER_CYCLE: ClassVar[float] = 2.0
    _EDGE_SHIFT: ClassVar[float] = 0.0

    amplitude: float = 0.1
    frequency: float = 1.0
    phase: float = 0.0
    offset: float = 0.0
    rise_time: float | None = None
    name: str = "square"

    def __post_init__(self) -> None:
        _check_periodic(self)

    def _piece_value(self, index: Any, t: Any, ops: Any) -> Any:
        return self.offset + self.amplitude * self._parity_sign(index, ops)

    def _piece_rate(self, index: Any, t: Any, ops: Any) -> Any:
        return 0.0 * t

    def _jump_size(self, index: Any, ops: Any) -> Any:
        return 2.0 * self.amplitude * self._parity_sign(index, ops)


@dataclass(frozen=True)
class Sawtooth(_EdgedRoad):
    """Sawtooth road: rising ramps with sharp drops.

    ``z = offset + 2 amplitude (s - round(s))`` with ``s = f t + phase / (2 pi)``:
    with phase 0 it starts at ``offset`` and rises (like a sine) to
    ``offset + amplitude``, drops by ``-2 amplitude`` at ``t = 0.5 / f`` and rises
    again; the drops are at ``(m + 0.5 - phase / (2 pi)) / f``. The road is
    right-continuous. Piece ``k`` is the ramp ``k = floor(s + 1/2)`` on which
    ``z = offset + 2 amplitude (s - k)``.

    Smoothed (``rise_time > 0``): each drop is replaced by the tanh step of the
    same size with 10 %-90 % time ``rise_time`` (as for :class:`Square`); the ramp
    is otherwise unchanged (it keeps rising through the smoothed drop).

    Parameters
    ----------
    amplitude : float
        ``>= 0`` (m).
    frequency : float
        ``> 0`` (Hz).
    phase : float
        (rad).
    offset : float
        (m).
    rise_time : float or None
        None or 0 for the exact road, else in ``(0, 1 / (4 frequency))`` (s).
    name : str
        Default ``"sawtooth"``.
    """

    kind: ClassVar[str] = "sawtooth"
    _EDGES_PER_CYCLE: ClassVar[float] = 1.0
    _EDGE_SHIFT: ClassVar[float] = 0.5

    amplitude: float = 0.1
    frequency: float = 1.0
    phase: float = 0.0
    offset: float = 0.0
    rise_time: float | None = None
    name: str = "sawtooth"

    def __post_init__(self) -> None:
        _check_periodic(self)

    def _piece_value(self, index: Any, t: Any, ops: Any) -> Any:
        cycles = self.frequency * t + self.phase / _TWO_PI
        return self.offset + 2.0 * self.amplitude * (cycles - index)

    def _piece_rate(self, index: Any, t: Any, ops: Any) -> Any:
        return 2.0 * self.amplitude * self.frequency + 0.0 * t

    def _jump_size(self, index: Any, ops: Any) -> Any:
        return -2.0 * self.amplitude + 0.0 * index


@dataclass(frozen=True)
class ISO8608Road(Road):
    """ISO 8608 random road as a sum of cosines, driven at a constant speed.

    Displacement PSD ``G_d(n) = G_d(n0) (n / n0)^-2`` (m^3) with ``n0 = 0.1``
    cycle/m and ``G_d(n0)`` the class midpoint (:data:`ISO8608_CLASSES`). The band
    ``[min_wavenumber, max_wavenumber]`` is cut into ``n_waves`` bins (equal on a
    log or a linear scale); bin ``[n_a, n_b]`` contributes one cosine at the
    wavenumber ``sqrt(n_a n_b)`` (log) or ``(n_a + n_b) / 2`` (linear) with
    amplitude ``a = sqrt(2 G_d(n0) n0^2 (1 / n_a - 1 / n_b))``, the exact integral
    of ``G_d`` over the bin, so the variance ``sum a^2 / 2`` equals the integral of
    ``G_d`` over the band::

        z(t) = sum_i a_i cos(2 pi n_i speed t + phi_i)

    with phases ``phi_i`` uniform in ``[0, 2 pi)`` from
    ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    road_class : str
        ``"A"`` ... ``"H"`` (lower case accepted).
    speed : float
        Vehicle speed ``> 0`` (m/s).
    seed : int
        ``>= 0``; the same seed gives the same road.
    duration : float
        Nominal length of a run ``> 0`` (s); kept for the record (``length``).
        The profile itself is defined for every ``t``.
    min_wavenumber, max_wavenumber : float
        Band ``0 < min < max`` (cycle/m).
    n_waves : int
        Number of cosines ``>= 1``.
    spacing : {"log", "linear"}
        Bin spacing.
    name : str
        Default ``"iso8608"``.

    Attributes
    ----------
    wavenumbers : numpy.ndarray
        Spatial frequency of each cosine (cycle/m).
    temporal_frequencies : numpy.ndarray
        ``wavenumbers * speed`` (Hz).
    amplitudes : numpy.ndarray
        Cosine amplitudes (m).
    phases : numpy.ndarray
        Cosine phases (rad).
    """

    kind: ClassVar[str] = "iso8608"

    road_class: str = "C"
    speed: float = 20.0
    seed: int = 0
    duration: float = 20.0
    min_wavenumber: float = 0.011
    max_wavenumber: float = 2.83
    n_waves: int = 200
    spacing: str = "log"
    name: str = "iso8608"
    wavenumbers: np.ndarray = field(init=False, repr=False, compare=False)
    temporal_frequencies: np.ndarray = field(init=False, repr=False, compare=False)
    amplitudes: np.ndarray = field(init=False, repr=False, compare=False)
    phases: np.ndarray = field(init=False, repr=False, compare=False)

    _CHUNK: ClassVar[int] = 4096

    def __post_init__(self) -> None:
        owner = type(self).__name__
        classes = ", ".join(ISO8608_CLASSES)
        if not isinstance(self.road_class, str) or self.road_class.upper() not in ISO8608_CLASSES:
            raise RoadError(f"{owner}: road_class must be one of {classes}; got {self.road_class!r}")
        _set(self, "road_class", self.road_class.upper())
        _set(self, "speed", _positive(owner, "speed", self.speed, "m/s"))
        _set(self, "seed", _integer(owner, "seed", self.seed, 0))
        _set(self, "duration", _positive(owner, "duration", self.duration, "s"))
        low = _positive(owner, "min_wavenumber", self.min_wavenumber, "cycle/m")
        high = _real(owner, "max_wavenumber", self.max_wavenumber, "cycle/m")
        if high <= low:
            raise RoadError(
                f"{owner}: max_wavenumber must be > min_wavenumber = {low!r} cycle/m; got {self.max_wavenumber!r}"
            )
        _set(self, "min_wavenumber", low)
        _set(self, "max_wavenumber", high)
        _set(self, "n_waves", _integer(owner, "n_waves", self.n_waves, 1))
        if self.spacing not in ("log", "linear"):
            raise RoadError(f"{owner}: spacing must be 'log' or 'linear'; got {self.spacing!r}")
        _set(self, "name", _text(owner, "name", self.name))

        if self.spacing == "log":
            edges = np.geomspace(low, high, self.n_waves + 1)
            centres = np.sqrt(edges[:-1] * edges[1:])
        else:
            edges = np.linspace(low, high, self.n_waves + 1)
            centres = 0.5 * (edges[:-1] + edges[1:])
        edges[0], edges[-1] = low, high
        n0 = ISO8608_REFERENCE_WAVENUMBER
        bin_variance = self.psd_reference * n0**2 * (1.0 / edges[:-1] - 1.0 / edges[1:])
        phases = np.random.default_rng(self.seed).uniform(0.0, _TWO_PI, self.n_waves)
        _set(self, "wavenumbers", _readonly(centres))
        _set(self, "temporal_frequencies", _readonly(centres * self.speed))
        _set(self, "amplitudes", _readonly(np.sqrt(2.0 * bin_variance)))
        _set(self, "phases", _readonly(phases))

    @property
    def psd_reference(self) -> float:
        """``G_d(n0)`` of the class (m^3)."""
        return ISO8608_CLASSES[self.road_class]

    @property
    def variance(self) -> float:
        """``sum a_i^2 / 2`` (m^2), the integral of ``G_d`` over the band."""
        return float(0.5 * np.sum(self.amplitudes**2))

    @property
    def rms(self) -> float:
        """``sqrt(variance)`` (m)."""
        return math.sqrt(self.variance)

    @property
    def length(self) -> float:
        """``speed * duration`` (m)."""
        return self.speed * self.duration

    def displacement_psd(self, wavenumber: Any) -> np.ndarray:
        """``G_d(n) = G_d(n0) (n / n0)^-2`` (m^3) at wavenumber(s) ``n > 0`` (cycle/m)."""
        n = np.asarray(wavenumber, dtype=float)
        if not np.all(np.isfinite(n) & (n > 0.0)):
            raise RoadError(f"{self._owner}: wavenumber must be finite and > 0 cycle/m; got {wavenumber!r}")
        return self.psd_reference * (n / ISO8608_REFERENCE_WAVENUMBER) ** -2

    def _sum(self, t: np.ndarray, derivative: bool) -> np.ndarray:
        flat = t.ravel()
        out = np.empty_like(flat)
        omega = _TWO_PI * self.temporal_frequencies
        for begin in range(0, flat.size, self._CHUNK):
            chunk = flat[begin : begin + self._CHUNK]
            angle = np.outer(chunk, omega) + self.phases
            if derivative:
                out[begin : begin + self._CHUNK] = -np.sin(angle) @ (self.amplitudes * omega)
            else:
                out[begin : begin + self._CHUNK] = np.cos(angle) @ self.amplitudes
        return out.reshape(t.shape)

    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray:
        return self._sum(t, derivative=False)

    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray:
        return self._sum(t, derivative=True)

    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]:
        omega = _TWO_PI * self.temporal_frequencies
        angle = ca.DM(omega) * t + ca.DM(self.phases)
        z = ca.dot(ca.DM(self.amplitudes), ca.cos(angle))
        v = -ca.dot(ca.DM(self.amplitudes * omega), ca.sin(angle))
        return z, v


@dataclass(frozen=True, eq=False)
class CsvRoad(Road):
    """A road sampled at given times, linearly interpolated.

    Between samples ``z`` is linear; ``rate`` is the slope of the segment (at a
    sample time the right segment for ``side="right"``, the left one for
    ``side="left"``; at the first and last sample the only adjacent one). A time
    within ``1e-9`` of a segment's length from a sample counts as that sample.
    Evaluating ``displacement`` or ``rate`` outside ``[t_first, t_last]`` (beyond
    ``1e-9`` of the data span) raises :class:`RoadError`; the CasADi expression of
    :meth:`symbolic` extrapolates the end segments linearly instead (CasADi's
    ``linear`` interpolant).

    Parameters
    ----------
    times : array_like
        Sample times, 1-D, finite, strictly increasing, at least 2 (s).
    displacements : array_like
        Displacements at those times, same length, finite (m).
    name : str
        Default ``"csv"``.
    source : str
        Where the data came from, for messages (a file name).
    """

    kind: ClassVar[str] = "csv"

    times: np.ndarray
    displacements: np.ndarray
    name: str = "csv"
    source: str = "<arrays>"
    _function: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        owner = type(self).__name__
        _set(self, "name", _text(owner, "name", self.name))
        _set(self, "source", _text(owner, "source", self.source))
        owner = f"{owner} {self.name!r} ({self.source})"
        arrays = {}
        for label in ("times", "displacements"):
            value = getattr(self, label)
            try:
                array = np.array(value, dtype=float)
            except (TypeError, ValueError) as error:
                raise RoadError(f"{owner}: {label} must be a 1-D array of real numbers; got {value!r}") from error
            if array.ndim != 1:
                raise RoadError(f"{owner}: {label} must be 1-D; got shape {array.shape}")
            bad = np.nonzero(~np.isfinite(array))[0]
            if bad.size:
                raise RoadError(f"{owner}: {label} must be finite; got {float(array[bad[0]])!r} at index {bad[0]}")
            arrays[label] = array
        times, displacements = arrays["times"], arrays["displacements"]
        if times.size != displacements.size:
            raise RoadError(
                f"{owner}: times and displacements must have the same length; got {times.size} and {displacements.size}"
            )
        if times.size < 2:
            raise RoadError(f"{owner}: at least 2 samples are needed; got {times.size}")
        bad = np.nonzero(np.diff(times) <= 0.0)[0]
        if bad.size:
            i = bad[0] + 1
            raise RoadError(
                f"{owner}: times must be strictly increasing; got {float(times[i])!r} at index {i} "
                f"after {float(times[i - 1])!r} at index {i - 1}"
            )
        _set(self, "times", _readonly(times))
        _set(self, "displacements", _readonly(displacements))

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike[str],
        *,
        time_column: str = "time",
        displacement_column: str = "displacement",
        name: str | None = None,
    ) -> CsvRoad:
        """Read a road from a comma-separated file.

        The first non-blank, non-comment line is a header naming the columns;
        every later non-blank line is a data row with one cell per column. Text
        from ``#`` to the end of a line is a comment; blank lines are skipped.
        Only the two named columns are read (they must be numeric and finite in
        every row); no row is ever dropped.

        Parameters
        ----------
        path : str or os.PathLike
            The file.
        time_column, displacement_column : str
            Header names of the time (s) and displacement (m) columns.
        name : str or None
            Road name; default ``"csv"``.

        Returns
        -------
        CsvRoad

        Raises
        ------
        RoadError
            Naming the file (and the line) for a missing or unreadable file, a
            missing header or column, a row of the wrong width, a non-numeric or
            non-finite cell, a time not greater than the previous one, or fewer
            than 2 data rows.
        """
        file = Path(path)
        where = f"CsvRoad: {str(file)!r}"
        try:
            text = file.read_text(encoding="utf-8-sig")
        except FileNotFoundError as error:
            raise RoadError(f"{where}: file not found") from error
        except (OSError, UnicodeDecodeError) as error:
            raise RoadError(f"{where}: cannot read the file: {error}") from error

        header: list[str] | None = None
        header_line = 0
        columns: tuple[int, int] = (0, 0)
        times: list[float] = []
        displacements: list[float] = []
        previous_line = 0
        for line_number, raw in enumerate(text.splitlines(), start=1):
            content = raw.split("#", 1)[0].strip()
            if not content:
                continue
            cells = [cell.strip() for cell in next(csv.reader([content]))]
            if header is None:
                header, header_line = cells, line_number
                found = ", ".join(repr(cell) for cell in header)
                for cell in header:
                    if not cell:
                        raise RoadError(f"{where}, line {line_number}: empty column name in the header ({found})")
                    if header.count(cell) > 1:
                        raise RoadError(f"{where}, line {line_number}: column {cell!r} appears twice in the header")
                for wanted in (time_column, displacement_column):
                    if wanted not in header:
                        raise RoadError(
                            f"{where}, line {line_number}: no column {wanted!r} in the header; columns found: {found}"
                        )
                columns = (header.index(time_column), header.index(displacement_column))
                continue
            if len(cells) != len(header):
                raise RoadError(
                    f"{where}, line {line_number}: {len(cells)} cell(s), but the header (line {header_line}) "
                    f"names {len(header)} column(s)"
                )
            values = []
            for column, label in zip(columns, (time_column, displacement_column)):
                cell = cells[column]
                try:
                    value = float(cell)
                except ValueError as error:
                    raise RoadError(
                        f"{where}, line {line_number}: column {label!r} holds {cell!r}, which is not a number"
                    ) from error
                if not math.isfinite(value):
                    raise RoadError(
                        f"{where}, line {line_number}: column {label!r} holds {cell!r}, which is not finite"
                    )
                values.append(value)
            time, displacement = values
            if times and time <= times[-1]:
                raise RoadError(
                    f"{where}, line {line_number}: time {time!r} is not greater than the previous time "
                    f"{times[-1]!r} (line {previous_line}); times must be strictly increasing"
                )
            times.append(time)
            displacements.append(displacement)
            previous_line = line_number
        if header is None:
            raise RoadError(f"{where}: no header row (the file holds no non-blank, non-comment line)")
        if len(times) < 2:
            raise RoadError(
                f"{where}: {len(times)} data row(s) after the header (line {header_line}); at least 2 are needed"
            )
        return cls(np.array(times), np.array(displacements), name="csv" if name is None else name, source=str(file))

    @property
    def start_time(self) -> float:
        """First sample time (s)."""
        return float(self.times[0])

    @property
    def end_time(self) -> float:
        """Last sample time (s)."""
        return float(self.times[-1])

    @property
    def _owner(self) -> str:
        return f"CsvRoad {self.name!r} ({self.source})"

    def _check_range(self, t: np.ndarray) -> None:
        tolerance = JUMP_TOLERANCE * (self.end_time - self.start_time)
        outside = (t < self.start_time - tolerance) | (t > self.end_time + tolerance)
        if np.any(outside):
            bad = float(t[outside].ravel()[0])
            raise RoadError(
                f"{self._owner}: time {bad!r} s is outside the data range [{self.start_time!r}, {self.end_time!r}] s"
            )

    def _interval(self, t_start: Any, t_end: Any) -> tuple[float, float]:
        start, end = super()._interval(t_start, t_end)
        self._check_range(np.array([start, end]))
        return start, end

    def _displacement(self, t: np.ndarray, left: bool) -> np.ndarray:
        self._check_range(t)
        return np.interp(t, self.times, self.displacements)

    def _rate(self, t: np.ndarray, left: bool) -> np.ndarray:
        self._check_range(t)
        times = self.times
        last = times.size - 2
        segment = np.clip(np.searchsorted(times, t, side="right") - 1, 0, last)
        length = times[segment + 1] - times[segment]
        tolerance = JUMP_TOLERANCE * length
        if left:
            at_start = np.abs(t - times[segment]) <= tolerance
            segment = np.where(at_start, np.maximum(segment - 1, 0), segment)
        else:
            at_end = np.abs(times[segment + 1] - t) <= tolerance
            segment = np.where(at_end, np.minimum(segment + 1, last), segment)
        slopes = np.diff(self.displacements) / np.diff(times)
        return slopes[segment]

    def _symbolic(self, t: Any, piece: int | None) -> tuple[Any, Any]:
        if self._function is None:
            interpolant = ca.interpolant("csv_road", "linear", [self.times.tolist()], self.displacements.tolist())
            # An SX function (CasADi >= 3.6 embeds the interpolant as a call node)
            # serves SX and MX times; if SX cannot hold it, an MX function serves MX.
            try:
                tau = ca.SX.sym("t")
                z = interpolant(tau)
                function = ca.Function("csv_road_zv", [tau], [z, ca.jacobian(z, tau)])
            except (RuntimeError, NotImplementedError, TypeError):
                tau = ca.MX.sym("t")
                z = interpolant(tau)
                function = ca.Function("csv_road_zv", [tau], [z, ca.jacobian(z, tau)])
            _set(self, "_function", function)
        try:
            z, v = self._function(t)
        except (RuntimeError, NotImplementedError, TypeError) as error:
            raise RoadError(
                f"{self._owner}: symbolic() could not build the interpolant for a {type(t).__name__} time "
                f"(use casadi.MX): {error}"
            ) from error
        return z, v


# ---------------------------------------------------------------------------
# factory
# ---------------------------------------------------------------------------

ROAD_KINDS: Mapping[str, type[Road]] = MappingProxyType(
    {road.kind: road for road in (Sine, Square, Sawtooth, ISO8608Road, CsvRoad)}
)
"""Road classes by kind."""

_SPEC_KEYS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "sine": ("kind", "name", "amplitude", "frequency", "phase", "offset"),
        "square": ("kind", "name", "amplitude", "frequency", "phase", "offset", "rise_time"),
        "sawtooth": ("kind", "name", "amplitude", "frequency", "phase", "offset", "rise_time"),
        "iso8608": (
            "kind",
            "name",
            "road_class",
            "speed",
            "seed",
            "duration",
            "min_wavenumber",
            "max_wavenumber",
            "n_waves",
            "spacing",
        ),
        "csv": ("kind", "name", "file", "time_column", "displacement_column"),
    }
)


def road_from_spec(
    spec: Mapping[str, Any],
    *,
    source: str = "<spec>",
    base_dir: str | os.PathLike[str] | None = None,
) -> Road:
    """Build a road from a mapping such as a TOML problem file's road table.

    Parameters
    ----------
    spec : Mapping
        ``{"kind": ..., **settings}``; the settings are the road class's
        constructor arguments (see :data:`ROAD_KINDS`). For ``kind = "csv"`` the
        keys are ``file`` (required), ``time_column``, ``displacement_column``
        and ``name``.
    source : str
        Where the spec came from, for messages.
    base_dir : str or os.PathLike or None
        Directory a relative CSV ``file`` is resolved against (default: the
        current directory).

    Returns
    -------
    Road

    Raises
    ------
    RoadError
        Naming ``source`` for a missing or unknown kind, an unknown key (listing
        the valid ones) or a bad value.
    """
    if not isinstance(spec, Mapping):
        raise RoadError(f"{source}: a road spec must be a table (mapping); got {type(spec).__name__}")
    kinds = ", ".join(repr(kind) for kind in ROAD_KINDS)
    if "kind" not in spec:
        raise RoadError(f"{source}: road spec has no 'kind'; valid kinds: {kinds}")
    kind = spec["kind"]
    if not isinstance(kind, str) or kind not in ROAD_KINDS:
        raise RoadError(f"{source}: unknown road kind {kind!r}; valid kinds: {kinds}")
    valid = _SPEC_KEYS[kind]
    unknown = [key for key in spec if key not in valid]
    if unknown:
        raise RoadError(
            f"{source}: unknown key {unknown[0]!r} for a {kind!r} road; valid keys: {', '.join(map(repr, valid))}"
        )
    settings = {key: value for key, value in spec.items() if key != "kind"}
    try:
        if kind != "csv":
            return ROAD_KINDS[kind](**settings)
        if "file" not in settings:
            raise RoadError(f"road spec of kind 'csv' has no 'file'; valid keys: {', '.join(map(repr, valid))}")
        file = settings.pop("file")
        if not isinstance(file, (str, os.PathLike)):
            raise RoadError(f"file must be a path string; got {file!r}")
        path = Path(file)
        if base_dir is not None and not path.is_absolute():
            path = Path(base_dir) / path
        for key in ("time_column", "displacement_column"):
            if key in settings:
                _text("CsvRoad", key, settings[key])
        return CsvRoad.from_file(path, **settings)
    except RoadError as error:
        raise RoadError(f"{source}: {error}") from error

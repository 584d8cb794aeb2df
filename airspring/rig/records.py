"""Rig records: time, imposed deflection, measured force, and the deflection between samples.

The collocation needs the imposed deflection at its collocation points, which
fall between the samples, and the spring-damper interface wants its rate. Both
come from one curve through the samples (:class:`DeflectionCurve`):

- without a rate column, by default the **interpolating cubic spline**
  (SciPy's ``CubicSpline``, not-a-knot ends) through the samples, its
  derivative the rate; for a noisy deflection, the **smoothing spline**
  (SciPy's ``make_smoothing_spline``: the natural cubic spline minimising
  ``sum (d_i - s(t_i))^2 + lam int s''(t)^2 dt``, ``lam`` given or chosen by
  generalised cross-validation, ``smoothing = "gcv"``). GCV is not the default:
  on noise-free samples it over-smooths at the record's ends (a 4 Hz, 5 mm sine
  at 500 Hz: 78 um deflection and 5 % rate error at t = 0, against 1e-10 m and
  1e-6 relative for the interpolating spline). Errors measured on known sines
  are in ``tests/test_rig.py`` and docs/rig.md;
- with a rate column, the cubic Hermite spline through the samples' values
  and rates (exact at the samples).

The fit compares forces at the sample times with the deflection as measured
there; the curve only feeds the spring's internal dynamics between samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from airspring.errors import ProblemError

__all__ = ["RigRecord", "DeflectionCurve", "deflection_curve"]


@dataclass(frozen=True, eq=False)
class DeflectionCurve:
    """The imposed deflection and its rate at any time of a record (module notes)."""

    spline: Any
    method: str
    smoothing: float | None

    def deflection(self, times: Sequence[float] | np.ndarray) -> np.ndarray:
        return np.asarray(self.spline(np.asarray(times, dtype=float)), dtype=float)

    def rate(self, times: Sequence[float] | np.ndarray) -> np.ndarray:
        return np.asarray(self.spline.derivative()(np.asarray(times, dtype=float)), dtype=float)


def deflection_curve(time: np.ndarray, deflection: np.ndarray, rate: np.ndarray | None = None, *,
                     smoothing: float | str | None = None) -> DeflectionCurve:
    """A :class:`DeflectionCurve` through the samples (module notes).

    ``smoothing`` None: the interpolating cubic spline (not-a-knot); ``"gcv"``:
    the smoothing spline with ``lam`` by generalised cross-validation; a number:
    the smoothing spline with that ``lam`` (s^3: it weighs ``int s''^2 dt``
    against squared metres). A measured ``rate`` gives the cubic Hermite spline.
    """
    from scipy.interpolate import CubicHermiteSpline, CubicSpline, make_smoothing_spline

    if rate is not None:
        return DeflectionCurve(CubicHermiteSpline(time, deflection, rate), "cubic Hermite spline (measured rate)", None)
    if smoothing is None:
        return DeflectionCurve(CubicSpline(time, deflection), "interpolating cubic spline (not-a-knot)", None)
    if smoothing == "gcv":
        return DeflectionCurve(make_smoothing_spline(time, deflection), "smoothing spline (lam by GCV)", None)
    spline = make_smoothing_spline(time, deflection, lam=float(smoothing))
    return DeflectionCurve(spline, f"smoothing spline (lam = {float(smoothing):g})", float(smoothing))


@dataclass(frozen=True, eq=False)
class RigRecord:
    """One rig test: samples of time (s), imposed deflection (m) and measured force (N).

    Attributes
    ----------
    name : str
        Shown in reports and file names.
    time, deflection, force : numpy.ndarray
        The samples, time strictly increasing.
    rate : numpy.ndarray or None
        Measured deflection rate (m/s), if the record has one.
    frequency : float or None
        The drive frequency (Hz) of a sinusoidal record (for the dynamic-stiffness fit).
    weight : float
        Weight of the record's mean square in the objective.
    smoothing : float, "gcv" or None
        How the deflection is interpolated (:func:`deflection_curve`): None the
        interpolating cubic spline, ``"gcv"`` or a number a smoothing spline.
    source : str
        Where the record came from, for messages.
    """

    name: str
    time: np.ndarray
    deflection: np.ndarray
    force: np.ndarray
    rate: np.ndarray | None = None
    frequency: float | None = None
    weight: float = 1.0
    smoothing: float | str | None = None
    source: str = "<arrays>"
    curve: DeflectionCurve = field(init=False, repr=False)

    def __post_init__(self) -> None:
        where = f"rig record {self.name!r} ({self.source})"
        arrays = {}
        for label in ("time", "deflection", "force", "rate"):
            value = getattr(self, label)
            if value is None:
                continue
            array = np.array(value, dtype=float)
            if array.ndim != 1 or array.size < 4:
                raise ProblemError(f"{where}: {label} must be a 1-D array of at least 4 samples; got shape {array.shape}")
            bad = np.nonzero(~np.isfinite(array))[0]
            if bad.size:
                raise ProblemError(f"{where}: {label} must be finite; got {array[bad[0]]!r} at index {bad[0]}")
            arrays[label] = array
            object.__setattr__(self, label, array)
        sizes = {label: a.size for label, a in arrays.items()}
        if len(set(sizes.values())) != 1:
            raise ProblemError(f"{where}: columns must have the same length; got {sizes}")
        steps = np.diff(arrays["time"])
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0)) + 1
            raise ProblemError(f"{where}: time must increase strictly; got {arrays['time'][i]!r} at index {i}")
        if not np.ptp(arrays["deflection"]) > 0:
            raise ProblemError(f"{where}: the imposed deflection is constant ({arrays['deflection'][0]!r} m); "
                               "a rig record must move the spring")
        if self.frequency is not None and not (math.isfinite(self.frequency) and self.frequency > 0):
            raise ProblemError(f"{where}: frequency must be a finite number > 0 Hz; got {self.frequency!r}")
        object.__setattr__(self, "curve", deflection_curve(arrays["time"], arrays["deflection"], arrays.get("rate"),
                                                           smoothing=self.smoothing))

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    @property
    def samples(self) -> int:
        return int(self.time.size)

    def with_force(self, force: np.ndarray) -> RigRecord:
        """The same record with other force samples (a re-fit of resampled data)."""
        return RigRecord(self.name, self.time, self.deflection, np.asarray(force, dtype=float), self.rate,
                         self.frequency, self.weight, self.smoothing, self.source)

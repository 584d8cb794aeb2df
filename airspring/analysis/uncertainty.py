"""Uncertainty of a least-squares fit to measured data: noise, covariance, intervals, profiles.

For any fit that minimises a sum of squared residuals ``SSR(theta) = r^T r``
(a rig fit, a car fit to measured body displacement), at the optimum
``theta_hat`` with the residuals' Jacobian ``J = dr/dtheta`` (N x p):

- **noise level** ``s^2 = SSR / (N - p_eff)``, ``p_eff`` the numerical rank of ``J``;
- **covariance** ``C = s^2 (J^T J)^+`` (Gauss-Newton; the pseudo-inverse is taken
  on the columns scaled by the parameter values, so the rank and the free
  directions are those of relative changes ``d theta_i / theta_i``);
- **intervals** ``theta_i +- t_(N - p_eff, (1 + level) / 2) sqrt(C_ii)``
  (Student t), for every parameter the data determine;
- where ``J`` is rank deficient, the **free directions** are its null space
  (relative coordinates), named by parameter; a parameter with a component in
  a free direction has no interval (None), but functions of the parameters
  whose gradient lies in ``J``'s row space do (:meth:`UncertaintyReport.derived`);
- **profile likelihood** (:func:`profile`): the fit re-solved with one
  parameter held at a grid of values (a callback the caller supplies); the
  interval is where ``SSR`` rises by less than ``s^2 F_(1, N - p_eff)(level)``
  (noise estimated) or ``sigma^2 chi^2_1(level)`` (noise known), found by
  linear interpolation between grid points (for a weighted fit the threshold
  is scaled so that it matches the sandwich variance, an approximation). It is honest where the model is
  nonlinear in the parameter, where the Student t interval is not.

The quantiles come from SciPy (``scipy.stats``).

Use from a fit::

    report = uncertainty(jacobian, residuals, names, values)
    report = with_profiles(report, resolve)     # resolve(name, value) -> SSR or None
    report.as_dict()                            # strict-JSON-ready
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from airspring.errors import ParameterError

__all__ = ["UncertaintyReport", "Profile", "uncertainty", "profile", "with_profiles", "DEFAULT_RANK_TOLERANCE"]

#: Relative singular-value threshold of the numerical rank of the scaled Jacobian.
DEFAULT_RANK_TOLERANCE = 1e-8


@dataclass(frozen=True)
class Profile:
    """One parameter's profile likelihood: grid, SSR at each point, threshold and interval.

    ``lower``/``upper`` are None where the SSR does not cross the threshold
    inside the grid (the interval reaches beyond it); ``failed`` counts
    re-solves that did not converge (left out of the profile).
    """

    name: str
    grid: tuple[float, ...]
    ssr: tuple[float, ...]
    threshold: float
    lower: float | None
    upper: float | None
    failed: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {"grid": list(self.grid), "ssr": list(self.ssr), "ssr_rise_threshold": self.threshold,
                "lower": self.lower, "upper": self.upper, "failed_solves": self.failed}


@dataclass(frozen=True)
class UncertaintyReport:
    """What the data say about the parameters of a least-squares fit (module notes)."""

    names: tuple[str, ...]
    values: np.ndarray
    ssr: float
    n_residuals: int
    rank: int
    dof: int
    noise_std: float
    covariance: np.ndarray
    standard_errors: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    identifiable: tuple[bool, ...]
    singular_values: np.ndarray
    free_directions: tuple[dict[str, float], ...]
    level: float
    t_quantile: float
    known_noise_std: float | None = None
    profiles: Mapping[str, Profile] = field(default_factory=dict)
    _scaled_null: np.ndarray | None = field(default=None, repr=False)
    #: ``diag((J^T W J)^+)``: the curvature of the fitted objective per parameter (the profile's threshold)
    _inverse_curvature: np.ndarray | None = field(default=None, repr=False)
    _weighted: bool = False

    @property
    def correlation(self) -> np.ndarray:
        se = self.standard_errors
        with np.errstate(divide="ignore", invalid="ignore"):
            result = self.covariance / np.outer(se, se)
        result[~np.isfinite(result)] = np.nan
        return result

    def interval(self, name: str) -> tuple[float, float] | None:
        """The Student t interval of one parameter, None if the data do not determine it."""
        i = self.names.index(name)
        return (float(self.lower[i]), float(self.upper[i])) if self.identifiable[i] else None

    def covers(self, truth: Mapping[str, float]) -> dict[str, bool]:
        """Whether each determined parameter's interval holds its true value."""
        return {n: bool(self.lower[i] <= truth[n] <= self.upper[i])
                for i, n in enumerate(self.names) if self.identifiable[i] and n in truth}

    def derived(self, gradient: np.ndarray, names: Sequence[str], values: Sequence[float]) -> dict[str, Any]:
        """Delta-method covariance and intervals of functions ``g(theta)`` with ``gradient = dg/dtheta`` (m x p).

        A function is estimable when its gradient has no component along a free
        direction (relative 1e-6); otherwise its interval is None.
        """
        gradient = np.atleast_2d(np.asarray(gradient, dtype=float))
        covariance = gradient @ self.covariance @ gradient.T
        standard = np.sqrt(np.clip(np.diag(covariance), 0, None))
        result = {}
        for i, name in enumerate(names):
            scaled = gradient[i] * np.where(self.values != 0, np.abs(self.values), 1.0)
            leak = 0.0 if self._scaled_null is None or not self._scaled_null.size else float(
                np.linalg.norm(scaled @ self._scaled_null) / max(np.linalg.norm(scaled), 1e-300))
            estimable = leak < 1e-6
            half = self.t_quantile * standard[i]
            result[name] = {"value": float(values[i]), "standard_error": float(standard[i]) if estimable else None,
                            "lower": float(values[i] - half) if estimable else None,
                            "upper": float(values[i] + half) if estimable else None, "estimable": estimable}
        return {"covariance": covariance, "parameters": result}

    def as_dict(self) -> dict[str, Any]:
        """The report as plain values for ``result.json``."""
        parameters = {}
        for i, name in enumerate(self.names):
            ok = self.identifiable[i]
            parameters[name] = {
                "value": float(self.values[i]),
                "standard_error": float(self.standard_errors[i]) if ok else None,
                "lower": float(self.lower[i]) if ok else None,
                "upper": float(self.upper[i]) if ok else None,
                "identifiable": ok,
            }
            if name in self.profiles:
                parameters[name]["profile"] = self.profiles[name].as_dict()
        return {
            "method": "Gauss-Newton covariance s^2 (J^T J)^+, Student t intervals; profile likelihood by re-solves",
            "level": self.level,
            "residuals": self.n_residuals,
            "rank": self.rank,
            "degrees_of_freedom": self.dof,
            "ssr": self.ssr,
            "ssr_note": "weighted, sum w_i r_i^2, as the fit minimised it" if self._weighted else "sum r_i^2",
            "noise_std": self.noise_std,
            "known_noise_std": self.known_noise_std,
            "t_quantile": self.t_quantile,
            "parameters": parameters,
            "correlation": self.correlation.tolist(),
            "singular_values_scaled": self.singular_values.tolist(),
            "free_directions": [dict(d) for d in self.free_directions],
        }


def uncertainty(
    jacobian: np.ndarray,
    residuals: np.ndarray,
    names: Sequence[str],
    values: Sequence[float],
    *,
    level: float = 0.95,
    rank_tolerance: float = DEFAULT_RANK_TOLERANCE,
    noise_std: float | None = None,
    weights: Sequence[float] | np.ndarray | None = None,
) -> UncertaintyReport:
    """Noise level, covariance, intervals and free directions of a least-squares optimum (module notes).

    Parameters
    ----------
    jacobian : array (N x p)
        ``dr/dtheta`` at the optimum, the residuals ``r`` in the units of the data.
    residuals : array (N,)
        The residuals at the optimum (model minus data, or the reverse).
    names, values : sequences of length p
        The parameters and their fitted values.
    level : float
        Confidence level of the intervals (0.95).
    rank_tolerance : float
        Singular values of the value-scaled Jacobian below this fraction of the
        largest count as zero.
    noise_std : float, optional
        A known noise standard deviation; the covariance then uses it instead
        of the estimate ``s`` (the estimate is reported either way).
    weights : array (N,), optional
        The fit minimised ``sum w_i r_i^2`` (e.g. a mean square per record), with
        the same noise on every residual: the covariance is then the sandwich
        ``s^2 (J^T W J)^+ (J^T W^2 J) (J^T W J)^+``, ``s^2 = sum r_i^2 / (N - p)``,
        and a profile's SSR is the weighted one, its threshold scaled to match.
    """
    from scipy import stats

    J = np.asarray(jacobian, dtype=float)
    r = np.asarray(residuals, dtype=float).ravel()
    names, values = tuple(names), np.asarray(values, dtype=float).ravel()
    if J.ndim != 2 or J.shape != (r.size, len(names)) or values.size != len(names):
        raise ParameterError(f"uncertainty: the Jacobian must be N x p = {r.size} x {len(names)} and values of length "
                             f"{len(names)}; got {J.shape} and {values.size}")
    if not (0 < level < 1):
        raise ParameterError(f"uncertainty: level must be within (0, 1); got {level!r}")
    if not (np.all(np.isfinite(J)) and np.all(np.isfinite(r))):
        raise ParameterError("uncertainty: the Jacobian and the residuals must be finite")
    scale = np.where(values != 0, np.abs(values), np.linalg.norm(J, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    scaled = J * scale[None, :]
    w = np.ones(r.size) if weights is None else np.asarray(weights, dtype=float).ravel()
    if w.size != r.size or not np.all(np.isfinite(w)) or np.any(w <= 0):
        raise ParameterError(f"uncertainty: weights must be {r.size} finite numbers > 0")
    _, s, vt = np.linalg.svd(scaled * np.sqrt(w)[:, None], full_matrices=True)
    rank = int(np.sum(s > rank_tolerance * s[0])) if s.size and s[0] > 0 else 0
    dof = r.size - rank
    if dof <= 0:
        raise ParameterError(f"uncertainty: {r.size} residuals cannot estimate the noise of {rank} parameters")
    ssr = float(r @ (w * r))
    estimate = math.sqrt(float(r @ r) / dof)
    sigma = estimate if noise_std is None else float(noise_std)
    inverse = (vt[:rank].T / s[:rank] ** 2) @ vt[:rank]  # (A^T W A)^+ in scaled coordinates
    if weights is None:
        sandwich = inverse
    else:
        weighted = scaled * w[:, None]
        sandwich = inverse @ (weighted.T @ weighted) @ inverse
    covariance = sigma**2 * sandwich * np.outer(scale, scale)
    null = vt[rank:].T  # scaled (relative) coordinates
    identifiable = tuple(bool(np.linalg.norm(null[i]) < 1e-6) if null.size else True for i in range(len(names)))
    se = np.sqrt(np.clip(np.diag(covariance), 0, None))
    quantile = float(stats.t.ppf((1 + level) / 2, dof)) if noise_std is None else float(stats.norm.ppf((1 + level) / 2))
    directions = []
    for k in range(null.shape[1]):
        column = null[:, k] / null[np.argmax(np.abs(null[:, k])), k]
        directions.append({n: float(v) for n, v in zip(names, column) if abs(v) > 1e-9})
    return UncertaintyReport(
        names=names, values=values, ssr=ssr, n_residuals=int(r.size), rank=rank, dof=dof, noise_std=estimate,
        covariance=covariance, standard_errors=se, lower=values - quantile * se, upper=values + quantile * se,
        identifiable=identifiable, singular_values=s / s[0] if s.size and s[0] > 0 else s,
        free_directions=tuple(directions), level=level, t_quantile=quantile, known_noise_std=noise_std,
        _scaled_null=null, _inverse_curvature=np.diag(inverse) * scale**2, _weighted=weights is not None,
    )


def profile(
    report: UncertaintyReport,
    name: str,
    resolve: Callable[[str, float], float | None],
    *,
    points: int = 6,
    width: float = 4.0,
) -> Profile:
    """The profile likelihood of one parameter (module notes).

    ``resolve(name, value)`` re-solves the fit with ``name`` held at ``value``
    and returns its SSR, or None if the solve did not converge. The grid has
    ``points`` values on each side of the estimate, out to ``width`` standard
    errors (geometric for a positive parameter, so it never crosses zero).
    """
    from scipy import stats

    i = report.names.index(name)
    if not report.identifiable[i]:
        raise ParameterError(f"profile: {name} is not determined by the data (it moves along a free direction)")
    value, se = float(report.values[i]), float(report.standard_errors[i])
    steps = np.linspace(-width, width, 2 * points + 1)
    if value > 0:
        grid = value * np.exp(steps * se / value)
    else:
        grid = value + steps * se
    quantile = (float(stats.f.ppf(report.level, 1, report.dof)) if report.known_noise_std is None
                else float(stats.chi2.ppf(report.level, 1)))
    # the SSR rises as (theta - theta_hat)^2 / diag((J^T W J)^+); its threshold matches the variance se^2,
    # which is s^2 F (or sigma^2 chi^2) for an unweighted fit
    curvature = report._inverse_curvature[i] if report._inverse_curvature is not None else None
    threshold = quantile * se**2 / curvature if curvature else quantile * report.noise_std**2
    kept, ssr, failed = [], [], 0
    for g in grid:
        if abs(g - value) <= 1e-14 * max(abs(value), 1.0):
            kept.append(float(g))
            ssr.append(report.ssr)
            continue
        result = resolve(name, float(g))
        if result is None or not math.isfinite(result):
            failed += 1
            continue
        kept.append(float(g))
        ssr.append(float(result))
    grid_kept, rise = np.array(kept), np.array(ssr) - report.ssr
    centre = int(np.argmin(np.abs(grid_kept - value)))

    def crossing(indices: range) -> float | None:
        previous = centre
        for j in indices:
            if rise[j] >= threshold:
                a, b = rise[previous], rise[j]
                fraction = (threshold - a) / (b - a) if b != a else 0.0
                return float(grid_kept[previous] + fraction * (grid_kept[j] - grid_kept[previous]))
            previous = j
        return None

    return Profile(name, tuple(kept), tuple(ssr), threshold, crossing(range(centre - 1, -1, -1)),
                   crossing(range(centre + 1, grid_kept.size)), failed)


def with_profiles(report: UncertaintyReport, resolve: Callable[[str, float], float | None], *,
                  names: Sequence[str] | None = None, points: int = 6, width: float = 4.0) -> UncertaintyReport:
    """``report`` with the profile of every determined parameter (or of ``names``)."""
    chosen = [n for i, n in enumerate(report.names) if report.identifiable[i]] if names is None else list(names)
    return replace(report, profiles={n: profile(report, n, resolve, points=points, width=width) for n in chosen})

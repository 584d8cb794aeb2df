"""The collocation constraints of one road as one CasADi Function with an assembled Jacobian.

Ipopt evaluates the constraint Jacobian once per iteration. Left to CasADi's
automatic differentiation of the NLP graph, that Jacobian is computed by forward
sweeps through the MX graph of every road: a mapped interval function, the
repetitions of the scale and the parameters, the jump map, the continuity
differences. On the article's case (2,000 intervals, 480,000 nonzeros) that
costs about 0.13 s per evaluation, a quarter of Ipopt's time.

The Jacobian of the collocation constraints is block-banded, and every block is
the Jacobian of one interval's equations with respect to that interval's
unknowns. The builders here therefore differentiate one interval once,
symbolically and in scalar operations (SX), map that Jacobian over the mesh, and
place its nonzeros into the road's Jacobian by an index permutation computed
once with NumPy (:func:`_assemble`). CasADi takes it through the Function's
``custom_jacobian`` option, so the NLP built on it is the same NLP: same
constraints, same values, same sparsity; only the way the Jacobian is evaluated
changes. Each builder has a ``plain_`` twin without it, the reference of
``tests/test_constraints.py`` and what the exact Hessian is written from.

Two forms of the equations (model.md section 7; :mod:`airspring.fit.collocation`):

* :func:`road_constraints`, every interval start a variable, with continuity::

      residual_k   = X_k C - h_k f(X_kj, u_kj, p_k, eps) / scale       (n_x by d)
      continuity_k = X_(k+1)0 - X_k D - kick(jump_(k+1), p_(k+1)) / scale

* :func:`chained_road_constraints`, for Radau points, whose last point is the
  interval's end (``tau_d = 1``): the start of interval ``k + 1`` *is* the last
  point of interval ``k`` plus the jump map's kick, so it is not a variable and
  there is no continuity equation. Only the road's first start is a variable.
  The NLP has ``n_x`` fewer variables and equations per interval (68,006 to
  56,024 on the article's case), and each block of the KKT matrix is smaller:
  with MUMPS's AMF ordering the solve takes 0.66 to 0.85 times as long.

``kick`` is the model's jump map at a zero state (model.md section 4).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from airspring.fit.collocation import CollocationScheme, interval_function, kicks_at
from airspring.physics.model import Model

__all__ = ["road_constraints", "plain_road_constraints", "chained_road_constraints", "plain_chained_road_constraints",
           "chains_starts", "chained_starts", "builders"]

_NAMES = ["start", "points", "parameters", "eps", "scale"]


def chains_starts(scheme: CollocationScheme) -> bool:
    """Whether the scheme's last point is the interval's end (Radau), so the starts can be chained."""
    return bool(np.isclose(scheme.tau[-1], 1.0))


def _require_chained(scheme: CollocationScheme) -> None:
    if not chains_starts(scheme):
        raise ValueError(f"chained starts need a scheme whose last point is 1 (Radau), not {scheme.name}")


def builders(*, chained: bool, assembled: bool = True) -> tuple[Any, Any]:
    """The road-constraint builder of a transcription and its plain twin (which the exact Hessian is
    written from): chained or not, with the assembled Jacobian or CasADi's own."""
    plain = plain_chained_road_constraints if chained else plain_road_constraints
    if not assembled:
        return plain, plain
    return (chained_road_constraints if chained else road_constraints), plain


def _symbols(model: Model, scheme: CollocationScheme, n: int, start_columns: int) -> list[ca.MX]:
    n_x, d = model.n_states, scheme.degree
    return [ca.MX.sym("start", n_x, start_columns), ca.MX.sym("points", n_x, n * d),
            ca.MX.sym("parameters", len(model.parameters), n), ca.MX.sym("eps"), ca.MX.sym("scale", n_x)]


def _kicks(model: Model, jumps: np.ndarray, parameters: Any, scale: Any) -> Any:
    """The scaled state jump at every interval start after the first, ``n_x`` by ``N - 1``."""
    n = jumps.shape[1]
    return kicks_at(model, jumps, parameters) / ca.repmat(scale, 1, n - 1) if n > 1 else ca.DM(model.n_states, 0)


def chained_starts(model: Model, scheme: CollocationScheme, jumps: np.ndarray, first: Any, points: Any,
                   parameters: Any, scale: Any) -> Any:
    """Every interval's start (``n_x`` by N) when chained: the first, then each interval's last point
    plus the kick of the jump before the next."""
    d = scheme.degree
    last = points[:, d - 1 :: d]
    return ca.horzcat(first, last[:, :-1] + _kicks(model, jumps, parameters, scale))


def _residual_and_end(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                      starts: Any, symbols: list[ca.MX]) -> tuple[Any, Any]:
    _, points, parameters, eps, scale = symbols
    return interval_function(model, scheme).map(lengths.size)(
        starts, points, ca.DM(lengths).T, ca.DM(inputs), parameters, eps, scale)


def _road_expression(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                     jumps: np.ndarray, symbols: list[ca.MX]) -> ca.MX:
    start, _, parameters, _, scale = symbols
    residual, end = _residual_and_end(model, scheme, lengths, inputs, start, symbols)
    continuity = start[:, 1:] - end[:, :-1] - _kicks(model, jumps, parameters, scale)
    return ca.vertcat(ca.vec(residual), ca.vec(continuity))


def _chained_expression(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                        jumps: np.ndarray, symbols: list[ca.MX]) -> ca.MX:
    first, points, parameters, _, scale = symbols
    starts = chained_starts(model, scheme, jumps, first, points, parameters, scale)
    return ca.vec(_residual_and_end(model, scheme, lengths, inputs, starts, symbols)[0])


def _checked(lengths: Any, jumps: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(lengths, dtype=float), np.atleast_2d(np.asarray(jumps, dtype=float))


def plain_road_constraints(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                           jumps: np.ndarray, name: str = "road") -> ca.Function:
    """``name(start, points, parameters, eps, scale) -> g``, differentiated by CasADi's own AD.

    ``start`` (``n_x`` by N) and ``points`` (``n_x`` by ``N d``) are scaled states,
    ``parameters`` the model's parameters per interval (``n_p`` by N), ``lengths``
    the interval lengths, ``inputs`` the road inputs at the collocation points
    (``n_u`` by ``N d``), ``jumps`` the road jump before every interval (one row per
    jump input of the model, N columns; the first is not used). ``g`` stacks
    ``vec(residual)`` (``n_x d N``) and ``vec(continuity)`` (``n_x (N - 1)``).
    """
    lengths, jumps = _checked(lengths, jumps)
    symbols = _symbols(model, scheme, lengths.size, lengths.size)
    g = _road_expression(model, scheme, lengths, inputs, jumps, symbols)
    return ca.Function(name, symbols, [g], _NAMES, ["g"])


def plain_chained_road_constraints(model: Model, scheme: CollocationScheme, lengths: np.ndarray,
                                   inputs: np.ndarray, jumps: np.ndarray, name: str = "road") -> ca.Function:
    """``name(start, points, parameters, eps, scale) -> vec(residual)`` with chained starts (module
    notes), ``start`` the road's first (``n_x`` by 1); CasADi's own AD. Radau schemes only."""
    _require_chained(scheme)
    lengths, jumps = _checked(lengths, jumps)
    symbols = _symbols(model, scheme, lengths.size, 1)
    g = _chained_expression(model, scheme, lengths, inputs, jumps, symbols)
    return ca.Function(name, symbols, [g], _NAMES, ["g"])


def _interval_jacobian(model: Model, scheme: CollocationScheme, n_jump: int, chained: bool) -> ca.Function:
    """One interval's equations differentiated in SX.

    Not chained: arguments ``(x0, xc, x1, p_k, p_(k+1), h, u, jump_(k+1), eps, scale)``;
    the Jacobian of ``[vec(residual_k); continuity_k]`` with respect to
    ``[x0; vec(xc); x1; p_k; p_(k+1); eps; scale]``.
    Chained: arguments ``(x_before, xc, p_k, h, u, jump_k, eps, scale)``, the start
    being ``x_before + kick(jump_k, p_k) / scale``; the Jacobian of ``vec(residual_k)``
    with respect to ``[x_before; vec(xc); p_k; eps; scale]``.
    """
    n_x, d, n_p = model.n_states, scheme.degree, len(model.parameters)
    step = interval_function(model, scheme).expand()
    jump_map = model.jump_function.expand()
    xc, p_k = ca.SX.sym("xc", n_x, d), ca.SX.sym("p_k", n_p)
    h, u, jump = ca.SX.sym("h"), ca.SX.sym("u", len(model.inputs), d), ca.SX.sym("jump", n_jump)
    eps, scale = ca.SX.sym("eps"), ca.SX.sym("scale", n_x)
    if chained:
        before = ca.SX.sym("x_before", n_x)
        x0 = before + jump_map(ca.SX.zeros(n_x), jump, p_k) / scale
        residual = step(x0, xc, h, u, p_k, eps, scale)[0]
        unknowns = ca.vertcat(before, ca.vec(xc), p_k, eps, scale)
        return ca.Function(f"{model.name}_chained_interval_jacobian", [before, xc, p_k, h, u, jump, eps, scale],
                           [ca.jacobian(ca.vec(residual), unknowns)])
    x0, x1, p_next = ca.SX.sym("x0", n_x), ca.SX.sym("x1", n_x), ca.SX.sym("p_next", n_p)
    residual, x_end = step(x0, xc, h, u, p_k, eps, scale)
    kick = jump_map(ca.SX.zeros(n_x), jump, p_next)
    equations = ca.vertcat(ca.vec(residual), x1 - x_end - kick / scale)
    unknowns = ca.vertcat(x0, ca.vec(xc), x1, p_k, p_next, eps, scale)
    return ca.Function(f"{model.name}_interval_jacobian", [x0, xc, x1, p_k, p_next, h, u, jump, eps, scale],
                       [ca.jacobian(equations, unknowns)])


def _assemble(local: ca.Sparsity, columns: np.ndarray, rows: np.ndarray, shape: tuple[int, int]) -> tuple[ca.Sparsity, np.ndarray]:
    """Where the mapped interval Jacobians' nonzeros go in the road's Jacobian.

    ``columns[k, j]`` is the road column of interval ``k``'s local unknown ``j``,
    ``rows[k, i]`` the road row of its local equation ``i`` (-1: dropped). Returns
    the road Jacobian's sparsity and, for each of its nonzeros in CasADi's
    column-major order, the index of the nonzero of the mapped Jacobian (N interval
    Jacobians side by side) it is.
    """
    local_rows, local_columns = (np.asarray(a, dtype=np.int64) for a in local.get_triplet())
    n = columns.shape[0]
    global_rows, global_columns = rows[:, local_rows], columns[:, local_columns]
    source = np.arange(n * local_rows.size, dtype=np.int64).reshape(n, local_rows.size)
    keep = global_rows >= 0
    global_rows, global_columns, source = global_rows[keep], global_columns[keep], source[keep]
    n_rows, n_columns = shape
    order = np.argsort(global_columns * n_rows + global_rows, kind="stable")  # column-major, as CasADi stores
    column_starts = np.concatenate([[0], np.cumsum(np.bincount(global_columns, minlength=n_columns))])
    sparsity = ca.Sparsity(n_rows, n_columns, column_starts.tolist(), global_rows[order].tolist())
    return sparsity, source[order]


def _offsets(n_x: int, d: int, n_p: int, n: int, start_columns: int) -> list[int]:
    """The first road column of each argument ``[start, points, parameters, eps, scale]`` and the total."""
    return list(np.cumsum([0, n_x * start_columns, n_x * d * n, n_p * n, 1, n_x]))


def _with_jacobian(name: str, symbols: list[ca.MX], g: ca.MX, mapped: ca.MX, sparsity: ca.Sparsity,
                   source: np.ndarray, offsets: list[int]) -> ca.Function:
    jacobian = ca.sparsity_cast(mapped.nz[source.tolist()], sparsity)
    jacobian_function = ca.Function(f"jac_{name}", [*symbols, ca.MX.sym("g", g.sparsity())],
                                    ca.horzsplit(jacobian, [int(o) for o in offsets]))
    return ca.Function(name, symbols, [g], _NAMES, ["g"],
                       {"custom_jacobian": jacobian_function, "jac_penalty": 0, "never_inline": True})


def road_constraints(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                     jumps: np.ndarray, name: str = "road") -> ca.Function:
    """:func:`plain_road_constraints` with its Jacobian assembled from one interval's (module notes).

    The Jacobian with respect to every argument (the states, the parameters, ``eps``
    and ``scale``) is assembled, so the Function can be differentiated with respect
    to any of them.
    """
    lengths, jumps = _checked(lengths, jumps)
    n, n_x, d, n_p = lengths.size, model.n_states, scheme.degree, len(model.parameters)
    symbols = _symbols(model, scheme, n, n)
    start, points, parameters, eps, scale = symbols
    local = _interval_jacobian(model, scheme, jumps.shape[0], chained=False)
    offsets = _offsets(n_x, d, n_p, n, n)
    k = np.arange(n, dtype=np.int64)[:, None]
    state, point, parameter = np.arange(n_x), np.arange(n_x * d), np.arange(n_p)
    columns = np.hstack([k * n_x + state, offsets[1] + k * n_x * d + point, (k + 1) * n_x + state,
                         offsets[2] + k * n_p + parameter, offsets[2] + (k + 1) * n_p + parameter,
                         np.full((n, 1), offsets[3]), offsets[4] + np.broadcast_to(state, (n, n_x))])
    residual_rows = n_x * d
    continuity = np.where(k < n - 1, n * residual_rows + k * n_x + state, -1)  # the last has none
    rows = np.hstack([k * residual_rows + np.arange(residual_rows), continuity])
    sparsity, source = _assemble(local.sparsity_out(0), columns, rows,
                                 (n * residual_rows + (n - 1) * n_x, int(offsets[-1])))
    # the next interval's start and parameters; the last interval's are padding (its continuity rows are dropped)
    following_start = ca.horzcat(start[:, 1:], ca.DM.zeros(n_x, 1))
    following_parameters = ca.horzcat(parameters[:, 1:], parameters[:, -1:])
    following_jumps = np.hstack([jumps[:, 1:], np.zeros((jumps.shape[0], 1))])
    mapped = local.map(n)(start, points, following_start, parameters, following_parameters, ca.DM(lengths).T,
                          ca.DM(inputs), ca.DM(following_jumps), eps, scale)
    g = _road_expression(model, scheme, lengths, inputs, jumps, symbols)
    return _with_jacobian(name, symbols, g, mapped, sparsity, source, offsets)


def chained_road_constraints(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                             jumps: np.ndarray, name: str = "road") -> ca.Function:
    """:func:`plain_chained_road_constraints` with its Jacobian assembled from one interval's."""
    _require_chained(scheme)
    lengths, jumps = _checked(lengths, jumps)
    n, n_x, d, n_p = lengths.size, model.n_states, scheme.degree, len(model.parameters)
    symbols = _symbols(model, scheme, n, 1)
    first, points, parameters, eps, scale = symbols
    local = _interval_jacobian(model, scheme, jumps.shape[0], chained=True)
    offsets = _offsets(n_x, d, n_p, n, 1)
    k = np.arange(n, dtype=np.int64)[:, None]
    state, point, parameter = np.arange(n_x), np.arange(n_x * d), np.arange(n_p)
    # interval k starts from the road's first start (k = 0) or from interval k - 1's last point
    before = np.where(k == 0, state, offsets[1] + ((k - 1) * d + d - 1) * n_x + state)
    columns = np.hstack([before, offsets[1] + k * n_x * d + point, offsets[2] + k * n_p + parameter,
                         np.full((n, 1), offsets[3]), offsets[4] + np.broadcast_to(state, (n, n_x))])
    rows = k * n_x * d + np.arange(n_x * d)
    sparsity, source = _assemble(local.sparsity_out(0), columns, rows, (n * n_x * d, int(offsets[-1])))
    last = points[:, d - 1 :: d]
    starting = ca.horzcat(first, last[:, :-1])
    first_jumps = np.hstack([np.zeros((jumps.shape[0], 1)), jumps[:, 1:]])  # no kick into the first interval
    mapped = local.map(n)(starting, points, parameters, ca.DM(lengths).T, ca.DM(inputs), ca.DM(first_jumps), eps, scale)
    g = _chained_expression(model, scheme, lengths, inputs, jumps, symbols)
    return _with_jacobian(name, symbols, g, mapped, sparsity, source, offsets)

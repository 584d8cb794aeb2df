"""The collocation constraints of one road as one CasADi Function with an assembled Jacobian.

Ipopt evaluates the constraint Jacobian once per iteration. Left to CasADi's
automatic differentiation of the NLP graph, that Jacobian is computed by forward
sweeps through the MX graph of every road: a mapped interval function, the
repetitions of the scale and the parameters, the jump map, the continuity
differences. On the article's case (2,000 intervals, 480,000 nonzeros) that
costs about 0.13 s per evaluation, a quarter of Ipopt's time.

The Jacobian of the collocation constraints is block-banded, and every block is
the Jacobian of one interval's equations with respect to that interval's
unknowns. :func:`road_constraints` therefore differentiates one interval once,
symbolically and in scalar operations (SX), maps that Jacobian over the mesh, and
places its nonzeros into the road's Jacobian by an index permutation computed
once with NumPy. CasADi takes it through the Function's ``custom_jacobian``
option, so the NLP built on it is the same NLP: same constraints, same values,
same sparsity; only the way the Jacobian is evaluated changes.
:func:`plain_road_constraints` is the same Function without it, for comparison
(``tests/test_constraints.py`` checks that both give the same Jacobian).

The interval equations are those of :func:`~airspring.fit.collocation.interval_function`
and the continuity those of :func:`~airspring.fit.collocation.collocation_equations`::

    residual_k   = X_k C - h_k f(X_kj, u_kj, p_k, eps) / scale       (n_x by d)
    continuity_k = X_(k+1)0 - X_k D - kick(jump_(k+1), p_(k+1)) / scale

with ``kick`` the model's jump map at a zero state (model.md section 4).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from airspring.fit.collocation import CollocationScheme, interval_function
from airspring.physics.model import Model

__all__ = ["road_constraints", "plain_road_constraints"]


def _symbols(model: Model, scheme: CollocationScheme, n: int) -> list[ca.MX]:
    n_x, d = model.n_states, scheme.degree
    return [ca.MX.sym("start", n_x, n), ca.MX.sym("points", n_x, n * d), ca.MX.sym("parameters", len(model.parameters), n),
            ca.MX.sym("eps"), ca.MX.sym("scale", n_x)]


def _kicks(model: Model, jumps: np.ndarray, parameters: Any, scale: Any) -> Any:
    """The scaled state jump at every interval start after the first, ``n_x`` by ``N - 1``."""
    n = jumps.shape[1]
    if n < 2:
        return ca.DM(model.n_states, 0)
    kick = model.jump_function.map(n - 1)(ca.DM.zeros(model.n_states, n - 1), ca.DM(jumps[:, 1:]), parameters[:, 1:])
    return kick / ca.repmat(scale, 1, n - 1)


def _road_expression(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                     jumps: np.ndarray, symbols: list[ca.MX]) -> ca.MX:
    start, points, parameters, eps, scale = symbols
    n = lengths.size
    residual, end = interval_function(model, scheme).map(n)(
        start, points, ca.DM(lengths).T, ca.DM(inputs), parameters, eps, scale)
    continuity = start[:, 1:] - end[:, :-1] - _kicks(model, jumps, parameters, scale)
    return ca.vertcat(ca.vec(residual), ca.vec(continuity))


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
    jumps = np.atleast_2d(np.asarray(jumps, dtype=float))
    symbols = _symbols(model, scheme, lengths.size)
    g = _road_expression(model, scheme, np.asarray(lengths, dtype=float), inputs, jumps, symbols)
    return ca.Function(name, symbols, [g], ["start", "points", "parameters", "eps", "scale"], ["g"])


def _interval_jacobian(model: Model, scheme: CollocationScheme, n_jump: int) -> tuple[ca.Function, list[int]]:
    """One interval's equations differentiated in SX, and the sizes of its arguments' blocks.

    Arguments ``(x0, xc, x1, p_k, p_(k+1), h, u, jump, eps, scale)``; the output is the
    Jacobian of ``[vec(residual_k); continuity_k]`` with respect to
    ``[x0; vec(xc); x1; p_k; p_(k+1); eps; scale]``.
    """
    n_x, d, n_p = model.n_states, scheme.degree, len(model.parameters)
    step = interval_function(model, scheme).expand()
    jump_map = model.jump_function.expand()
    x0, xc, x1 = ca.SX.sym("x0", n_x), ca.SX.sym("xc", n_x, d), ca.SX.sym("x1", n_x)
    p_k, p_next = ca.SX.sym("p_k", n_p), ca.SX.sym("p_next", n_p)
    h, u, jump = ca.SX.sym("h"), ca.SX.sym("u", len(model.inputs), d), ca.SX.sym("jump", n_jump)
    eps, scale = ca.SX.sym("eps"), ca.SX.sym("scale", n_x)
    residual, x_end = step(x0, xc, h, u, p_k, eps, scale)
    kick = jump_map(ca.SX.zeros(n_x), jump, p_next)
    equations = ca.vertcat(ca.vec(residual), x1 - x_end - kick / scale)
    unknowns = ca.vertcat(x0, ca.vec(xc), x1, p_k, p_next, eps, scale)
    function = ca.Function(f"{model.name}_interval_jacobian", [x0, xc, x1, p_k, p_next, h, u, jump, eps, scale],
                           [ca.jacobian(equations, unknowns)])
    return function, [n_x, n_x * d, n_x, n_p, n_p, 1, n_x]


def _placement(local: ca.Sparsity, blocks: list[int], n_x: int, d: int, n_p: int, n: int) -> tuple[ca.Sparsity, np.ndarray]:
    """Where the mapped interval Jacobians' nonzeros go in the road's Jacobian.

    The road's columns are ``[vec(start); vec(points); vec(parameters); eps; scale]``
    and its rows ``[vec(residual); vec(continuity)]``. Returns the road Jacobian's
    sparsity and, for each of its nonzeros in CasADi's column-major order, the index
    of the nonzero of the mapped Jacobian (N interval Jacobians side by side) it is.
    The last interval has no continuity rows; its entries there are dropped.
    """
    rows, columns = (np.asarray(a, dtype=np.int64) for a in local.get_triplet())
    k = np.arange(n, dtype=np.int64)[:, None]
    residual_rows = n_x * d
    points_offset = n_x * n
    parameters_offset = points_offset + n_x * d * n
    eps_column = parameters_offset + n_p * n
    scale_offset = eps_column + 1
    # per argument block: the global column of its first entry for interval k
    block_base = [k * n_x, points_offset + k * n_x * d, (k + 1) * n_x, parameters_offset + k * n_p,
                  parameters_offset + (k + 1) * n_p, np.full_like(k, eps_column), np.full_like(k, scale_offset)]
    edges = np.cumsum([0, *blocks])
    block = np.searchsorted(edges, columns, side="right") - 1
    global_columns = np.empty((n, columns.size), dtype=np.int64)
    for b, base in enumerate(block_base):
        mask = block == b
        global_columns[:, mask] = base + (columns[mask] - edges[b])
    is_residual = rows < residual_rows
    global_rows = np.where(is_residual, k * residual_rows + rows, n * residual_rows + k * n_x + (rows - residual_rows))
    keep = ~((k == n - 1) & ~is_residual)
    source = np.arange(n * rows.size, dtype=np.int64).reshape(n, rows.size)
    global_rows, global_columns, source = global_rows[keep], global_columns[keep], source[keep]
    n_rows, n_columns = n * residual_rows + (n - 1) * n_x, scale_offset + n_x
    order = np.argsort(global_columns * n_rows + global_rows, kind="stable")  # column-major, as CasADi stores
    column_starts = np.concatenate([[0], np.cumsum(np.bincount(global_columns, minlength=n_columns))])
    sparsity = ca.Sparsity(n_rows, n_columns, column_starts.tolist(), global_rows[order].tolist())
    return sparsity, source[order]


def road_constraints(model: Model, scheme: CollocationScheme, lengths: np.ndarray, inputs: np.ndarray,
                     jumps: np.ndarray, name: str = "road") -> ca.Function:
    """:func:`plain_road_constraints` with its Jacobian assembled from one interval's (module notes).

    The Jacobian with respect to every argument (the states, the parameters, ``eps``
    and ``scale``) is assembled, so the Function can be differentiated with respect
    to any of them.
    """
    lengths = np.asarray(lengths, dtype=float)
    jumps = np.atleast_2d(np.asarray(jumps, dtype=float))
    n, n_x, d, n_p = lengths.size, model.n_states, scheme.degree, len(model.parameters)
    symbols = _symbols(model, scheme, n)
    start, points, parameters, eps, scale = symbols
    local, blocks = _interval_jacobian(model, scheme, jumps.shape[0])
    sparsity, source = _placement(local.sparsity_out(0), blocks, n_x, d, n_p, n)
    # the next interval's start and parameters; the last interval's are padding (its continuity rows are dropped)
    following_start = ca.horzcat(start[:, 1:], ca.DM.zeros(n_x, 1))
    following_parameters = ca.horzcat(parameters[:, 1:], parameters[:, -1:])
    following_jumps = np.hstack([jumps[:, 1:], np.zeros((jumps.shape[0], 1))])
    mapped = local.map(n)(start, points, following_start, parameters, following_parameters, ca.DM(lengths).T,
                          ca.DM(inputs), ca.DM(following_jumps), eps, scale)
    jacobian = ca.sparsity_cast(mapped.nz[source.tolist()], sparsity)
    n_columns = [0, n_x * n, n_x * n * (d + 1), n_x * n * (d + 1) + n_p * n, sparsity.size2() - n_x, sparsity.size2()]
    g = _road_expression(model, scheme, lengths, inputs, jumps, symbols)
    jacobian_function = ca.Function(f"jac_{name}", [*symbols, ca.MX.sym("g", g.sparsity())],
                                    ca.horzsplit(jacobian, n_columns))
    return ca.Function(name, symbols, [g], ["start", "points", "parameters", "eps", "scale"], ["g"],
                       {"custom_jacobian": jacobian_function, "jac_penalty": 0, "never_inline": True})

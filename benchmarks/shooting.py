"""Expert single-shooting baseline for the article's air-spring identification.

Self-contained (casadi, numpy, tomllib, standard library; it does not import
``airspring``) reference solver for ``problems/paper.toml``: the six air-spring
design parameters are fitted so that the GENSYS air car's body displacement
matches the passive quarter car's on the sine, square and sawtooth roads
(equations: the project's design note ``model.md``, sections 1, 2, 4, 5).

Method
------
* **Models, exact.** Passive car (4 states) and GENSYS air car (6 states) as in
  model.md, with the exact ``|w'|^beta sign(w')`` and ``v|v|`` (no smoothing).
  Front-left corner of ``models/article_vehicle.toml``, ``m_s = M/4 = 365 kg``,
  ``zeta`` from ``[nonlinearity]`` (per-term overrides honoured if present),
  constants from ``models/air_spring_constants.toml``, ``beta = 2``.
* **Roads, exact, piecewise.** Each road is cut at its jumps into smooth pieces
  (sine: 1 piece; square: 40, constant at +-A; sawtooth: 21, ramps; 62 in all for
  20 s). All jumps (k/2 s, 0.5 + k s) lie on the 1 ms sample grid. At a jump J
  the wheel velocity gets ``c_t J / m_u`` (both cars); positions are continuous.
  Both cars start at rest on the road's height (the square starts at +A with no
  kick). Every piece is a fresh CVODES start (``CVodeReInit``) after the kick.
* **One integrator per piece shape, built once.** Pieces are integrated in local
  time ``tau = t - t_start`` with the road as parameters: ``sine`` (A, omega,
  offset) and ``affine`` ``z_r = z0 + slope tau`` (square: slope 0; sawtooth:
  slope 2 A f), keyed by (shape, piece length): 3 integrators for the article's
  case (sine 20 s, affine 0.5 s, affine 1 s), shared by all pieces.
* **Sensitivities as one ODE.** The air car's ODE is augmented with
  ``S = dx/dq`` (6 x 4, q = log(C_z1, C_z2, M, b_z)): ``dS/dt = f_x S + f_q``,
  ``S(0) = 0``, in the same CVODES problem, so the sensitivities are under the
  same error control as the states. The kick does not depend on q: S passes a
  jump unchanged. (The response depends on the design only through these 4
  coefficients: a two-parameter family of designs is equivalent, and the box
  pins it: D_b, h_b, l_s end at their upper bounds.)
* **Objective, ``--method quadrature`` (default).**
  ``J = sum_r (w_r / T) int_0^T e^2 dt``, ``e = z_s,passive - z_s,air``. The
  passive car is integrated together with the air car, and the Gauss-Newton
  pieces as 15 more ODE states, ``int e^2``, ``int e S_z`` (4) and
  ``int S_z S_z^T`` (10, upper triangle), ``S_z = dz_s,air/dq``: 4 + 30 + 15 = 49
  states, no output grid, one output at the end of each piece. Then
  ``dJ/dq = -2 sum_r (w_r/T) int e S_z``, Gauss-Newton ``d2J/dq2 =
  2 sum_r (w_r/T) int S_z S_z^T``, mapped to theta with dq/dtheta from CasADi on
  the coefficient expressions (they reproduce model.md's vector A: C_z1 9288.42,
  C_z2 52561.7, M 34.1244, b_z 12234.3). The integral
  differs from the 1 ms trapezoid of the grid method by O(dt^2): 4.7e-8 relative
  in J at the initial design (20 s; 2.8e-7 on 4 s), 3.2e-8 in the gradient.
  One CasADi ``Function`` (an MX graph built once) chains the 62 integrator
  calls and the kicks, so one call evaluates J, its gradient and the
  Gauss-Newton Hessian.
* **``--method grid``**: the original formulation (with the same CVODES and
  Ipopt settings), residual
  ``r_i = sqrt(w_r q_i / T) (z_s,passive - z_s,air)(t_i)`` at the 1 ms samples
  (trapezoid weights q_i), ``||r||^2 = J``, Jacobian from S at the samples; the
  passive car simulated once at setup (BDF, reltol 1e-10, abstol 1e-12, the
  tolerances of paper.toml's ``[validation]``).
* **CVODES**: Adams, functional iteration, reltol 1e-7, abstol 1e-9 (as
  specified) on displacements, ``abstol * omega_t`` on velocities (below),
  ``nonlin_conv_coeff = 0.3`` (CVODES default 0.1), ``max_num_steps`` 1e5.
  Right-hand sides compiled to C (CasADi ``jit``, gcc ``-O2``; ``--no-jit``).
* **Ipopt.** ``nlpsol("ipopt")`` over theta in [0, 1]^6 (log-scaled design),
  tol 1e-7, from the initial design of paper.toml, exact-Hessian mode fed with
  the Gauss-Newton Hessian plus ``1e-5 I`` (``--regularisation``),
  ``mu_strategy = adaptive``, ``accept_after_max_steps = 2``. Three
  ``casadi.Callback``: the objective (with a Jacobian, because CasADi's Ipopt
  interface also builds ``nlp_grad`` for the final multipliers), ``grad_f`` and
  ``hess_lag`` (upper triangle). All share one cached evaluation: J, gradient
  and Hessian are computed together, once per new theta. ``evaluations`` counts
  those (Ipopt's own call counts are in ``ipopt_calls``).

Results (article's case, 20 s; this machine: 2 cores, shared with another
benchmark; load average 0.8-3.1 during the runs, our own run included)
------------------------------------------------------------------------
Solve_Succeeded, 17 iterations, 22 evaluations (Ipopt: 28 f, 19 grad_f, 17
hess_l calls). Medians of 8 runs: setup 0.8 s (integrators, C compilation),
solve 18.7 s, total 19.5 s (range 15.8-22.4), 0.85 s per evaluation (~1.0 s at
the initial design, ~0.55 s near the optimum). The previous version, run
interleaved with these (3 runs): 21 iterations, 26 evaluations, 1.54 s per
evaluation, total 41.7 s.
J = 5.48426e-4 m^2 at p_i 6.3288e5 Pa, D_b 0.2 m, h_b 0.75 m, V_r 0.027238 m^3,
l_s 5.0 m, d_s 0.018847 m (D_b, h_b, l_s within 1e-7 of their upper bounds in
theta). The previous version's monotone barrier stopped at mu ~ 1e-8 with those
three ~1e-4 inside the bounds: J = 5.48454e-4 (+5e-5 relative), the same
optimum. On a 4 s horizon: 20 iterations, 28 evaluations, total 5.9 s (was 23,
25, 11.2 s), J = 6.32260e-4.

What was measured, and what did not help
----------------------------------------
Per-evaluation times are medians of interleaved repeats, whole runs medians of
3 interleaved runs (load 1.5-3); "A -> B" switches one change off (A) and on
(B) with all the others on.

* **Where the time goes.** With the previous settings ~96 000 CVODES steps per
  evaluation at the initial design (reltol 1e-7): ~900 per 0.5 s square piece,
  ~2 200 per 1 s sawtooth piece, ~15 000 for the 20 s sine. Not stiffness: h omega ~ 0.03 for the
  fastest mode (wheel hop, 66 rad/s), and BDF + Newton needs *more* steps
  (1 270 vs 904 per square piece). Barely the tolerance: reltol 1e-6 / 1e-7 /
  1e-8 give 676 / 904 / 1 124 steps per square piece; the 6 states alone (no
  sensitivities) still need 659. Consistent with the non-smooth terms setting
  the steps: each sign change of a ``v|v|`` argument (tyre damper at the 11 Hz
  wheel hop, the passive damper, the pipe flow) is a jump in the second
  derivative of the sensitivity right-hand side; 4 000 - 7 000 error-test
  failures per evaluation. With ~1.7 right-hand-side calls per step,
  the cost per call decides, and on this virtual machine CasADi's
  per-call timing dominates it: ``OracleFunction::calc_function`` times every
  call with ``std::clock()`` (unconditional in CasADi 3.8), a system call of
  1.6 us here, twice per call. A ``perf`` profile of the final version: ~33 %
  in those clock calls, ~20 % CVODES vector operations, 1.6 % in the compiled
  right-hand side.
* **Quadrature formulation: 1.16 -> 0.80 s per evaluation** (both with all
  other changes; whole run 26.6 -> 18.3 s). Removes the 60 000 outputs per
  evaluation (~12 us each: CVODES returns to CasADi at every output time) and
  the 62 per-piece Python/NumPy round trips.
* **ODE states instead of CVODES quadratures** for the 15 sums: 1.96 -> 1.21 s
  per evaluation (prototype, initial design). CasADi evaluates quadratures with
  a second timed function call (``quadF``) per step; as states they come out of
  the one ``daeF`` call. Their error control costs nothing measurable (scaling
  them by 1e-3, i.e. looser abstol: 94 662 vs 93 402 steps).
* **Velocity scaling: 0.91 -> 0.80 s per evaluation** (whole run 20.9 -> 18.3
  s), 11-17 % fewer steps. With one abstol for every component the velocities
  (up to 10 m/s on the wheel after a square jump) get the same absolute accuracy
  as the displacements (0.1 m), i.e. 100 times the relative accuracy. Velocities are integrated as ``v / omega_t``,
  omega_t = sqrt(k_t/m_u): abstol on velocities ``omega_t * 1e-9``, the
  displacements' accuracy in the wheel hop's energy norm; sensitivity rows scaled
  like their states. Cost in accuracy: J against a reltol 1e-11 run 1.9e-6
  relative at the optimum (5e-7 unscaled); gradient error ~5e-8 (3e-8).
* **nonlin_conv_coeff 0.3: 0.92 -> 0.80 s per evaluation** (whole run 23.8 ->
  18.3 s; 0.1 also took 18 iterations, 25 evaluations). CVODES's first
  functional iteration starts with a convergence-rate estimate of 1, so at the
  default 0.1 most steps take a second right-hand-side call although h f_x ~
  0.03; 0.3 gives 1.3 calls per step instead of 1.7 (more steps: 91 000 vs
  77 000, fewer calls: 123 000 vs 133 000). 0.5 was no better, 1.0 worse
  (138 000 calls).
* **JIT: 0.92 -> 0.80 s per evaluation** (whole run 20.3 -> 18.3 s) for
  0.6 s more setup. The integrator's generated functions do not take ``jit``
  (``specific_options``/``common_options`` do not reach them: no speed-up, no
  compilation); an MX DAE calling a jitted SX function does. Letting its
  derivatives inherit ``jit`` compiled the Jacobian too: 4 s setup.
* **Did not help.** Adams + Newton with CasADi's analytic Jacobian (fewer steps,
  67 900 vs 77 300, but 1.00 vs 0.88 s per evaluation: Jacobian and linear
  solves); BDF + Newton (1.8 vs 1.0 s); ``max_multistep_order`` 5 or 7 (same);
  CasADi's own forward sensitivities (``F.forward(4)`` or ``jacobian`` of the
  integrator): CasADi 3.8 does not use the CVODES sensitivity module, it builds
  the same augmented ODE and evaluates it as two timed calls, 27.6 vs 12.3 ms
  per square piece (``fsens_err_con``, ``sensitivity_method`` and
  ``second_order_correction`` are accepted but unused for this: the first two
  are read nowhere in CasADi's source, the last only with Newton); one
  integrator call per road with the road as a piecewise-constant control
  (``u``): CasADi does not re-initialise CVODES at control changes, and at tight
  tolerances the corrector then failed at the first jump (``CV_CONV_FAILURE``).
  Call overhead is ~0.2 ms per integrator call (62 per evaluation, ~1.5 %),
  so the MX chain matters little. Not tried: threads over the three roads
  (another process shares the 2 cores).
* **Ipopt.** The integrator makes J and its gradient noisy at the level of its
  tolerance (gradient error ~5e-8 at reltol 1e-7 against Ipopt's tol 1e-7).
  Gauss-Newton converges linearly at the end (rate ~0.28 per iteration: the
  residual is not small), so the last ~5 iterations take steps whose predicted
  decrease (~1e-12) is below the noise of J (~1e-11): Armijo backtracking then
  runs to tiny steps unless stopped. Evaluations (iterations) at three noise
  realisations (reltol 1e-7, 0.8e-7, 1.25e-7, all else final):

  ======================================================  ===================
  monotone mu, watchdog trigger 1 (previous version)      32 (21), 25, 25
  monotone, Ipopt default watchdog (trigger 10)           225 (30)
  monotone, watchdog off                                  376 (33, acceptable)
  monotone, mu_init 1e-4 / 1e-3                           24 (22), 42, 24 / 31
  monotone, regularisation 1e-5 / 1e-6                    26 (21) / 26 (21)
  adaptive mu                                             24 (19), 26, 23
  adaptive, default watchdog                              366 (28)
  adaptive, mu_oracle probing / loqo                      20 (18), 20, 56 / 23
  adaptive, regularisation 1e-5                           22 (17), 22, 22
  adaptive, regularisation 3e-6 / 3e-5 / 1e-4             21, 44 / 78, 20 / 25, 58
  adaptive, accept_after_max_steps 2                      24 (19), 27, 23
  adaptive, reg 1e-5, accept_after_max_steps 2            22 (17), 22, 22
    the same with the default watchdog (final)            22 (17), 22, 22
  accept_after_max_steps 2 on the 78 / 58 / 56 cases      26 / 23 / 21
  ======================================================  ===================

  The regularisation (``lam_f 1e-5 I``, against Gauss-Newton eigenvalues
  6.4e-4 ... 8.4 on the range and 0 on the two-dimensional null space) damps
  the barrier-only steps along the null space, which otherwise get cut by the
  fraction-to-the-boundary rule; the gradient and the optimum are unchanged.
  ``accept_after_max_steps = 2`` ends a noise-driven line search after two
  backtracks (without it single runs took 44-78 evaluations). The watchdog is
  then irrelevant and left at Ipopt's default.

Checks (``--check``, quadrature): at the initial design the gradient against
central differences (step 1e-4 in theta) of J computed at reltol 1e-11: 1.8e-6
relative (20 s) / 2.1e-6 (4 s), the same as the tight-tolerance gradient's
(2.2e-6 / 6.9e-7), i.e. difference truncation; the Gauss-Newton Hessian against
the grid method's ``2 J_r^T J_r`` at tight tolerances: 2.1e-6 / 2.6e-6 (tight:
3.5e-8 / 1.5e-7). ``--check --method grid``: dr/dtheta column errors <= 8.2e-6
(4 s), gradient 1.0e-6, passive car against reltol 1e-12: 1.8e-10 m.

Usage (from the repository root)::

    python benchmarks/shooting.py                 # the article's case, ~20 s here
    python benchmarks/shooting.py --horizon 4 --verbose
    python benchmarks/shooting.py --check --horizon 4
    python benchmarks/shooting.py --method grid --no-jit --cvodes nonlin_conv_coeff=0.1
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

DESIGN_NAMES = (
    "initial_pressure",
    "bag_diameter",
    "bag_height",
    "reservoir_volume",
    "pipe_length",
    "pipe_diameter",
)
COEFFICIENT_NAMES = ("C_z1", "C_z2", "M", "b_z")
SAMPLE_STEP = 1e-3  # s, grid of the objective
AIR_OPTIONS = {  # the air car with its sensitivities (evaluated every iteration)
    "linear_multistep_method": "adams",
    "nonlinear_solver_iteration": "functional",
    "reltol": 1e-7,
    "abstol": 1e-9,
    "max_num_steps": 100000,
    "nonlin_conv_coeff": 0.3,
}
IPOPT_OPTIONS = {  # see the module docstring: integrator noise vs the line search
    "mu_strategy": "adaptive",
    "accept_after_max_steps": 2,
}
REGULARISATION = 1e-5  # lam_f * reg * I added to the rank-4 Gauss-Newton Hessian
PASSIVE_OPTIONS = {  # the passive car (simulated once, at setup)
    "linear_multistep_method": "bdf",
    "reltol": 1e-10,
    "abstol": 1e-12,
    "max_num_steps": 100000,
}
N_AIR, N_Q = 6, 4  # air-car states, log-coefficients
N_AUG = N_AIR * (1 + N_Q)  # state plus its 6 x 4 sensitivity, column-major
N_PASSIVE = 4


# --------------------------------------------------------------------------- case


def _read_toml(path: Path) -> dict:
    with path.open("rb") as handle:
        return tomllib.load(handle)


def load_article_case(root: Path) -> dict:
    """The article's case (problems/paper.toml and the model files) as a plain dict."""
    root = Path(root)
    problem = _read_toml(root / "problems" / "paper.toml")
    vehicle = _read_toml(root / "models" / f"{problem['passive']['vehicle']}.toml")
    corner_name = problem["passive"]["corner"]
    corner = vehicle["corners"][corner_name]
    share = problem["passive"].get("mass_share", "quarter")
    if share == "quarter":
        sprung = vehicle["sprung_mass"] / 4.0
    elif share == "axle":  # static share of the corner's axle, half per side
        l1, l2 = vehicle["front_axle_distance"], vehicle["rear_axle_distance"]
        axle = l2 / (l1 + l2) if corner_name.startswith("front") else l1 / (l1 + l2)
        sprung = vehicle["sprung_mass"] * axle / 2.0
    else:
        raise ValueError(f"unknown mass_share {share!r}")
    nonlin = vehicle.get("nonlinearity", {})
    zeta = float(nonlin.get("zeta", 0.0))
    passive = {
        "sprung_mass": float(sprung),
        "unsprung_mass": float(corner["unsprung_mass"]),
        "spring_stiffness": float(corner["spring_stiffness"]),
        "damping_coefficient": float(corner["damping_coefficient"]),
        "tyre_stiffness": float(corner["tyre_stiffness"]),
        "tyre_damping_coefficient": float(corner["tyre_damping_coefficient"]),
        "zeta_spring": float(nonlin.get("spring", zeta)),
        "zeta_damper": float(nonlin.get("damper", zeta)),
        "zeta_tyre_spring": float(nonlin.get("tyre_spring", zeta)),
        "zeta_tyre_damper": float(nonlin.get("tyre_damper", zeta)),
    }
    constants_name = problem.get("air_spring", {}).get("constants", "air_spring_constants")
    constants = {k: float(v) for k, v in _read_toml(root / "models" / f"{constants_name}.toml").items()}
    design = problem["design"]
    if design.get("scaling", "log") != "log":
        raise ValueError("only log scaling of the design is supported")
    bounds = {name: (float(design[name]["lower"]), float(design[name]["upper"])) for name in DESIGN_NAMES}
    initial = {name: float(design[name]["initial"]) for name in DESIGN_NAMES}
    roads = []
    for road in problem["roads"]:
        if float(road.get("phase", 0.0)) != 0.0:
            raise ValueError("roads with a non-zero phase are not supported")
        roads.append(
            {
                "kind": str(road["kind"]),
                "amplitude": float(road["amplitude"]),
                "frequency": float(road["frequency"]),
                "weight": float(road.get("weight", 1.0)),
            }
        )
    return {
        "passive": passive,
        "constants": constants,
        "bounds": bounds,
        "initial": initial,
        "roads": roads,
        "horizon": float(problem["horizon"]),
        "weights": [r["weight"] for r in roads],
    }


# ------------------------------------------------------------------- coefficients


def _coefficient_function(case: dict) -> ca.Function:
    """theta (log-scaled design in [0, 1]^6) -> (q = log(C_z1, C_z2, M, b_z), dq/dtheta, design)."""
    c = case["constants"]
    theta = ca.SX.sym("theta", 6)
    x = []
    for i, name in enumerate(DESIGN_NAMES):
        lo, hi = case["bounds"][name]
        x.append(lo * (hi / lo) ** theta[i])
    p_i, D_b, h_b, V_r, l_s, d_s = x
    n, beta = c["polytropic_index"], c["flow_exponent"]
    A_e = math.pi * D_b**2 / 4
    V_b = A_e * h_b
    A_s = math.pi * d_s**2 / 4
    rho = p_i / (c["gas_constant"] * c["temperature"])
    C_z1 = n * p_i * A_e**2 / (V_b + V_r)
    C_z2 = C_z1 * V_r / V_b
    k = (A_e / A_s) * V_r / (V_b + V_r)
    M = rho * l_s * A_s * k**2
    K_tot = (
        c["friction_factor"] * l_s / d_s
        + c["contraction_loss"]
        + c["enlargement_loss"]
        + c["bend_count"] * c["bend_loss"]
    )
    b_z = rho * K_tot * A_s / 2 * k ** (1 + beta)
    q = ca.log(ca.vertcat(C_z1, C_z2, M, b_z))
    return ca.Function("coefficients", [theta], [q, ca.jacobian(q, theta), ca.vertcat(*x)],
                       ["theta"], ["q", "dq_dtheta", "design"])


def design_to_theta(case: dict, design: dict) -> np.ndarray:
    out = []
    for name in DESIGN_NAMES:
        lo, hi = case["bounds"][name]
        out.append(math.log(design[name] / lo) / math.log(hi / lo))
    return np.array(out)


# -------------------------------------------------------------------------- roads


def _road_pieces(road: dict, n_samples: int) -> list[dict]:
    """Smooth pieces of an exact road on the sample grid 0..n_samples (step SAMPLE_STEP).

    Each piece: start/stop sample indices, its shape ("sine" or "affine"), the road
    parameters in local time tau = t - t_start, and the jump J = z_r(t_start+) -
    z_r(t_start-) at its start (0 for the first piece: both cars start at rest on the
    road).
    """
    A, f, kind = road["amplitude"], road["frequency"], road["kind"]
    T = n_samples * SAMPLE_STEP
    if kind == "sine":
        return [{"start": 0, "stop": n_samples, "shape": "sine", "params": [A, 2 * math.pi * f, 0.0], "jump": 0.0}]
    if kind == "square":  # +A on [0, 1/2f), -A on [1/2f, 1/f), ...
        edges = [k / (2 * f) for k in range(1, math.floor(2 * f * T) + 1)]
        value = lambda k: A if k % 2 == 0 else -A  # value on piece k
        slope = 0.0
    elif kind == "sawtooth":  # 2A (s - round(s)), s = f t: drops by 2A at (k + 1/2)/f
        edges = [(k + 0.5) / f for k in range(math.floor(f * T - 0.5) + 1)]
        value = lambda k: 0.0 if k == 0 else -A  # value at the start of piece k
        slope = 2 * A * f
    else:
        raise ValueError(f"unknown road kind {kind!r}")
    idx = []
    for t in edges:
        i = round(t / SAMPLE_STEP)
        if abs(i * SAMPLE_STEP - t) > 1e-9:
            raise ValueError(f"jump at t = {t} s is not on the {SAMPLE_STEP} s grid")
        if 0 < i < n_samples:
            idx.append(i)
    bounds = [0, *idx, n_samples]
    pieces = []
    for k in range(len(bounds) - 1):
        z0 = value(k)
        if k == 0:
            jump = 0.0
        else:
            prev_len = (bounds[k] - bounds[k - 1]) * SAMPLE_STEP
            jump = z0 - (value(k - 1) + slope * prev_len)
        pieces.append({"start": bounds[k], "stop": bounds[k + 1], "shape": "affine",
                       "params": [z0, slope], "jump": jump})
    return pieces


def _road_expr(shape: str, rp: ca.SX, tau: ca.SX) -> tuple[ca.SX, ca.SX]:
    if shape == "sine":  # rp = [A, omega, t_offset]
        arg = rp[1] * (tau + rp[2])
        return rp[0] * ca.sin(arg), rp[0] * rp[1] * ca.cos(arg)
    if shape == "affine":  # rp = [z0, slope]
        return rp[0] + rp[1] * tau, rp[1]
    raise ValueError(shape)


N_ROAD_PARAMS = {"sine": 3, "affine": 2}


# --------------------------------------------------------------------------- cars


def _sgnsq(v):
    return v * ca.fabs(v)


def _sgnpow(v, beta: float):
    if beta == 2.0:
        return v * ca.fabs(v)
    if beta == 1.0:
        return v
    return ca.fabs(v) ** beta * ca.sign(v)


def _tyre_force(P: dict, e, ed):
    return (P["tyre_stiffness"] * (e + P["zeta_tyre_spring"] * e**3)
            + P["tyre_damping_coefficient"] * (ed + P["zeta_tyre_damper"] * _sgnsq(ed)))


def _passive_rhs(P: dict, x, zr, vr):
    zs, zu, vs, vu = x[0], x[1], x[2], x[3]
    d, dd = zs - zu, vs - vu
    F_s = (P["spring_stiffness"] * (d + P["zeta_spring"] * d**3)
           + P["damping_coefficient"] * (dd + P["zeta_damper"] * _sgnsq(dd)))
    F_t = _tyre_force(P, zu - zr, vu - vr)
    return ca.vertcat(vs, vu, -F_s / P["sprung_mass"], (F_s - F_t) / P["unsprung_mass"])


def _air_rhs(P: dict, beta: float, x, q, zr, vr):
    """Exact GENSYS air car; q = log(C_z1, C_z2, M, b_z)."""
    zs, zu, w, vs, vu, vw = (x[i] for i in range(6))
    C1, C2, M, bz = (ca.exp(q[i]) for i in range(4))
    d = zs - zu
    F_a = C1 * d + C2 * (d - w)
    F_t = _tyre_force(P, zu - zr, vu - vr)
    return ca.vertcat(vs, vu, vw, -F_a / P["sprung_mass"], (F_a - F_t) / P["unsprung_mass"],
                      (C2 * (d - w) - bz * _sgnpow(vw, beta)) / M)


def _state_scales(P: dict, velocity_scaling: bool) -> tuple[np.ndarray, np.ndarray]:
    """Scale factors of the integrated states: (passive car, air car).

    CVODES applies one ``abstol`` to every component. The specified 1e-9 is meant
    for displacements (m); velocities are integrated as ``v / omega_t`` with
    ``omega_t = sqrt(k_t / m_u)`` (66 rad/s, the fastest mode, the wheel hop), so
    their absolute tolerance is ``omega_t * abstol``: the same accuracy in the
    energy norm of that mode. reltol is unchanged by the scaling.
    """
    s = math.sqrt(P["tyre_stiffness"] / P["unsprung_mass"]) if velocity_scaling else 1.0
    return np.array([1.0, 1.0, s, s]), np.array([1.0, 1.0, 1.0, s, s, s])


def _air_augmented(P: dict, beta: float, shape: str, scale: np.ndarray) -> dict:
    """Symbols and right-hand side of the scaled air car plus its sensitivities.

    States ``xs = x / scale`` and ``Ss = S / scale`` (row-wise), ``S = dx/dq``:
    ``dSs/dt = (f_xs Ss + f_q) / scale``; the wheel kick does not depend on q.
    """
    xs = ca.SX.sym("x", N_AIR)
    Ss = ca.SX.sym("S", N_AIR, N_Q)
    q = ca.SX.sym("q", N_Q)
    rp = ca.SX.sym("rp", N_ROAD_PARAMS[shape])
    tau = ca.SX.sym("tau")
    zr, vr = _road_expr(shape, rp, tau)
    f = _air_rhs(P, beta, xs * scale, q, zr, vr)
    D = np.tile(scale[:, None], (1, N_Q))
    dS = (ca.mtimes(ca.jacobian(f, xs), Ss) + ca.jacobian(f, q)) / D
    return {"tau": tau, "rp": rp, "q": q, "x": xs, "S": Ss, "ode": f / scale, "dS": dS, "zr": zr, "vr": vr}


def _grid(n: int) -> np.ndarray:
    return np.arange(n + 1) * SAMPLE_STEP


def _passive_integrator(P: dict, shape: str, n: int, opts: dict) -> ca.Function:
    x = ca.SX.sym("x", N_PASSIVE)
    rp = ca.SX.sym("rp", N_ROAD_PARAMS[shape])
    tau = ca.SX.sym("tau")
    zr, vr = _road_expr(shape, rp, tau)
    dae = {"x": x, "p": rp, "t": tau, "ode": _passive_rhs(P, x, zr, vr)}
    return ca.integrator(f"passive_{shape}_{n}", "cvodes", dae, 0.0, _grid(n), opts)


def _jit_available() -> bool:
    return shutil.which("gcc") is not None


def _dae(name: str, tau, x, p, ode, jit: bool, cache: dict) -> dict:
    """The DAE dict for ``ca.integrator``; with ``jit`` the right-hand side is compiled C.

    CasADi's integrator builds its own (interpreted) SX functions from an SX DAE,
    and does not pass ``jit`` on to them; an MX DAE that calls a jitted SX Function
    does run compiled code in every right-hand-side call. Its derivatives (only the
    Jacobian's sparsity is used, by functional iteration) stay interpreted, which
    keeps the compile time at ~0.3 s per function. One function per road shape,
    shared by the integrators of all piece lengths (``cache``).
    """
    if not jit:
        return {"t": tau, "x": x, "p": p, "ode": ode}
    if name not in cache:
        cache[name] = ca.Function(name, [tau, x, p], [ode], ["t", "x", "p"], ["ode"], {
            "jit": True, "compiler": "shell", "der_options": {"jit": False},
            "jit_options": {"flags": ["-O2"], "directory": tempfile.gettempdir() + os.sep}})
    tm, xm, pm = ca.MX.sym("t"), ca.MX.sym("x", x.shape[0]), ca.MX.sym("p", p.shape[0])
    return {"t": tm, "x": xm, "p": pm, "ode": cache[name](tm, xm, pm)}


def _air_integrator(P: dict, beta: float, shape: str, n: int, opts: dict, scale: np.ndarray,
                    jit: bool = False, cache: dict | None = None) -> ca.Function:
    """Grid method: air car plus forward sensitivities w.r.t. q, one ODE of 6 + 6*4 states.

    Output: the augmented state at every sample of the piece (start included).
    """
    a = _air_augmented(P, beta, shape, scale)
    dae = _dae(f"air_rhs_{shape}", a["tau"], ca.vertcat(a["x"], ca.vec(a["S"])), ca.vertcat(a["q"], a["rp"]),
               ca.vertcat(a["ode"], ca.vec(a["dS"])), jit, {} if cache is None else cache)
    return ca.integrator(f"air_{shape}_{n}", "cvodes", dae, 0.0, _grid(n), opts)


_TRIU = np.triu_indices(N_Q)
N_GN = 1 + N_Q + len(_TRIU[0])  # e^2, e S_z (4), S_z S_z^T (upper, 10)
N_JOINT = N_PASSIVE + N_AUG + N_GN  # 4 + 30 + 15 = 49
_GN = slice(N_PASSIVE + N_AUG, N_JOINT)


def _joint_integrator(P: dict, beta: float, shape: str, n: int, opts: dict,
                      scales: tuple[np.ndarray, np.ndarray], jit: bool = False,
                      cache: dict | None = None) -> ca.Function:
    """Quadrature method: passive car, air car, sensitivities and the Gauss-Newton sums.

    One ODE of 4 + 30 + 15 states integrated over a whole piece, output only at its
    end. The last 15 states accumulate ``int e^2``, ``int e S_z`` and ``int S_z S_z^T``
    (``e = z_s,passive - z_s,air``, ``S_z = dz_s,air/dq``). They are states, not
    CVODES quadratures: CasADi then evaluates one function per right-hand side
    call instead of two (``quadF`` is a second call, each timed with ``std::clock``,
    1.6 us on this machine); their error control costs nothing measurable (see the
    module docstring).
    """
    dp, da = scales
    a = _air_augmented(P, beta, shape, da)
    xp = ca.SX.sym("xp", N_PASSIVE)
    fp = _passive_rhs(P, xp * dp, a["zr"], a["vr"]) / dp
    e = xp[0] - a["x"][0] * da[0]
    sz = a["S"][0, :].T * da[0]
    M = ca.mtimes(sz, sz.T)
    gn = ca.vertcat(e * e, e * sz, *[M[i, j] for i, j in zip(*_TRIU)])
    g = ca.SX.sym("g", N_GN)
    dae = _dae(f"joint_rhs_{shape}", a["tau"], ca.vertcat(xp, a["x"], ca.vec(a["S"]), g),
               ca.vertcat(a["q"], a["rp"]), ca.vertcat(fp, a["ode"], ca.vec(a["dS"]), gn), jit,
               {} if cache is None else cache)
    return ca.integrator(f"joint_{shape}_{n}", "cvodes", dae, 0.0, [n * SAMPLE_STEP], opts)


# ------------------------------------------------------------------- simulations


class _Roads:
    """The roads cut into smooth pieces, with one integrator per (shape, length)."""

    def __init__(self, case: dict, horizon: float | None = None):
        self.case = case
        self.T = float(case["horizon"] if horizon is None else horizon)
        self.n = round(self.T / SAMPLE_STEP)
        if abs(self.n * SAMPLE_STEP - self.T) > 1e-9:
            raise ValueError("the horizon must be a multiple of the 1 ms sample step")
        self.pieces = [_road_pieces(road, self.n) for road in case["roads"]]
        self.shapes = sorted({(p["shape"], p["stop"] - p["start"]) for ps in self.pieces for p in ps})
        w = np.full(self.n + 1, SAMPLE_STEP)
        w[0] = w[-1] = SAMPLE_STEP / 2
        self.scale = [np.sqrt(road["weight"] * w / self.T) for road in case["roads"]]

    def z0(self, road_index: int) -> float:
        p = self.pieces[road_index][0]
        zr, _ = _road_expr(p["shape"], ca.DM(p["params"]), ca.DM(0.0))
        return float(zr)


def simulate_passive(case: dict, roads: _Roads, opts: dict = PASSIVE_OPTIONS) -> list[np.ndarray]:
    """Body displacement z_s of the passive car on every road at the samples."""
    P = case["passive"]
    integrators = {key: _passive_integrator(P, key[0], key[1], opts) for key in roads.shapes}
    out = []
    for r, pieces in enumerate(roads.pieces):
        z = roads.z0(r)
        x = np.array([z, z, 0.0, 0.0])
        zs = np.empty(roads.n + 1)
        for p in pieces:
            x[3] += P["tyre_damping_coefficient"] * p["jump"] / P["unsprung_mass"]
            X = integrators[(p["shape"], p["stop"] - p["start"])](x0=x, p=p["params"])["xf"].full()
            zs[p["start"]:p["stop"] + 1] = X[0]
            x = X[:, -1].copy()
        out.append(zs)
    return out


class _Model:
    """Objective J(theta), its gradient and Gauss-Newton Hessian, cached for the last theta."""

    method = ""

    def __init__(self, case: dict, horizon: float | None, air_options: dict, velocity_scaling: bool,
                 jit: bool | None):
        self.case = case
        self.jit = _jit_available() if jit is None else bool(jit)
        self._jit_cache: dict = {}
        self.roads = _Roads(case, horizon)
        self.air_options = dict(air_options)
        self.beta = case["constants"]["flow_exponent"]
        self.scales = _state_scales(case["passive"], velocity_scaling)
        self.coefficients = _coefficient_function(case)
        self.evaluations = 0
        self.evaluation_seconds = 0.0
        self._key: bytes | None = None
        self._value: tuple | None = None

    def evaluate_q(self, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """(J, dJ/dq, Gauss-Newton d2J/dq2) for log-coefficients q."""
        raise NotImplementedError

    def evaluate(self, theta) -> tuple[float, np.ndarray, np.ndarray]:
        """(J, grad J, Gauss-Newton Hessian) w.r.t. theta, cached for the last theta."""
        theta = np.asarray(theta, dtype=float).ravel()
        key = theta.tobytes()
        if key != self._key:
            t0 = time.perf_counter()
            q, dq, _ = self.coefficients(theta)
            dq = np.asarray(dq)
            f, gq, Hq = self.evaluate_q(np.asarray(q).ravel())
            self.evaluations += 1
            self.evaluation_seconds += time.perf_counter() - t0
            self._key, self._value = key, (f, dq.T @ gq, dq.T @ Hq @ dq)
        return self._value

    def design(self, theta) -> dict:
        _, _, x = self.coefficients(np.asarray(theta, dtype=float))
        return dict(zip(DESIGN_NAMES, np.asarray(x).ravel().tolist()))


class GridModel(_Model):
    """Sampled residual r(theta) and its Jacobian (the 1 ms output grid of the article's objective)."""

    method = "grid"

    def __init__(self, case: dict, horizon: float | None = None, air_options: dict = AIR_OPTIONS,
                 passive_options: dict = PASSIVE_OPTIONS, velocity_scaling: bool = True, jit: bool | None = None):
        super().__init__(case, horizon, air_options, velocity_scaling, jit)
        self.passive = simulate_passive(case, self.roads, passive_options)
        self.integrators = {key: _air_integrator(case["passive"], self.beta, key[0], key[1], self.air_options,
                                                 self.scales[1], self.jit, self._jit_cache)
                            for key in self.roads.shapes}

    def simulate_q(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual r and dr/dq for log-coefficients q."""
        P = self.case["passive"]
        da = self.scales[1]
        kick = P["tyre_damping_coefficient"] / P["unsprung_mass"] / da[4]
        rows = [0] + [N_AIR * (1 + j) for j in range(N_Q)]  # z_s and dz_s/dq_j (scale 1)
        res, jac = [], []
        for r, pieces in enumerate(self.roads.pieces):
            z = self.roads.z0(r)
            x = np.zeros(N_AUG)
            x[0] = x[1] = z
            out = np.empty((len(rows), self.roads.n + 1))
            for p in pieces:
                x[4] += kick * p["jump"]  # the kick does not depend on q: S passes unchanged
                X = self.integrators[(p["shape"], p["stop"] - p["start"])](
                    x0=x, p=np.concatenate([q, p["params"]]))["xf"].full()
                out[:, p["start"]:p["stop"] + 1] = X[rows]
                x = X[:, -1].copy()
            s = self.roads.scale[r]
            res.append(s * (self.passive[r] - out[0]))
            jac.append(-(s[:, None] * out[1:].T))
        return np.concatenate(res), np.vstack(jac)

    def evaluate_q(self, q):
        r, Jq = self.simulate_q(q)
        return float(r @ r), 2.0 * (Jq.T @ r), 2.0 * (Jq.T @ Jq)

    def residual(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """Residual and dr/dtheta (not cached, not counted)."""
        q, dq, _ = self.coefficients(np.asarray(theta, dtype=float))
        r, Jq = self.simulate_q(np.asarray(q).ravel())
        return r, Jq @ np.asarray(dq)


class QuadratureModel(_Model):
    """J = sum_r w_r/T int e^2 dt and its Gauss-Newton pieces as integrals, one CasADi call."""

    method = "quadrature"

    def __init__(self, case: dict, horizon: float | None = None, air_options: dict = AIR_OPTIONS,
                 velocity_scaling: bool = True, jit: bool | None = None):
        super().__init__(case, horizon, air_options, velocity_scaling, jit)
        P = case["passive"]
        self.integrators = {key: _joint_integrator(P, self.beta, key[0], key[1], self.air_options, self.scales,
                                                   self.jit, self._jit_cache)
                            for key in self.roads.shapes}
        self.function = self._chain()

    def _chain(self) -> ca.Function:
        """q -> (J, dJ/dq, upper triangle of the Gauss-Newton Hessian), all pieces of all roads."""
        P = self.case["passive"]
        dp, da = self.scales
        kick = np.zeros(N_JOINT)  # the wheel kick c_t J / m_u, both cars
        kick[3] = P["tyre_damping_coefficient"] / P["unsprung_mass"] / dp[3]
        kick[N_PASSIVE + 4] = P["tyre_damping_coefficient"] / P["unsprung_mass"] / da[4]
        q = ca.MX.sym("q", N_Q)
        total = ca.MX.zeros(N_GN)
        for r, pieces in enumerate(self.roads.pieces):
            z = self.roads.z0(r)
            x0 = np.zeros(N_JOINT)
            x0[[0, 1, N_PASSIVE, N_PASSIVE + 1]] = z  # both cars at rest on the road
            x = ca.MX(ca.DM(x0))
            for p in pieces:
                if p["jump"] != 0.0:
                    x = x + ca.DM(kick * p["jump"])
                F = self.integrators[(p["shape"], p["stop"] - p["start"])]
                x = F(x0=x, p=ca.vertcat(q, ca.DM(p["params"])))["xf"]
            total = total + (self.case["roads"][r]["weight"] / self.roads.T) * x[_GN]
        return ca.Function("shooting_evaluation", [q], [total[0], -2.0 * total[1:1 + N_Q], 2.0 * total[1 + N_Q:]],
                           ["q"], ["J", "dJ_dq", "gn_triu"])

    def evaluate_q(self, q):
        f, g, h = self.function(q)
        H = np.zeros((N_Q, N_Q))
        H[_TRIU] = np.asarray(h).ravel()
        H = H + np.triu(H, 1).T
        return float(f), np.asarray(g).ravel(), H


METHODS = {"quadrature": QuadratureModel, "grid": GridModel}
ShootingModel = GridModel  # the original name of the sampled formulation


def make_model(case: dict, method: str = "quadrature", horizon: float | None = None,
               air_options: dict = AIR_OPTIONS, velocity_scaling: bool = True, jit: bool | None = None) -> _Model:
    return METHODS[method](case, horizon, air_options=air_options, velocity_scaling=velocity_scaling, jit=jit)


# ------------------------------------------------------------------ Ipopt glue


class _GradCallback(ca.Callback):
    """theta -> (f, grad f)."""

    def __init__(self, model: _Model):
        ca.Callback.__init__(self)
        self.model = model
        self.construct("shooting_grad_f", {})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 2

    def get_name_in(self, i):
        return ("x", "p")[i]

    def get_name_out(self, i):
        return ("f", "grad_f")[i]

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(6, 1) if i == 0 else ca.Sparsity(0, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, 1) if i == 0 else ca.Sparsity.dense(6, 1)

    def eval(self, arg):
        f, g, _ = self.model.evaluate(arg[0].full())
        return [f, g]


class _ObjectiveCallback(_GradCallback):
    """theta -> f, the NLP's objective expression."""

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def __init__(self, model: _Model, grad: _GradCallback):
        ca.Callback.__init__(self)
        self.model, self.grad = model, grad
        self.construct("shooting_f", {})

    def eval(self, arg):
        return [self.model.evaluate(arg[0].full())[0]]

    # CasADi's Ipopt interface also builds "nlp_grad" (for the final multipliers):
    # give it the same cached gradient.
    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        x = ca.MX.sym("x", 6)
        f = ca.MX.sym("f", 1, 1)
        g = self.grad.call([x, ca.MX(0, 1)])[1]
        return ca.Function(name, [x, f], [g.T], inames, onames, opts)


class _HessCallback(ca.Callback):
    """(theta, p, lam_f, lam_g) -> triu(lam_f * H_GN) (+ lam_f * reg * I)."""

    def __init__(self, model: _Model, regularisation: float = 0.0):
        ca.Callback.__init__(self)
        self.model = model
        self.reg = regularisation
        self.construct("shooting_hess_lag", {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i):
        return "hess_gamma_x_x"

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(6, 1), ca.Sparsity(0, 1), ca.Sparsity.dense(1, 1), ca.Sparsity(0, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.upper(6)

    def eval(self, arg):
        H = self.model.evaluate(arg[0].full())[2]
        H = float(arg[2]) * (H + self.reg * np.eye(6))
        return [ca.triu(ca.DM(H))]


class _IterationCallback(ca.Callback):
    """Called by Ipopt once per iteration; prints one line."""

    def __init__(self, model: _Model, printer: Callable[[str], None], t0: float):
        ca.Callback.__init__(self)
        self.model, self.printer, self.t0 = model, printer, t0
        self.k = 0
        self.construct("shooting_iteration", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.dense(1, 1)
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(6, 1)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        theta = arg[0].full().ravel()
        grad = ""
        if self.model._key == theta.tobytes():  # never triggers an evaluation
            g = self.model._value[1]
            pinned = ((theta < 1e-3) & (g > 0)) | ((theta > 1 - 1e-3) & (g < 0))
            grad = f"  |grad free| {np.max(np.abs(g[~pinned]), initial=0.0):.3e}"
        self.printer(f"iter {self.k:3d}  J {float(arg[1]):.10e}{grad}  evaluations "
                     f"{self.model.evaluations:3d}  t {time.perf_counter() - self.t0:7.1f} s  "
                     f"theta [{', '.join(f'{v:.4f}' for v in theta)}]")
        self.k += 1
        return [0]


def shooting_identify(case: dict, *, tol: float = 1e-7, printer: Callable[[str], None] | None = None,
                      reltol: float = AIR_OPTIONS["reltol"], abstol: float = AIR_OPTIONS["abstol"],
                      regularisation: float = REGULARISATION, max_iter: int = 200,
                      ipopt_options: dict | None = None, method: str = "quadrature",
                      velocity_scaling: bool = True, integrator_options: dict | None = None,
                      jit: bool | None = None) -> dict:
    """Fit the six design parameters by single shooting + Ipopt (Gauss-Newton Hessian)."""
    t_start = time.perf_counter()
    air_options = dict(AIR_OPTIONS, reltol=reltol, abstol=abstol, **(integrator_options or {}))
    model = make_model(case, method, air_options=air_options, velocity_scaling=velocity_scaling, jit=jit)
    theta_sym = ca.MX.sym("theta", 6)
    grad_cb = _GradCallback(model)
    f_cb = _ObjectiveCallback(model, grad_cb)
    hess_cb = _HessCallback(model, regularisation)
    opts = {
        "grad_f": grad_cb,
        "hess_lag": hess_cb,
        "print_time": False,
        "ipopt": {"tol": tol, "max_iter": max_iter, "print_level": 0, "sb": "yes",
                  "hessian_approximation": "exact",
                  **IPOPT_OPTIONS,
                  **(ipopt_options or {})},
    }
    callbacks = [f_cb, grad_cb, hess_cb]
    t_setup = time.perf_counter()
    if printer is not None:
        it_cb = _IterationCallback(model, printer, t_setup)
        callbacks.append(it_cb)
        opts["iteration_callback"] = it_cb
    solver = ca.nlpsol("shooting", "ipopt", {"x": theta_sym, "f": f_cb(theta_sym)}, opts)
    theta0 = design_to_theta(case, case["initial"])
    setup = t_setup - t_start
    sol = solver(x0=theta0, lbx=0.0, ubx=1.0)
    theta = np.asarray(sol["x"]).ravel()
    f, _, _ = model.evaluate(theta)  # cached: Ipopt's last evaluation is at the solution
    t_end = time.perf_counter()
    stats = solver.stats()
    del callbacks
    return {
        "design": model.design(theta),
        "theta": theta.tolist(),
        "objective": float(f),
        "iterations": int(stats["iter_count"]),
        "evaluations": model.evaluations,
        "status": stats["return_status"],
        "success": bool(stats["success"]),
        "seconds": {"setup": setup, "solve": t_end - t_setup, "total": t_end - t_start,
                    "evaluations": model.evaluation_seconds},
        "seconds_per_evaluation": model.evaluation_seconds / max(model.evaluations, 1),
        "ipopt_calls": {k: int(stats.get(f"n_call_nlp_{k}", 0)) for k in ("f", "grad_f", "hess_l")},
        "integrator": {"method": method, "jit": model.jit, "reltol": reltol, "abstol": abstol,
                       "velocity_scale": float(model.scales[1][3]),
                       "options": {k: v for k, v in air_options.items() if k not in ("reltol", "abstol")},
                       "pieces": sum(map(len, model.roads.pieces)), "integrators": len(model.integrators)},
        "ipopt_options": {k: v for k, v in opts["ipopt"].items() if k not in ("print_level", "sb")},
        "regularisation": regularisation,
    }


# ------------------------------------------------------------------------ checks


def _fd_gradient(fun: Callable[[np.ndarray], float], theta: np.ndarray, step: float) -> np.ndarray:
    g = np.empty(theta.size)
    for j in range(theta.size):
        e = np.zeros(theta.size)
        e[j] = step
        g[j] = (fun(theta + e) - fun(theta - e)) / (2 * step)
    return g


def run_checks(case: dict, fd_step: float = 1e-4, method: str = "quadrature",
               velocity_scaling: bool = True, jit: bool | None = None) -> dict:
    """Checks of one evaluation at the initial design.

    ``grid``: dr/dtheta from the sensitivities (default tolerances, and tight ones)
    against central differences of the residual computed at tight tolerances
    (reltol 1e-11, abstol 1e-13), so the differences are not integrator noise; the
    passive car (reltol 1e-10) against a run at reltol 1e-12, abstol 1e-14.

    ``quadrature``: the gradient (from the sensitivity integrals) against central
    differences of J computed at tight tolerances; J and the Gauss-Newton Hessian
    against the grid formulation at tight tolerances (the integral against the
    1 ms trapezoid: an O(dt^2) difference).
    """
    out: dict[str, Any] = {"horizon": case["horizon"], "method": method}
    tight_options = dict(AIR_OPTIONS, reltol=1e-11, abstol=1e-13)
    theta = design_to_theta(case, case["initial"])
    t0 = time.perf_counter()
    model = make_model(case, method, velocity_scaling=velocity_scaling, jit=jit)
    out["setup_seconds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    f, g, H = model.evaluate(theta)
    out["evaluation_seconds"] = time.perf_counter() - t0
    out["objective_at_initial"] = f
    if method == "grid":
        tight_passive = dict(PASSIVE_OPTIONS, reltol=1e-12, abstol=1e-14)
        ref = simulate_passive(case, model.roads, tight_passive)
        out["passive_max_abs_diff_m"] = max(float(np.max(np.abs(a - b))) for a, b in zip(model.passive, ref))
        out["passive_max_abs_z_m"] = max(float(np.max(np.abs(b))) for b in ref)
        r, J = model.residual(theta)
        tight = GridModel(case, air_options=tight_options, velocity_scaling=velocity_scaling, jit=jit)
        tight.passive = model.passive
        rt, Jt = tight.residual(theta)
        out["objective_at_initial_tight"] = float(rt @ rt)
        cols = []
        for j in range(6):
            e = np.zeros(6)
            e[j] = fd_step
            rp, _ = tight.residual(theta + e)
            rm, _ = tight.residual(theta - e)
            cols.append((rp - rm) / (2 * fd_step))
        Jfd = np.column_stack(cols)
        norm = np.linalg.norm(Jfd, axis=0)
        out["fd_step_theta"] = fd_step
        out["column_rel_err_default_tol"] = (np.linalg.norm(J - Jfd, axis=0) / norm).tolist()
        out["column_rel_err_tight_tol"] = (np.linalg.norm(Jt - Jfd, axis=0) / norm).tolist()
        big = np.argsort(-np.abs(Jfd).ravel())[:3]
        rng = np.random.default_rng(0)
        some = rng.choice(Jfd.size, 3, replace=False)
        out["entries"] = [
            {"row": int(k // 6), "col": int(k % 6), "sensitivity": float(J.flat[k]),
             "central_difference": float(Jfd.flat[k]),
             "rel_err": float(abs(J.flat[k] - Jfd.flat[k]) / abs(Jfd.flat[k]))} for k in [*big, *some]]
        gfd = 2.0 * Jfd.T @ rt
        out["gradient_rel_err_default_tol"] = float(np.linalg.norm(g - gfd) / np.linalg.norm(gfd))
        return out
    tight = QuadratureModel(case, air_options=tight_options, velocity_scaling=velocity_scaling, jit=jit)
    ft, gt, Ht = tight.evaluate(theta)
    out["objective_at_initial_tight"] = ft
    gfd = _fd_gradient(lambda th: tight.evaluate(th)[0], theta, fd_step)
    out["fd_step_theta"] = fd_step
    out["gradient"] = g.tolist()
    out["gradient_central_difference"] = gfd.tolist()
    out["gradient_rel_err_default_tol"] = float(np.linalg.norm(g - gfd) / np.linalg.norm(gfd))
    out["gradient_rel_err_tight_tol"] = float(np.linalg.norm(gt - gfd) / np.linalg.norm(gfd))
    out["gradient_component_rel_err_default_tol"] = (np.abs(g - gfd) / np.abs(gfd)).tolist()
    grid = GridModel(case, air_options=tight_options, passive_options=dict(PASSIVE_OPTIONS, reltol=1e-12, abstol=1e-14),
                     velocity_scaling=velocity_scaling, jit=jit)
    fg, gg, Hg = grid.evaluate(theta)
    out["objective_grid_trapezoid_tight"] = fg
    out["objective_rel_diff_integral_vs_trapezoid"] = (ft - fg) / fg
    out["gradient_rel_diff_integral_vs_trapezoid"] = float(np.linalg.norm(gt - gg) / np.linalg.norm(gg))
    out["gn_hessian_rel_diff_default_tol_vs_grid_tight"] = float(np.linalg.norm(H - Hg) / np.linalg.norm(Hg))
    out["gn_hessian_rel_diff_tight_vs_grid_tight"] = float(np.linalg.norm(Ht - Hg) / np.linalg.norm(Hg))
    return out


def _parse_value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text.lower(), text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=float, default=20.0, help="shorten all roads (s), default 20")
    parser.add_argument("--verbose", action="store_true", help="one line per Ipopt iteration (stderr)")
    parser.add_argument("--method", choices=sorted(METHODS), default="quadrature",
                        help="quadrature (default): the integral objective and Gauss-Newton sums as ODE states; "
                             "grid: the residual at the 1 ms samples (trapezoid)")
    parser.add_argument("--tol", type=float, default=1e-7, help="Ipopt tol, default 1e-7")
    parser.add_argument("--reltol", type=float, default=AIR_OPTIONS["reltol"],
                        help=f"CVODES reltol of the air car, default {AIR_OPTIONS['reltol']:g}")
    parser.add_argument("--abstol", type=float, default=AIR_OPTIONS["abstol"],
                        help=f"CVODES abstol of the air car, default {AIR_OPTIONS['abstol']:g}")
    parser.add_argument("--no-velocity-scaling", action="store_true",
                        help="one abstol for all states (velocities not scaled by omega_t)")
    parser.add_argument("--no-jit", action="store_true",
                        help="interpreted right-hand sides (default: compiled with gcc if found)")
    parser.add_argument("--regularisation", type=float, default=REGULARISATION,
                        help=f"lam_f * reg * I added to the Gauss-Newton Hessian, default {REGULARISATION:g}")
    parser.add_argument("--cvodes", action="append", default=[], metavar="KEY=VALUE",
                        help="override a CVODES option of the air car, e.g. nonlin_conv_coeff=0.1")
    parser.add_argument("--ipopt", action="append", default=[], metavar="KEY=VALUE",
                        help="override an Ipopt option, e.g. watchdog_shortened_iter_trigger=10")
    parser.add_argument("--ipopt-print", type=int, default=0, metavar="LEVEL",
                        help="Ipopt's own print_level (5: its iteration table), default 0")
    parser.add_argument("--check", action="store_true",
                        help="instead of solving: derivatives vs central differences (see run_checks)")
    args = parser.parse_args(argv)
    root = Path(__file__).resolve().parents[1]
    case = dict(load_article_case(root), horizon=args.horizon)
    if args.check:
        print(json.dumps(run_checks(case, method=args.method, velocity_scaling=not args.no_velocity_scaling,
                                    jit=False if args.no_jit else None), indent=2))
        return 0
    printer = (lambda line: print(line, file=sys.stderr, flush=True)) if args.verbose else None
    pairs = lambda items: {k: _parse_value(v) for k, v in (item.split("=", 1) for item in items)}
    result = shooting_identify(case, tol=args.tol, printer=printer, reltol=args.reltol, abstol=args.abstol,
                               ipopt_options={"print_level": args.ipopt_print, **pairs(args.ipopt)},
                               method=args.method, velocity_scaling=not args.no_velocity_scaling,
                               integrator_options=pairs(args.cvodes), regularisation=args.regularisation,
                               jit=False if args.no_jit else None)
    result["horizon"] = args.horizon
    print(json.dumps(result, indent=2))
    return 0 if result["success"] else 1


if __name__ == "__main__":
    sys.exit(main())

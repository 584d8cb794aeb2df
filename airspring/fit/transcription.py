"""One NLP for any plant: collocation pieces -> Ipopt's problem.

The plant (:mod:`airspring.fit.plant`: the quarter car, the full car, the rig)
gives the model, the segments (a mesh, inputs, jumps and fitted terms each) and
the design; this module makes the NLP:

* variables: the design scaled to ``[0, 1]`` (``theta``), then per segment the
  scaled states at every point (with Radau points only the segment's first
  start: the others are chained, :mod:`airspring.fit.constraints`) and the
  carried parameters per interval over their starting scale;
* constraints: the collocation equations of every segment (one Function with
  an assembled Jacobian each), each carried parameter equal to its neighbour,
  the first interval's equal to the design's, the start at rest (by its bounds;
  by a constraint where the rest state depends on the design), and the plant's
  own constraints on the design (the static load, a held coefficient);
* objective ``sum over segments and terms of w (mean square error of the term)``:
  a term against a target at every point integrated exactly by the Gram matrix
  of the collocation basis, against samples by their quadrature weights.

States are scaled by their largest value in the starting march (at least the
plant's floor), carried parameters by their starting values. The NLP starts
from the model marched at the starting design on every mesh, so it starts
from a point that satisfies its equations (model.md section 7).

One transcription, two uses. Every number that depends on the data of a solve
is an NLP parameter: ``p = [eps, fixed, state scale, carried scale, targets]``
(the smoothing width, the plant's fixed model parameters, the scales, every
term's target). :meth:`Transcription.start` computes them and the starting
point from a design: the identification with numbers, the export
(:func:`airspring.export.functions.identification_function`) with symbols.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ProblemError
from airspring.fit.collocation import CollocationTrajectory, march, march_function
from airspring.fit.constraints import builders, chained_starts, chains_starts
from airspring.fit.plant import Plant, Segment, Term

__all__ = ["Transcription", "gram_mean_square", "term_mean_square"]


def gram_mean_square(points: np.ndarray, mesh: Any, horizon: float) -> float:
    """``(1/T) int y^2 dt`` of a collocation polynomial given at every point ``(d + 1, N)``."""
    return float(np.sum(mesh.length * np.sum(points * (mesh.scheme.gram @ points), axis=0)) / horizon)


def term_mean_square(values: Any, term: Term, mesh: Any, horizon: float, target: Any) -> Any:
    """The mean square error of one term: ``(1/T) int (y - target)^2 dt`` by the Gram matrix for a
    target at every point (``values`` and ``target`` ``(d + 1, N)``), or ``sum_i q_i (y_i - target_i)^2``
    against samples (``values`` at the samples, ``target`` the sampled values)."""
    error = values - target
    if term.samples is None:
        gram = ca.DM(mesh.scheme.gram)
        return ca.dot(ca.DM(mesh.length), ca.sum1(error * ca.mtimes(gram, error)).T) / horizon
    return ca.dot(ca.DM(term.samples.weights) * error, error)


def _label(index: int, name: str) -> str:
    """A CasADi name for a segment's symbols and Functions: letters, digits, single underscores."""
    return "_".join(part for part in (f"s{index}", *re.split(r"[^0-9A-Za-z]+", name)) if part)


def _row_max(matrix: Any) -> Any:
    """The largest entry of every row, as a column (numbers or symbols)."""
    return ca.vertcat(*[ca.mmax(matrix[i, :]) for i in range(matrix.shape[0])])


class Transcription:
    """The NLP of a plant on one mesh density, with its data-dependent numbers as parameters.

    Attributes
    ----------
    nlp : dict
        CasADi's ``{"x", "p", "f", "g"}``, ``p = [eps, fixed, scale, carried scale, targets]``.
    segments : list of Segment
        The plant's segments on this mesh.
    reference : float
        ``sum w (mean square of the target)`` over every term: the objective of a zero
        response, which scales the objective for Ipopt.
    lbg, ubg : numpy.ndarray
        The constraints' bounds (the plant's constraints may be inequalities).
    """

    def __init__(self, plant: Plant, *, intervals_per_second: float, assembled_jacobian: bool = True,
                 chained: bool | None = None) -> None:
        self.plant = plant
        self.intervals_per_second = intervals_per_second
        model = self.model = plant.model
        self.segments: list[Segment] = plant.segments(intervals_per_second)
        self.reference = float(sum(term.weight * term.mean_square for seg in self.segments for term in seg.terms))
        if not self.reference > 0:
            raise ProblemError("every term's weight is zero, or no target is excited: nothing to fit")
        scheme = self.segments[0].mesh.scheme
        self.degree = degree = scheme.degree
        self.n_theta = len(plant.design_names)
        n_x, n_c = model.n_states, len(plant.carried_names)
        self.chained = (plant.chained if chained is None else chained) and chains_starts(scheme)
        constraint_builder, plain_builder = builders(chained=self.chained, assembled=assembled_jacobian)
        self.assembled_jacobian = assembled_jacobian
        # per segment: the plain builder, its arguments and call, its place among the constraints (the exact
        # Hessian writes the constraints plainly); the assembled Function, its call, place and first column
        self._collocation: list[tuple[Any, tuple, tuple, int]] = []
        self._road_calls: list[tuple[ca.Function, tuple, int, int]] = []

        theta = self.theta_symbol = ca.MX.sym("theta", self.n_theta)
        eps = ca.MX.sym("eps")
        fixed = ca.MX.sym("fixed", len(plant.fixed_names))
        scale = ca.MX.sym("scale", n_x)
        carried_scale = self._carried_scale = ca.MX.sym("carried_scale", n_c)
        first_carried = plant.carried(theta) / carried_scale

        variables, constraints, lower, upper = [theta], [], [ca.DM.zeros(self.n_theta)], [ca.DM.ones(self.n_theta)]
        targets, mean_squares, road_objectives, starts, residuals = [], [], [], [], []
        self.blocks: list[tuple[int, int]] = []
        #: per segment: its symbols (first start, points, carried, model parameters)
        self._symbols: list[dict[str, Any]] = []
        self._rest_by_bounds: list[bool] = []
        offset = self.n_theta
        for index, segment in enumerate(self.segments):
            mesh, n, label = segment.mesh, segment.mesh.n_intervals, _label(index, segment.name)
            first = ca.MX.sym(f"{label}_start", n_x, 1 if self.chained else n)
            points = ca.MX.sym(f"{label}_points", n_x, n * degree)
            carried = ca.MX.sym(f"{label}_carried", n_c, n)
            p = plant.model_parameters(carried * ca.repmat(carried_scale, 1, n), fixed, n)
            self._symbols.append({"first": first, "points": points, "carried": carried, "p": p})
            road = (model, scheme, mesh.length, segment.inputs, segment.jumps, f"{label}_collocation")
            call = (first, points, p, eps, scale)
            self._collocation.append((plain_builder, road, call, len(constraints)))
            road_function = constraint_builder(*road)
            self._road_calls.append((road_function, call, len(constraints), offset))
            constraints += [road_function(*call), ca.vec(carried[:, 1:] - carried[:, :-1]), carried[:, 0] - first_carried]
            by_bounds = not plant.rest_moves(segment)
            self._rest_by_bounds.append(by_bounds)
            if not by_bounds:  # the rest state moves with the design: the start is held to it by a constraint
                constraints.append(first[:, 0] - plant.rest_state(segment, p[:, 0]) / scale)
            variables += [ca.vec(first), ca.vec(points), ca.vec(carried)]
            start = chained_starts(model, scheme, segment.jumps, first, points, p, scale) if self.chained else first
            starts.append(start)
            road_squares, road_objective, road_residuals = [], 0, []
            for term in segment.terms:
                values = self._term_values(term, segment, start, points, scale, p, eps)
                shape = (term.samples.values.size, 1) if term.samples is not None else (degree + 1, n)
                target = ca.MX.sym(f"{label}_{term.name}_target", *shape)
                targets.append(target)
                square = term_mean_square(values, term, mesh, self._horizon(segment), target)
                road_squares.append(square)
                road_objective += term.weight * square
                if term.nonlinear:
                    weights = ca.DM(np.sqrt(term.weight * term.samples.weights))
                    road_residuals.append(weights * (values - target))
            mean_squares.append(road_squares)
            road_objectives.append(road_objective)
            residuals.append(ca.vertcat(*road_residuals) if road_residuals else None)
            self.blocks.append((offset, n))
            offset += first.numel() + points.numel() + carried.numel()
            # the first state of every segment at rest: by its bounds (set by start()), unless constrained
            free = ca.DM.ones(first.numel() - n_x + points.numel() + carried.numel()) * ca.inf
            held = ca.DM.zeros(n_x) if by_bounds else ca.inf * ca.DM.ones(n_x)
            lower += [-held if not by_bounds else held, -free]
            upper += [held, free]

        self.plant_constraints = list(plant.constraints(theta, fixed))
        constraints += [c.expression for c in self.plant_constraints]
        self._constraints = constraints
        self._road_objectives, self._road_residuals = road_objectives, residuals
        x, g = ca.vertcat(*variables), ca.vertcat(*constraints)
        parameters = ca.vertcat(eps, fixed, scale, carried_scale, *[ca.vec(t) for t in targets])
        self.n_fixed = int(fixed.numel())
        self.nlp = {"x": x, "p": parameters, "f": sum(road_objectives), "g": g}
        self.n_x_nlp, self.n_g = int(x.numel()), int(g.numel())
        self._lower, self._upper = ca.vertcat(*lower), ca.vertcat(*upper)
        self.constraint_function = ca.Function("g", [x, parameters], [g])
        self.mean_squares = ca.Function("mean_squares", [x, parameters],
                                        [ca.vertcat(*[ca.vertcat(*m) for m in mean_squares])])
        self.starts = ca.Function("starts", [x, parameters], [ca.horzcat(*starts)])
        self.lbg, self.ubg = np.zeros(self.n_g), np.zeros(self.n_g)
        position = self.n_g - sum(int(c.expression.numel()) for c in self.plant_constraints)
        for c in self.plant_constraints:
            size = int(c.expression.numel())
            self.lbg[position:position + size], self.ubg[position:position + size] = c.lower, c.upper
            position += size
        self._plant_rows = {c.name: self.n_g - sum(int(k.expression.numel()) for k in self.plant_constraints[i:])
                            for i, c in enumerate(self.plant_constraints)}
        self.value_functions = ca.Function(
            "term_values", [x, parameters],
            [ca.vec(self._term_values(term, segment, start, symbols["points"], scale, symbols["p"], eps))
             for segment, start, symbols in zip(self.segments, starts, self._symbols) for term in segment.terms])

    # -- the pieces ---------------------------------------------------------------------

    def _horizon(self, segment: Segment) -> float:
        span = segment.mesh.horizon
        return float(self.plant.horizon) if self.plant.horizon is not None else float(span[1] - span[0])

    def _term_values(self, term: Term, segment: Segment, start: Any, points: Any, scale: Any, p: Any, eps: Any) -> Any:
        """A term's quantity: at every point ``(d + 1, N)``, or at the samples (a column)."""
        model, degree, n = self.model, self.degree, segment.mesh.n_intervals
        if term.combination is not None:
            values = sum(c * scale[model.state_index(name)] * ca.vertcat(
                start[model.state_index(name), :], ca.reshape(points[model.state_index(name), :], degree, n))
                for name, c in term.combination.items())
            if term.samples is None:
                return values
            return ca.mtimes(term.samples.matrix, ca.vec(values))
        # a model output at the samples: every state interpolated there, then the output function
        samples = term.samples
        states = ca.vertcat(*[
            ca.mtimes(samples.matrix, ca.vec(ca.vertcat(start[j, :], ca.reshape(points[j, :], degree, n)))).T * scale[j]
            for j in range(model.n_states)])
        count = samples.values.size
        width = type(model.x).sym("eps")
        output = ca.Function("output", [model.x, model.u, model.p, width],
                             [model.output_function_eps(model.x, model.u, model.p, width)[model.outputs.index(term.output)]])
        return output.map(count, "serial")(states, ca.DM(samples.inputs), ca.repmat(p[:, 0], 1, count),
                                           ca.repmat(eps, 1, count)).T

    def gauss_newton(self, regularisation: float) -> ca.Function:
        """The Gauss-Newton Hessian of the Lagrangian, for Ipopt's ``hess_lag``.

        A term that is a combination of the states makes the objective a quadratic form
        in the states at the points, so its Hessian is the exact Hessian of the
        objective, ``lam_f * d2f/dx2``, constant in ``x``; a term that is a model output
        gets ``2 J^T J`` of its weighted residuals; the constraints' curvature is
        dropped. Reduced to the design it is positive semidefinite of the rank the
        response sees, so ``regularisation * reference`` is added on the scaled design's
        entries for the directions it does not see. Block diagonal: each segment's
        share is differentiated with respect to its own variables only. It shapes the
        steps only; the optimum is that of the same NLP.
        """
        x, p = self.nlp["x"], self.nlp["p"]
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        n_c = len(self.plant.carried_names)
        blocks = [ca.MX(self.n_theta, self.n_theta)]
        for objective, residual, symbols, (_, n) in zip(self._road_objectives, self._road_residuals, self._symbols,
                                                        self.blocks):
            own = ca.vertcat(ca.vec(symbols["first"]), ca.vec(symbols["points"]))
            carried = n_c * n
            if residual is None:
                blocks.append(ca.hessian(objective, own)[0])
                blocks.append(ca.MX(carried, carried))
            else:  # a model output: Gauss-Newton of its residuals, the carried parameters included
                jacobian = ca.jacobian(residual, ca.vertcat(own, ca.vec(symbols["carried"])))
                blocks.append(2 * ca.mtimes(jacobian.T, jacobian))
        hessian = ca.diagcat(*blocks)
        if regularisation > 0:  # on the design's entries only (a dense diagonal of zeros costs 0.15 s to build)
            rows = list(range(self.n_theta))
            hessian = hessian + ca.DM.triplet(rows, rows, [regularisation * self.reference] * self.n_theta,
                                              self.n_x_nlp, self.n_x_nlp)
        return ca.Function("gauss_newton", [x, p, lam_f, lam_g], [ca.triu(lam_f * hessian)],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    def constraint_jacobian(self) -> ca.Function | None:
        """The constraints and their Jacobian, ``(x, p) -> (g, jac_g_x)``, for nlpsol's ``jac_g``;
        None without the assembled Jacobian (CasADi then makes its own).

        Each segment's rows are its assembled Jacobian (:mod:`airspring.fit.constraints`)
        with respect to its start, points and parameters, the parameters' columns
        carried to the carried variables by the chain rule (the plant's map from the
        carried values to the model's parameters: a scaled selection for the quarter car
        and the rig, the design's unscaling for a design-carried axle of the full car),
        placed at the segment's columns of ``x``; the few other rows (the ties of the
        carried parameters, the rest and design constraints) by CasADi's AD. The same
        matrix as CasADi's own ``jac_g`` of the NLP (the tests compare them entry by
        entry), built without differentiating the whole graph: ``nlpsol`` took 0.31 s on
        the article's case against 0.08 s with this one.
        """
        if not self.assembled_jacobian:
            return None
        x, n_columns = self.nlp["x"], self.n_x_nlp
        n_carried = len(self.plant.carried_names)
        blocks = list(self._constraints)
        for (function, call, position, offset), symbols in zip(self._road_calls, self._symbols):
            first, points, parameters = call[:3]
            n = parameters.shape[1]
            jac_first, jac_points, jac_parameters = function.jacobian()(*call, ca.MX(function.sparsity_out(0)))[:3]
            jac_carried = ca.mtimes(jac_parameters, ca.jacobian(ca.vec(parameters), ca.vec(symbols["carried"])))
            rows = jac_first.shape[0]
            after = n_columns - offset - first.numel() - points.numel() - n_carried * n
            blocks[position] = ca.horzcat(ca.MX(rows, offset), jac_first, jac_points, jac_carried, ca.MX(rows, after))
        placed = {position for _, _, position, _ in self._road_calls}
        others = [index for index in range(len(blocks)) if index not in placed]
        if others:  # differentiated together: one pass over x instead of one per piece
            sizes = np.cumsum([0] + [blocks[index].numel() for index in others]).tolist()
            pieces = ca.vertsplit(ca.jacobian(ca.vertcat(*[blocks[index] for index in others]), x), sizes)
            for index, piece in zip(others, pieces):
                blocks[index] = piece
        return ca.Function("jac_g", [x, self.nlp["p"]], [self.nlp["g"], ca.vertcat(*blocks)], ["x", "p"],
                           ["g", "jac_g_x"])

    def exact_hessian(self) -> ca.Function | None:
        """The exact Hessian of the Lagrangian for Ipopt's ``hess_lag``, or None to let CasADi make it.

        With the assembled Jacobian (:mod:`airspring.fit.constraints`) the constraints
        are calls to Functions whose derivative is the assembled Jacobian; CasADi's
        own Hessian through it is 1.6 times as costly per evaluation as through the
        plain expression (4 s horizon, exact Hessian). So the Hessian is made here
        from the same constraints written plainly: the same second derivatives.
        """
        if not self.assembled_jacobian:
            return None
        constraints = list(self._constraints)
        for plain_builder, road, call, position in self._collocation:
            constraints[position] = plain_builder(*road)(*call)
        x, p = self.nlp["x"], self.nlp["p"]
        lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", self.n_g)
        lagrangian = lam_f * self.nlp["f"] + ca.dot(lam_g, ca.vertcat(*constraints))
        return ca.Function("exact_hessian", [x, p, lam_f, lam_g], [ca.triu(ca.hessian(lagrangian, x)[0])],
                           ["x", "p", "lam_f", "lam_g"], ["hess_gamma_x_x"])

    # -- the data-dependent numbers -------------------------------------------------------

    @property
    def carried_names(self) -> tuple[str, ...]:
        return self.plant.carried_names

    def start(self, design: Mapping[str, Any], *, eps: float, fixed: Any = None, targets: Any = None,
              marches: Any = None, scales: tuple[np.ndarray, np.ndarray] | None = None) -> dict[str, Any]:
        """The starting point at ``design`` and the NLP's parameters.

        With numbers (the default: the plant's fixed parameters and targets) the model
        is marched on every segment by :func:`~airspring.fit.collocation.march`; with
        symbols (``fixed`` as CasADi MX and ``targets`` a list of MX, one per term in
        order, for the export) it is marched by the symbolic
        :func:`~airspring.fit.collocation.march_function`, and the result is an
        expression in them. ``marches``: the model's marches at ``design`` and ``eps``
        made elsewhere (:func:`marches_of` of the same plant and mesh), used instead of
        marching here. ``scales``: the state and carried scales to use instead of the march's (a
        re-solve from an earlier solution keeps that solution's, :meth:`scales_of`). Returns ``x0``,
        ``fixed`` (the parameters after ``eps``), ``p``
        (``[eps, fixed]``), ``lbx``, ``ubx`` and ``residual``, the largest residual the
        marches left.
        """
        plant, model = self.plant, self.model
        symbolic = fixed is not None
        theta = plant.theta_of(design) if not symbolic else self.theta_of_symbolic(design)
        carried = plant.carried(ca.DM(theta) if not symbolic else theta)
        if not symbolic:
            fixed = ca.DM(plant.fixed_values())
            carried_scale = ca.DM(plant.carried_scale(theta))
        else:
            carried_scale = plant.symbolic_carried_scale(carried)
        if marches is not None and (symbolic or len(marches) != len(self.segments) or any(
                m[0].shape != (model.n_states, s.mesh.n_intervals) for m, s in zip(marches, self.segments))):
            raise ProblemError("Transcription.start: the marches given are not of this transcription's segments (roads or "
                               "records) and mesh")
        p_model = plant.model_parameters(carried, fixed, 1)
        found, residuals, rests = [], [], []
        for index, segment in enumerate(self.segments):
            rest = plant.rest_state(segment, p_model)
            rests.append(rest)
            if marches is not None:
                x0, xc, left = marches[index]
            else:
                x0, xc, left = self._march(segment, p_model, rest, eps, symbolic)
            found.append((x0, xc))
            residuals.append(left)
        n_x, degree = model.n_states, self.degree
        # state scaling: the largest magnitude of each state over the starting trajectories, at least the floor
        largest = ca.horzcat(*[ca.horzcat(ca.fabs(x0), ca.reshape(ca.fabs(xc), n_x, -1)) for x0, xc in found])
        scale = ca.fmax(_row_max(largest), plant.state_floor)
        if scales is not None:
            scale, carried_scale = ca.DM(scales[0]), ca.DM(scales[1])
        x_start = [theta]
        for segment, (x0, xc) in zip(self.segments, found):
            x_start += [
                ca.vec((x0[:, 0] if self.chained else x0) / scale),  # chained: the first start only
                ca.vec(xc / ca.repmat(scale, degree, 1)),
                ca.vec(ca.repmat(carried / carried_scale, 1, segment.mesh.n_intervals)),
            ]
        if targets is None:
            if symbolic:
                raise ProblemError("Transcription.start with symbols needs the targets as symbols")
            targets = [self._target_values(term) for segment in self.segments for term in segment.terms]
        all_fixed = ca.vertcat(fixed, scale, carried_scale, *[ca.vec(t) for t in targets])
        lower, upper = ca.DM(self._lower), ca.DM(self._upper)
        result = {"x0": ca.vertcat(*x_start), "fixed": all_fixed, "p": ca.vertcat(eps, all_fixed),
                  "residual": ca.mmax(ca.vertcat(*residuals))}
        if symbolic:
            lower, upper = ca.MX(lower), ca.MX(upper)
        for (offset, _), rest, by_bounds in zip(self.blocks, rests, self._rest_by_bounds):
            if by_bounds:
                lower[offset:offset + n_x] = rest / scale
                upper[offset:offset + n_x] = rest / scale
        result["lbx"], result["ubx"] = lower, upper
        if not symbolic:
            result = {k: np.array(ca.evalf(v) if isinstance(v, ca.MX) else v, dtype=float).ravel() for k, v in result.items()}
            result["residual"] = float(result["residual"][0])
        return result

    def theta_of_symbolic(self, design: Mapping[str, Any]) -> Any:
        """The scaled coordinates of a symbolic design (the export's)."""
        return self.plant.theta_of_symbolic(design)

    @staticmethod
    def _target_values(term: Term) -> np.ndarray:
        if term.samples is not None:
            return np.asarray(term.samples.values, dtype=float).reshape(-1, 1)
        return np.asarray(term.points, dtype=float)

    def _march(self, segment: Segment, p: Any, rest: Any, eps: float, symbolic: bool) -> tuple[Any, Any, Any]:
        """March one segment: ``x0`` (n_x, N), ``xc`` (n_x d, N) and the largest residual."""
        return march_segment(self.model, segment, p, rest, eps, symbolic=symbolic)

    # -- reading a solution ---------------------------------------------------------------

    def constraint_rows(self, name: str) -> slice:
        """The rows of one of the plant's constraints (:meth:`~airspring.fit.plant.Plant.constraints`) in
        ``g``: a solve may bound them otherwise than :attr:`lbg` and :attr:`ubg` (a held coefficient)."""
        for constraint in self.plant_constraints:
            if constraint.name == name:
                start = self._plant_rows[name]
                return slice(start, start + int(constraint.expression.numel()))
        raise KeyError(f"no plant constraint named {name!r}; the plant's are "
                       f"{', '.join(c.name for c in self.plant_constraints) or 'none'}")

    def infeasibility(self, x: np.ndarray, p: np.ndarray) -> float:
        """Largest constraint violation at ``x`` (the scaled ``inf_pr``)."""
        g = np.array(self.constraint_function(x, p)).ravel()
        return float(np.max(np.maximum(np.maximum(self.lbg - g, g - self.ubg), 0.0), initial=0.0))

    def theta_of_solution(self, x: np.ndarray) -> np.ndarray:
        """The scaled design of a solution, clipped into the box (Ipopt may relax its bounds by
        ``bound_relax_factor``: a design reported at a bound is inside the box)."""
        return np.clip(np.asarray(x).ravel()[: self.n_theta], 0.0, 1.0)

    def air_trajectories(self, x: np.ndarray, p: np.ndarray) -> list[CollocationTrajectory]:
        """The model's collocation states of every segment, unscaled, from a solution and the parameters."""
        x = np.asarray(x).ravel()
        scale = self.scale_of(p)
        n_x, degree = self.model.n_states, self.degree
        starts = np.array(self.starts(x, p)) if self.chained else None
        result, column = [], 0
        for segment, (offset, n) in zip(self.segments, self.blocks):
            size = n_x * n
            if self.chained:  # the first start only is in x; the others are the chained expressions
                start_values, points_offset = starts[:, column : column + n], offset + n_x
                column += n
            else:
                start_values, points_offset = x[offset : offset + size].reshape(n, n_x).T, offset + size
            point_values = x[points_offset : points_offset + size * degree].reshape(n, degree, n_x)
            states = np.empty((n_x, n, degree + 1))
            states[:, :, 0] = start_values * scale[:, None]
            states[:, :, 1:] = point_values.transpose(2, 0, 1) * scale[:, None, None]
            result.append(CollocationTrajectory(segment.mesh, states, self.model.states))
        return result

    def term_mean_squares(self, x: np.ndarray, p: np.ndarray) -> list[dict[str, float]]:
        """Per segment, each term's mean square error (not weighted)."""
        values = np.array(self.mean_squares(x, p)).ravel().tolist()
        result = []
        for segment in self.segments:
            result.append({term.name: float(values.pop(0)) for term in segment.terms})
        return result

    def term_values(self, x: np.ndarray, p: np.ndarray) -> list[dict[str, np.ndarray]]:
        """Per segment, each term's values at a solution (at every point ``(d + 1, N)`` column-major,
        or at its samples)."""
        values = [np.array(v).ravel() for v in self.value_functions.call([x, p])]
        result = []
        for segment in self.segments:
            result.append({term.name: values.pop(0) for term in segment.terms})
        return result

    def scale_of(self, p: np.ndarray) -> np.ndarray:
        """The state scale held in a parameter vector ``[eps, fixed]``."""
        return self.scales_of(p)[0]

    def scales_of(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state and the carried parameters' scales held in a parameter vector ``[eps, fixed]``."""
        start, n_x = 1 + self.n_fixed, self.model.n_states
        values = np.asarray(p, dtype=float).ravel()
        return values[start : start + n_x], values[start + n_x : start + n_x + len(self.plant.carried_names)]

    def carried_of_solution(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The carried parameters (unscaled) of a solution's first interval."""
        offset, n = self.blocks[0]
        symbols = self._symbols[0]
        at = offset + symbols["first"].numel() + symbols["points"].numel()
        return np.asarray(x, dtype=float).ravel()[at : at + len(self.plant.carried_names)] * self.scales_of(p)[1]

    def value_sensitivity(self, x: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The derivative of every term's values (:meth:`term_values`, in order) with respect to the
        carried parameters shared by every interval (unscaled), at a solution: the states follow the
        collocation equations and the rest start, ``G(X, c) = 0``, by the implicit function theorem,
        ``dX/dc = -G_X^-1 G_c`` (one sparse LU). For the uncertainty of a fit (the rig's)."""
        from scipy.sparse.linalg import splu

        if getattr(self, "_sensitivity", None) is None:
            self._sensitivity = self._sensitivity_function()
        x = np.asarray(x, dtype=float).ravel()
        states = np.concatenate([x[offset : offset + symbols["first"].numel() + symbols["points"].numel()]
                                 for (offset, _), symbols in zip(self.blocks, self._symbols)])
        G_X, G_c, V_X, V_c = self._sensitivity(states, self.carried_of_solution(x, p), p)
        dX = -splu(G_X.sparse().tocsc()).solve(np.asarray(G_c))
        return V_X.sparse() @ dX + np.asarray(V_c)

    def _sensitivity_function(self) -> ca.Function:
        plant, model, n_c = self.plant, self.model, len(self.plant.carried_names)
        p = self.nlp["p"]
        eps, fixed, scale = p[0], p[1 : 1 + self.n_fixed], p[1 + self.n_fixed : 1 + self.n_fixed + model.n_states]
        shared = ca.MX.sym("carried", n_c)
        states, equations, values = [], [], []
        for segment, symbols, (function, _, _, _) in zip(self.segments, self._symbols, self._road_calls):
            first, points, n = symbols["first"], symbols["points"], segment.mesh.n_intervals
            parameters = plant.model_parameters(ca.repmat(shared, 1, n), fixed, n)
            states += [ca.vec(first), ca.vec(points)]
            equations += [function(first, points, parameters, eps, scale),
                          first[:, 0] - plant.rest_state(segment, parameters[:, 0]) / scale]
            start = chained_starts(model, self.segments[0].mesh.scheme, segment.jumps, first, points, parameters,
                                   scale) if self.chained else first
            values += [ca.vec(self._term_values(term, segment, start, points, scale, parameters, eps))
                       for term in segment.terms]
        X, G, V = ca.vertcat(*states), ca.vertcat(*equations), ca.vertcat(*values)
        return ca.Function("value_sensitivity", [X, shared, p],
                           [ca.jacobian(G, X), ca.jacobian(G, shared), ca.jacobian(V, X), ca.jacobian(V, shared)])


def march_segment(model: Any, segment: Segment, p: Any, rest: Any, eps: float, *,
                  symbolic: bool = False) -> tuple[Any, Any, Any]:
    """The model marched over one segment from ``rest``: ``x0`` (n_x, N), ``xc`` (n_x d, N) and the
    largest residual (numbers, or with ``symbolic`` expressions of ``p`` and ``rest``)."""
    mesh = segment.mesh
    n, degree, n_x = mesh.n_intervals, mesh.scheme.degree, model.n_states
    if symbolic:
        inputs = segment.inputs.reshape((len(model.inputs) * degree, n), order="F")
        _, x0, xc, left = march_function(model, mesh.scheme, n)(
            rest, ca.DM(mesh.length).T, ca.DM(inputs), ca.DM(segment.jumps), ca.repmat(p, 1, n), ca.DM.ones(1, n) * eps)
        return x0, xc, ca.mmax(left)
    trajectory = march(model, mesh, segment.inputs, np.array(p, dtype=float).ravel(),
                       np.array(rest, dtype=float).ravel(), eps=eps, jumps=segment.jumps)
    states = trajectory.states  # (n_x, N, d + 1)
    x0 = ca.DM(states[:, :, 0])
    xc = ca.DM(states[:, :, 1:].transpose(0, 2, 1).reshape(n_x * degree, n, order="F"))
    return x0, xc, trajectory.diagnostics["max_residual"]

"""What one identification fits: a model, its data and its objective, for the one transcription.

The quarter car, the full car and the rig are three *plants* of one engine: a
model collocated on meshes (:mod:`airspring.fit.collocation`), data to fit on
each mesh, and a design in a box. :class:`airspring.fit.transcription.Transcription`
makes the NLP of any plant, :mod:`airspring.fit.continuation` solves it, and
:class:`airspring.fit.result.FitResult` says what was found. A plant says:

* its *model* (the air car, or the spring on its rig) and its *design*: the
  names of the scaled coordinates ``theta`` in ``[0, 1]`` and the map from
  ``theta`` to the physical design (:meth:`Plant.design_of`);
* its *carried* parameters: the model's parameters that depend on the design,
  carried per interval as NLP variables tied to their neighbour and, at the
  first interval of each segment, to the design (a parameter shared by every
  interval would make dense rows in the Hessian: docs/performance.md); the map
  ``theta -> carried`` (:meth:`Plant.carried`), their scale, and how the model's
  whole parameter vector is made of them and of the *fixed* parameters, which
  the design does not change (:meth:`Plant.model_parameters`);
* its *segments* (:class:`Segment`): one per road or rig record, each a mesh,
  the model's inputs at the collocation points, the jumps at the interval
  starts, the state at rest at the start, and the *terms* fitted on it
  (:class:`Term`): a linear combination of the states against a target at every
  collocation point (a model target, integrated exactly by the Gram matrix), or
  against samples (a measured target, by quadrature weights), or a model output
  against samples (the rig's force);
* further constraints on the design (the static load, a held coefficient).

Every number that depends on the data (the targets, the fixed parameters, the
scales) is an NLP parameter, so one built NLP solves other data and other
starts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from airspring.fit.collocation import Mesh
from airspring.physics.model import Model

__all__ = ["Term", "Samples", "Segment", "Plant", "Constraint"]


@dataclass(eq=False)
class Samples:
    """A target at sample times: ``matrix`` maps a quantity's values at every collocation point of the
    mesh (column-major ``(d + 1, N)``) to the sample times; ``values`` the target there; ``weights`` the
    quadrature weight of each sample in the mean square; ``inputs`` the model's inputs at the sample
    times (``n_u`` by S), for a term that is a model output."""

    matrix: Any
    values: np.ndarray
    weights: np.ndarray
    inputs: np.ndarray | None = None
    times: np.ndarray | None = None


@dataclass(eq=False)
class Term:
    """One fitted quantity of a segment, its target and the weight of its mean square.

    ``combination`` is the quantity as a linear combination of the model's states,
    ``{state: coefficient}``; or ``output`` names a model output (then the target is
    ``samples``). The target is ``points`` (its values at every collocation point,
    ``(d + 1, N)``: integrated exactly by the Gram matrix) or ``samples``.
    ``mean_square`` is the target's own mean square (for NRMSE), ``weight`` the
    factor of the term's mean square error in the objective.
    """

    name: str
    weight: float
    combination: Mapping[str, float] | None = None
    output: str | None = None
    points: np.ndarray | None = None
    samples: Samples | None = None
    mean_square: float = float("nan")
    #: The target as a collocation trajectory, for reading fits (None for a measured target).
    trajectory: Any = None

    @property
    def nonlinear(self) -> bool:
        """Whether the term is a model output (not a combination of states): its Hessian is then
        the Gauss-Newton ``2 J^T J`` of its residuals, not its own exact Hessian."""
        return self.output is not None


@dataclass(eq=False)
class Segment:
    """One road or rig record: mesh, inputs, jumps, rest state and fitted terms.

    ``inputs`` are the model's inputs at the collocation points (``n_u`` by ``N d``);
    ``jumps`` the road jumps at each interval's start (``n_j`` by N, the model's
    jump input: one row for a quarter car, one per corner for the full car);
    ``case`` what the plant built it from (a road case, a record).
    """

    name: str
    weight: float
    mesh: Mesh
    inputs: np.ndarray
    jumps: np.ndarray
    terms: list[Term]
    case: Any = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass(eq=False)
class Constraint:
    """A constraint on the design, ``lower <= expression <= upper`` (an equality by default); ``name``
    says what it is (``static_load``, ``hold_C_z1``)."""

    name: str
    expression: Any
    lower: float = 0.0
    upper: float = 0.0


class Plant:
    """The interface :class:`airspring.fit.transcription.Transcription` builds an NLP from (module notes).

    Subclasses: :class:`airspring.fit.quarter_car.QuarterCarPlant`,
    :class:`airspring.car.plant.FullCarPlant`, :class:`airspring.rig.plant.RigPlant`.
    """

    #: The model collocated on every segment.
    model: Model
    #: The scaled design coordinates, in order.
    design_names: tuple[str, ...]
    #: The carried parameters, in order, and the fixed ones (their values are NLP parameters).
    carried_names: tuple[str, ...]
    fixed_names: tuple[str, ...]
    #: The horizon every segment's mean squares are taken over (s); None: each segment's own span.
    horizon: float | None
    #: Chain the interval starts (Radau points only: airspring.fit.constraints).
    chained: bool = True
    #: The smallest scale of a state (its largest value in the starting march, at least this).
    state_floor: float = 1e-3
    #: The air-spring element at each spring position (``""`` for a quarter car or a rig, the axles
    #: of a full car): the result's coefficients are theirs.
    springs: Mapping[str, Any]

    def segments(self, intervals_per_second: float) -> list[Segment]:
        """Every segment on a mesh of ``intervals_per_second``, with its targets."""
        raise NotImplementedError

    def design_of(self, theta: Any) -> dict[str, Any]:
        """The physical design (flat, by :attr:`design_names`' parameters) of scaled coordinates."""
        raise NotImplementedError

    def designs_of(self, theta: Any) -> dict[str, dict[str, Any]]:
        """The design per spring position (:attr:`springs`' keys): one position ``""`` by default."""
        return {"": self.design_of(theta)}

    def theta_of(self, design: Mapping[str, float]) -> np.ndarray:
        """The scaled coordinates of a physical design."""
        raise NotImplementedError

    def carried(self, theta: Any) -> Any:
        """The carried parameters (unscaled) of the scaled design, a column (numbers or symbols)."""
        raise NotImplementedError

    def carried_scale(self, theta: np.ndarray) -> np.ndarray:
        """The carried parameters' scales at a starting design (the values themselves by default)."""
        return np.abs(np.array(self.carried(theta), dtype=float).ravel())

    def symbolic_carried_scale(self, carried: Any) -> Any:
        """:meth:`carried_scale` of symbolic carried parameters (the export's start): their magnitudes
        by default; a plant whose numeric scale is not the magnitudes overrides both."""
        return ca.fabs(carried)

    def model_parameters(self, carried: Any, fixed: Any, n: int) -> Any:
        """The model's parameters, ``n_p`` by ``n`` (one column per interval), from the carried
        parameters (unscaled, ``n_c`` by ``n``) and the fixed ones (a column)."""
        raise NotImplementedError

    def fixed_values(self) -> np.ndarray:
        """The fixed parameters' values (the NLP parameters after ``eps``)."""
        raise NotImplementedError

    def rest_state(self, segment: Segment, parameters: Any) -> Any:
        """The state at rest at a segment's start for the model's parameters (a column of numbers; an
        expression of symbolic parameters where :meth:`rest_moves`)."""
        raise NotImplementedError

    def rest_moves(self, segment: Segment) -> bool:
        """Whether the rest state at a segment's start moves with the design (the polytropic spring on a
        rig, held at a deflection): then the NLP constrains the start to it; else it is fixed by the
        start's bounds at the starting design (False by default)."""
        return False

    def constraints(self, theta: Any, fixed: Any) -> Sequence[Constraint]:
        """Constraints on the design (none by default)."""
        return ()

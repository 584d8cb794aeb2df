"""Linearised quarter cars and the closed forms of the linear air spring (model.md section 6).

Four small tools, for checks and for the documentation:

* :func:`linearise` -- the Jacobians ``A = df/dx`` and ``B = df/du`` of a model's
  right-hand side at a state (at rest by default), by CasADi's ``jacobian``;
* :func:`modes` -- undamped natural frequencies and damping ratios of ``A``;
* :func:`dynamic_stiffness` and :func:`loss_angle` -- the closed form of the
  linearised (``beta = 1``) GENSYS branch,
  ``K(s) = C_z1 + C_z2 (M s^2 + c s) / (M s^2 + c s + C_z2)``;
* :func:`helmholtz_frequencies` -- the branch's antiresonance and resonance
  (Helmholtz) frequencies from the design;
* :func:`frequency_response` and :func:`transmissibility` -- body displacement
  over road displacement of a linearised car.

At rest every nonlinear term of both cars has a zero derivative (``d^3``, and
``v |v|`` whose CasADi derivative ``2 |v|`` is 0 at ``v = 0``), so the exact
models linearise to their linear parts: the passive car to springs and dampers
``k_s, c_s, k_t, c_t``, and the air car with ``beta > 1`` to an *undamped* branch
(the turbulent pipe flow has no linear damping). The smooth stand-in
``v (v^2 + eps^2)^((beta - 1) / 2)`` has the slope ``eps^(beta - 1)`` at 0, so a
smooth model linearises with that small extra damping.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np

from airspring.errors import ParameterError
from airspring.physics.model import Model
from airspring.physics.springs.base import default_constants

__all__ = [
    "linearise",
    "modes",
    "real_eigenvalues",
    "dynamic_stiffness",
    "loss_angle",
    "helmholtz_frequencies",
    "frequency_response",
    "transmissibility",
]

# An eigenvalue counts as real (no oscillation) when |Im| <= this fraction of |lambda|.
_REAL_TOLERANCE = 1e-9


def _operating_point(
    model: Model,
    parameters: Mapping[str, float],
    state: Sequence[float] | np.ndarray | None,
    road_displacement: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parameter vector, state and input ``[z_r, 0, ...]`` of the operating point."""
    p = model.parameter_vector(parameters)
    if not math.isfinite(road_displacement):
        raise ParameterError(f"road_displacement must be finite (m); got {road_displacement!r}")
    if state is None:
        x = model.initial_state(float(road_displacement))
    else:
        x = np.asarray(state, dtype=float).ravel()
        if x.size != model.n_states:
            raise ParameterError(
                f"state must have {model.n_states} entries ({', '.join(model.states)}); got {x.size}"
            )
        if not np.all(np.isfinite(x)):
            raise ParameterError(f"state must be finite; got {x.tolist()}")
    u = np.zeros(len(model.inputs))  # the road's rate and an element's own inputs (a valve command) at 0
    u[0] = float(road_displacement)
    return p, x, u


def linearise(
    model: Model,
    parameters: Mapping[str, float],
    *,
    state: Sequence[float] | np.ndarray | None = None,
    road_displacement: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of a model's right-hand side with respect to its states and inputs.

    Parameters
    ----------
    model : Model
        Either quarter car; a smooth model is linearised with ``eps`` at its setting.
    parameters : mapping
        A value for every name in ``model.parameters``.
    state : array, optional
        The state to linearise at; default: at rest on a road of height
        ``road_displacement`` (:meth:`Model.initial_state`).
    road_displacement : float
        Road height (m) of the operating point; the road rate is 0.

    Returns
    -------
    A : numpy.ndarray
        ``df/dx``, shape ``(n_states, n_states)``.
    B : numpy.ndarray
        ``df/du``, shape ``(n_states, 2)``; column 0 belongs to the road
        displacement, column 1 to the road rate.

    Examples
    --------
    >>> from airspring.physics.quarter_car import build_passive_quarter_car
    >>> model = build_passive_quarter_car()
    >>> values = dict(sprung_mass=365.0, unsprung_mass=40.0, spring_stiffness=19960.0,
    ...               damping_coefficient=1290.0, tyre_stiffness=175500.0,
    ...               tyre_damping_coefficient=14.6, spring_nonlinearity=0.1,
    ...               damper_nonlinearity=0.1, tyre_spring_nonlinearity=0.1,
    ...               tyre_damper_nonlinearity=0.1)
    >>> A, B = linearise(model, values)
    >>> round(float(A[2, 0]), 4)  # -k_s / m_s
    -54.6849
    """
    p, x, u = _operating_point(model, parameters, state, road_displacement)
    rhs = model.rhs
    x_symbol = ca.SX.sym("x", model.n_states)
    u_symbol = ca.SX.sym("u", len(model.inputs))
    xdot = rhs(x_symbol, u_symbol, ca.DM(p))
    jacobians = ca.Function(
        f"{model.name}_jacobians",
        [x_symbol, u_symbol],
        [ca.jacobian(xdot, x_symbol), ca.jacobian(xdot, u_symbol)],
    )
    a_matrix, b_matrix = jacobians(x, u)
    return np.array(a_matrix, dtype=float), np.array(b_matrix, dtype=float)


def modes(A: np.ndarray) -> list[tuple[float, float]]:
    """Oscillatory modes of a state matrix: natural frequency and damping ratio.

    Each complex-conjugate pair ``lambda = -zeta w_n +- j w_n sqrt(1 - zeta^2)``
    gives one mode, reported once: ``(|lambda| / (2 pi), -Re(lambda) / |lambda|)``,
    i.e. the undamped natural frequency in Hz and the damping ratio.

    Real eigenvalues (overdamped or rigid-body motions, ``|Im| <= 1e-9 |lambda|``)
    are skipped; :func:`real_eigenvalues` lists them.

    Parameters
    ----------
    A : array_like
        Square state matrix, e.g. from :func:`linearise`.

    Returns
    -------
    list of (float, float)
        ``(frequency_hz, damping_ratio)`` sorted by frequency.
    """
    eigenvalues = _eigenvalues(A)
    magnitude = np.abs(eigenvalues)
    oscillatory = (eigenvalues.imag > _REAL_TOLERANCE * magnitude) & (magnitude > 0)
    chosen = eigenvalues[oscillatory]
    result = [(float(abs(value) / (2 * math.pi)), float(-value.real / abs(value))) for value in chosen]
    return sorted(result)


def real_eigenvalues(A: np.ndarray) -> np.ndarray:
    """The real eigenvalues of ``A`` (1/s), sorted; those :func:`modes` skips."""
    eigenvalues = _eigenvalues(A)
    magnitude = np.abs(eigenvalues)
    real = np.abs(eigenvalues.imag) <= _REAL_TOLERANCE * magnitude
    return np.sort(eigenvalues[real].real)


def _eigenvalues(A: np.ndarray) -> np.ndarray:
    matrix = np.asarray(A, dtype=float)
    if matrix.ndim != 2 or matrix.shape[0] != matrix.shape[1] or matrix.shape[0] == 0:
        raise ParameterError(f"A must be a non-empty square matrix; got shape {matrix.shape}")
    if not np.all(np.isfinite(matrix)):
        raise ParameterError("A must be finite")
    return np.linalg.eigvals(matrix)


def _check_branch_coefficients(C_z1: float, C_z2: float, M: float, damping: float) -> None:
    checks = (("C_z1", C_z1, False), ("C_z2", C_z2, True), ("M", M, True), ("damping", damping, False))
    for name, value, positive in checks:
        if not (isinstance(value, (int, float)) and math.isfinite(value)):
            raise ParameterError(f"{name} must be a finite number; got {value!r}")
        if positive and value <= 0:
            raise ParameterError(f"{name} must be > 0; got {value!r}")
        if not positive and value < 0:
            raise ParameterError(f"{name} must be >= 0; got {value!r}")


def dynamic_stiffness(
    frequency_hz: float | np.ndarray, *, C_z1: float, C_z2: float, M: float, damping: float
) -> complex | np.ndarray:
    """Dynamic stiffness of the linearised GENSYS air spring (``beta = 1``).

    ``K(s) = C_z1 + C_z2 (M s^2 + c s) / (M s^2 + c s + C_z2)`` at ``s = j 2 pi f``:
    force over deflection of ``F = C_z1 d + C_z2 (d - w)`` with
    ``M w'' = C_z2 (d - w) - c w'`` in steady state. ``K(0) = C_z1`` and
    ``K -> C_z1 + C_z2`` as ``f -> oo``.

    Parameters
    ----------
    frequency_hz : float or array_like
        Frequency ``f >= 0`` (Hz).
    C_z1, C_z2 : float
        Low-frequency and series stiffness (N/m).
    M : float
        Equivalent pipe-air mass (kg).
    damping : float
        Linear branch damping ``c`` (N s/m), ``b_z`` of a model with ``beta = 1``.

    Returns
    -------
    complex or numpy.ndarray
        ``K`` (N/m); real part the storage, imaginary part the loss stiffness.
    """
    _check_branch_coefficients(C_z1, C_z2, M, damping)
    frequency = np.asarray(frequency_hz, dtype=float)
    if not np.all(np.isfinite(frequency) & (frequency >= 0)):
        raise ParameterError(f"frequency_hz must be finite and >= 0 Hz; got {frequency_hz!r}")
    s = 2j * math.pi * frequency
    inertial = M * s**2 + damping * s
    stiffness = C_z1 + C_z2 * inertial / (inertial + C_z2)
    return complex(stiffness) if stiffness.ndim == 0 else stiffness


def loss_angle(
    frequency_hz: float | np.ndarray, *, C_z1: float, C_z2: float, M: float, damping: float
) -> float | np.ndarray:
    """Loss angle of :func:`dynamic_stiffness` in degrees: the argument of ``K``.

    Equal to ``atan(Im K / Re K)`` while the storage stiffness ``Re K`` is
    positive; computed as ``atan2(Im K, Re K)`` so that it continues past 90
    degrees where ``Re K < 0`` (a lightly damped branch between its
    antiresonance and resonance). ``Im K >= 0`` for ``c >= 0``, so the angle lies
    in ``[0, 180]``.
    """
    stiffness = dynamic_stiffness(frequency_hz, C_z1=C_z1, C_z2=C_z2, M=M, damping=damping)
    angle = np.degrees(np.angle(stiffness))
    return float(angle) if np.ndim(angle) == 0 else angle


def helmholtz_frequencies(
    design: Mapping[str, float], constants: Mapping[str, float] | None = None
) -> tuple[float, float]:
    """Antiresonance ``f_a`` and resonance ``f_r`` (Hz) of the pipe-air branch.

    With the speed of sound ``c_snd = sqrt(n p_i / rho)`` (``rho = p_i / (R T)``),
    ``A_s = pi d_s^2 / 4`` and ``V_b = pi D_b^2 h_b / 4``::

        f_a = c_snd sqrt(A_s / (l_s V_r)) / (2 pi)
        f_r = c_snd sqrt((A_s / l_s) (1 / V_b + 1 / V_r)) / (2 pi)

    (model.md section 6). In the GENSYS coefficients ``f_r = sqrt(C_z2 / M) / 2 pi``
    (the pole of the undamped ``K``) and
    ``f_a = sqrt(C_z1 C_z2 / ((C_z1 + C_z2) M)) / 2 pi`` (its zero).

    Parameters
    ----------
    design : mapping
        ``initial_pressure, bag_diameter, bag_height, reservoir_volume,
        pipe_length, pipe_diameter`` (SI); extra keys are ignored.
    constants : mapping, optional
        Needs ``polytropic_index``, ``gas_constant`` and ``temperature``; default
        the registry's (those of ``models/air_spring_constants.toml``, which a test keeps equal).

    Returns
    -------
    tuple of float
        ``(f_a, f_r)`` in Hz.
    """
    if constants is None:
        constants = default_constants()
    needed_design = ("initial_pressure", "bag_diameter", "bag_height", "reservoir_volume", "pipe_length", "pipe_diameter")
    needed_constants = ("polytropic_index", "gas_constant", "temperature")
    values: dict[str, float] = {}
    for source, names, label in ((design, needed_design, "design"), (constants, needed_constants, "constants")):
        missing = [n for n in names if n not in source]
        if missing:
            raise ParameterError(f"helmholtz_frequencies: {label} is missing {', '.join(missing)}")
        for n in names:
            value: Any = source[n]
            usable = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            if not usable or value <= 0:
                raise ParameterError(f"helmholtz_frequencies: {n} must be a finite number > 0; got {value!r}")
            values[n] = float(value)
    pressure = values["initial_pressure"]
    density = pressure / (values["gas_constant"] * values["temperature"])
    sound_speed = math.sqrt(values["polytropic_index"] * pressure / density)
    pipe_area = math.pi * values["pipe_diameter"] ** 2 / 4
    bag_volume = math.pi * values["bag_diameter"] ** 2 / 4 * values["bag_height"]
    reservoir_volume = values["reservoir_volume"]
    pipe_length = values["pipe_length"]
    antiresonance = sound_speed * math.sqrt(pipe_area / (pipe_length * reservoir_volume)) / (2 * math.pi)
    resonance = (
        sound_speed * math.sqrt(pipe_area / pipe_length * (1 / bag_volume + 1 / reservoir_volume)) / (2 * math.pi)
    )
    return antiresonance, resonance


def frequency_response(
    model: Model,
    parameters: Mapping[str, float],
    frequencies_hz: float | Sequence[float] | np.ndarray,
    *,
    output: str = "body_displacement",
    state: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """Complex response of a state to road displacement of the linearised model.

    A road ``z_r = Z e^{j w t}`` has the rate ``v_r = j w z_r``, so the input
    vector is ``[1, j w] z_r`` and ``X = (j w I - A)^-1 (B_0 + j w B_1) Z``.

    Parameters
    ----------
    model, parameters, state
        As for :func:`linearise` (at rest by default).
    frequencies_hz : float or array_like
        Frequencies ``>= 0`` (Hz).
    output : str
        A state name (default ``"body_displacement"``).

    Returns
    -------
    numpy.ndarray
        Complex ratio ``X / Z``, one per frequency (1-D).
    """
    index = model.state_index(output)
    frequencies = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    if frequencies.ndim != 1 or not np.all(np.isfinite(frequencies) & (frequencies >= 0)):
        raise ParameterError(f"frequencies_hz must be finite and >= 0 Hz; got {frequencies_hz!r}")
    a_matrix, b_matrix = linearise(model, parameters, state=state)
    identity = np.eye(model.n_states)
    response = np.empty(frequencies.size, dtype=complex)
    for i, frequency in enumerate(frequencies):
        omega = 2 * math.pi * frequency
        forcing = b_matrix[:, 0] + 1j * omega * b_matrix[:, 1]
        response[i] = np.linalg.solve(1j * omega * identity - a_matrix, forcing)[index]
    return response


def transmissibility(
    model: Model,
    parameters: Mapping[str, float],
    frequencies_hz: float | Sequence[float] | np.ndarray,
    *,
    state: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """``|body displacement / road displacement|`` of the linearised model.

    The magnitude of :func:`frequency_response` for the body displacement; 1 at
    0 Hz. An exact air car with ``beta > 1`` linearises to an undamped branch (see
    the module notes), so its transmissibility is damped only by the tyre.
    """
    return np.abs(frequency_response(model, parameters, frequencies_hz, state=state))

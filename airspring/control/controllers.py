"""Controllers of the valve of the ``controlled`` air spring: skyhook, LQR and H-infinity.

Each is designed on the car linearised at rest (:func:`design_plant`) and returned as a
:class:`LinearController`: ``xc' = A xc + B y``, ``u = sat(C xc + D y)`` with ``sat`` the valve's
range [-1, 1] and ``y`` named measurements (:data:`MEASUREMENTS`), so that one closed loop
(:mod:`.closed_loop`) runs them all against the nonlinear car.

The design plant is the linearised quarter car in **relative coordinates** (the forces depend on
the relative displacements only, so the common translation of body, wheel and road is dropped):
``suspension_deflection = z_s - z_u``, ``tyre_deflection = z_u - z_r``, the body and wheel
velocities, the pipe air's displacement and velocity, and the valve air ``nu``; its inputs are
the road rate ``v_r`` (a disturbance) and the valve command ``u``.

The valve is a **force-rate actuator**: ``u`` sets the air mass flow, so ``nu' = b u`` and the
spring force changes by the air let in (an integrator), unlike a semi-active damper, whose command
sets a force at once. So the skyhook law is built on what the valve does (:func:`skyhook`): an
inner loop makes the valve's own force (``m_s a_nu nu``, ``a_nu`` the body acceleration per unit
``nu`` at rest) track the skyhook force ``-c_sky v_s`` with a first-order bandwidth ``w_f``:
``u = w_f (-c_sky v_s / m_s - a_nu nu) / (a_nu b)``. It is the *continuous active* skyhook (the
valve can push and pull, so the semi-active on-off switch on ``v_s (v_s - v_u)`` is not needed
and the relative velocity does not enter).

LQR and H-infinity weigh the ride outputs (:class:`RideWeights`): the ISO 2631-1 W_k weighted body
acceleration (the rational filter of :mod:`airspring.physics.comfort_filter` without its 100 Hz
low pass, six states appended to the plant), the suspension travel, the dynamic tyre load over the
static wheel load ``(m_s + m_u) g``, and the valve command, each over its scale:
``z = [a_w / a_ref, d / d_ref, (F_t / F_0) / r_ref, u / u_ref]``.

* LQR (:func:`lqr`): ``min int z^T z dt``, full state feedback; the assumption is that every
  relative state is measured (the tyre deflection and the pipe air would in practice be estimated)
  and the W_k filter runs in the controller on the measured body acceleration.
* H-infinity (:func:`hinfinity`, slycot's ``sb10fd`` with gamma bisected: python-control's
  ``hinfsyn`` reports a gamma its controller does not achieve on this plant, see the code): output
  feedback from three sensors, suspension travel, body acceleration and bag pressure (deviation from rest), each
  with a measurement noise input of a stated size; the disturbance is the road rate (1 m/s), with a small leak
  of the valve air. It minimises the H-infinity norm from ``[v_r, leak, noises]`` to ``z``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from airspring.control.linear import state_space
from airspring.errors import ParameterError
from airspring.physics.comfort_filter import filter_matrices
from airspring.physics.model import Model

__all__ = ["DesignPlant", "RideWeights", "LinearController", "design_plant", "weighted_plant", "skyhook",
           "lqr", "hinfinity", "RELATIVE_STATES", "MEASUREMENTS", "GRAVITY"]

GRAVITY = 9.80665
#: The design plant's states (module notes).
RELATIVE_STATES = ("suspension_deflection", "tyre_deflection", "body_velocity", "wheel_velocity",
                   "pipe_air_displacement", "pipe_air_velocity", "valve_air_mass_ratio")
#: What a controller may measure: the relative states, the body acceleration and the bag
#: pressure's deviation from rest (Pa).
MEASUREMENTS = (*RELATIVE_STATES, "body_acceleration", "bag_pressure_deviation")
_OUTPUTS = ("body_acceleration", "suspension_deflection", "tyre_force", "bag_pressure")


@dataclass(frozen=True)
class DesignPlant:
    """The linearised car in relative coordinates: ``x' = A x + b_road v_r + b_valve u`` and the
    output rows ``C[name] x + D_road[name] v_r`` (module notes)."""

    a: np.ndarray
    b_road: np.ndarray
    b_valve: np.ndarray
    c: Mapping[str, np.ndarray]
    d_road: Mapping[str, float]
    static_load: float
    sprung_mass: float
    transform: np.ndarray = field(repr=False)  # relative states = transform @ [absolute states, z_r]


@dataclass(frozen=True)
class RideWeights:
    """The scales of the ride outputs (module notes): a weighted acceleration of
    ``acceleration`` (m/s^2), a travel of ``travel`` (m), a dynamic tyre load ratio of
    ``tyre_load`` (1) and a valve command of ``valve`` (1) cost the same."""

    acceleration: float = 0.5
    travel: float = 0.03
    tyre_load: float = 0.3
    valve: float = 1.0

    def __post_init__(self) -> None:
        for name in ("acceleration", "travel", "tyre_load", "valve"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ParameterError(f"RideWeights.{name} must be a finite number > 0; got {value!r}")


@dataclass(frozen=True)
class LinearController:
    """``xc' = a xc + b y``, ``u = sat(c xc + d y)`` on the named ``measurements`` (module notes)."""

    name: str
    measurements: tuple[str, ...]
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray

    def __post_init__(self) -> None:
        unknown = [m for m in self.measurements if m not in MEASUREMENTS]
        if unknown:
            raise ParameterError(f"controller {self.name}: unknown measurements {', '.join(unknown)}; "
                                 f"allowed: {', '.join(MEASUREMENTS)}")
        n, m = self.a.shape[0], len(self.measurements)
        shapes = {"a": (n, n), "b": (n, m), "c": (1, n), "d": (1, m)}
        for key, shape in shapes.items():
            if getattr(self, key).shape != shape:
                raise ParameterError(f"controller {self.name}: {key} must have shape {shape}; "
                                     f"got {getattr(self, key).shape}")

    @classmethod
    def static(cls, name: str, measurements: Sequence[str], gain: Sequence[float]) -> LinearController:
        """``u = sat(gain . y)``: no controller states."""
        gain = np.asarray(gain, dtype=float).reshape(1, -1)
        return cls(name, tuple(measurements), np.zeros((0, 0)), np.zeros((0, gain.shape[1])), np.zeros((1, 0)), gain)

    @property
    def n_states(self) -> int:
        return self.a.shape[0]


def design_plant(model: Model, parameters: Mapping[str, float]) -> DesignPlant:
    """The ``controlled`` quarter car linearised at rest, in relative coordinates (module notes)."""
    if "valve_command" not in model.inputs:
        raise ParameterError(f"design_plant needs a car with the input valve_command (the 'controlled' element); "
                             f"{model.name} has inputs {', '.join(model.inputs)}")
    system = state_space(model, parameters, road_input="rate", outputs=_OUTPUTS)
    names = list(system.state_labels)  # the model's states, then road_displacement
    index = {n: i for i, n in enumerate(names)}
    transform = np.zeros((len(RELATIVE_STATES), len(names)))
    transform[0, [index["body_displacement"], index["wheel_displacement"]]] = (1.0, -1.0)
    transform[1, [index["wheel_displacement"], index["road_displacement"]]] = (1.0, -1.0)
    for row, name in enumerate(RELATIVE_STATES[2:], start=2):
        transform[row, index[name]] = 1.0
    a, b, c, d = (np.asarray(m, dtype=float) for m in (system.A, system.B, system.C, system.D))
    inverse = np.linalg.pinv(transform)
    # the dynamics and the outputs do not see the common translation (the null space of transform)
    translation = np.eye(len(names)) - inverse @ transform
    scale = np.abs(a).max()
    if np.abs(transform @ a @ translation).max() > 1e-9 * scale or np.abs(c @ translation).max() > 1e-9 * np.abs(c).max():
        raise ParameterError(f"{model.name}: the linearised car depends on the absolute displacements; "
                             "relative coordinates do not apply")
    rows = {n: c[i] @ inverse for i, n in enumerate(_OUTPUTS)}
    rows["bag_pressure_deviation"] = rows.pop("bag_pressure")
    masses = parameters["sprung_mass"] + parameters["unsprung_mass"]
    return DesignPlant(a=transform @ a @ inverse, b_road=transform @ b[:, 0], b_valve=transform @ b[:, 1], c=rows,
                       d_road={n: float(d[i, 0]) for i, n in enumerate(_OUTPUTS)},
                       static_load=float(masses * GRAVITY), sprung_mass=float(parameters["sprung_mass"]),
                       transform=transform)


def weighted_plant(plant: DesignPlant, weights: RideWeights) -> dict[str, np.ndarray]:
    """The plant with the W_k filter appended (states ``[x, q]``) and the weighted outputs
    ``z = cz x + dz_road v_r + dz_valve u`` (module notes): ``{a, b_road, b_valve, cz, dz_road,
    dz_valve, c_measured}`` (``c_measured`` the measurements' rows, :data:`MEASUREMENTS` order)."""
    af, bf, cf, df = filter_matrices("Wk", low_pass=False)
    n, nf = plant.a.shape[0], af.shape[0]
    acc = plant.c["body_acceleration"]  # no road or valve feedthrough at rest
    a = np.block([[plant.a, np.zeros((n, nf))], [bf @ acc[None, :], af]])
    b_road = np.concatenate([plant.b_road, np.zeros(nf)])
    b_valve = np.concatenate([plant.b_valve, np.zeros(nf)])
    weighted_acc = np.concatenate([df[0, 0] * acc, cf[0]])
    tyre = np.concatenate([plant.c["tyre_force"], np.zeros(nf)]) / plant.static_load
    travel = np.concatenate([plant.c["suspension_deflection"], np.zeros(nf)])
    cz = np.vstack([weighted_acc / weights.acceleration, travel / weights.travel, tyre / weights.tyre_load,
                    np.zeros(n + nf)])
    dz_road = np.array([0.0, 0.0, plant.d_road["tyre_force"] / plant.static_load / weights.tyre_load, 0.0])
    dz_valve = np.array([0.0, 0.0, 0.0, 1.0 / weights.valve])
    measured = np.vstack([*np.eye(n, n + nf), np.concatenate([acc, np.zeros(nf)]),
                          np.concatenate([plant.c["bag_pressure_deviation"], np.zeros(nf)])])
    return {"a": a, "b_road": b_road, "b_valve": b_valve, "cz": cz, "dz_road": dz_road, "dz_valve": dz_valve,
            "c_measured": measured, "filter": (af, bf, cf, df)}


def skyhook(plant: DesignPlant, *, sky_damping: float = 5000.0, force_bandwidth: float = 2 * math.pi * 2.0
            ) -> LinearController:
    """The continuous active skyhook through the valve's force loop (module notes): ``c_sky``
    (N s/m) and the force loop's bandwidth ``w_f`` (rad/s)."""
    for name, value in (("sky_damping", sky_damping), ("force_bandwidth", force_bandwidth)):
        if not (math.isfinite(value) and value > 0):
            raise ParameterError(f"skyhook: {name} must be finite and > 0; got {value!r}")
    nu = RELATIVE_STATES.index("valve_air_mass_ratio")
    a_nu = plant.c["body_acceleration"][nu]  # body acceleration per unit nu (1/s^2 * m)
    b_nu = plant.b_valve[nu]  # nu' per unit command (1/s)
    scale = force_bandwidth / (a_nu * b_nu)
    gain = [-scale * sky_damping / plant.sprung_mass, -scale * a_nu]
    return LinearController.static("skyhook", ("body_velocity", "valve_air_mass_ratio"), gain)


def _lqr_problem(plant: DesignPlant, weights: RideWeights) -> tuple[np.ndarray, ...]:
    w = weighted_plant(plant, weights)
    cz, dz = w["cz"], w["dz_valve"][:, None]
    return w["a"], w["b_valve"][:, None], cz.T @ cz, dz.T @ dz, cz.T @ dz, w


def lqr(plant: DesignPlant, weights: RideWeights = RideWeights()) -> tuple[LinearController, np.ndarray]:
    """The LQR of the ride weights, full state feedback (module notes): the controller (the W_k
    filter its states, driven by the measured body acceleration) and the gain ``K`` on
    ``[relative states, filter states]`` (``u = -K x``)."""
    import control

    a, b, q, r, n, w = _lqr_problem(plant, weights)
    gain, _, _ = control.lqr(a, b, q, r, n)
    gain = np.asarray(gain, dtype=float)
    k_x, k_q = gain[:, : len(RELATIVE_STATES)], gain[:, len(RELATIVE_STATES):]
    af, bf, cf, df = w["filter"]
    acc_column = np.zeros((af.shape[0], 1 + len(RELATIVE_STATES)))
    acc_column[:, -1] = bf[:, 0]
    controller = LinearController("lqr", (*RELATIVE_STATES, "body_acceleration"), af, acc_column, -k_q,
                                  np.hstack([-k_x, np.zeros((1, 1))]))
    return controller, gain


def hinfinity(plant: DesignPlant, weights: RideWeights = RideWeights(), *,
              noise: Mapping[str, float] | None = None, valve_leak: float = 0.01,
              tolerance: float = 1e-3) -> tuple[LinearController, float, object]:
    """The H-infinity output feedback of the ride weights (module notes), from the sensors
    ``noise`` names (default travel 1 mm, body acceleration 0.05 m/s^2, bag pressure 500 Pa, each
    its noise size) and a leak of the valve air ``valve_leak`` (1/s per unit input): the controller,
    the closed loop's H-infinity norm (gamma bisected to ``tolerance``, see the code's notes) and
    the generalized plant (inputs ``[road_rate, leak, noises,
    valve_command]``, outputs ``[z, y]``)."""
    import control

    sizes = dict(noise or {"suspension_deflection": 1e-3, "body_acceleration": 0.05, "bag_pressure_deviation": 500.0})
    bad = {k: v for k, v in sizes.items() if k not in MEASUREMENTS or not (math.isfinite(v) and v > 0)}
    if not (math.isfinite(valve_leak) and valve_leak > 0):
        raise ParameterError(f"hinfinity: valve_leak must be finite and > 0 (1/s); got {valve_leak!r}")
    if bad:
        raise ParameterError(f"hinfinity: noise must map measurements ({', '.join(MEASUREMENTS)}) to sizes > 0; "
                             f"got {bad}")
    w = weighted_plant(plant, weights)
    names = tuple(sizes)
    cy = w["c_measured"][[MEASUREMENTS.index(m) for m in names]]
    ny, nz = len(names), w["cz"].shape[0]
    # a leak of the valve air (nu' = leak w_l): the integrator nu is no mode the road drives, and
    # hinfsyn needs every mode on the imaginary axis driven by a disturbance
    leak = np.zeros(w["a"].shape[0])
    leak[RELATIVE_STATES.index("valve_air_mass_ratio")] = valve_leak
    b = np.column_stack([w["b_road"], leak, np.zeros((w["a"].shape[0], ny)), w["b_valve"]])
    c = np.vstack([w["cz"], cy])
    d = np.zeros((nz + ny, 2 + ny + 1))
    d[:nz, 0], d[:nz, -1] = w["dz_road"], w["dz_valve"]
    d[nz:, 2:2 + ny] = np.diag([sizes[m] for m in names])
    generalized = control.ss(w["a"], b, c, d)
    # hinfsyn (sb10ad's gamma iteration) reports gamma 1.16 here while its own closed loop's norm is
    # 133: its X-Riccati is ill-conditioned (rcond 1e-19). So the plant is scaled (states by their
    # sizes on the roads, the pressure in bar) and gamma bisected with slycot's sb10fd (the
    # controller for a given gamma), each candidate kept only if its closed loop is stable and its
    # norm (control.linfnorm, ab13dd) is at most gamma
    sizes_x = np.ones(w["a"].shape[0])
    sizes_x[: len(RELATIVE_STATES)] = _STATE_SIZES
    units = np.ones(nz + ny)
    units[nz:] = [1e-5 if m == "bag_pressure_deviation" else 1.0 for m in names]
    scaled = control.ss(w["a"] * (1 / sizes_x)[:, None] * sizes_x[None, :], b / sizes_x[:, None],
                        units[:, None] * c * sizes_x[None, :], units[:, None] * d)
    gamma, k, norm = _bisect_gamma(scaled, ny, tolerance)
    bk, dk = np.asarray(k.B, float) * units[nz:], np.asarray(k.D, float) * units[nz:]
    controller = LinearController("hinfinity", names, np.asarray(k.A, float), bk, np.asarray(k.C, float), dk)
    return controller, norm, generalized


#: Sizes of the relative states on the roads (m, m, m/s, m/s, m, m/s, 1): the H-infinity plant's scaling.
_STATE_SIZES = (0.05, 0.005, 0.5, 1.0, 10.0, 60.0, 0.02)


def _bisect_gamma(plant: object, nmeas: int, tolerance: float) -> tuple[float, object, float]:
    """The smallest gamma (to ``tolerance``, relative) for which slycot's sb10fd gives a stabilising
    controller whose closed loop's H-infinity norm is at most gamma: ``(gamma, K, norm)``."""
    import control
    from slycot import sb10fd

    a, b, c, d = (np.asarray(m, dtype=float) for m in (plant.A, plant.B, plant.C, plant.D))

    def attempt(gamma: float) -> tuple[object, float] | None:
        try:
            ak, bk, ck, dk, _ = sb10fd(a.shape[0], b.shape[1], c.shape[0], 1, nmeas, gamma, a, b, c, d)
        except Exception:  # slycot's errors: no admissible controller at this gamma
            return None
        k = control.ss(ak, bk, ck, dk)
        closed = plant.lft(k)
        if np.linalg.eigvals(closed.A).real.max() >= 0:
            return None
        norm = float(control.linfnorm(closed)[0])
        return (k, norm) if norm <= gamma * (1 + 1e-9) else None

    high, found = 1e3, None
    while found is None:
        found = attempt(high)
        if found is None:
            high *= 10
            if high > 1e9:
                raise ParameterError("hinfinity: no stabilising H-infinity controller up to gamma 1e9")
    low = 0.0
    while high - low > tolerance * high:
        middle = (low + high) / 2
        result = attempt(middle)
        if result is None:
            low = middle
        else:
            high, found = middle, result
    return high, found[0], found[1]


"""Trajectory check: can these motors execute this motion, where do they run out, how much faster could it go?

Input: N samples of a motion, t (N,) [s] strictly increasing, q (N, n) [rad or m] and optionally
q̇ (N, n) [rad/s or m/s] and q̈ (N, n) [rad/s² or m/s²]. Everything is evaluated **at the samples
only**: between two samples nothing is checked.

**Derivatives.** A missing q̇ or q̈ is taken from the cubic spline through every sample of q
(``scipy.interpolate.CubicSpline``): *not-a-knot* ends by default, or *clamped* ends when the end
velocities are given. Joints that are continuous in the URDF (no stops,
:attr:`pipeline.model.robot.Robot.continuous`) are unwrapped first and have no limit test; a
joint with stops, even stops wider than 2π (PUMA joints 4 and 6), keeps its q as given and is
tested against them. Unwrapping (``np.unwrap``) reads a jump of more than π rad between two
samples as the angle wrapping, not as motion. For a smooth q(t) sampled at spacing h
the interior error is O(h⁴) in q, O(h³) in q̇ and O(h²) in q̈ (about 4x smaller per halving of h).
The spline interpolates: measurement noise ε in q becomes noise of about ε/h² in q̈, so filter noisy
data first, or give q̇ and q̈.

**Torques** (per actuator set, motor side). τ = A(q) q̈ + b(q, q̇) + g(q) [N·m] with A the link
mass matrix plus the reflected rotor inertia Gᵀ diag(I_rotor) G, b the Coriolis/centrifugal torque
(:mod:`pipeline.dce.dynamics`, the batched engine) and an optional payload, a point mass [kg] at the
operational point; motor torques τ_m = G⁻ᵀ τ, rotor speeds θ̇ = G q̇ [rad/s]. The capacity at that
speed is :func:`pipeline.dce.velocity.torque_capacity`; margin_j = capacity_j − |τ_m,j| [N·m],
usage_j = |τ_m,j| / capacity_j [-]. A prismatic joint's τ is a force [N]; the linear motor of a
prismatic joint (diagonal G) gives forces [N] at speeds [m/s] (:func:`kind_units`,
:attr:`pipeline.model.robot.Robot.motor_units`). A sample is feasible when every usage ≤ 1 and every rotor and
joint speed is within its limit (the URDF velocity limits, where the URDF gives them (> 0)); the
limiting joint of a sample is the one of largest usage.

**Time scaling.** The same path run s times faster (t → t/s) has q̇ → s q̇, q̈ → s² q̈, hence
τ_m(s) = s² a + g with a = τ_m − g_m (the inertial and Coriolis part, g_m = G⁻ᵀ g(q)), and rotor
speeds s θ̇. Actuator j at sample k holds when, with the linear speed–torque curve of slope k_j,

    P₊(s) = a s² + k_j |θ̇| s + (g − Υ_j) ≤ 0   and   P₋(s) = −a s² + k_j |θ̇| s − (g + Υ_j) ≤ 0,

and s |θ̇| ≤ θ̇_max,j, s |q̇| ≤ q̇_max (joint speed limit). Each quadratic's infeasible part of
s ≥ 0 is, from its (at most two) roots, a left ray (−∞, x), a right ray (x, ∞) or a bounded open
interval (r₁, r₂) (a < 0: gravity is helped by the inertial term at some speeds only). So the
feasible set S = ∩ F_(sample, actuator) is computed exactly (:func:`time_scale`): the rays reduce
to one bound each (the largest left end L, the smallest right end U), and S = [max(L, 0), U] minus
the union of the bounded intervals (sorted and merged). S need not be an interval; the margin is
the component [s_lo, s_hi] that contains s = 1. If 1 ∉ S, the answer is the largest feasible
s < 1 (how much slower it must run), or none. A trajectory entirely at rest (q̇ = q̈ = 0 at every
sample) is unaffected by s: s_hi = +∞ (JSON ``"inf"``), as is a trajectory no speed limit or torque
ever bounds.

**Thermal check** (where an actuator has a continuous torque, catalogue column
``continuous_torque[N*m]``): the RMS motor torque over the trajectory repeated as a cycle,
√(∫ τ_m² dt / T) (trapezoidal rule over the samples, T = t_N − t_1), against the continuous torque.

**Task space (indicative).** ϑ = J q̇ and ϑ̇ = J q̈ + J̇ q̇ at each sample: ‖v‖ [m/s], ‖ω‖
[rad/s], ‖v̇‖ [m/s²], ‖ω̇‖ [rad/s²] of the operational point (NaN for rows the task does not have),
and the capability utilisation 1/α_p of the performance point p = (‖v̇‖, ‖ω̇‖, 0, 0, ‖v‖, ‖ω‖) at
that q (:func:`point_utilisation`). Above 100 % is possible for a feasible trajectory: the DCE bound
holds for *every* direction of acceleration and velocity of those magnitudes, the trajectory needs
one. For redundant arms the DCE assume q̇ = J⁺ϑ (no null-space motion), not the trajectory's own q̇.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pipeline.dce import dynamics as dyn
from pipeline.dce.capability import PointCapability, point_capability_sets
from pipeline.dce.payload import with_payload
from pipeline.dce.points import point_scale
from pipeline.dce.velocity import speed_torque_slope, torque_capacity, torque_usage
from pipeline.errors import InputError
from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import PayloadGeometry
from pipeline.model.robot import Robot

if TYPE_CHECKING:
    from scipy.interpolate import CubicSpline

#: Samples per block of the dynamics (keeps the (n, n, n, block) Christoffel arrays small).
BLOCK = 4096
#: Kinds of the constraint that bounds a time scale.
KINDS = ("torque", "motor speed", "joint speed")
#: Fewest samples a trajectory may have (a not-a-knot cubic spline needs four).
MIN_SAMPLES = 4


@dataclass(frozen=True)
class Samples:
    """The trajectory as checked: t (N,) [s], q, q̇, q̈ (N, n) SI (q unwrapped on continuous
    joints); ``derived``: the names ("qd", "qdd") that came from the spline."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    derived: tuple[str, ...] = ()


@dataclass(frozen=True)
class Limit:
    """The constraint that bounds a time scale: sample (0-based), joint (0-based), kind (:data:`KINDS`)."""

    sample: int
    joint: int
    kind: str


@dataclass(frozen=True)
class TimeScale:
    """The feasible set S of time scales s ≥ 0 (module docstring).

    ``components`` (C, 2): S as closed intervals, ascending (hi may be inf). ``lo``, ``hi``: the
    component containing s = 1 (NaN if 1 ∉ S). ``slower``: when 1 ∉ S, the largest feasible s < 1
    (NaN if none). ``limit_hi``: what bounds ``hi`` (or ``slower``); ``limit_lo``: what bounds
    ``lo`` (None when lo = 0 or nothing binds)."""

    components: np.ndarray
    lo: float
    hi: float
    slower: float
    limit_hi: Limit | None
    limit_lo: Limit | None

    @property
    def contains_one(self) -> bool:
        return bool(np.isfinite(self.lo))

    @property
    def max(self) -> float:
        """s_hi when 1 ∈ S, else the largest feasible s < 1 (NaN if none)."""
        return self.hi if self.contains_one else self.slower


@dataclass(frozen=True)
class SetCheck:
    """The check of one actuator set (N samples, n actuators; motor side, SI)."""

    actuators: ActuatorSet
    torque: np.ndarray  # (N, n) τ_m [N·m]
    gravity: np.ndarray  # (N, n) G⁻ᵀ g [N·m]
    rotor_speed: np.ndarray  # (N, n) θ̇ = G q̇ [rad/s]
    capacity: np.ndarray  # (N, n) [N·m]
    margin: np.ndarray  # (N, n) capacity − |τ_m| [N·m]
    usage: np.ndarray  # (N, n) |τ_m| / capacity [-] (inf where capacity is 0 and τ_m ≠ 0)
    speed_ok: np.ndarray  # (N,) every rotor and joint speed within its limit
    time_scale: TimeScale
    rms: np.ndarray  # (n,) RMS τ_m over the cycle [N·m]
    continuous: np.ndarray  # (n,) continuous torque [N·m], NaN where not given
    point_utilisation: np.ndarray  # (N,) 1/α_p of the task point at each sample [-] (indicative)

    @property
    def sample_feasible(self) -> np.ndarray:
        """(N,) bool: every |τ_m| within its capacity and every speed within its limit."""
        return np.all(self.usage <= 1.0, axis=1) & self.speed_ok

    @property
    def feasible(self) -> bool:
        return bool(np.all(self.sample_feasible))

    @property
    def limiting(self) -> np.ndarray:
        """(N,) the joint (0-based) of largest usage at each sample."""
        return np.argmax(self.usage, axis=1)

    @property
    def worst(self) -> tuple[int, int]:
        """(sample, joint), 0-based, of the largest usage over the trajectory."""
        k = int(np.argmax(self.usage))
        return divmod(k, self.usage.shape[1])

    @property
    def thermal_usage(self) -> np.ndarray:
        """(n,) RMS / continuous torque [-], NaN where no continuous torque is given."""
        return self.rms / self.continuous

    @property
    def thermal_ok(self) -> bool | None:
        """Every RMS within its continuous torque; None when no actuator gives one."""
        u = self.thermal_usage
        known = np.isfinite(u)
        return bool(np.all(u[known] <= 1.0)) if known.any() else None


@dataclass(frozen=True)
class TaskMotion:
    """Operational-point speed and acceleration norms at each sample, (N,) each (NaN where the
    task has no such rows): m/s, rad/s, m/s², rad/s²."""

    vel_lin: np.ndarray
    vel_ang: np.ndarray
    acc_lin: np.ndarray
    acc_ang: np.ndarray


@dataclass(frozen=True)
class TrajectoryCheck:
    """A trajectory checked against one or more actuator sets (see the module docstring)."""

    robot: Robot
    samples: Samples
    sets: tuple[SetCheck, ...]
    task: TaskMotion
    payload: float = 0.0

    @property
    def feasible(self) -> bool:
        """Feasible for every actuator set."""
        return all(s.feasible for s in self.sets)

    def summary(self) -> dict:
        """The verdict as plain values (:func:`set_summary` per set), SI; ``units``: per kind of
        limit the unit of each joint's (or motor's) values (:func:`kind_units`: torques, margins
        and RMS torques of motor j in ``units["torque"][j]``)."""
        s = self.samples
        units = kind_units(self.robot)
        return {
            "robot": self.robot.name,
            "samples": len(s.t),
            "duration": float(s.t[-1] - s.t[0]),
            "derived": list(s.derived),
            "payload": self.payload,
            "feasible": self.feasible,
            "units": units,
            "sets": [set_summary(c, s.t) | given_timing(c, s, joint_speed_limit(self.robot), units) for c in self.sets],
        }


def checked_payload(payload: float | None, key: str = "payload") -> float:
    """A payload point mass at the operational point [kg]: finite, in [0, MAX_MASS] (None: 0);
    else one-line :class:`~pipeline.errors.InputError` naming ``key`` (``check``, ``retime``)."""
    from pipeline.model.urdf_load import MAX_MASS

    m = 0.0 if payload is None else float(payload)
    if not (np.isfinite(m) and 0 <= m <= MAX_MASS):
        raise InputError(f"expected a payload mass from 0 to {MAX_MASS:g} kg, got {payload!r}", key)
    return m


def kind_units(robot: Robot) -> dict[str, list[str]]:
    """Per kind of limit (:data:`pipeline.dce.binding.UNITS`, and ``acceleration``: retime's
    joint acceleration limit) the unit of each joint's (or its motor's) values, (n,) each:
    ``torque`` and ``motor speed`` from :attr:`pipeline.model.robot.Robot.motor_units` (N, m/s
    for a linear motor; N·m, rad/s otherwise), ``joint speed`` and ``acceleration`` m/s, m/s² for
    a prismatic joint (rad/s, rad/s² otherwise); and ``position``, m or rad."""
    pri = robot.prismatic
    return {
        "position": ["m" if p else "rad" for p in pri],
        "torque": [u for u, _ in robot.motor_units],
        "motor speed": [v for _, v in robot.motor_units],
        "joint speed": ["m/s" if p else "rad/s" for p in pri],
        "acceleration": ["m/s^2" if p else "rad/s^2" for p in pri],
    }


def _limit_dict(lim: Limit | None, t: np.ndarray) -> dict | None:
    if lim is None:
        return None
    return {"sample": lim.sample, "t": float(t[lim.sample]), "joint": lim.joint + 1, "kind": lim.kind}


def _nanmax(x: np.ndarray) -> float | None:
    """The largest non-NaN value (None if all are NaN)."""
    return float(np.nanmax(x)) if (~np.isnan(x)).any() else None


def given_timing(
    c: SetCheck, samples: Samples, joint_limit: np.ndarray, units: dict[str, list[str]] | None = None
) -> dict:
    """The trajectory as given (s = 1), :mod:`pipeline.dce.binding`: ``binding`` (the limit it
    comes closest to or exceeds most: kind, sample, t, joint, usage, value, limit, unit,
    violated) and ``constraints`` (the worst of each kind, largest usage first); ``units``:
    :func:`kind_units` (None: revolute units)."""
    from pipeline.dce.binding import constraint_dicts, constraints, usages

    per_kind = usages(c.torque, c.capacity, c.rotor_speed, c.actuators.max_speed, samples.qd, joint_limit)
    cons = constraint_dicts(constraints(per_kind), samples.t, units)
    return {"binding": cons[0] if cons else None, "constraints": cons}


def set_summary(c: SetCheck, t: np.ndarray) -> dict:
    """One actuator set's verdict as plain values (joints 1-based; s, N·m or N (the summary's
    ``units``), -): what ``dcmap check
    --json`` prints per set. ``time_scale_max``: s_hi when feasible, else the largest feasible
    s < 1 (None if none; inf if unbounded); ``time_scale_min``: s_lo (None when 1 ∉ S)."""
    ts = c.time_scale
    k, j = c.worst
    thermal = None
    if np.isfinite(c.continuous).any():
        thermal = {
            "ok": c.thermal_ok,
            "rms": c.rms,
            "continuous": c.continuous,
            "usage": c.thermal_usage,
            "limiting_joint": int(np.nanargmax(c.thermal_usage)) + 1,
        }
    return {
        "actuator_set": c.actuators.name,
        "feasible": c.feasible,
        "infeasible_samples": int(np.count_nonzero(~c.sample_feasible)),
        "over_speed_samples": int(np.count_nonzero(~c.speed_ok)),
        "worst": {
            "sample": k,
            "t": float(t[k]),
            "joint": j + 1,
            "usage": float(c.usage[k, j]),
            "margin": float(c.margin[k, j]),
        },
        "limiting_joint": j + 1,
        "time_scale_max": None if np.isnan(ts.max) else float(ts.max),
        "time_scale_min": float(ts.lo) if ts.contains_one else None,
        "time_scale_limit": _limit_dict(ts.limit_hi, t),
        "time_scale_components": ts.components,
        "point_utilisation_max": _nanmax(c.point_utilisation),
        "rms_torque": c.rms,
        "thermal": thermal,
    }


def joint_speed_limit(robot: Robot) -> np.ndarray:
    """(n,) the URDF joint speed limits [rad/s or m/s]; inf where the URDF gives none (0)."""
    v = np.asarray(robot.model.velocityLimit, dtype=float)
    return np.where((v > 0) & np.isfinite(v), v, np.inf)


#: The stated ranges of a trajectory's columns, checked before anything is computed: |t| [s],
#: |q| [rad or m], |q̇| [rad/s or m/s], |q̈| [rad/s² or m/s²]; a time step between samples
#: [s]. Far beyond any arm (q̈ = 10⁶ rad/s² is 10⁵ g at a 1 m lever), far inside float range:
#: torques and time scales stay finite (q̈ = 1e308 would overflow to inf).
RANGES = {"t": 1e9, "q": 1e3, "qd": 1e4, "qdd": 1e6}
#: The time steps between samples, [s]: (0, 10⁶] (a step of 1e300 s is refused, one line).
MAX_STEP = 1e6


def _check_finite(name: str, x: np.ndarray, source: str) -> None:
    """InputError naming the first sample (and column ``name<j>``) of x (N,) or (N, n) that is not
    finite or beyond its stated range ``|x| <= RANGES[name]``."""
    bad = ~np.isfinite(x)
    if bad.any():
        where = np.argwhere(bad)[0]
        col = name if x.ndim == 1 else f"{name}{where[1] + 1}"
        raise InputError(f"sample {where[0]}: expected a finite number, got {x[tuple(where)]}", source, col)
    big = np.abs(x) > RANGES[name]
    if big.any():
        where = np.argwhere(big)[0]
        col = name if x.ndim == 1 else f"{name}{where[1] + 1}"
        raise InputError(
            f"sample {where[0]}: expected |{name}| <= {RANGES[name]:g} (SI), got {x[tuple(where)]:g}", source, col
        )


def _check_steps(t: np.ndarray, source: str) -> None:
    """t strictly increasing, every step in (0, :data:`MAX_STEP`] s (InputError naming the sample)."""
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0)) + 1
        raise InputError(
            f"t must be strictly increasing: sample {k} has t = {t[k]:g} s after {t[k - 1]:g} s", source, "t"
        )
    if np.any(steps > MAX_STEP):
        k = int(np.argmax(steps > MAX_STEP)) + 1
        raise InputError(f"sample {k}: expected a time step <= {MAX_STEP:g} s, got {steps[k - 1]:g} s", source, "t")


def _end_velocity(v: np.ndarray | None, n: int, key: str, source: str) -> np.ndarray:
    """A clamped spline end: (n,) finite [rad/s or m/s]; 0 when not given."""
    if v is None:
        return np.zeros(n)
    v = np.asarray(v, dtype=float)
    if v.shape != (n,) or not np.all(np.abs(v) <= RANGES["qd"]):  # NaN fails the test too
        raise InputError(
            f"expected {n} joint velocities within ±{RANGES['qd']:g} (rad/s or m/s), got {v.tolist()}", source, key
        )
    return v


def prepare(
    robot: Robot,
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray | None = None,
    qdd: np.ndarray | None = None,
    *,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    source: str = "trajectory",
) -> Samples:
    """Validate a trajectory and fill in q̇, q̈ from the spline of q (module docstring).

    Raises :class:`InputError` (``source``: the file) for fewer than 4 samples, a wrong shape, a
    NaN, t not strictly increasing, or q outside the joint limits (naming the sample and joint).
    ``start_velocity``/``end_velocity`` (n,) give clamped spline ends (a missing one is 0)."""
    t = np.asarray(t, dtype=float).reshape(-1)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n, N = robot.n, len(t)
    if N < MIN_SAMPLES:
        raise InputError(f"expected at least {MIN_SAMPLES} samples, got {N}", source, "t")
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        if x is not None and np.shape(x) != (N, n):
            raise InputError(f"expected {N} samples of {n} joints, got shape {np.shape(x)}", source, name)
    _check_finite("t", t, source)
    _check_steps(t, source)
    for name, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        if x is not None:
            _check_finite(name, np.asarray(x, dtype=float), source)
    cont = robot.continuous  # continuous in the URDF: no stops; a joint with stops keeps its q
    q = q.copy()
    q[:, cont] = np.unwrap(q[:, cont], axis=0)
    out = ((q < robot.lower - 1e-12) | (q > robot.upper + 1e-12)) & ~cont
    if out.any():
        k, j = np.argwhere(out)[0]
        raise InputError(
            f"sample {k} (t = {t[k]:g} s): {q[k, j]:.6g} is outside the joint limits "
            f"[{robot.lower[j]:.6g}, {robot.upper[j]:.6g}] rad (or m)",
            source,
            f"q{j + 1}",
        )
    derived = tuple(name for name, x in (("qd", qd), ("qdd", qdd)) if x is None)
    if derived:
        spline = cubic_spline(t, q, start_velocity, end_velocity, source=source)
        qd = spline(t, 1) if qd is None else qd
        qdd = spline(t, 2) if qdd is None else qdd
    return Samples(t, q, np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float), derived)


def cubic_spline(
    t: np.ndarray,
    q: np.ndarray,
    start_velocity: np.ndarray | None = None,
    end_velocity: np.ndarray | None = None,
    *,
    source: str = "trajectory",
) -> CubicSpline:
    """The cubic spline of q (N, n) over t (N,) [s] that ``check`` derives q̇, q̈ from (module
    docstring): *not-a-knot* ends when neither end velocity is given, else clamped ends
    (``start_velocity``/``end_velocity`` (n,) [rad/s or m/s], a missing one is 0)."""
    from scipy.interpolate import CubicSpline

    n = q.shape[1]
    if start_velocity is None and end_velocity is None:
        bc: object = "not-a-knot"
    else:
        v0 = _end_velocity(start_velocity, n, "start_velocity", source)
        v1 = _end_velocity(end_velocity, n, "end_velocity", source)
        bc = ((1, v0), (1, v1))
    return CubicSpline(t, q, axis=0, bc_type=bc)


@dataclass(frozen=True)
class _JointTerms:
    """Joint-side terms of one block for one group of motor masses (rotors excluded)."""

    inertial: np.ndarray  # (N, n) A_links q̈ + b(q, q̇) [N·m]
    gravity: np.ndarray  # (N, n) [N·m]


def coriolis_torque(christoffel: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """b_k = Σ_ij Γ[k, i, j] q̇_i q̇_j, (N, n) [N·m], component-major (Γ is an N-first view)."""
    gam = np.moveaxis(christoffel, 0, -1)  # (k, i, j, N)
    qT = np.ascontiguousarray(qd.T)
    return ((gam * qT[None, None]).sum(axis=2) * qT[None]).sum(axis=1).T


def _task_motion(d: dyn.Dynamics, qd: np.ndarray, qdd: np.ndarray, n_linear: int) -> np.ndarray:
    """(N, 4): ‖v‖, ‖ω‖, ‖v̇‖, ‖ω̇‖ from J q̇ and J q̈ + J̇ q̇ (J̇ q̇ = Σ_ij D[a, j, i] q̇_j q̇_i)."""
    assert d.jacobian_derivative is not None
    vel = np.einsum("Naj,Nj->Na", d.jacobian, qd)
    drift = np.einsum("Naji,Nj,Ni->Na", d.jacobian_derivative, qd, qd)
    acc = np.einsum("Naj,Nj->Na", d.jacobian, qdd) + drift
    r, m = n_linear, vel.shape[1]

    def norms(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        lin = np.linalg.norm(x[:, :r], axis=1) if r else np.full(len(x), np.nan)
        ang = np.linalg.norm(x[:, r:], axis=1) if m > r else np.full(len(x), np.nan)
        return lin, ang

    return np.column_stack([*norms(vel), *norms(acc)])


def point_utilisation(pc: PointCapability, task: np.ndarray) -> np.ndarray:
    """1/α_p, (N,) [-]: the DCE scale α_p (seed 001 eq. 10–12) of the point p = (‖v̇‖, ‖ω̇‖, 0, 0,
    ‖v‖, ‖ω‖) of each sample (``task`` (N, 4): ‖v‖, ‖ω‖, ‖v̇‖, ‖ω̇‖; NaN rows count as 0), from
    :func:`~pipeline.dce.capability.point_capability_sets` at the samples' q. Its Coriolis term when
    both speeds are nonzero is the Cauchy–Schwarz bound C_v ‖v‖² + C_w ‖ω‖² + 2 ‖H_vω‖_F ‖v‖ ‖ω‖
    (more conservative than the map's Lagrangian-dual bound: a per-sample speed pair). 0 where no
    DCE row binds, NaN at a singular configuration."""
    assert pc.C_v is not None and pc.C_w is not None and pc.H is not None
    v, w, dv, dw = np.nan_to_num(task).T
    A, r = pc.dce.A, pc.robot.n_linear
    lin = A[..., 0] * dv[:, None] + A[..., 1] * dw[:, None] + pc.S_v * v[:, None] + pc.S_w * w[:, None]
    cross = np.linalg.norm(pc.H[:, :, :r, r:], axis=(2, 3)) if pc.H.shape[-1] > r else np.zeros(pc.H.shape[:2])
    quad = pc.C_v * (v * v)[:, None] + pc.C_w * (w * w)[:, None] + np.tile(2 * cross, 2) * (v * w)[:, None]
    scale = point_scale(lin, quad, pc.dce.T).scale
    with np.errstate(divide="ignore"):
        return np.where(pc.dce.singular, np.nan, 1.0 / scale)


def _joint_terms(
    robot: Robot, samples: Samples, sets: list[ActuatorSet]
) -> tuple[dict[bytes, _JointTerms], TaskMotion, np.ndarray]:
    """Per motor-mass group the link inertial torque and gravity, the task motion, and per set the
    point utilisation (:func:`point_utilisation`), in blocks of :data:`BLOCK` samples."""
    N = len(samples.t)
    groups = {s.mass.tobytes(): s for s in sets}
    inertial = {k: np.empty((N, robot.n)) for k in groups}
    gravity = {k: np.empty((N, robot.n)) for k in groups}
    task = np.empty((N, 4))
    util = np.empty((len(sets), N))
    for s in range(0, N, BLOCK):
        b = slice(s, min(s + BLOCK, N))
        q, qd, qdd = samples.q[b], samples.qd[b], samples.qdd[b]
        links = {}
        for i, (key, acts) in enumerate(groups.items()):
            d = links[key] = dyn.compute(robot, q, acts, velocity=True, rotors=False)
            assert d.christoffel is not None
            inertial[key][b] = np.einsum("Nij,Nj->Ni", d.mass_matrix, qdd) + coriolis_torque(d.christoffel, qd)
            gravity[key][b] = d.gravity
            if i == 0:
                task[b] = _task_motion(d, qd, qdd, robot.n_linear)
        for k, pc in enumerate(point_capability_sets(robot, q, sets, velocity=True, links=links)):
            util[k, b] = point_utilisation(pc, task[b])
    return {k: _JointTerms(inertial[k], gravity[k]) for k in groups}, TaskMotion(*task.T), util


def rms_torque(t: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """√(∫ τ² dt / T), (n,) [N·m]: the RMS of τ (N, n) over one cycle t (N,) [s] (trapezoidal rule)."""
    return np.sqrt(np.trapezoid(torque * torque, t, axis=0) / (t[-1] - t[0]))


def check(
    robot: Robot,
    samples: Samples,
    sets: list[ActuatorSet],
    *,
    payload: float = 0.0,
) -> TrajectoryCheck:
    """Check a prepared trajectory (:func:`prepare`) against each actuator set (module docstring);
    ``payload`` [kg] is a point mass at the operational point."""
    rob = with_payload(robot, PayloadGeometry(), payload) if payload > 0 else robot
    terms, task, util = _joint_terms(rob, samples, sets)
    G = robot.transmission
    G_inv = np.linalg.inv(G)
    rotor = samples.qd @ G.T
    vmax = joint_speed_limit(robot)
    joint_ok = np.all(np.abs(samples.qd) <= vmax, axis=1)
    out = []
    for i, acts in enumerate(sets):
        jt = terms[acts.mass.tobytes()]
        R = dyn.reflected_rotor_inertia(G, acts.rotor_inertia)
        a = (jt.inertial + samples.qdd @ R) @ G_inv  # τ_m − g_m = G⁻ᵀ (A q̈ + b); A, R symmetric
        g = jt.gravity @ G_inv
        tau = a + g
        cap = torque_capacity(acts.peak_torque, acts.max_speed, rotor, acts.flat_speed_torque)
        usage = torque_usage(tau, cap)
        speed_ok = joint_ok & np.all(np.abs(rotor) <= acts.max_speed, axis=1)
        ts = time_scale(
            a,
            g,
            peak=acts.peak_torque,
            slope=speed_torque_slope(acts.peak_torque, acts.max_speed, acts.flat_speed_torque),
            rotor_speed=rotor,
            max_speed=acts.max_speed,
            joint_speed=samples.qd,
            joint_limit=vmax,
        )
        out.append(
            SetCheck(
                acts, tau, g, rotor, cap, cap - np.abs(tau), usage, speed_ok, ts,
                rms_torque(samples.t, tau), acts.continuous_torque, util[i],
            )
        )  # fmt: skip
    return TrajectoryCheck(robot, samples, tuple(out), task, float(payload))


def _infeasible_parts(
    A: np.ndarray, B: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where p(s) = A s² + B s + C > 0, elementwise (B ≥ 0): (left, right, lo, hi) with p > 0 on
    (−∞, left) ∪ (right, ∞) ∪ (lo, hi); left = −∞, right = +∞, lo = hi = NaN when absent (left =
    +∞: p > 0 everywhere). Roots by the cancellation-free formula q = −(B + √disc)/2, r = q/A, C/q."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = B * B - 4.0 * A * C
        qq = -0.5 * (B + np.sqrt(np.maximum(disc, 0.0)))
        ra = qq / A
        rb = np.where(qq != 0, C / qq, ra)
        r1, r2 = np.minimum(ra, rb), np.maximum(ra, rb)
        real = disc >= 0
        up, down, flat = A > 0, A < 0, A == 0
        # A = 0: B s + C > 0 on (−C/B, ∞) (B > 0); everywhere or nowhere (B = 0).
        x_lin = np.where(B > 0, -C / B, np.inf)
        left = np.where(up, np.where(real, r1, np.inf), np.where(flat & (B == 0) & (C > 0), np.inf, -np.inf))
        right = np.where(up & real, r2, np.where(flat, x_lin, np.inf))
        bounded = down & (disc > 0)
        lo, hi = np.where(bounded, r1, np.nan), np.where(bounded, r2, np.nan)
    return left, right, lo, hi


def time_scale(
    a: np.ndarray,
    g: np.ndarray,
    *,
    peak: np.ndarray,
    slope: np.ndarray,
    rotor_speed: np.ndarray,
    max_speed: np.ndarray,
    joint_speed: np.ndarray,
    joint_limit: np.ndarray,
) -> TimeScale:
    """The exact feasible set of time scales s ≥ 0 (module docstring), for motor torques
    τ_m(s) = s² a + g (a, g (N, n) [N·m]), capacities peak − slope · s |θ̇| (peak (n,) [N·m],
    slope (n,) [N·m/(rad/s)], θ̇ = ``rotor_speed`` (N, n) [rad/s]), rotor speeds s |θ̇| ≤
    ``max_speed`` (n,) and joint speeds s |q̇| ≤ ``joint_limit`` (n,) (q̇ = ``joint_speed``)."""
    N, n = a.shape
    B = slope * np.abs(rotor_speed)
    parts = [_infeasible_parts(a, B, g - peak), _infeasible_parts(-a, B, -g - peak)]
    with np.errstate(divide="ignore"):
        motor = np.where(rotor_speed != 0, max_speed / np.abs(rotor_speed), np.inf)
        joint = np.where(joint_speed != 0, joint_limit / np.abs(joint_speed), np.inf)
    # Constraint ids: kind k (KINDS), flat index into (N, n).
    lefts = np.stack([p[0] for p in parts]).reshape(2, -1)
    rights = np.stack([parts[0][1], parts[1][1], motor, joint]).reshape(4, -1)
    right_kind = np.array([0, 0, 1, 2])
    L_at = np.unravel_index(np.argmax(lefts), lefts.shape)
    U_at = np.unravel_index(np.argmin(rights), rights.shape)
    L, U = float(lefts[L_at]), float(rights[U_at])
    lo = np.concatenate([p[2].ravel() for p in parts])
    hi = np.concatenate([p[3].ravel() for p in parts])
    start = max(L, 0.0)

    def limit(kind: int, flat: int | np.integer) -> Limit:
        k, j = divmod(int(flat), n)
        return Limit(k, j, KINDS[kind])

    keep = np.flatnonzero((hi > start) & (lo < U))
    order = keep[np.argsort(lo[keep], kind="stable")]
    blo, bhi = lo[order], hi[order]
    reach_at = _running_argmax(bhi)
    reach = bhi[reach_at] if len(bhi) else bhi
    lefts_c = np.concatenate([[start], reach])
    rights_c = np.concatenate([blo, [U]])
    valid = lefts_c <= rights_c
    if len(blo) and blo[0] < start:
        valid[0] = False
    if start > U:
        valid[:] = False
    comps = np.column_stack([lefts_c, rights_c])[valid]
    # Who bounds each end: component i (of lefts_c/rights_c) starts after interval i − 1 and ends at interval i.
    right_by = [limit(0, order[i] % (N * n)) for i in range(len(blo))] + [limit(right_kind[U_at[0]], U_at[1])]
    left_by = [limit(0, L_at[1]) if L > 0 else None] + [limit(0, order[i] % (N * n)) for i in reach_at]
    idx = np.flatnonzero(valid)
    inside = np.flatnonzero((comps[:, 0] <= 1.0) & (comps[:, 1] >= 1.0)) if len(comps) else np.array([], int)
    if len(inside):
        c = int(inside[0])
        s_lo, s_hi = comps[c]
        by_hi, by_lo = right_by[idx[c]], left_by[idx[c]]
        if not np.isfinite(s_hi):
            by_hi = None
        return TimeScale(comps, float(s_lo), float(s_hi), np.nan, by_hi, by_lo)
    below = np.flatnonzero(comps[:, 1] < 1.0) if len(comps) else np.array([], int)
    if len(below) and comps[below[-1], 1] > 0:
        c = int(below[-1])
        return TimeScale(comps, np.nan, np.nan, float(comps[c, 1]), right_by[idx[c]], left_by[idx[c]])
    return TimeScale(comps, np.nan, np.nan, np.nan, None, None)


def _running_argmax(x: np.ndarray) -> np.ndarray:
    """(K,) index of the running maximum of x (the first index attaining it)."""
    if not len(x):
        return np.zeros(0, dtype=np.intp)
    best = np.maximum.accumulate(x)
    is_new = np.concatenate([[True], x[1:] > best[:-1]])
    return np.maximum.accumulate(np.where(is_new, np.arange(len(x)), 0))

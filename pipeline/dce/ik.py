"""Batched inverse kinematics: every IK branch within the joint limits of a batch of target poses.

**Method.** Damped least squares (Levenberg–Marquardt) on the batched forward kinematics and
Jacobian of :mod:`pipeline.dce.rigid`, iterated on the whole batch at once (leading axis N =
targets × seeds; no Python loop per pose). Per iteration, for each problem still running:
e = [p* − p; log(R* Rᵀ)] (world frame, m and rad, the task rows only), Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e
with λ² = λ₀² min(1, ‖e‖²) (λ₀ = :data:`DAMPING`: damped far away and near singularities,
Gauss–Newton close to a regular solution), the step clipped to :data:`MAX_STEP` rad. Revolute
joints iterate unconstrained and are then shifted by multiples of 2π into their limits
(:func:`into_limits`; a solution that no shift brings within them is not reached): clamping them
during the iterations stalls half of the seeds on a limit (measured on the PUMA 560: 45 % of seeds
converge with clamping, > 99.8 % without). Prismatic joints are clamped. A problem stops when
its errors are below a tenth of the tolerances, or after ``max_iter`` iterations.

**Seeds.** ``seeds`` random configurations per target, uniform within the joint limits
(``numpy.random.default_rng([seed, chunk])``: reproducible per chunk). The first
:data:`PROBE_SEEDS` run first; the others only for the targets that one of them reached or left
within :data:`PROBE_RESIDUAL` (so an unreachable target costs 8 problems, not ``seeds``). Random seeds, not a coarse
joint-space map: they need no precomputation, and their spread over the whole joint box is what
finds the branches; the tests measure the completeness that this gives.

**Reached.** A target is reached by a solution when ‖p* − p‖ ≤ 1e-6 m and the rotation angle of
R* Rᵀ ≤ 1e-6 rad (position-only tasks: the position alone), recomputed by forward kinematics after
the last step, within the joint limits (q is clamped to them).

**Branches.** The reached solutions of a target, told apart modulo 2π on each revolute joint (two
solutions whose every revolute joint differs by a multiple of 2π, within :data:`BRANCH_TOL` rad,
and every prismatic joint by less than it, in m, are one branch: PUMA joints 4 and 6 span more
than a turn). The first solution found of a branch (lowest seed index) represents it.

**Continuum** (fewer task rows m than joints n: a 7-joint arm at a 6-D pose, a 6-joint arm at a
position): the solutions form an (n − m)-dimensional family. It is sampled by holding the n − m
``fixed`` joints at each row of ``fixed_values`` (a grid over their limits,
:meth:`pipeline.model.taskgrid.TaskGrid.continuum_values`) and solving for the other m joints
from ``seeds`` seeds each; each distinct solution is a branch. The best capability over these
samples is a **lower bound** of the best over the continuum. A task map samples it by the run-time
rule of :mod:`pipeline.dce.ik_continuum` (the grid, then every joint free and nested refinements
for the targets the grid misses).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.dce import rigid
from pipeline.dce.ik_pose import pose_error
from pipeline.errors import RobotSpecError
from pipeline.model.mimic import no_ik
from pipeline.model.robot import Robot

#: Pose tolerances: position [m] and rotation angle [rad].
TOL_POS, TOL_ROT = 1e-6, 1e-6
#: λ₀ of the damping λ² = λ₀² min(1, ‖e‖²) [m or rad].
DAMPING = 0.05
#: Largest step per iteration, max-norm [rad or m].
MAX_STEP = 0.5
#: Stall rule of the iterations (:func:`_iterate`): error ratio per iteration, and how many in a row.
STALL, STALL_STEPS = 0.9, 3
#: Seeds tried first per target (and continuum sample); the rest only for targets reached by one of
#: them or left within PROBE_RESIDUAL (m + rad) of it: an unreachable target costs PROBE_SEEDS problems.
PROBE_SEEDS, PROBE_RESIDUAL = 8, 0.05
#: Two solutions closer than this (modulo 2π on revolute joints) are one branch [rad or m].
BRANCH_TOL = 1e-4


@dataclass(frozen=True)
class Kinematics:
    """What the IK needs of a robot: the numpy tree, the operational frame's rotation in its
    joint's (re-expressed) frame, the task rows and the joint limits (rad or m)."""

    tree: rigid.Tree
    frame_rotation: np.ndarray  # (3, 3)
    rows: tuple[int, ...]
    lower: np.ndarray
    upper: np.ndarray
    revolute: np.ndarray  # (n,) bool
    pieper: object = None  # pipeline.dce.ik_pieper.Pieper: the closed form applies (6-joint Pieper arms)
    ur: object = None  # pipeline.dce.ik_ur.URArm: the UR arms' closed form applies (and no Pieper form)

    @classmethod
    def of(cls, robot: Robot) -> Kinematics:
        why = no_ik(robot.mimic)
        if why is not None:
            raise RobotSpecError(why, robot.source, "robot")
        tree = rigid.tree_of(robot.model, robot.frame_id)
        if tree is None:
            raise RobotSpecError("IK needs a chain of one-DoF revolute/prismatic joints", robot.name, "robot")
        q0 = np.zeros(robot.n)
        data = robot.model.createData()
        pin.framesForwardKinematics(robot.model, data, q0)
        R_pin = np.asarray(data.oMf[robot.frame_id].rotation)
        R, _, _ = rigid.forward_kinematics(tree, q0[:, None])
        f = tree.frame_joint
        Rj = R[:, :, f, 0] if f >= 0 else np.eye(3)
        lo, hi = robot.lower.copy(), robot.upper.copy()
        lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -np.pi, np.pi
        rev = np.array([not p for p in tree.prismatic])
        kin = cls(tree, Rj.T @ R_pin, tuple(robot.task_rows), lo, hi, rev)
        from dataclasses import replace

        from pipeline.dce.ik_pieper import pieper_of
        from pipeline.dce.ik_ur import ur_of

        pp = pieper_of(kin)
        return replace(kin, pieper=pp, ur=None if pp is not None else ur_of(kin))


@dataclass(frozen=True)
class Solutions:
    """IK result for P targets: the rows of ``taskspace/`` (one per target and branch; a target
    with no branch has one row, its best attempt, with ``branch`` = -1)."""

    target: np.ndarray  # (S,) target index 0..P-1
    branch: np.ndarray  # (S,) 0-based branch number within the target, -1 when not reached
    q: np.ndarray  # (S, n) rad or m
    pos_err: np.ndarray  # (S,) m
    rot_err: np.ndarray  # (S,) rad (0 for position-only tasks)

    @property
    def reached(self) -> np.ndarray:
        return self.branch >= 0


def solve(
    kin: Kinematics,
    p_t: np.ndarray,
    R_t: np.ndarray | None,
    *,
    seeds: int = 16,
    rng: np.random.Generator,
    fixed: tuple[int, ...] = (),
    fixed_values: np.ndarray | None = None,
    max_iter: int = 30,
    analytic: bool = True,
) -> Solutions:
    """Every branch found for targets p_t (P, 3) [m], R_t (P, 3, 3) (None: position-only) from
    ``seeds`` random seeds per target and per row of ``fixed_values`` (C, len(fixed)) (module
    docstring). ``analytic``: use the closed form of :mod:`pipeline.dce.ik_pieper` or
    :mod:`pipeline.dce.ik_ur` where the arm has its geometry (6-D pose tasks, no held joints): 8
    candidates per target, no seeds."""
    n = kin.tree.n
    P = len(p_t)
    closed = kin.pieper is not None or kin.ur is not None
    if analytic and closed and R_t is not None and not fixed:
        return _solve_closed_form(kin, p_t, R_t)
    fv = np.zeros((1, 0)) if fixed_values is None else np.asarray(fixed_values)
    C = len(fv)
    B = C * seeds  # problems per target
    q = kin.lower + (kin.upper - kin.lower) * rng.random((P, C, seeds, n))
    if fixed:
        q[..., list(fixed)] = fv[None, :, None, :]
    free = np.ones(n, dtype=bool)
    free[list(fixed)] = False
    pe, re = np.full((P, C, seeds), np.inf), np.full((P, C, seeds), np.inf)
    inside = np.zeros((P, C, seeds), dtype=bool)
    first = min(seeds, PROBE_SEEDS)
    todo = np.arange(P)
    for sl in (slice(0, first), slice(first, seeds)):
        if sl.start >= sl.stop or todo.size == 0:
            continue
        k = sl.stop - sl.start
        qT = np.ascontiguousarray(q[todo, :, sl].reshape(-1, n).T)
        tgt = np.repeat(todo, C * k)
        pT = p_t[tgt].T
        RT = None if R_t is None else np.moveaxis(R_t[tgt], 0, -1)
        qT, ins = into_limits(kin, _iterate(kin, qT, pT, RT, free, max_iter))
        _, e_p, e_r, _ = pose_error(kin, qT, pT, RT)
        if RT is None:
            e_r = np.zeros_like(e_r)
        q[todo, :, sl] = qT.T.reshape(len(todo), C, k, n)
        pe[todo, :, sl], re[todo, :, sl] = e_p.reshape(len(todo), C, k), e_r.reshape(len(todo), C, k)
        inside[todo, :, sl] = ins.reshape(len(todo), C, k)
        # after the probe: only targets reached, or nearly (residual < PROBE_RESIDUAL), get the other seeds
        hit = ((pe[todo] <= TOL_POS) & (re[todo] <= TOL_ROT) & inside[todo]).any(axis=(1, 2))
        near = (pe[todo] + re[todo]).min(axis=(1, 2)) < PROBE_RESIDUAL
        todo = todo[hit | near]
    return _branches(kin, q.reshape(P, B, n), pe.reshape(P, B), re.reshape(P, B), inside.reshape(P, B))


def _solve_closed_form(kin: Kinematics, p_t: np.ndarray, R_t: np.ndarray) -> Solutions:
    """The 8 closed-form candidates per target (Pieper's or the UR arms'), checked like numeric
    solutions (:func:`solve`); an approximate UR form's candidates are first polished
    (:func:`_polish`)."""
    from pipeline.dce import ik_pieper, ik_ur

    P = len(p_t)
    polish = False
    if isinstance(kin.pieper, ik_pieper.Pieper):
        q = ik_pieper.candidates(kin, kin.pieper, p_t, R_t).reshape(P * 8, -1)
    else:
        assert isinstance(kin.ur, ik_ur.URArm)
        q = ik_ur.candidates(kin.ur, p_t, R_t).reshape(P * 8, -1)
        polish = not kin.ur.exact
    tgt = np.repeat(np.arange(P), 8)
    pT, RT = p_t[tgt].T, np.moveaxis(R_t[tgt], 0, -1)
    qT = np.ascontiguousarray(q.T)
    if polish:
        qT = _polish(kin, qT, pT, RT, ik_ur.POLISH_RESIDUAL)
    qT, inside = into_limits(kin, qT)
    _, pe, re, _ = pose_error(kin, qT, pT, RT)
    return _branches(kin, qT.T.reshape(P, 8, -1), pe.reshape(P, 8), re.reshape(P, 8), inside.reshape(P, 8))


def _polish(kin: Kinematics, qT: np.ndarray, pT: np.ndarray, RT: np.ndarray, residual: float) -> np.ndarray:
    """The candidates qT (n, N) of an approximate closed form not yet at their targets but within
    ``residual`` (m + rad) of them, iterated by :func:`_iterate` (every joint free)."""
    _, pe, re, _ = pose_error(kin, qT, pT, RT)
    sel = np.flatnonzero(((pe > 0.1 * TOL_POS) | (re > 0.1 * TOL_ROT)) & (pe + re < residual))
    if sel.size:
        sub = np.ascontiguousarray(qT[:, sel])
        qT[:, sel] = _iterate(kin, sub, pT[:, sel], RT[:, :, sel], np.ones(kin.tree.n, dtype=bool), 30)
    return qT


def _iterate(
    kin: Kinematics, qT: np.ndarray, pT: np.ndarray, RT: np.ndarray | None, free: np.ndarray, max_iter: int
) -> np.ndarray:
    """Damped least-squares iterations on the columns of qT (n, N) still running (module docstring).
    A problem also stops when it stalls: its error ‖e‖ fell by less than :data:`STALL` in each of
    :data:`STALL_STEPS` consecutive iterations while above 1e3 × the tolerance (a least-squares
    point of an unreachable target, or a local minimum; a converging problem shrinks its error
    much faster)."""
    rows = list(kin.rows)
    act = np.arange(qT.shape[1])
    pri = ~kin.revolute
    lo, hi = kin.lower[pri, None], kin.upper[pri, None]
    prev = np.full(act.size, np.inf)
    stalls = np.zeros(act.size, dtype=np.int8)
    for _ in range(max_iter):
        if act.size == 0:
            break
        q = qT[:, act]
        Rt = None if RT is None else RT[:, :, act]
        e, pe, re, J = pose_error(kin, q, pT[:, act], Rt)
        err = np.sqrt(pe * pe + (0.0 if Rt is None else re * re))
        stalls = np.where((err > STALL * prev) & (err > 1e3 * TOL_POS), stalls + 1, 0).astype(np.int8)
        done = ((pe <= 0.1 * TOL_POS) & ((re <= 0.1 * TOL_ROT) | (Rt is None))) | (stalls >= STALL_STEPS)
        if done.any():
            keep = ~done
            act, q, e, J, err, stalls = act[keep], q[:, keep], e[:, keep], J[:, :, keep], err[keep], stalls[keep]
            if act.size == 0:
                break
        prev = err
        Jm = J[rows][:, free]  # (m, f, N), component-major
        em = e[rows]  # (m, N)
        A = np.einsum("ikN,jkN->ijN", Jm, Jm)
        A[np.arange(len(rows)), np.arange(len(rows))] += DAMPING**2 * np.minimum(1.0, np.sum(em * em, axis=0))
        dq = np.einsum("ikN,iN->kN", Jm, spd_solve(A, em))  # (f, N)
        big = np.max(np.abs(dq), axis=0)
        dq *= np.minimum(1.0, MAX_STEP / np.maximum(big, 1e-300))
        q[free] += dq
        if pri.any():
            q[pri] = np.clip(q[pri], lo, hi)
        qT[:, act] = q
    return qT


def spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b for N symmetric positive definite m × m systems, component-major: A (m, m, N),
    b (m, N). Cholesky over the N-vectors (m ≤ 6: a few dozen vector operations, no per-matrix
    LAPACK call); a pivot below 1e-300 is taken as 1e-300."""
    m = len(b)
    L = np.zeros_like(A)
    for j in range(m):
        d = A[j, j] - np.sum(L[j, :j] ** 2, axis=0)
        L[j, j] = np.sqrt(np.maximum(d, 1e-300))
        for i in range(j + 1, m):
            L[i, j] = (A[i, j] - np.sum(L[i, :j] * L[j, :j], axis=0)) / L[j, j]
    y = np.empty_like(b)
    for i in range(m):
        y[i] = (b[i] - np.sum(L[i, :i] * y[:i], axis=0)) / L[i, i]
    x = np.empty_like(b)
    for i in range(m - 1, -1, -1):
        x[i] = (y[i] - np.sum(L[i + 1 :, i] * x[i + 1 :], axis=0)) / L[i, i]
    return x


def into_limits(kin: Kinematics, qT: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each revolute joint of qT (n, N) outside its limits shifted by a multiple of 2π to its
    lowest value ≥ its lower limit (kept where it is within them); (shifted qT, (N,) bool: every
    joint then within its limits ± 1e-12)."""
    rev = kin.revolute
    lo, hi = kin.lower[:, None], kin.upper[:, None]
    out = qT.copy()
    k = np.ceil((lo[rev] - qT[rev]) / (2 * np.pi) - 1e-12)
    inside = (qT[rev] >= lo[rev] - 1e-12) & (qT[rev] <= hi[rev] + 1e-12)
    out[rev] = np.where(inside, qT[rev], qT[rev] + 2 * np.pi * k)
    ok = np.all((out >= lo - 1e-12) & (out <= hi + 1e-12), axis=0)
    return out, ok


def _branches(kin: Kinematics, q: np.ndarray, pe: np.ndarray, re: np.ndarray, inside: np.ndarray) -> Solutions:
    """Distinct reached solutions per target (modulo 2π on revolute joints), else its best attempt."""
    P, B, n = q.shape
    ok = (pe <= TOL_POS) & (re <= TOL_ROT) & inside
    rev = kin.revolute

    def wrap(x: np.ndarray) -> np.ndarray:
        x = x.copy()
        x[..., rev] = (x[..., rev] + np.pi) % (2 * np.pi) - np.pi
        return x

    # candidates: one per (target, q rounded to BRANCH_TOL, modulo 2π), in seed order ...
    t, s = np.nonzero(ok)
    key = np.round(wrap(q[t, s]) / BRANCH_TOL).astype(np.int64)
    _, first = np.unique(np.column_stack([t, key]), axis=0, return_index=True)
    first = np.sort(first)
    t1, s1 = t[first], s[first]
    # ... then merged pairwise within BRANCH_TOL (neighbours across a rounding boundary)
    cnt = np.bincount(t1, minlength=P)
    U = int(cnt.max()) if t1.size else 0
    slot = np.arange(t1.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    pad = np.zeros((P, U, n))
    pad[t1, slot] = q[t1, s1]
    valid = np.zeros((P, U), dtype=bool)
    valid[t1, slot] = True
    same = np.max(np.abs(wrap(pad[:, :, None, :] - pad[:, None, :, :])), axis=-1) < BRANCH_TOL
    earlier = np.tril(np.ones((U, U), dtype=bool), -1)  # [i, j]: j < i
    dup = np.any(same & earlier[None] & valid[:, None, :], axis=2)
    keep = np.zeros((P, B), dtype=bool)
    keep[t1, s1] = ~dup[t1, slot]
    none = ~keep.any(axis=1)
    best = np.argmin(pe + re + np.where(inside, 0.0, 1e3), axis=1)
    keep[np.flatnonzero(none), best[none]] = True
    t, s = np.nonzero(keep)
    branch = np.cumsum(keep, axis=1)[t, s] - 1
    branch = np.where(ok[t, s], branch, -1)
    return Solutions(t, branch.astype(np.int64), q[t, s], pe[t, s], re[t, s])

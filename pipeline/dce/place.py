"""Capability-aware base placement: where to put the robot so that it reaches every task pose and
meets each pose's requirement there (``dcmap place``, :mod:`pipeline.jobs.place`).

**Frames.** A candidate base pose b = (x, y, z, ψ) puts the robot's base frame at (x, y, z) [m]
turned by ψ [rad] about the world z axis. A world task pose (p, R) is, in that base frame,
p_b = R_z(ψ)ᵀ (p − (x, y, z)), R_b = R_z(ψ)ᵀ R. Gravity is along world −z, so neither the
translation nor the yaw changes the dynamics: the DCE at a joint configuration q is the same for
every base, and only the IK depends on b.

**Margin.** For task row i with requirement r_i and candidate b, each IK branch q of (p_b, R_b)
within the joint limits (and kept by the collision filter, when one is given) has the margin

- α_p(q), the scale of the row's performance point p (with its payload), seed 001 eqs. 10–12
  (:func:`pipeline.dce.points.point_result` through :func:`pipeline.dce.capability.point_capability`);
- m_max(q) / m_req for a payload-only row (m_max: the largest payload held at rest, "hold" of
  :func:`pipeline.dce.payload.payload_capacity`, searched up to ``[payload_capacity] bound``
  (default 20 kg), so this margin is at most bound / m_req; 0 when m_req is below the interval's
  m_min);
- +∞ for a row with no requirement (reach only).

The pose's margin is the best branch's, m_i(b) = max_q margin(q) (the planner chooses the
branch), and the candidate's margin(b) = min_i m_i(b), null unless every pose is reached.

**Search.** IK of every (candidate, pose) pair, batched (the closed forms of the PUMA and UR
arms, the damped least squares otherwise: :func:`pipeline.dce.ik.solve`), gives ``reached``
exactly for every candidate and the branches, which are kept. The DCE, the expensive part, is
then evaluated lazily:

1. *probe*: every pose at a few candidates that reach all poses (spread over the grid);
2. *estimate*: at every candidate that reaches all poses, only the S poses that were the
   hardest at the probe: est(b) = min_{i∈S} m_i(b). It is an **upper bound** of margin(b) because
   a minimum over a subset of the poses is never below the minimum over all of them, and the
   m_i(b) of the subset are the exact values of the same branches;
3. *verification*: candidates in decreasing order of estimate get every pose evaluated (then
   ``verified``: their margin is the exact one) until the next estimate is below the 10th
   verified margin. No unverified candidate can then beat the 10th (its margin ≤ its
   estimate < the 10th verified margin): the verified top 10 is the true top 10 of the grid.

**Collisions.** The robot's own body and the scene (:mod:`pipeline.dce.collision`, when the
model has collision geometry) enter lazily too, as ``collision_filter``: a pair's branches are
checked when the pair's margin is first evaluated, and a branch in contact (not proven clear) is
dropped there. Steps 1–3 then use collision-free branches only, so the estimate is still an
upper bound (it drops branches from a subset of the poses), a verified candidate's ``reached``
and margin are the exact collision-free values (``reached`` recounted from its evaluated
poses), and an unverified candidate's ``reached`` is an upper bound (reached by IK, collisions
not yet checked). ``branch_filter`` applies a filter eagerly to every branch instead.

An inverse capability map (the task-space map in the robot frame, inverted per task pose) was not
chosen: its values at voxel centres and sampled orientations are samples, not bounds, of the
margin at the exact base-frame pose, and it needs every R_z(−ψ) R_task resolved; the batched IK
here is exact at every candidate and cheap next to the DCE (measured: docs/placement.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.model.actuators import ActuatorSet
from pipeline.model.levels import PayloadCapacity, PayloadGeometry, PerformancePoint
from pipeline.model.robot import Robot

#: A collision filter on IK branches: (q (S, n) rad, base poses (S, 4) [x, y, z m, yaw rad]) →
#: (S,) bool, True for a branch to keep (collision-free at that base).
BranchFilter = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: IK problems per block (targets × candidates per target), as the task-space map's blocks.
IK_BLOCK = 1 << 16
#: Configurations per DCE evaluation.
EVAL_BLOCK = 4096


def base_transform(base: np.ndarray) -> np.ndarray:
    """The homogeneous transform (4, 4) of a base pose [x, y, z m, yaw rad]: T = [R_z(ψ), p; 0, 1]."""
    c, s = np.cos(base[3]), np.sin(base[3])
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:3, 3] = base[:3]
    return T


def per_base_filter(check: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> BranchFilter:
    """A :data:`BranchFilter` from ``check(q (K, n), T (4, 4)) -> (K,) bool``, a check of
    configurations at one base pose T in the world (a collision check with the robot's base at T
    and the scene in the world): the branches are grouped by their base, one call per base."""

    def keep(q: np.ndarray, bases: np.ndarray) -> np.ndarray:
        out = np.zeros(len(q), dtype=bool)
        uniq, inv = np.unique(bases, axis=0, return_inverse=True)
        for k, b in enumerate(uniq):
            sel = np.flatnonzero(inv.ravel() == k)
            out[sel] = np.asarray(check(q[sel], base_transform(b)), dtype=bool)
        return out

    return keep


@dataclass(frozen=True)
class TaskPoses:
    """P task poses in the world frame with their requirements (module docstring).

    ``position`` (P, 3) m; ``rotation`` (P, 3, 3) or None (position-only tasks); ``point`` (P,)
    index into ``points`` or -1; ``payload_req`` (P,) kg, > 0 for a payload-only row."""

    position: np.ndarray
    rotation: np.ndarray | None
    point: np.ndarray
    points: tuple[PerformancePoint, ...]
    payload_req: np.ndarray

    @property
    def size(self) -> int:
        return len(self.position)


@dataclass(frozen=True)
class Settings:
    """How to search: IK seeds (numeric IK), the continuum's held joints and values (m < n), the
    payload capacity settings of payload-only rows, the point payload's body, the verified top
    count, probe candidates, estimate poses S and the verification batch."""

    seeds: int = 16
    seed: int = 0
    fixed: tuple[int, ...] = ()
    fixed_values: np.ndarray | None = None
    payload: PayloadCapacity = field(default_factory=PayloadCapacity)
    geometry: PayloadGeometry | None = None
    top: int = 10
    probe: int = 4
    subset: int = 3
    batch: int = 8
    branch_filter: BranchFilter | None = None
    #: a filter applied lazily, to the branches of a pair when its margin is evaluated (the
    #: collision check: module docstring)
    collision_filter: BranchFilter | None = None


@dataclass(frozen=True)
class Placement:
    """One row per candidate base pose (C) and the best candidate's per-pose solution.

    ``bases`` (C, 4) [x, y, z m, yaw rad]; ``reached`` (C,) fraction of poses reached (exact for
    every row); ``margin`` (C,) [-], NaN where reached < 1, exact where ``verified`` else the
    estimate (an upper bound); ``limiting_pose`` (C,) row of the task (-1: none); ``limiting_actuator``
    (C,) 1-based (0: none binds); ``best`` the index of the best verified candidate (-1: none);
    ``best_q`` (P, n) its best branch per pose, ``best_pose_margin`` (P,); ``stats`` counts and seconds."""

    bases: np.ndarray
    reached: np.ndarray
    margin: np.ndarray
    limiting_pose: np.ndarray
    limiting_actuator: np.ndarray
    verified: np.ndarray
    best: int
    best_q: np.ndarray
    best_pose_margin: np.ndarray
    stats: dict


def base_frame_targets(
    task: TaskPoses, bases: np.ndarray, cand: np.ndarray, pose: np.ndarray
) -> tuple[np.ndarray, np.ndarray | None]:
    """Task poses ``pose`` (K,) in the base frames of candidates ``cand`` (K,): p_b (K, 3) [m] and
    R_b (K, 3, 3) (None for position-only tasks), p_b = R_z(ψ)ᵀ (p − b), R_b = R_z(ψ)ᵀ R."""
    b = bases[cand]
    c, s = np.cos(b[:, 3]), np.sin(b[:, 3])
    Rt = np.zeros((len(cand), 3, 3))  # R_z(ψ)ᵀ
    Rt[:, 0, 0], Rt[:, 0, 1], Rt[:, 1, 0], Rt[:, 1, 1], Rt[:, 2, 2] = c, s, -s, c, 1.0
    p = np.einsum("kij,kj->ki", Rt, task.position[pose] - b[:, :3])
    R = None if task.rotation is None else np.einsum("kij,kjl->kil", Rt, task.rotation[pose])
    return p, R


@dataclass(frozen=True)
class Branches:
    """The reached IK branches of (candidate, pose) pairs: ``pair`` (S,) = candidate · P + pose,
    ``q`` (S, n) rad (or m)."""

    pair: np.ndarray
    q: np.ndarray


def solve_pairs(kin: object, task: TaskPoses, bases: np.ndarray, st: Settings) -> Branches:
    """Every reached branch of every (candidate, pose) pair (:func:`pipeline.dce.ik.solve`, in
    blocks), less those the collision filter drops."""
    from pipeline.dce import ik

    assert isinstance(kin, ik.Kinematics)
    P, C = task.size, len(bases)
    per_target = max(8, st.seeds * (1 if st.fixed_values is None else len(st.fixed_values)))
    per = max(1, IK_BLOCK // (per_target * per_target // 16 + per_target))
    pairs, qs = [], []
    for k, s in enumerate(range(0, C * P, per)):
        idx = np.arange(s, min(s + per, C * P))
        p_b, R_b = base_frame_targets(task, bases, idx // P, idx % P)
        sol = ik.solve(kin, p_b, R_b, seeds=st.seeds, rng=np.random.default_rng([st.seed, k]), fixed=st.fixed,
                       fixed_values=st.fixed_values)  # fmt: skip
        ok = sol.reached
        pair, q = idx[sol.target[ok]], sol.q[ok]
        if st.branch_filter is not None and len(pair):
            keep = np.asarray(st.branch_filter(q, bases[pair // P]), dtype=bool)
            pair, q = pair[keep], q[keep]
        pairs.append(pair)
        qs.append(q)
    n = kin.tree.n
    return Branches(np.concatenate(pairs) if pairs else np.zeros(0, np.int64),
                    np.concatenate(qs) if qs else np.zeros((0, n)))  # fmt: skip


def branch_margins(
    robot: Robot, acts: ActuatorSet, q: np.ndarray, rows: np.ndarray, task: TaskPoses, st: Settings
) -> tuple[np.ndarray, np.ndarray]:
    """Margin (S,) [-] and limiting actuator (S,) (1-based, 0: none binds) of branches q (S, n)
    of task rows ``rows`` (S,) (module docstring), in blocks of :data:`EVAL_BLOCK`."""
    margin, act = np.full(len(q), np.inf), np.zeros(len(q), dtype=np.int64)
    for s in range(0, len(q), EVAL_BLOCK):
        b = slice(s, s + EVAL_BLOCK)
        margin[b], act[b] = _block_margins(robot, acts, q[b], rows[b], task, st)
    return margin, act


def _block_margins(
    robot: Robot, acts: ActuatorSet, q: np.ndarray, rows: np.ndarray, task: TaskPoses, st: Settings
) -> tuple[np.ndarray, np.ndarray]:
    from pipeline.dce.capability import evaluate, point_capability
    from pipeline.dce.payload import HOLD

    margin, act = np.full(len(q), np.inf), np.zeros(len(q), dtype=np.int64)
    pt = task.point[rows]
    for k, p in enumerate(task.points):
        sel = np.flatnonzero(pt == k)
        if sel.size:
            pc = point_capability(robot, q[sel], acts, points=(p,), payload_geometry=st.geometry)
            res = pc.point_results[0]
            margin[sel] = np.where(np.isnan(res.scale), 0.0, res.scale)
            act[sel] = pc.dce.actuator_of(res.row) + 1
    m_req = task.payload_req[rows]
    sel = np.flatnonzero((pt < 0) & (m_req > 0))
    if sel.size:
        cap = evaluate(robot, q[sel], acts, velocity=False, payload_capacity=st.payload)
        assert cap.payload is not None
        iv = cap.payload[HOLD]
        ok = np.isfinite(iv.m_max) & (iv.m_min <= m_req[sel])
        margin[sel] = np.where(ok, np.nan_to_num(iv.m_max) / m_req[sel], 0.0)
        act[sel] = np.asarray(iv.actuator) + 1
    return margin, act


class _Pairs:
    """The per-pair best branch (margin, actuator, branch index), filled lazily."""

    def __init__(
        self, robot: Robot, acts: ActuatorSet, task: TaskPoses, br: Branches, bases: np.ndarray, st: Settings
    ) -> None:
        self.robot, self.acts, self.task, self.br, self.st, self.bases = robot, acts, task, br, st, bases
        C = len(bases)
        self.P = task.size
        self.margin = np.full(C * self.P, np.nan)  # NaN: not evaluated; -inf: not reached
        self.act = np.zeros(C * self.P, dtype=np.int64)
        self.branch = np.full(C * self.P, -1, dtype=np.int64)
        self.order = np.argsort(br.pair, kind="stable")
        self.starts = np.searchsorted(br.pair[self.order], np.arange(C * self.P + 1))
        self.dce_seconds, self.configs, self.dropped = 0.0, 0, 0

    def evaluate(self, cands: np.ndarray, rows: np.ndarray) -> None:
        """Evaluate the pairs (cands × rows) not evaluated yet."""
        pairs = (cands[:, None] * self.P + rows[None, :]).ravel()
        pairs = pairs[np.isnan(self.margin[pairs])]
        if pairs.size == 0:
            return
        t0 = time.perf_counter()
        cnt = self.starts[pairs + 1] - self.starts[pairs]
        first = np.repeat(self.starts[pairs], cnt)
        off = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        sel = self.order[first + off]
        if self.st.collision_filter is not None and sel.size:
            keep = np.asarray(self.st.collision_filter(self.br.q[sel], self.bases[self.br.pair[sel] // self.P]), bool)
            self.dropped += int((~keep).sum())
            sel = sel[keep]
        m, a = branch_margins(self.robot, self.acts, self.br.q[sel], self.br.pair[sel] % self.P, self.task, self.st)
        pair = self.br.pair[sel]
        o = np.lexsort((-m, pair))  # per pair, the best margin first
        head = np.r_[True, pair[o][1:] != pair[o][:-1]] if o.size else np.zeros(0, bool)
        best = o[head]
        self.margin[pairs] = -np.inf
        self.margin[pair[best]], self.act[pair[best]], self.branch[pair[best]] = m[best], a[best], sel[best]
        self.dce_seconds += time.perf_counter() - t0
        self.configs += int(sel.size)

    def candidate(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(margin, limiting pose, limiting actuator, every pose evaluated) of candidates c (K,):
        the minimum over the poses evaluated so far."""
        M = self.margin[(c[:, None] * self.P + np.arange(self.P)[None, :])]
        done = ~np.isnan(M).any(axis=1)
        filled = np.where(np.isnan(M), np.inf, M)
        lim = np.argmin(filled, axis=1)
        act = self.act[c * self.P + lim]
        return filled[np.arange(len(c)), lim], lim, act, done


def _probe_rows(pairs: _Pairs, probes: np.ndarray, subset: int) -> np.ndarray:
    """The estimate's poses S: per probe candidate its limiting pose, then the poses with the
    lowest margin over the probes, up to ``subset`` (at least the probes' limiting poses)."""
    P = pairs.P
    M = pairs.margin[(probes[:, None] * P + np.arange(P)[None, :])]
    lim = list(dict.fromkeys(np.argmin(M, axis=1).tolist()))
    for r in np.argsort(M.min(axis=0), kind="stable").tolist():
        if len(lim) >= subset:
            break
        if r not in lim:
            lim.append(r)
    return np.asarray(lim, dtype=np.int64)


def _verify(pairs: _Pairs, full: np.ndarray, st: Settings) -> None:
    """Verification in decreasing order of estimate until the next estimate is below the
    ``st.top``-th verified margin (module docstring)."""
    while True:
        m, _, _, done = pairs.candidate(full)
        ver = np.sort(m[done])[::-1]
        todo = full[~done][np.argsort(-m[~done], kind="stable")]
        if todo.size == 0:
            return
        est = m[~done][np.argsort(-m[~done], kind="stable")]
        if ver.size >= st.top and est[0] < ver[st.top - 1]:
            return
        pairs.evaluate(todo[: st.batch], np.arange(pairs.P))


def _collision_free_reach(
    pairs: _Pairs, done: np.ndarray, reached: np.ndarray, margin: np.ndarray, lim: np.ndarray
) -> None:
    """For the verified candidates ``done`` (every pose evaluated): ``reached`` recounted from the
    poses with a kept (collision-free) branch; where one is missing, the margin is null (NaN) and
    ``lim`` the first such pose (in place). Without a collision filter nothing changes."""
    if pairs.st.collision_filter is None or done.size == 0:
        return
    M = pairs.margin[(done[:, None] * pairs.P + np.arange(pairs.P)[None, :])]
    ok = M > -np.inf
    reached[done] = ok.mean(axis=1)
    miss = ~ok.all(axis=1)
    margin[done[miss]] = np.nan
    lim[done[miss]] = np.argmin(ok[miss], axis=1)


def place_search(
    robot: Robot, acts: ActuatorSet, kin: object, task: TaskPoses, bases: np.ndarray, st: Settings
) -> Placement:
    """Search the candidate base poses ``bases`` (C, 4) for the task (module docstring)."""
    t0 = time.perf_counter()
    br = solve_pairs(kin, task, bases, st)
    t_ik = time.perf_counter() - t0
    C, P = len(bases), task.size
    count = np.zeros(C * P, dtype=bool)
    count[br.pair] = True
    per_cand = count.reshape(C, P)
    reached = per_cand.mean(axis=1)
    full = np.flatnonzero(per_cand.all(axis=1))
    pairs = _Pairs(robot, acts, task, br, bases, st)
    if full.size:
        probes = full[np.unique(np.round(np.linspace(0, full.size - 1, min(st.probe, full.size))).astype(int))]
        pairs.evaluate(probes, np.arange(P))
        pairs.evaluate(full, _probe_rows(pairs, probes, st.subset))
        _verify(pairs, full, st)
    margin = np.full(C, np.nan)
    lim = np.argmin(per_cand, axis=1)  # the first unreached pose (0 when all are reached)
    lim = np.where(reached < 1, lim, -1)
    act = np.zeros(C, dtype=np.int64)
    verified = np.zeros(C, dtype=bool)
    best, best_q, best_m = -1, np.zeros((P, robot.n)), np.full(P, np.nan)
    if full.size:
        m, li, a, done = pairs.candidate(full)
        margin[full], lim[full], act[full], verified[full] = m, np.where(np.isinf(m), -1, li), a, done
        _collision_free_reach(pairs, full[done], reached, margin, lim)
        k = np.flatnonzero(done & ~np.isnan(margin[full]))
        best = int(full[k[np.argmax(m[k])]]) if k.size else -1
        if best >= 0:
            ids = best * P + np.arange(P)
            best_q, best_m = br.q[pairs.branch[ids]], pairs.margin[ids]
    stats = {"candidates": C, "poses": P, "pairs": C * P, "branches": int(len(br.pair)), "reach_all": int(full.size),
             "verified": int(verified.sum()), "dce_configs": pairs.configs, "collision_dropped": pairs.dropped,
             "ik_seconds": t_ik,
             "dce_seconds": pairs.dce_seconds, "seconds": time.perf_counter() - t0}  # fmt: skip
    return Placement(bases, reached, margin, lim, act, verified, best, best_q, best_m, stats)

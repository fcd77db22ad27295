"""The continuum of a redundant task, sampled by a rule applied at run time (issue 33).

With fewer task rows m than joints n the solutions of a pose form an (n − m)-dimensional family;
:func:`pipeline.dce.ik.solve` samples it by holding the n − m ``fixed`` joints on a grid (the
``continuum_samples`` midpoints of equal bins of each held joint's limits). A pose whose family
exists only for a narrow range of the held joints can fall between the grid values: at the default
8 values, 6.5 % of poses made by forward kinematics of a 7-joint arm were missed.

**Rule.** :func:`solve_refined` solves every target on the configured grid (level 0, s₀ values per
held joint). The targets no value reached are then solved with **every joint free** (``seeds``
seeds, the same probe rule: an unreachable target costs :data:`pipeline.dce.ik.PROBE_SEEDS`
problems); its reached solutions are samples of the continuum like the others (their held joints
are not on the grid) and are kept. The targets still unreached are **refined**, level by level:
level L holds the held joints at the midpoints of s₀·3ᴸ equal bins, which contain those of level
L − 1 (each bin split in three), so a level solves only its new values (two per old bin and joint).
A target enters a level only while it is unreached and *near* (its best residual so far, position
error in m plus rotation angle in rad, below :data:`pipeline.dce.ik.PROBE_RESIDUAL`). The
refinement stops at the first level that adds no branch to any of its targets, at :data:`LEVELS`,
or where a level would exceed ``max_values`` held values.

Reached targets are never refined, so the cost on poses the grid reaches is that of the grid; an
unreachable target far from the workspace costs the grid and one free probe. A target reached after
level 0 keeps at most ``B`` = seeds × (values of level 0) branches (the first found), so that
branch numbers stay below the map's problems per target (``config_id`` = pose · B + branch).
"""

from __future__ import annotations

import numpy as np

from pipeline.dce import ik

#: Refinement levels at most (level L: s₀·3ᴸ values per held joint).
LEVELS = 3


def level_values(lower: np.ndarray, upper: np.ndarray, samples: int, level: int) -> np.ndarray:
    """(C, d) values of the held joints at ``level`` that level − 1 does not have (level 0: all):
    midpoints of samples·3^level equal bins of each of the d held joints' limits ``lower``,
    ``upper`` (d,), every combination holding at least one new value."""
    s = samples * 3**level
    axes = [lo + (np.arange(s) + 0.5) * (hi - lo) / s for lo, hi in zip(lower, upper)]
    mesh = np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], axis=1)
    if level == 0:
        return mesh
    idx = np.stack([m.ravel() for m in np.meshgrid(*[np.arange(s)] * len(axes), indexing="ij")], axis=1)
    old = np.all(idx % 3 == 1, axis=1)  # the middle third of a bin is the bin of level − 1
    return mesh[~old]


def _residual(sol: ik.Solutions, P: int) -> tuple[np.ndarray, np.ndarray]:
    """Per target (P,): reached by some branch, and the smallest residual (m + rad) of its rows."""
    reached = np.zeros(P, dtype=bool)
    reached[sol.target[sol.reached]] = True
    best = np.full(P, np.inf)
    np.minimum.at(best, sol.target, sol.pos_err + sol.rot_err)
    return reached, best


def solve_refined(
    kin: ik.Kinematics,
    p_t: np.ndarray,
    R_t: np.ndarray | None,
    *,
    seeds: int,
    rng: np.random.Generator,
    fixed: tuple[int, ...],
    samples: int,
    max_values: int,
    max_iter: int = 30,
) -> ik.Solutions:
    """Every branch found for targets p_t (P, 3) [m], R_t (P, 3, 3) (None: position-only) with the
    joints ``fixed`` held on ``samples`` values each, refined by the rule of the module docstring;
    as :func:`pipeline.dce.ik.solve` (a target with no branch has one row, its best attempt)."""
    lo, hi = kin.lower[list(fixed)], kin.upper[list(fixed)]
    base = level_values(lo, hi, samples, 0)
    B = seeds * len(base)
    sols = [ik.solve(kin, p_t, R_t, seeds=seeds, rng=rng, fixed=fixed, fixed_values=base, max_iter=max_iter)]
    P = len(p_t)
    reached, best = _residual(sols[0], P)
    miss = np.flatnonzero(~reached)
    if miss.size:  # every joint free: its solutions are samples of the continuum too
        Rf = None if R_t is None else R_t[miss]
        free = ik.solve(kin, p_t[miss], Rf, seeds=seeds, rng=rng, max_iter=max_iter, analytic=False)
        sols.append(ik.Solutions(miss[free.target], free.branch, free.q, free.pos_err, free.rot_err))
        got, res = _residual(free, miss.size)
        best[miss] = np.minimum(best[miss], res)
        reached[miss[got]] = True
    for level in range(1, LEVELS + 1):
        todo = np.flatnonzero(~reached & (best < ik.PROBE_RESIDUAL))
        values = level_values(lo, hi, samples, level)
        if todo.size == 0 or len(base) + len(values) > max_values:
            break
        Rl = None if R_t is None else R_t[todo]
        sol = ik.solve(kin, p_t[todo], Rl, seeds=seeds, rng=rng, fixed=fixed, fixed_values=values, max_iter=max_iter)
        sols.append(ik.Solutions(todo[sol.target], sol.branch, sol.q, sol.pos_err, sol.rot_err))
        got, res = _residual(sol, todo.size)
        best[todo] = np.minimum(best[todo], res)
        if not got.any():
            break  # this refinement added no branch
        reached[todo[got]] = True
    return merge(sols, P, B)


def merge(sols: list[ik.Solutions], P: int, B: int) -> ik.Solutions:
    """One :class:`~pipeline.dce.ik.Solutions` of the levels ``sols`` (target indices of the whole
    batch, P targets): per target the reached rows of every level, renumbered 0.. in level order and
    at most ``B`` of them; a target no level reached keeps one row, its best attempt (branch −1)."""
    t = np.concatenate([s.target for s in sols])
    br = np.concatenate([s.branch for s in sols])
    q = np.concatenate([s.q for s in sols])
    pe = np.concatenate([s.pos_err for s in sols])
    re = np.concatenate([s.rot_err for s in sols])
    ok = br >= 0
    reached = np.zeros(P, dtype=bool)
    reached[t[ok]] = True
    # reached rows in (target, level, branch) order: a stable sort on target keeps the level order
    rows = np.flatnonzero(ok)
    rows = rows[np.argsort(t[rows], kind="stable")]
    start = np.searchsorted(t[rows], np.arange(P))
    number = np.arange(rows.size) - start[t[rows]]
    rows, number = rows[number < B], number[number < B]
    # unreached targets: their best attempt over every level
    miss = np.flatnonzero(~reached)
    score = pe + re
    best_row = np.full(P, -1)
    order = np.lexsort((score, t))  # by target, then residual
    first = np.unique(t[order], return_index=True)[1]
    best_row[t[order][first]] = order[first]
    keep = np.concatenate([rows, best_row[miss]])
    branch = np.concatenate([number, np.full(miss.size, -1)])
    o = np.lexsort((branch, t[keep]))
    keep, branch = keep[o], branch[o]
    return ik.Solutions(t[keep], branch.astype(np.int64), q[keep], pe[keep], re[keep])

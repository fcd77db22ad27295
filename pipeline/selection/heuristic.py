"""The actuator selection heuristic (seed 001 §3.1, Fig. 7) on a discrete catalogue."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from pipeline.model.actuators import ActuatorSet, Catalog
from pipeline.selection.problem import Problem, evaluate_points, gravity_need
from pipeline.selection.result import SelectionResult


def _catalog_set(catalog: Catalog, idx: Iterable[int], name: str) -> ActuatorSet:
    return ActuatorSet(name, tuple(catalog.entries[i] for i in idx))


def heuristic(problem: Problem, catalog: Catalog, max_iter: int = 10000) -> SelectionResult:
    """Seed 001 Fig. 7 on a discrete catalogue; every iteration is recorded in ``history``."""
    robot, n = problem.robot, problem.robot.n
    peaks = catalog.peak_torque
    before = evaluate_points(problem, robot.actuators).alpha
    need = gravity_need(robot, problem.q, max(p.payload for p in problem.points), problem.payload_geometry)
    idx = []
    for i in range(n):
        above = np.nonzero(peaks > need[i])[0]
        if not len(above):
            start = _catalog_set(catalog, [len(peaks) - 1] * n, "start")
            unit = robot.motor_units[i][0]  # N*m, or N for a prismatic joint's motor
            msg = (
                f"gravity: actuator {i + 1} needs more than {need[i]:.4g} {unit} to hold the arm; "
                f"the largest catalogue entry {catalog.entries[-1].name!r} has {peaks[-1]:.4g} {unit}"
            )
            return SelectionResult(
                "heuristic",
                problem.mode,
                "infeasible",
                msg,
                start,
                start,
                before,
                np.zeros(len(problem.points)),
                problem.points,
                [],
                info={"gravity_need": need},
            )
        idx.append(int(above[0]))
    start = _catalog_set(catalog, idx, "start")
    idx0 = list(idx)
    status, msg, history, alpha = _upsize(problem, catalog, idx, max_iter=max_iter)
    acts = _catalog_set(catalog, idx, "heuristic")
    return SelectionResult(
        "heuristic",
        problem.mode,
        status,
        msg,
        acts,
        start,
        before,
        alpha,
        problem.points,
        history,
        info={"gravity_need": need, "catalog": catalog.path, "catalog_index": list(idx), "start_index": idx0},
    )


def _upsize(
    problem: Problem, catalog: Catalog, idx: list[int], *, max_iter: int
) -> tuple[str, str, list[dict], np.ndarray]:
    """Seed 001 Fig. 7's loop from the catalogue indices ``idx`` (moved in place): the limiting
    actuator of the worst point moves one catalogue entry up until every point is satisfied, a point
    has no limiting actuator or the catalogue runs out. Returns (status, message, history, the
    points' alpha at the last set evaluated)."""
    peaks = catalog.peak_torque
    history = []
    status, msg = "not_converged", f"stopped after {max_iter} iterations"
    for it in range(max_iter):
        acts = _catalog_set(catalog, idx, "heuristic")
        ev = evaluate_points(problem, acts)
        rec = {
            "iteration": it,
            "actuators": acts.names,
            "peak_torque": acts.peak_torque,
            "alpha": ev.alpha,
            "limiting": ev.limiting + 1,
        }
        history.append(rec)
        if ev.satisfied.all():
            status, msg = "ok", f"all {len(problem.points)} points satisfied after {it} changes"
            break
        worst = int(np.argmin(ev.alpha))
        pname = problem.points[worst].name
        j = int(ev.limiting[worst])
        if j < 0:
            status = "infeasible"
            msg = (
                f"point {pname} (alpha {ev.alpha[worst]:.4g}) has no limiting actuator: the "
                f"configuration is singular; no actuator can satisfy it"
            )
            break
        if idx[j] + 1 >= len(peaks):
            status = "infeasible"
            msg = (
                f"catalogue ran out: point {pname} (alpha {ev.alpha[worst]:.4g} < 1) is limited by "
                f"actuator {j + 1}, already the largest entry {catalog.entries[idx[j]].name!r} "
                f"({peaks[idx[j]]:g} {problem.robot.motor_units[j][0]})"
            )
            break
        rec.update(point=pname, moved=j + 1, from_=catalog.entries[idx[j]].name, to=catalog.entries[idx[j] + 1].name)
        idx[j] += 1
    return status, msg, history, ev.alpha

"""The collision hook of ``place``: a branch filter (``dc.place(..., branch_filter=f)``) sees every
reached IK branch with its own base pose, and what it drops is not counted: planar2 with a filter
that keeps one elbow (q2 > 0), and one that drops every branch of the bases at x > 0."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import polars as pl

import pipeline as dc
from pipeline.dce.place import per_base_filter
from tests.helpers.placement import place_config, write_task

PLACE = "x = [-0.4, 0.4]\ny = [0.0, 0.0]\nstep = 0.1\nz = [-0.4, 0.4]\nz_step = 0.1"
PTS = np.array([[0.31, 0.0, 0.17], [-0.13, 0.0, 0.29]])


def test_the_filter_sees_each_branch_at_its_base_and_drops_count(tmp_path):
    cfg = place_config(tmp_path, "planar2", PLACE)
    task = write_task(tmp_path / "task.csv", PTS, None, {"acc_lin": [0.5, 0.5]})
    rob = dc.load_robot("planar2")
    data = rob.model.createData()
    seen = []

    def one_elbow(q: np.ndarray, T: np.ndarray) -> np.ndarray:
        for qk in q:  # Pinocchio's FK of the branch, placed at the base, is one of the task points
            pin.framesForwardKinematics(rob.model, data, qk)
            p = T[:3, :3] @ data.oMf[rob.frame_id].translation + T[:3, 3]
            seen.append(float(np.min(np.linalg.norm(PTS - p, axis=1))))
        return q[:, 1] > 0

    plain = dc.place(cfg, task, out=tmp_path / "a", figure=False, top=10**6).candidates
    kept = dc.place(cfg, task, out=tmp_path / "b", figure=False, top=10**6, branch_filter=per_base_filter(one_elbow))
    assert seen and max(seen) < 1e-6
    a, b = plain["margin"].to_numpy(), kept.candidates["margin"].to_numpy()
    both = ~np.isnan(a) & ~np.isnan(b)
    assert both.sum() > 10
    assert np.all(b[both] <= a[both] * (1 + 1e-12))  # fewer branches: never a better margin
    assert np.any(b[both] < a[both] * (1 - 1e-6))  # and here, with one elbow, worse somewhere

    def none_right(q: np.ndarray, bases: np.ndarray) -> np.ndarray:
        return bases[:, 0] <= 0.0

    cut = dc.place(cfg, task, out=tmp_path / "c", figure=False, branch_filter=none_right).candidates
    right = cut.filter(pl.col("base_x") > 1e-9)
    assert right.height and (right["reached"] == 0).all()
    left = cut.filter(pl.col("base_x") <= 0)
    assert (left["reached"].to_numpy() == plain.filter(pl.col("base_x") <= 0)["reached"].to_numpy()).all()

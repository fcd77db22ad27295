"""The recording of a map with a ``[scene]``: every scene object drawn where it is (B⁻¹ · P in the
robot's root frame, read back from the .rrd), and the recording's worst and best configurations
never among the proven collisions."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import polars as pl

from pipeline.api import run_map
from pipeline.viz.recording import read_recording, run_record
from pipeline.viz.sampling import choose
from tests.helpers.collision_reference import BASE_RPY, BASE_XYZ, BOX, TABLE, ur5_scene_config


def _first(batches: list, column: str) -> list:
    for b in batches:
        if column in b.schema.names:
            return b.column(column).to_pylist()[0]
    raise AssertionError(f"no {column}")


def test_scene_objects_are_drawn_in_the_root_frame(tmp_path):
    cfg = ur5_scene_config(tmp_path)
    out = tmp_path / "out"
    run_map(cfg, out, scheduler="sync")
    s = run_record(out, max_configs=20)
    rec = read_recording(s.path)
    assert {"/scene/table", "/scene/box", "/scene/floor"} <= set(rec)
    B = pin.SE3(pin.rpy.rpyToMatrix(*BASE_RPY), np.array(BASE_XYZ)).inverse()
    for name, obj, yaw in (("table", TABLE, 0.0), ("box", BOX, 0.2)):
        pose = B * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw), np.array(obj["xyz"]))
        np.testing.assert_allclose(_first(rec[f"/scene/{name}"], "Boxes3D:centers")[0], pose.translation, atol=1e-6)
        np.testing.assert_allclose(
            _first(rec[f"/scene/{name}"], "Boxes3D:half_sizes")[0], np.array(obj["size"]) / 2, atol=1e-6
        )
        q = np.array(_first(rec[f"/scene/{name}"], "Boxes3D:quaternions")[0])
        R = pin.Quaternion(q[3], q[0], q[1], q[2]).toRotationMatrix()
        np.testing.assert_allclose(R, pose.rotation, atol=1e-6)


def test_worst_and_best_are_not_proven_collisions(tmp_path):
    cfg = ur5_scene_config(tmp_path)
    out = tmp_path / "out"
    run_map(cfg, out, scheduler="sync")
    cap = pl.read_parquet(sorted((out / "capability").glob("*.parquet")))
    hit = set(cap.filter(pl.col("colliding"))["config_id"].to_list())
    assert hit
    picked = choose(cap, 10).extremes["original"]
    assert not (set(picked.values()) & hit)
    # without the column the same table would pick a colliding configuration as an extreme
    assert set(choose(cap.drop("colliding"), 10).extremes["original"].values()) & hit


def test_show_and_plot_name_the_colliding_pair(tmp_path):
    from pipeline.viz.pose import contact_segments, describe, load_config_view

    cfg = ur5_scene_config(tmp_path)
    out = tmp_path / "out"
    run_map(cfg, out, scheduler="sync")
    cap = pl.read_parquet(sorted((out / "capability").glob("*.parquet")))
    row = cap.filter(pl.col("colliding")).row(0, named=True)
    view = load_config_view(out, row["config_id"])
    assert f"proven in contact (closest pair {row['closest_pair']}" in describe(view)
    links = [n for n in row["closest_pair"].split("|") if n.endswith("_link")]
    model = view.robot.model
    joints = {int(model.frames[model.getFrameId(n, pin.FrameType.BODY)].parentJoint) for n in links}
    assert joints and contact_segments(view) == joints
    clear = cap.filter(pl.col("collision_free")).row(0, named=True)
    view = load_config_view(out, clear["config_id"])
    assert contact_segments(view) == set() and "collisions: clear" in describe(view)

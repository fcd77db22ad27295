"""A task-space map in the UR5 scene (table under the base, box in front, floor) keeps only IK
branches proven collision-free: it reaches fewer voxels than the same map without the scene, every
branch it keeps is clear by the brute force (:func:`tests.helpers.collision_reference.brute_force`), and
``collision_dropped`` counts the branches it dropped (null without collision checking)."""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.api import run_map
from pipeline.model.config import load_config
from tests.helpers.collision_reference import brute_force, scene_toml, ur5_scene_config

TASK_GRID = """[grid]
kind = "task"
box = { x = [0.25, 0.65], y = [-0.2, 0.2], z = [0.05, 0.45], step = 0.2 }
orientations = { axis = [0, 0, -1], spin_samples = 2 }
seeds = 4
"""


def _task_config(tmp: Path, scene: bool) -> Path:
    text = ur5_scene_config(tmp).read_text()
    head = text.split("[grid]")[0]
    rest = "[[actuator_sets]]" + text.split("[[actuator_sets]]", 1)[1].split("[scene]")[0]
    p = tmp / f"task_{scene}.toml"
    p.write_text(head + TASK_GRID + "\n" + rest + (scene_toml("convex") if scene else ""))
    return p


def _reached(out: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted((out / "taskspace").glob("part-*.parquet")))


def test_task_map_keeps_only_collision_free_branches(tmp_path):
    outs = {}
    for scene in (False, True):
        cfg = _task_config(tmp_path, scene)
        outs[scene] = tmp_path / f"out_{scene}"
        run_map(cfg, outs[scene], scheduler="sync")
    bare, walled = _reached(outs[False]), _reached(outs[True])
    voxels = {k: set(t.filter(pl.col("reached"))["voxel_id"].to_list()) for k, t in ((0, bare), (1, walled))}
    assert voxels[1] < voxels[0]  # fewer voxels reached, none newly reached
    kept = walled.filter(pl.col("reached"))
    cfg = load_config("ur5", _task_config(tmp_path, True))
    q = kept.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    _, touch, _ = brute_force(cfg.robot.description.file, q, "convex")
    assert len(q) and not touch.any()
    assert walled["collision_dropped"].null_count() == 0 and walled["collision_dropped"].sum() > 0
    assert bare["collision_dropped"].null_count() == 0  # the bare map still checks the self pairs
    # every reached branch of the bare map that the walled one dropped touches the scene or itself
    key = ["pose_id", "branch"]
    gone = bare.filter(pl.col("reached")).join(kept.select(key), on=key, how="anti")
    q_gone = gone.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    _, touch_gone, _ = brute_force(cfg.robot.description.file, q_gone, "convex")
    assert len(gone) and touch_gone.all()

    def dropped(t: pl.DataFrame) -> int:
        return int(t.group_by("pose_id").agg(pl.col("collision_dropped").first())["collision_dropped"].sum())

    assert dropped(walled) == dropped(bare) + len(gone)  # the same IK branches (same seeds) in both maps

"""Targets travel with the tasks: a poses-file task map on a real loopback Dask cluster (a ``dask
scheduler`` and two ``dask worker`` processes in an empty directory) whose workers cannot open the
poses file — it is moved away once the client has read it — equals the same map run in-process."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from polars.testing import assert_frame_equal

import pipeline.jobs.taskspace as taskspace
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from pipeline.model.config import load_config
from pipeline.model.taskgrid import matrix_to_quat
from tests.helpers import DASK, dask_scheduler_argv, scheduler_address, task_config
from tests.helpers.kinematics import fk

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]


def _cluster(tmp: Path, log) -> tuple[str, list[subprocess.Popen]]:
    """A scheduler and two single-threaded workers started in the empty directory ``tmp``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    sched = tmp / "scheduler.json"
    procs = [subprocess.Popen(dask_scheduler_argv(DASK, sched), cwd=tmp, env=env, stdout=log, stderr=log)]
    address = scheduler_address(sched)
    argv = [DASK, "worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
            "--local-directory", str(tmp)]  # fmt: skip
    procs += [subprocess.Popen(argv, cwd=tmp, env=env, stdout=log, stderr=log) for _ in range(2)]
    return address, procs


def _frames(out: Path) -> dict[str, pl.DataFrame]:
    keys = {"taskspace": ["pose_id", "branch"], "voxels": ["actuator_set", "voxel_id"], "capability": ["config_id"]}
    return {ds: pl.read_parquet(out / ds / "*.parquet").sort(k) for ds, k in keys.items()}


def test_poses_file_map_on_a_cluster_whose_workers_cannot_open_the_file(tmp_path, monkeypatch):
    rob = load_config("puma560").robot
    q = rob.lower + (rob.upper - rob.lower) * np.random.default_rng(3).random((24, rob.n))
    P, R = fk(rob, q)
    cols = dict(zip(["x", "y", "z", "qx", "qy", "qz", "qw"], np.column_stack([P, matrix_to_quat(R)]).T))
    cfg_dir, empty = tmp_path / "client", tmp_path / "empty"
    cfg_dir.mkdir()
    empty.mkdir()
    pl.DataFrame(cols).write_csv(cfg_dir / "poses.csv")
    cfg = task_config(cfg_dir, '[grid]\nkind = "task"\nposes = "poses.csv"\n')
    run_map("x", str(cfg), tmp_path / "local", options=MapOptions(scheduler="sync", chunk=5, progress=False))

    hidden = tmp_path / "moved-away.csv"
    orig = taskspace.chunks_of

    def read_then_hide(grid, chunk):
        chunks = list(orig(grid, chunk))
        (cfg_dir / "poses.csv").rename(hidden)  # no worker could open it now
        return iter(chunks)

    with open(tmp_path / "dask.log", "w") as log:
        address, procs = _cluster(empty, log)
        try:
            monkeypatch.setattr(taskspace, "chunks_of", read_then_hide)
            summary = run_map(
                "x", str(cfg), tmp_path / "cluster", options=MapOptions(scheduler=address, chunk=5, progress=False)
            )
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=60)
    assert hidden.exists() and not (cfg_dir / "poses.csv").exists()
    assert summary.task["targets"] == 24 and summary.tasks == 5 * 2  # 5 chunks x 2 actuator sets
    local, cluster = _frames(tmp_path / "local"), _frames(tmp_path / "cluster")
    for ds in local:
        assert_frame_equal(cluster[ds], local[ds])
    assert local["taskspace"].filter(pl.col("reached"))["voxel_id"].n_unique() >= 23

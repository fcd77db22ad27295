"""Worker loss survived at any moment (issue 23), on a real local Dask cluster (scheduler and
worker processes on 127.0.0.1), by fault injection: a worker SIGKILLed at its first task, a
cluster whose worker fails to start, a task that kills every worker it runs on."""

from __future__ import annotations

import json

import polars as pl
import pytest
from polars.testing import assert_frame_equal

from tests.helpers import ok, small_config


@pytest.fixture
def cli(proc_cli):
    """This module is about processes (Dask worker processes killed mid-run):
    its command line runs in a subprocess."""
    return proc_cli


KEYS = ["config_id", "actuator_set"]


def _frame(out):
    return pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort(KEYS)


def test_a_worker_killed_at_its_first_task_is_survived(cli, tmp_path):
    """Killing one local worker early aborted the whole map, exit 1, manifest `running`
    (`FutureCancelledError … lost dependencies`: the scattered job was lost with the worker)."""
    cfg = small_config(tmp_path, "planar3", grid={"count": 600}, run={"chunk": 100})
    ref = tmp_path / "ref"
    ok(cli("map", cfg, "--out", ref, "--scheduler", "sync"))
    out = tmp_path / "out"
    env = {"DCMAP_FAULT": "map.task-start:kill-once", "DCMAP_FAULT_ONCE": str(tmp_path / "killed")}
    r = ok(cli("map", cfg, "--out", out, "--workers", "2", env=env))
    assert (tmp_path / "killed").exists(), "the fault did not fire"
    assert "Traceback" not in r.stderr
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    ok(cli("verify", "planar3", "--out", out))
    assert_frame_equal(_frame(out), _frame(ref))


def test_a_worker_that_fails_to_start_is_retried(cli, tmp_path):
    cfg = small_config(tmp_path, "planar3", grid={"count": 300}, run={"chunk": 100})
    out = tmp_path / "out"
    env = {"DCMAP_FAULT": "map.cluster-start:fail-once", "DCMAP_FAULT_ONCE": str(tmp_path / "failed")}
    ok(cli("map", cfg, "--out", out, "--workers", "2", env=env))
    assert (tmp_path / "failed").exists()
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_every_worker_gone_ends_failed_with_the_reason(cli, tmp_path):
    cfg = small_config(tmp_path, "planar3", grid={"count": 300}, run={"chunk": 100})
    out = tmp_path / "out"
    r = cli("map", cfg, "--out", out, "--workers", "2", env={"DCMAP_FAULT": "map.task-start:kill"}, timeout=600)
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert line.startswith("error: the map run failed") and "\n" not in line, r.stderr  # logs: OUT/map-workers.log
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "failed" and "KilledWorker" in man["failure"]
    r = ok(cli("map", cfg, "--out", out, "--workers", "2"))  # the same command resumes
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"

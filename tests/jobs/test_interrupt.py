"""Ctrl-C and SIGTERM during `map` (pipeline/jobs/interrupt.py), through the real command line:
real signals to a real process (group), real files, then a resume that equals an uninterrupted run."""

from __future__ import annotations

import json
import os
import re
import signal
import time
from pathlib import Path

import polars as pl
import pytest
from polars.testing import assert_frame_equal

from tests.helpers import wait_for


@pytest.fixture
def cli(proc_cli):
    """This module is about processes (signals sent to a running command):
    its command line runs in a subprocess."""
    return proc_cli


#: Subprocesses, kills and clusters: the slow tier (`make test-fast` leaves it out).
pytestmark = pytest.mark.slow

LINE = re.compile(r"^interrupted: (\d+) of (\d+) parts complete; run the same command again to resume$")


def starter(cli, tmp_path: Path, count: int, chunk: int) -> Path:
    """A planar3 config from `init`, with a random grid of ``count`` and chunks of ``chunk``."""
    cfg = tmp_path / "p3.toml"
    r = cli("init", "planar3", "--to", cfg)
    assert r.returncode == 0, r.stderr
    text = re.sub(r"^count = \d+", f"count = {count}", cfg.read_text(), flags=re.M)
    text = re.sub(r"^chunk = \d+", f"chunk = {chunk}", text, flags=re.M)
    cfg.write_text(text)
    return cfg


def parts(out: Path) -> int:
    d = out / "capability"
    return len(list(d.glob("part-*.parquet"))) if d.is_dir() else 0


def temp_files(out: Path) -> list[Path]:
    return [p for d in (out, out / "capability", out / "dcc") if d.is_dir() for p in d.glob(".*.tmp-*")]


def interrupt(cli, cfg: Path, out: Path, sig: int, scheduler: str, group: bool, after_parts: int = 2):
    """Start `map`, wait for ``after_parts`` parts, send ``sig`` (to the process group when
    ``group``, as a terminal does), return (exit code, stderr)."""
    p = cli.start("map", cfg, "--out", out, "--scheduler", scheduler, "--workers", "2")
    t0 = time.monotonic()
    while parts(out) < after_parts and p.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.02)
    assert p.poll() is None, "the map finished before it could be interrupted: make the grid larger"
    if group:
        os.killpg(p.pid, sig)
    else:
        p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    return p.returncode, err


def frame(out: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort("config_id")


@pytest.mark.parametrize(
    "sig, code, scheduler, group",
    [
        (signal.SIGINT, 130, "sync", False),
        (signal.SIGTERM, 143, "sync", False),
        (signal.SIGINT, 130, "processes", True),  # Ctrl-C reaches the local workers too
        (signal.SIGTERM, 143, "threads", False),
    ],
)
def test_signal_stops_map_cleanly_and_same_command_resumes(cli, tmp_path, sig, code, scheduler, group):
    cfg = starter(cli, tmp_path, 48000, 1000)
    out = tmp_path / "out"
    rc, err = interrupt(cli, cfg, out, sig, scheduler, group)
    assert rc == code, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and LINE.match(lines[0]), err  # workers print nothing
    k, m = map(int, LINE.match(lines[0]).groups())
    assert m == 48 and 2 <= k < m
    assert k == parts(out)  # the count is what is on disk
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "interrupted" and man["parts"] == m and man["parts_complete"] == k
    assert temp_files(out) == []
    assert not (out / ".lock").exists()
    # the same command resumes and finishes
    r = cli("map", cfg, "--out", out, "--scheduler", "sync")
    assert r.returncode == 0, r.stderr
    assert f"({k} already complete)" in r.stdout
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    if scheduler == "sync" and sig == signal.SIGINT:  # once: equal to an uninterrupted run
        ref = tmp_path / "ref"
        assert cli("map", cfg, "--out", ref, "--scheduler", "sync", "-q").returncode == 0
        assert_frame_equal(frame(out), frame(ref))
        assert cli("verify", "planar3", "--out", out).returncode == 0


def test_partial_run_is_refused_unless_allowed(cli, tmp_path):
    cfg = starter(cli, tmp_path, 48000, 1000)
    out = tmp_path / "out"
    rc, _ = interrupt(cli, cfg, out, signal.SIGINT, "sync", False, after_parts=3)
    assert rc == 130
    k = parts(out)
    sql = "SELECT COUNT(*) AS n FROM capability"
    for argv in (
        ["query", out, sql],
        ["stats", "planar3", "--out", out],
        ["record", "planar3", "--out", out],
        ["plot", "planar3", "--out", out],
    ):
        r = cli(*argv)
        assert r.returncode == 2, (argv, r.stderr)
        line = r.stderr.strip()
        assert line.count("\n") == 0 and f"{k} of 48 parts complete" in line and "--allow-partial" in line, line
        assert "interrupted" in line
    r = cli("query", out, sql, "--format", "json", "--allow-partial")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == [{"n": 1000 * k}]
    assert r.stderr.startswith("warning: ") and f"{k} of 48 parts complete" in r.stderr
    r = cli("stats", "planar3", "--out", out, "--allow-partial", "--scheduler", "sync")
    assert r.returncode == 0 and "warning: " in r.stderr, r.stderr


def test_other_commands_interrupted_exit_at_once_with_130(cli, tmp_path):
    cfg = starter(cli, tmp_path, 24000, 4000)
    out = tmp_path / "out"
    assert cli("map", cfg, "--out", out, "--scheduler", "sync").returncode == 0
    cfg.write_text(cfg.read_text() + "\n[stats]\nrays = 5000\n")  # ~10 s of per-part tasks (528 rays: ~1 s)
    marks = tmp_path / "marks"
    fault = {"DCMAP_FAULT": "stats.part_done@1:mark", "DCMAP_FAULT_DIR": str(marks)}
    p = cli.start("stats", "planar3", "--out", out, "--config", cfg, env=fault)
    wait_for(lambda: (marks / "stats.part_done.1").exists() or p.poll() is not None, "the first per-part task")
    assert p.poll() is None, "stats finished before it could be interrupted: make its work larger"
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130 and err.strip() == "interrupted (SIGINT)", err
    assert time.monotonic() - t0 < 5  # does not wait for the worker threads' tasks
    assert not (out / "stats").exists() or not list((out / "stats").glob(".*tmp*"))

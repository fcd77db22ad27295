"""``init`` killed (SIGKILL) between its write and its rename left its hidden temporary file (the
staged ``.STEM.tmp-PID.toml``, the atomic ``.NAME.tmp-PID``, the staged derived URDF
``.STEM.from-mjcf.tmp-PID.urdf`` and its own atomic temporary) behind for good (issue 32). Now the
next ``init`` to the same target removes those whose process is dead, and never a live ``init``'s
(:func:`pipeline.jobs.starter.clean_dead_init_temps`). Real processes, killed or paused at a
named fault point (``pipeline.faults``)."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from pipeline.model.config import load_config
from tests.helpers import ok, run_cli, wait_for_path
from tests.helpers.mjcf_models import ARM3


def _temps(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".tmp-" in p.name)


def test_the_next_init_removes_a_killed_inits_temp_file_and_never_a_live_ones(proc_cli, tmp_path):
    """``init ROBOT --to F`` killed before its rename: ``.F.tmp-PID.toml`` is left. The next
    ``init`` to F (here one paused at the same point, so still alive) removes it; a third,
    while that one is paused, leaves the paused one's file alone; the paused one then completes."""
    to, marks, go = tmp_path / "arm.toml", tmp_path / "marks", tmp_path / "go"
    r = proc_cli("init", "planar3", "--to", to, env={"DCMAP_FAULT": "init.before-rename:kill"})
    assert r.returncode == -9, r.stderr
    dead = _temps(tmp_path)
    assert len(dead) == 1 and dead[0].startswith(".arm.tmp-") and not to.exists(), dead
    env = {"DCMAP_FAULT": "init.before-rename:pause", "DCMAP_FAULT_DIR": str(marks), "DCMAP_FAULT_RESUME": str(go)}
    holder = proc_cli.start("init", "planar3", "--to", to, env=env)
    try:
        wait_for_path(marks / "init.before-rename.1", holder, "the second init to stage its file")
        live = [f".arm.tmp-{holder.pid}.toml"]
        assert _temps(tmp_path) == live  # the dead one gone, its own staged
        ok(run_cli(["init", "planar3", "--to", to, "--force"]))
        assert _temps(tmp_path) == live  # a live init's temporary file is not another's to remove
        go.touch()
        _, err = holder.communicate(timeout=120)
        assert holder.returncode == 0, err
    finally:
        if holder.poll() is None:
            os.killpg(holder.pid, signal.SIGKILL)
            holder.wait()
    assert _temps(tmp_path) == []
    load_config(str(to))


@pytest.mark.parametrize(
    ("k", "left"),
    [(1, "..arm3.from-mjcf.tmp-"), (2, ".arm3.toml.tmp-")],
    ids=["staging-the-urdf", "writing-the-config"],
)
def test_the_next_init_removes_the_temp_files_of_a_staged_urdf_killed_mid_write(proc_cli, tmp_path, k, left):
    """``init --mjcf`` stages the derived URDF (its 1st atomic write: the temporary file of the
    staged ``.arm3.from-mjcf.tmp-PID.urdf``), renames it into place, then writes the config (2nd);
    killed at either rename, a temporary file stays. The next ``init`` to the same target removes
    it and writes both files."""
    xml, to = tmp_path / "arm3.xml", tmp_path / "arm3.toml"
    xml.write_text(ARM3)
    argv = ["init", "--mjcf", xml, "--frame", "tip", "--to", to, "--samples", "30", "--no-velocity", "-q"]
    r = proc_cli(*argv, env={"DCMAP_FAULT": f"atomic.before-rename@{k}:kill"})
    assert r.returncode == -9, r.stderr
    got = _temps(tmp_path)
    assert len(got) == 1 and got[0].startswith(left), got
    ok(run_cli([*argv, "--force"]))
    assert _temps(tmp_path) == []
    assert load_config(str(to)).robot.n == 3 and (tmp_path / "arm3.from-mjcf.urdf").is_file()

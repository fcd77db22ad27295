"""Issue 32's adversarial list, the cases that no other test reproduced as the issue states them:
each test is one case, through the real command line (in-process unless a signal is the point),
with expectations of its own (the bytes of the user's file by SHA-256, the values written).

- ``init --urdf all_massless.urdf --frame tip --to precious.toml --force`` fails: the existing
  ``precious.toml`` is kept, byte for byte (the other test of a failing ``--force`` fails earlier,
  on a singular task; this one fails when ``init`` re-reads the config it generated);
- ``init`` stopped by SIGTERM while its new file is whole beside the old one keeps the old file;
- ``record --allow-partial`` on 3 of 10 parts is stale once the map finishes (the other tests
  cover ``stats`` and ``plot``);
- ``query`` cannot ``read_parquet()`` the parts of another, partial run (past its refusal);
- ``check`` keeps PUMA joint 4's angle (stops ±4.64 rad, wider than a turn): q4 = +2.0 and
  the valid q4 = -1.2, through the command line and its Parquet parts;
- ``compare`` refuses a 6-joint config named "planar3" against the 3-joint planar3 run.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.jobs.maprun import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import (
    one_line_refusal,
    planar2_config,
    run_cli,
    small_config,
    wait_for_path,
)
from tests.helpers.urdf_edits import planar3_urdf


def sha256(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _map(cfg: Path, out: Path, **env: str) -> None:
    r = run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"], env=env or None)
    assert r.returncode == (0 if not env else 2), r.stderr


# --- data loss -----------------------------------------------------------------------------------


def _all_massless(text: str) -> str:
    text = re.sub(r'<mass value="[^"]*"/>', '<mass value="0"/>', text)
    return re.sub(r"<inertia [^/]*/>", '<inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>', text)


def test_init_force_on_an_all_massless_urdf_that_fails_keeps_precious_toml(tmp_path):
    urdf = tmp_path / "all_massless.urdf"
    urdf.write_text(_all_massless(planar3_urdf()))
    precious = tmp_path / "precious.toml"
    precious.write_text('# the user\'s own config\n[robot]\nname = "mine"\n')
    before = sha256(precious)
    argv = ["init", "--urdf", urdf, "--frame", "tip", "--to", precious, "--samples", "20", "--force"]
    line = one_line_refusal(run_cli(argv))
    assert line.startswith(f"error: {urdf}: inertial: the accelerations at rest are unbounded"), (
        line
    )  # the cause, in the URDF
    assert sha256(precious) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["all_massless.urdf", "precious.toml"]  # no temp file


def test_init_stopped_by_sigterm_before_its_rename_keeps_the_old_file(proc_cli, tmp_path):
    """SIGTERM while the new config is whole beside the old one (the step before the rename):
    exit 143, the old bytes in place, no temporary file left."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(planar3_urdf())
    to = tmp_path / "precious.toml"
    to.write_text("# precious\n")
    before = sha256(to)
    marks = tmp_path / "marks"
    env = {"DCMAP_FAULT": "atomic.before-rename:pause", "DCMAP_FAULT_DIR": str(marks)}
    p = proc_cli.start("init", "--urdf", urdf, "--frame", "tip", "--to", to, "--samples", "20", "--force", env=env)
    try:
        wait_for_path(marks / "atomic.before-rename.1", p, "init to reach its rename")
        assert p.poll() is None, p.communicate()
        assert [x.name for x in tmp_path.iterdir() if ".tmp-" in x.name]  # the new file is there, whole
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert p.returncode == 143, err
    assert sha256(to) == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["arm.urdf", "marks", "precious.toml"]


# --- silent wrong answers ------------------------------------------------------------------------


def test_a_recording_of_a_partial_map_is_stale_once_the_map_finishes(tmp_path):
    """The map stops after 3 of its 10 parts (a full disk at the 4th write), ``record
    --allow-partial`` draws those 3; once the same ``map`` finishes, ``verify`` calls the
    recording stale, and a new ``record`` makes it current."""
    cfg = planar2_config(tmp_path, count=20, chunk=2)
    out = tmp_path / "run"
    _map(cfg, out, DCMAP_FAULT="map.write-part@4:fail")
    assert len(list((out / "capability").glob("part-*.parquet"))) == 3
    r = run_cli(["record", "planar2", "--out", out, "--allow-partial", "-q"])
    assert r.returncode == 0 and "not complete: 3 of 10 parts" in r.stderr, r.stderr
    _map(cfg, out)
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    r = run_cli(["verify", "planar2", "--out", out])
    assert r.returncode == 1 and f"{out / 'planar2.rrd'}: stale derived output" in r.stderr, r.stderr
    assert run_cli(["record", "planar2", "--out", out, "-q"]).returncode == 0
    r = run_cli(["verify", "planar2", "--out", out])
    assert r.returncode == 0 and "derived outputs current" in r.stdout, r.stdout + r.stderr


# --- files read outside the run ------------------------------------------------------------------


def test_query_cannot_read_parquet_the_parts_of_another_partial_run(tmp_path):
    mine, other = tmp_path / "mine", tmp_path / "other"
    for k, out in enumerate((mine, other)):
        run_map(planar2_config(tmp_path, count=6, chunk=3, name=f"{k}.toml"), out=out,
                options=MapOptions(scheduler="sync", progress=False))  # fmt: skip
    doc = json.loads((other / "manifest.json").read_text())
    doc["status"] = "interrupted"
    (other / "manifest.json").write_text(json.dumps(doc))
    assert "not complete" in one_line_refusal(run_cli(["query", other, "SELECT COUNT(*) FROM capability"]))
    sql = f"SELECT config_id, acc_lin_max FROM read_parquet('{other}/capability/*.parquet')"
    r = run_cli(["query", mine, sql, "--format", "json"])
    assert "reads only this run's tables" in one_line_refusal(r) and r.stdout == ""


# --- check keeps the angle of a joint with stops wider than a turn --------------------------------


@pytest.mark.parametrize("q4", [2.0, -1.2])
def test_check_keeps_puma_q4_inside_stops_wider_than_a_turn(tmp_path, q4):
    t = np.linspace(0.0, 4.0, 21)
    q = np.tile([0.0, -0.7, 2.3, q4, 0.7, 0.0], (21, 1))
    q[:, 0] = 0.05 * np.sin(t)  # a slow motion of joint 1: feasible for the PUMA's motors
    traj = tmp_path / "ok.csv"
    pl.DataFrame({"t": t} | {f"q{j + 1}": q[:, j] for j in range(6)}).write_csv(traj)
    out = tmp_path / "results"
    r = run_cli(["check", "puma560", traj, "--out", out, "--no-figure", "--no-recording", "-q"])
    assert r.returncode == 0, r.stderr  # q4 = -1.2 was refused; +2.0 was analysed as -4.283
    for part in sorted((out / "check").glob("part-*.parquet")):
        assert pl.read_parquet(part)["q4"].to_list() == [q4] * 21


# --- compare like with like ----------------------------------------------------------------------


def test_compare_refuses_a_six_joint_config_named_planar3_against_planar3(tmp_path):
    six = small_config(tmp_path, "puma560", name="six.toml", robot={"name": "planar3"})
    three = small_config(tmp_path, "planar3", grid={"count": 24}, run={"chunk": 12})
    _map(six, tmp_path / "six")
    _map(three, tmp_path / "three")
    line = one_line_refusal(run_cli(["compare", tmp_path / "three", tmp_path / "six", "--no-figures"]))
    assert "another robot model: joints (joint1:JointModelRY joint2:JointModelRY joint3:JointModelRY vs" in line
    assert not (tmp_path / "three" / "compare").exists()

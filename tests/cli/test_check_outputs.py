"""`check`: only joints continuous in the URDF are unwrapped (a joint with stops keeps its q), its
outputs follow the derived-output protocol (nothing foreign deleted or overwritten, a killed run
leaves no summary that disagrees with its parts), stated input ranges, and `--out` through the
one input gate."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline.api import check_trajectory, load_config
from pipeline.errors import InputError
from tests.helpers import ROOT, run_cli


def write_traj(path: Path, q: np.ndarray, t: np.ndarray | None = None, extra: dict | None = None) -> Path:
    t = np.linspace(0.0, 1.0, len(q)) if t is None else t
    cols = {"t": t} | {f"q{j + 1}": q[:, j] for j in range(q.shape[1])} | (extra or {})
    pl.DataFrame(cols).write_csv(path)
    return path


@pytest.fixture
def traj(tmp_path) -> Path:
    t = np.linspace(0.0, 1.0, 21)
    q = np.column_stack([0.3 * np.sin(2 * t), 0.5 + 0.2 * t])
    return write_traj(tmp_path / "ok.csv", q, t)


def planar2_continuous(tmp: Path) -> Path:
    """configs/planar2.toml on a copy of its URDF whose joint1 is continuous (no stops)."""
    urdf = (ROOT / "configs" / "urdf" / "planar2.urdf").read_text()
    head, rest = urdf.split('<joint name="joint1" type="revolute">', 1)
    rest = rest.replace('<limit lower="-3.141592653589793" upper="3.141592653589793"', "<limit", 1)
    (tmp / "p2c.urdf").write_text(head + '<joint name="joint1" type="continuous">' + rest)
    text = (ROOT / "configs" / "planar2.toml").read_text().replace('"urdf/planar2.urdf"', f'"{tmp / "p2c.urdf"}"')
    (tmp / "p2c.toml").write_text(text.replace('name = "planar2"', 'name = "planar2c"'))
    return tmp / "p2c.toml"


# --- joints with stops keep their q; only continuous joints are unwrapped ------------------------


def test_a_puma_joint_with_stops_wider_than_a_turn_keeps_its_angle():
    cfg = load_config("puma560")
    t = np.linspace(0, 1, 11)
    q = np.tile([0.0, -0.7, 2.3, 2.0, 0.7, 0.0], (11, 1))
    q[:, 5] = np.linspace(-1.2, 4.0, 11)  # joint 6 sweeps 5.2 rad, inside its stops ±4.64
    res = check_trajectory(cfg.robot, t, q, actuators=[cfg.actuator_sets[0]])
    assert np.array_equal(res.samples.q, q)  # q4 = +2.0 stays +2.0 (was analysed as -4.283)


def test_a_puma_angle_beyond_its_stops_is_refused_not_wrapped():
    cfg = load_config("puma560")
    q = np.tile([0.0, -0.7, 2.3, 5.0, 0.7, 0.0], (6, 1))  # 5.0 > 4.64: outside joint 4's stops
    with pytest.raises(InputError, match="outside the joint limits") as e:
        check_trajectory(cfg.robot, np.linspace(0, 1, 6), q, actuators=[cfg.actuator_sets[0]])
    assert e.value.key == "q4"


def test_a_continuous_joint_through_pi_is_unwrapped_and_not_limit_tested(tmp_path):
    cfg = load_config(planar2_continuous(tmp_path))
    assert cfg.robot.continuous.tolist() == [True, False]
    t = np.linspace(0, 1, 11)
    q = np.column_stack([np.linspace(3.0, 3.3, 11), np.full(11, 0.4)])
    wrapped = q.copy()
    wrapped[:, 0] = np.angle(np.exp(1j * q[:, 0]))  # as an encoder gives it: jumps to -π
    for given in (q, wrapped):
        res = check_trajectory(cfg.robot, t, given, actuators=[cfg.actuator_sets[0]])
        assert np.allclose(res.samples.q, q, atol=1e-12)
        assert np.allclose(res.samples.qd[:, 0], 0.3, atol=1e-9)  # 0.3 rad over 1 s, no jump of 2π


def test_planar2_stops_at_pi_still_refuse_3_15(tmp_path):
    """planar2's URDF gives joint1 stops at ±π (revolute): a joint with stops keeps its q and is
    tested against them; the same motion on a continuous joint passes (test above)."""
    cfg = load_config("planar2")
    q = np.column_stack([np.linspace(3.0, 3.3, 11), np.full(11, 0.4)])
    with pytest.raises(InputError, match="outside the joint limits"):
        check_trajectory(cfg.robot, np.linspace(0, 1, 11), q, actuators=[cfg.actuator_sets[0]])


# --- stated ranges and malformed files: one line ------------------------------------------------


def one_line(code: int, err: str) -> str:
    assert code == 2, err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_an_absurd_acceleration_is_one_line_not_an_infinite_time_scale(tmp_path, capsys):
    q = np.column_stack([np.linspace(0, 0.1, 8), np.full(8, 0.4)])
    p = write_traj(tmp_path / "qdd.csv", q, extra={"qd1": [0.0] * 8, "qd2": [0.0] * 8, "qdd1": [1e308] * 8,
                                                   "qdd2": [0.0] * 8})  # fmt: skip
    err = one_line(*run_cli(["check", "planar2", p, "--out", tmp_path / "o", "--json"], capsys)[::2])
    assert "qdd1" in err and "1e+06" in err
    assert not (tmp_path / "o").exists()


def test_a_time_step_of_1e300_is_one_line(tmp_path, capsys):
    q = np.column_stack([np.linspace(0, 0.1, 5), np.full(5, 0.4)])
    p = write_traj(tmp_path / "dt.csv", q, t=np.array([0.0, 1.0, 2.0, 3.0, 1e300]))
    err = one_line(*run_cli(["check", "planar2", p, "--out", tmp_path / "o"], capsys)[::2])
    assert ": t:" in err


def test_a_duplicate_q1_column_is_refused(tmp_path, capsys):
    p = tmp_path / "dup.csv"
    p.write_text("t,q1,q2,q1\n" + "".join(f"{k * 0.1},0.1,0.2,0.9\n" for k in range(6)))
    err = one_line(*run_cli(["check", "planar2", p, "--out", tmp_path / "o"], capsys)[::2])
    assert ": q1: " in err and "more than once" in err


@pytest.mark.parametrize("command", ["check", "retime"])
@pytest.mark.parametrize("bad", ["s3://caps/chk", " s3://b/p", "s:bucket/p", "a:b/c", "ftp://h/p"])
def test_check_out_goes_through_the_input_gate(traj, tmp_path, bad, command, capsys, monkeypatch):
    """``check`` and ``retime`` write a local folder: an object-store URL, a stray space or an
    unknown scheme is one line, and nothing is created (``retime --out s3://caps/r`` wrote
    ``./s3:/caps/r``: its option was a bare Path)."""
    monkeypatch.chdir(tmp_path)
    line = one_line(*run_cli([command, "planar2", traj, "--out", bad], capsys)[::2])
    assert "--out" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.csv"]  # no ./s3:/caps/chk, no ./s:bucket


# --- the derived-output protocol ----------------------------------------------------------------


def test_check_never_deletes_a_foreign_part_in_its_folder(traj, tmp_path, capsys):
    out = tmp_path / "results"
    (out / "check").mkdir(parents=True)
    foreign = out / "check" / "part-my-experiment-2024.parquet"
    pl.DataFrame({"x": [1.0]}).write_parquet(foreign)  # plain Polars: no dcmap metadata
    before = foreign.read_bytes()
    err = one_line(*run_cli(["check", "planar2", traj, "--out", out], capsys)[::2])
    assert "part-my-experiment-2024.parquet is not dcmap's" in err
    assert foreign.read_bytes() == before and sorted(p.name for p in (out / "check").iterdir()) == [foreign.name]


@pytest.mark.parametrize("name", ["check.png", "check/summary.json", "check.rrd"])
def test_check_never_overwrites_a_users_file(traj, tmp_path, name, capsys):
    out = tmp_path / "results"
    mine = out / name
    mine.parent.mkdir(parents=True, exist_ok=True)
    mine.write_bytes(b"the user's own file")
    one_line(*run_cli(["check", "planar2", traj, "--out", out], capsys)[::2])
    assert mine.read_bytes() == b"the user's own file"


def test_check_replaces_its_own_output_and_lists_it_in_its_manifest(traj, tmp_path, capsys):
    out = tmp_path / "results"
    for _ in range(2):  # the second run replaces the first's files: they are listed in its manifest
        code, _, err = run_cli(["check", "planar2", traj, "--out", out, "--no-recording"], capsys)
        assert code in (0, 1), err
    man = json.loads((out / "check" / "provenance.json").read_text())
    assert sorted(man["files"]) == ["check.png", "check.svg", "check/part-original-000000.parquet",
                                    "check/summary.json"]  # fmt: skip
    assert man["command"] == "check" and man["settings"]["payload"] == 0


def test_a_killed_check_leaves_no_summary_that_disagrees_with_its_parts(proc_cli, traj, tmp_path):
    out = tmp_path / "results"
    r = proc_cli("check", "planar2", traj, "--out", out, "--no-figure", "--no-recording")
    assert r.returncode in (0, 1), r.stderr
    r = proc_cli("check", "planar2", traj, "--out", out, "--payload", "5", "--no-figure", "--no-recording",
            env={"DCMAP_FAULT": "check.after-parts:kill"})  # fmt: skip
    assert r.returncode == -signal.SIGKILL, r.stderr
    part = out / "check" / "part-original-000000.parquet"
    assert pq.read_schema(part).metadata[b"dcmap.payload_kg"] == b"5"  # the new parts
    assert not (out / "check" / "summary.json").exists()  # the old summary (payload 0) is gone
    assert not (out / "check" / "provenance.json").exists()  # the output is absent, not mixed
    r = proc_cli("check", "planar2", traj, "--out", out, "--payload", "5", "--no-figure", "--no-recording")
    assert r.returncode in (0, 1), r.stderr
    assert json.loads((out / "check" / "summary.json").read_text())["payload"] == 5
    assert not any(n.startswith(".") for n in os.listdir(out))  # no lock or temp file left


@pytest.mark.parametrize(
    "args, key",
    [
        (["--payload", "1e308"], "payload"),
        (["--payload", "-1"], "payload"),
        (["--start-velocity", "1e308,0"], "start_velocity"),
        (["--end-velocity", "0.1"], "--end-velocity"),  # one number for two joints: parsed against the arm
    ],  # fmt: skip
)
def test_absurd_check_options_are_one_line(traj, tmp_path, args, key, capsys):
    err = one_line(*run_cli(["check", "planar2", traj, "--out", tmp_path / "o", *args], capsys)[::2])
    assert f"{key}: " in err and not (tmp_path / "o").exists()

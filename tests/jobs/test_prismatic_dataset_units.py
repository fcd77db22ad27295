"""A prismatic joint's columns are in metres in every dataset (issue 34): the Parquet field metadata
of ``q{i}``, ``qd{i}``, ``qdd{i}`` of ``check/`` and ``retime/`` and of ``q{i}`` of ``taskspace/``
gives m, m/s, m/s² for the slide joint of a planar arm (rad, rad/s, rad/s² for its hinges), read
back from the files ``dcmap`` wrote; the selection's comparison table and UNITS give the slide's
motor in N (and m/s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq

from pipeline.model.config import load_config
from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, slide_urdf

REVOLUTE = {"": "rad", "d": "rad/s", "dd": "rad/s^2"}
PRISMATIC = {"": "m", "d": "m/s", "dd": "m/s^2"}


def _slide_config(tmp: Path) -> Path:
    code, _, err = run_cli(init_argv(tmp, slide_urdf()))
    assert code == 0, err
    return tmp / "arm.toml"


def _trajectory(tmp: Path) -> Path:
    """A slow 2 s move near upright: hinges over 0.3 rad, the slide from 0.05 to 0.25 m."""
    t = np.linspace(0.0, 2.0, 41)
    s = 0.5 - 0.5 * np.cos(np.pi * t / 2.0)
    q = np.stack([0.3 * s - 1.5, 0.05 + 0.2 * s, -0.3 * s + 0.1], axis=1)  # near upright: gravity held
    p = tmp / "move.csv"
    pl.DataFrame({"t": t, **{f"q{j + 1}": q[:, j] for j in range(3)}}).write_csv(p)
    return p


def _units(part: Path, names: list[str]) -> dict[str, str]:
    schema = pq.read_schema(part)
    return {n: schema.field(n).metadata[b"unit"].decode() for n in names}


def _expected(kinds: dict[str, dict[str, str]]) -> dict[str, str]:
    """{q1: rad, qd1: rad/s, ..., q2: m, ...} for the derivative suffixes of ``kinds[joint]``."""
    out = {}
    for j, units in kinds.items():
        for d, u in units.items():
            out[f"q{d}{j}"] = u
    return out


def test_check_and_retime_columns_carry_metres(tmp_path):
    cfg = _slide_config(tmp_path)
    traj = _trajectory(tmp_path)
    want = _expected({"1": REVOLUTE, "2": PRISMATIC, "3": REVOLUTE})
    code, _, err = run_cli(["check", cfg, traj, "--out", tmp_path / "chk", "-q"])
    assert code in (0, 1), err
    part = sorted((tmp_path / "chk" / "check").glob("*.parquet"))[0]
    assert _units(part, list(want)) == want
    code, _, err = run_cli(["retime", cfg, traj, "--out", tmp_path / "rt", "--samples", "60", "-q"])
    assert code == 0, err
    part = sorted((tmp_path / "rt" / "retime").glob("part-*.parquet"))[0]
    assert _units(part, list(want)) == want
    q2 = pq.read_table(part, columns=["q2"]).column("q2").to_numpy()
    assert q2.min() >= 0.05 - 1e-9 and q2.max() <= 0.25 + 1e-9  # the path's slide positions, in metres


def test_taskspace_q_of_the_slide_is_in_metres(tmp_path):
    from pipeline.datasets.schema import taskspace_columns
    from pipeline.datasets.taskspace import taskspace_table
    from pipeline.dce.ik import Solutions

    cols = {c.name: c.unit for c in taskspace_columns(3, True, (False, True, False)) if c.name in ("q1", "q2", "q3")}
    assert cols == {"q1": "rad", "q2": "m", "q3": "rad"}
    rob = load_config(str(_slide_config(tmp_path))).robot
    assert rob.prismatic == (False, True, False)
    k = 2
    sol = Solutions(
        target=np.arange(k),
        branch=np.zeros(k, dtype=int),
        q=np.array([[0.1, 0.2, 0.3], [0.0, 0.1, 0.0]]),
        pos_err=np.zeros(k),
        rot_err=np.zeros(k),
    )
    tab = taskspace_table(
        pose_id=np.arange(k),
        voxel_id=np.arange(k),
        orientation_id=np.zeros(k, dtype=int),
        position=np.zeros((k, 3)),
        quat=None,
        sol=sol,
        config_id=np.arange(k),
        metadata={},
        prismatic=rob.prismatic,
    )
    assert {n: tab.schema.field(n).metadata[b"unit"].decode() for n in ("q1", "q2", "q3")} == cols


def test_selection_table_and_units_name_newtons(tmp_path):
    from pipeline.api import comparison_markdown
    from pipeline.selection import UNITS

    rob = load_config(str(_slide_config(tmp_path))).robot
    table = comparison_markdown(rob.actuators, None, None, units=[u for u, _ in rob.motor_units])
    lines = table.splitlines()
    assert lines[0] == "| Joint | Unit | Original |"
    assert lines[2:] == ["| 1 | N*m | 40 |", "| 2 | N | 100 |", "| 3 | N*m | 40 |"]
    assert "Unit" not in comparison_markdown(rob.actuators, None, None)  # no units given: as before
    assert "N for the motor of a prismatic joint" in UNITS["peak_torque"]
    assert "m/s for the motor of a prismatic joint" in UNITS["max_speed"]
    assert "m for a prismatic joint" in UNITS["q"]


def test_taskspace_map_of_the_slide_arm_writes_metres(tmp_path):
    import tomli_w
    import tomllib

    cfg = _slide_config(tmp_path)
    raw = tomllib.loads(cfg.read_text())
    raw["grid"] = {
        "kind": "task",
        "box": {"x": [1.0, 1.2], "y": [0.0, 0.0], "z": [-0.2, 0.2], "step": 0.2},  # tip 1.05 + slide (m) at q = 0
        "orientations": [[0.0, 0.0, 0.0, 1.0]],
    }
    raw.pop("levels", None)
    raw["points"] = [p for p in raw.get("points", []) if "vel_lin" not in p]
    task = tmp_path / "task.toml"
    task.write_bytes(tomli_w.dumps(raw).encode())
    out = tmp_path / "ot"
    code, _, err = run_cli(["map", task, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    part = sorted((out / "taskspace").glob("*.parquet"))[0]
    assert _units(part, ["q1", "q2", "q3"]) == {"q1": "rad", "q2": "m", "q3": "rad"}
    tab = pl.from_arrow(pq.read_table(part, columns=["q2", "branch"]))
    assert isinstance(tab, pl.DataFrame)
    q2 = tab.filter(pl.col("branch").is_not_null())["q2"].to_numpy()
    assert len(q2) and q2.min() >= -1e-9 and q2.max() <= 0.3 + 1e-9  # within the slide's limits, in metres
    code, _, err = run_cli(["verify", task, "--out", out])
    assert code == 0, err

"""``dcmap check``: the example trajectories, the summary and --json, exit codes 0/1/2, the check/
Parquet with units, the figure and the Rerun recording (read back)."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline import jsonio
from pipeline.model.config import load_config
from pipeline.viz.recording import read_recording
from tests.helpers import ROOT, run_cli

TRAJ = ROOT / "configs" / "trajectories"


def minimum_jerk(q0, q1, T: float, N: int):
    """The recipe of configs/trajectories/README.md: t, q, q̇, q̈ of a quintic rest-to-rest move."""
    q0, q1 = np.asarray(q0, dtype=float), np.asarray(q1, dtype=float)
    t = np.linspace(0, T, N)
    u = t / T
    s = 10 * u**3 - 15 * u**4 + 6 * u**5
    ds = (30 * u**2 - 60 * u**3 + 30 * u**4) / T
    dds = (60 * u - 180 * u**2 + 120 * u**3) / T**2
    d = q1 - q0
    return t, q0 + d * s[:, None], d * ds[:, None], d * dds[:, None]


def test_example_files_follow_their_recipe():
    t, q, _, _ = minimum_jerk(np.deg2rad([0, -45, 135, 0, 45, 0]), np.deg2rad([90, -10, 60, 0, -30, 90]), 3.0, 151)
    df = pl.read_csv(TRAJ / "puma560_pick.csv")
    assert df.columns == ["t", *[f"q{i}" for i in range(1, 7)]]
    assert np.allclose(df["t"].to_numpy(), t, atol=1e-11)
    assert np.allclose(df.select(df.columns[1:]).to_numpy(), q, atol=1e-11)
    q0 = [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
    t, q, qd, qdd = minimum_jerk(q0, [1.2, 0.3, -0.5, -1.2, 0.6, 2.2, -0.4], 2.5, 251)
    df = pl.read_csv(TRAJ / "panda_reach.csv")
    for prefix, x in (("q", q), ("qd", qd), ("qdd", qdd)):
        assert np.allclose(df.select([f"{prefix}{i}" for i in range(1, 8)]).to_numpy(), x, atol=1e-10)


def test_examples_ship_as_package_data():
    text = (ROOT / "pyproject.toml").read_text()
    assert '"pipeline._data.configs.trajectories" = ["*.csv", "*.md"]' in text
    assert '"pipeline._data.configs.trajectories"' in text.split("[tool.setuptools.package-dir]")[0]


@pytest.fixture(scope="module")
def puma_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("check") / "puma"
    from pipeline.cli import main

    code = 0
    try:
        main(["check", "puma560", str(TRAJ / "puma560_pick.csv"), "--out", str(out), "--json"])
    except SystemExit as e:
        code = e.code
    return out, code


def test_puma_example_is_feasible_with_both_sets_and_writes_everything(puma_run, capsys):
    out, code = puma_run
    assert code in (0, None)
    summary = json.loads((out / "check" / "summary.json").read_text())
    assert summary["feasible"] is True and summary["derived"] == ["qd", "qdd"]
    assert [s["actuator_set"] for s in summary["sets"]] == ["original", "redesign_j3_half"]
    for s in summary["sets"]:
        assert s["feasible"] is True and s["time_scale_min"] == 0.0 and 1 < s["time_scale_max"] < 10
    for f in ("check.png", "check.svg", "check.rrd"):
        assert (out / f).stat().st_size > 0
    parts = sorted((out / "check").glob("part-*.parquet"))
    assert len(parts) == 2
    schema = pq.read_schema(parts[0])
    assert schema.field("torque1").metadata[b"unit"] == b"N*m"
    assert schema.field("t").metadata[b"unit"] == b"s"
    assert schema.field("qdd3").metadata[b"unit"] == b"rad/s^2"
    assert schema.metadata[b"dcmap.dataset"] == b"check"
    df = pl.read_parquet(parts[0])
    assert df.height == 151 and df["feasible"].all()
    assert df["usage_max"].max() == pytest.approx(summary["sets"][0]["worst"]["usage"])


def test_recording_has_the_arm_the_margins_and_the_limiting_joint(puma_run):
    out, _ = puma_run
    r = read_recording(out / "check.rrd")
    df = pl.read_parquet(sorted((out / "check").glob("part-original-*.parquet"))[0])
    for j in range(1, 7):
        assert f"/robot/joints/joint{j}" in r
        timed = [b for b in r[f"/margins/original/joint{j}"] if "t" in b.schema.names]
        assert sum(b.num_rows for b in timed) == 151
        t = np.concatenate([b.column("t").cast("int64").to_numpy() for b in timed]) * 1e-9  # duration, ns
        vals = np.array([x[0] for b in timed for x in b.column("Scalars:scalars").to_pylist()])
        assert np.allclose(t, df["t"].to_numpy(), atol=1e-9)
        assert np.allclose(vals, np.maximum(1 - df[f"usage{j}"].to_numpy(), -1.0))
    lim = r["/robot/limiting/original"]
    labels = [x for b in lim if "Points3D:labels" in b.schema.names for x in b.column("Points3D:labels").to_pylist()]
    assert len(labels) == 151
    want = df["limiting_joint"].to_list()
    assert [int(lab[0].rsplit(" ", 1)[1]) for lab in labels] == want


def test_summary_text_and_exit_one_when_a_set_fails(tmp_path, capsys):
    """The PUMA example run 1.6 times faster: beyond its time-scale margin (≈ 1.43), exit 1."""
    df = pl.read_csv(TRAJ / "puma560_pick.csv").with_columns(pl.col("t") / 1.6)
    path = tmp_path / "fast.parquet"
    df.write_parquet(path)
    argv = ["check", "puma560", path, "--out", tmp_path / "o"]
    code, out, err = run_cli([*argv, "--no-figure", "--no-recording"], capsys)
    assert code == 1, err
    lines = out.splitlines()
    assert lines[0].startswith("puma560: 151 samples over 1.875 s")
    assert "original: NOT feasible at" in lines[1] and "largest feasible time scale below 1: s = 0.89" in lines[1]
    code, out, _ = run_cli([*argv, "--json", "--actuators", "original"], capsys)
    d = json.loads(out)
    assert code == 1 and d["sets"][0]["feasible"] is False
    assert d["sets"][0]["time_scale_max"] == pytest.approx(1.431 / 1.6, rel=1e-3)
    assert d["sets"][0]["time_scale_min"] is None


def test_panda_example_uses_the_given_derivatives(tmp_path, capsys):
    code, out, err = run_cli(
        ["check", "panda", TRAJ / "panda_reach.csv", "--out", tmp_path, "--json", "--no-recording"], capsys
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["derived"] == [] and d["sets"][0]["feasible"] is True
    df = pl.read_parquet(next((tmp_path / "check").glob("part-*.parquet")))
    t, _, qd, _ = minimum_jerk(
        [0, -0.785, 0, -2.356, 0, 1.571, 0.785], [1.2, 0.3, -0.5, -1.2, 0.6, 2.2, -0.4], 2.5, 251
    )
    assert np.allclose(df.select([f"qd{i}" for i in range(1, 8)]).to_numpy(), qd, atol=1e-10)


def test_payload_option_matches_the_api(tmp_path, capsys):
    import pipeline as dc

    code, out, _ = run_cli(
        ["check", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path, "--json", "--payload", "1.5",
         "--actuators", "original", "--no-figure", "--no-recording"],
        capsys,
    )  # fmt: skip
    d = json.loads(out)
    cfg = load_config("puma560")
    df = pl.read_csv(TRAJ / "puma560_pick.csv")
    res = dc.check_trajectory(
        cfg.robot, df["t"].to_numpy(), df.select(df.columns[1:]).to_numpy(), actuators=cfg.actuator_set("original"),
        payload=1.5,
    )  # fmt: skip
    assert d["payload"] == 1.5
    assert d["sets"][0]["worst"]["usage"] == pytest.approx(float(res.sets[0].usage.max()), rel=1e-12)
    assert code == (0 if res.feasible else 1)


def _set(column: str, row: int, value):
    """Replace one cell of a column."""
    return lambda df: df.with_columns(
        pl.when(pl.int_range(pl.len()) == row).then(value).otherwise(pl.col(column)).alias(column)
    )


def _write(tmp_path, df: pl.DataFrame, name: str = "bad.csv"):
    p = tmp_path / name
    df.write_csv(p)
    return p


@pytest.mark.parametrize(
    "edit, key, words",
    [
        (lambda df: df.drop("q4"), "q4", "missing column"),
        (lambda df: df.drop("t"), "t", "missing column"),
        (_set("t", 9, 0.0), "t", "strictly increasing: sample 9"),
        (_set("q2", 5, None), "q2", "sample 5"),
        (_set("q3", 7, 4.0), "q3", "sample 7 (t = 0.14 s)"),
        (lambda df: df.head(3), "t", "at least 4 samples"),
        (lambda df: df.with_columns(qd1=0.0), "qd2", "missing column"),
    ],
)  # fmt: skip
def test_bad_input_is_one_error_line_exit_2_and_nothing_written(tmp_path, capsys, edit, key, words):
    df = edit(pl.read_csv(TRAJ / "puma560_pick.csv"))
    p = _write(tmp_path, df)
    out = tmp_path / "out"
    code, stdout, err = run_cli(["check", "puma560", p, "--out", out], capsys)
    assert code == 2 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: {key}: ") and words in lines[0], err
    assert not out.exists()


def test_nan_in_a_file_is_refused(tmp_path, capsys):
    text = (TRAJ / "puma560_pick.csv").read_text().splitlines()
    row = text[4].split(",")
    row[2] = "NaN"
    text[4] = ",".join(row)
    p = tmp_path / "nan.csv"
    p.write_text("\n".join(text) + "\n")
    code, _, err = run_cli(["check", "puma560", p, "--out", tmp_path / "o"], capsys)
    assert code == 2 and err.startswith(f"error: {p}: q2: sample 3: expected a finite number")


def test_readme_example_output_is_what_check_prints(tmp_path, capsys):
    """The summary lines of the README's "Check a trajectory" example are the command's own."""
    page = (ROOT / "docs" / "check.md").read_text()
    text = page.split("# Check a trajectory", 1)[1].split("```text", 1)[1].split("```")[0]
    runs = [r for r in text.split("$ python -m pipeline ")[1:]]
    assert len(runs) == 2
    for k, run in enumerate(runs):
        lines = run.strip().splitlines()
        argv = lines[0].split()
        code, out, _ = run_cli([*argv, "--out", tmp_path / str(k), "--no-recording"], capsys)
        got = out.splitlines()
        want = [ln for ln in lines[1:] if not ln.startswith(("wrote", "$", "1"))]
        assert got[: len(want)] == want
        assert code == (0 if k == 0 else 1)


def test_summary_lines_report_the_thermal_check():
    import pipeline as dc
    from pipeline.cli.check import summary_lines
    from pipeline.model.actuators import Actuator, ActuatorSet

    cfg = load_config("puma560")
    acts = cfg.actuator_set("original")
    rated = ActuatorSet(
        "rated",
        tuple(
            Actuator(a.name, a.peak_torque, a.max_speed, a.rotor_inertia, continuous_torque=c)
            for a, c in zip(acts.actuators, [0.5, 0.3, 0.5, None, None, None])
        ),
    )
    df = pl.read_csv(TRAJ / "puma560_pick.csv")
    res = dc.check_trajectory(cfg.robot, df["t"].to_numpy(), df.select(df.columns[1:]).to_numpy(), actuators=rated)
    s = res.summary()["sets"][0]
    rms2 = float(res.sets[0].rms[1])
    assert s["thermal"]["ok"] is (rms2 <= 0.3) and s["thermal"]["limiting_joint"] == 2
    line = summary_lines(res.summary())[1]
    assert f"thermal {'ok' if rms2 <= 0.3 else 'OVER'} (RMS {rms2 / 0.3:.0%} of continuous, joint 2)" in line
    thermal = json.loads(jsonio.dumps(res.summary()))["sets"][0]["thermal"]
    assert thermal["continuous"] == [0.5, 0.3, 0.5, None, None, None]  # NaN: not given -> null

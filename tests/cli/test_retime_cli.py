"""``dcmap retime``: the files it writes (read back), ``check`` on its retimed.csv, exit codes and
one-line errors for bad input, nothing written then."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline.datasets.schema import retime_columns
from tests.dce.retime_paths import curved
from tests.helpers import ROOT, run_cli

TRAJ = ROOT / "configs" / "trajectories"


def run(argv: list, capsys) -> tuple[int, str, str]:
    """``dcmap ARGV`` in-process (:func:`tests.helpers.run_cli`): (exit code, stdout, stderr)."""
    return tuple(run_cli(argv))  # type: ignore[return-value]


def write_csv(path, t, q, **extra) -> None:
    cols = {"t": t, **{f"q{j + 1}": q[:, j] for j in range(q.shape[1])}, **extra}
    pl.DataFrame(cols).write_csv(path)


@pytest.fixture(scope="module")
def ur5_run(tmp_path_factory):
    import pipeline as dc

    tmp = tmp_path_factory.mktemp("retime")
    rob = dc.load_config("ur5").robot
    t, q = curved(rob, seed=4)
    src = tmp / "move.csv"
    write_csv(src, t, q)
    out = tmp / "out"
    from pipeline.cli import main

    main(["retime", "ur5", str(src), "--out", str(out), "--samples", "300", "-q"])
    return src, out


def test_outputs_are_written_and_read_back(ur5_run):
    src, out = ur5_run
    summary = json.loads((out / "retime" / "summary.json").read_text())
    tab = pq.read_table(out / "retime" / "part-original-000000.parquet")
    want = retime_columns(6)
    assert tab.schema.names == [c.name for c in want]
    assert [tab.schema.field(c.name).metadata[b"unit"].decode() for c in want] == [c.unit for c in want]
    df = pl.from_arrow(tab)
    assert df.height == 300 == summary["stages"]
    assert summary["cycle_time"] == pytest.approx(df["t"][-1], rel=1e-12)
    assert summary["input_duration"] == pytest.approx(2.0)
    assert summary["cycle_time"] < summary["uniform_cycle_time"]
    # the cycle time is the integral of dt = ds / sd (trapezoids in 1/sd need sd > 0: interior)
    t, s, sd = df["t"].to_numpy(), df["s"].to_numpy(), df["sd"].to_numpy()
    assert np.all(np.diff(t) > 0) and sd[0] == 0 and sd[-1] == 0
    assert np.allclose(np.diff(t), 2 * np.diff(s) / (sd[:-1] + sd[1:]), rtol=1e-12)
    prov = json.loads((out / "retime" / "provenance.json").read_text())
    assert set(prov["files"]) == {"retime/part-original-000000.parquet", "retime/summary.json", "retimed.csv",
                                  "retime.png", "retime.svg"}  # fmt: skip
    assert prov["settings"]["stages"] == 300


def test_check_reads_retimed_csv_feasible_and_tight(ur5_run, capsys, tmp_path):
    _, out = ur5_run
    code, stdout, _ = run(["check", "ur5", out / "retimed.csv", "--json", "--no-figure", "--no-recording",
                           "--out", tmp_path / "ck"], capsys)  # fmt: skip
    s = json.loads(stdout)["sets"][0]
    assert code == 0 and s["feasible"]
    assert 0.99 <= s["worst"]["usage"] <= 1 + 1e-6
    assert 1.0 <= s["time_scale_max"] <= 1.01


def test_summary_line_and_json(capsys, tmp_path):
    code, stdout, _ = run(["retime", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path, "--samples", "200",
                           "--no-figure", "--json"], capsys)  # fmt: skip
    d = json.loads(stdout)
    assert code == 0
    assert d["input_duration"] == pytest.approx(3.0)
    assert d["uniform_cycle_time"] == pytest.approx(3.0 / d["uniform_time_scale"])
    assert d["speed_torque"] == "linear" and d["tangent_iterations"] >= 1
    assert d["limiting"][0]["kind"] == "torque"
    assert not (tmp_path / "retime.png").exists()


def test_acc_limit_option_binds(capsys, tmp_path):
    code, stdout, _ = run(["retime", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path, "--samples", "200",
                           "--no-figure", "--json", "--acc-limit", "1,1,1,1,1,1"], capsys)  # fmt: skip
    d = json.loads(stdout)
    df = pl.read_parquet(tmp_path / "retime" / "part-original-000000.parquet")
    qdd = df.select([f"qdd{j}" for j in range(1, 7)]).to_numpy()
    assert code == 0 and np.abs(qdd).max() <= 1.0 + 1e-9
    assert any(x["kind"] == "acceleration" for x in d["limiting"])


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda t, q: (t[::-1].copy(), q), "t must be strictly increasing"),
        (lambda t, q: (t, np.where(np.arange(len(t))[:, None] == 7, np.nan, q)), "q1"),
    ],
    ids=["non-monotonic t", "NaN"],
)
def test_bad_input_is_one_line_and_exit_2(edit, needle, capsys, tmp_path):
    import pipeline as dc

    t, q = edit(*curved(dc.load_config("ur5").robot))
    src = tmp_path / "bad.csv"
    write_csv(src, t, q)
    code, stdout, stderr = run(["retime", "ur5", src, "--out", tmp_path / "out"], capsys)
    assert code == 2
    assert len(stderr.strip().splitlines()) == 1 and needle in stderr and str(src) in stderr
    assert not (tmp_path / "out").exists()


def test_bad_samples_option_is_exit_2(capsys, tmp_path):
    code, _, stderr = run(["retime", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path / "o", "--samples", "2"],
                          capsys)  # fmt: skip
    assert code == 2 and "--samples" in stderr and not (tmp_path / "o").exists()


@pytest.mark.parametrize("mass", ["1e9", "-1", "nan"])
def test_a_payload_outside_its_range_is_exit_2(mass, capsys, tmp_path):
    """``retime --payload`` has check's range, [0, 1e5] kg (it took any mass >= 0)."""
    argv = ["retime", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path / "o", "--payload", mass]
    code, _, stderr = run(argv, capsys)
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and "--payload" in stderr and "100000 kg" in stderr
    assert not (tmp_path / "o").exists()


def test_static_overload_is_exit_1_naming_stage_and_joint(capsys, tmp_path):
    code, _, stderr = run(["retime", "puma560", TRAJ / "puma560_pick.csv", "--out", tmp_path / "o", "--payload", "80"],
                          capsys)  # fmt: skip
    assert code == 1
    line = stderr.strip()
    assert len(line.splitlines()) == 1 and "static overload" in line and "stage" in line and "motor" in line
    assert not (tmp_path / "o").exists()

"""``check`` names the binding constraint of the trajectory as given (issue 33): at s = 1, the
sample, joint, cause and usage of the limit it comes closest to or exceeds most, on the set's line
before anything about slower or faster runs.

The binding constraint is recomputed here by brute force (a loop over samples, joints and kinds)
from the torques and joint speeds the check wrote and limits read from the sources themselves: the
actuator catalogue CSV (peak torque, no-load speed) and the config's scale factors, the gear ratios
of the config, and the URDF's velocity limits (the Panda has them; the PUMA URDF gives none)."""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import polars as pl
import pytest
import tomllib

from tests.helpers import ROOT

TRAJ = ROOT / "configs" / "trajectories"


def check_cli(capsys: pytest.CaptureFixture[str], *argv: object) -> tuple[int, str]:
    from pipeline.cli import main

    capsys.readouterr()
    code = 0
    try:
        main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    return code, capsys.readouterr().out


def faster(src: Path, k: float, dst: Path) -> Path:
    """The trajectory run k times faster: t / k, and q̇ × k, q̈ × k² where the file gives them."""
    f = pl.read_csv(src)
    f = f.with_columns(pl.col("t") / k)
    f = f.with_columns([pl.col(c) * k for c in f.columns if c.startswith("qd") and not c.startswith("qdd")])
    f = f.with_columns([pl.col(c) * k * k for c in f.columns if c.startswith("qdd")])
    f.write_csv(dst)
    return dst


def limits(robot: str) -> tuple[list[float], list[float], list[float], list[float]]:
    """(gear ratios, peak torques per set "original" [N·m], no-load speeds [rad/s], URDF joint
    speed limits [rad/s], inf where none) from the config, its catalogue and its URDF."""
    cfg_path = ROOT / "configs" / f"{robot}.toml"
    cfg = tomllib.loads(cfg_path.read_text())["robot"]
    with open((cfg_path.parent / cfg["catalog"]).resolve(), newline="") as fh:
        rows = {r["name"]: r for r in csv.DictReader(fh)}
    peak = [float(rows[a]["peak_torque[N*m]"]) for a in cfg["actuators"]]
    speed = [float(rows[a]["max_speed[rad/s]"]) for a in cfg["actuators"]]
    from pipeline.model.robot import load_robot

    root = ET.parse(load_robot(robot).description.file).getroot()  # the file the robot is built from (erd: resolved)
    vmax = []
    for j in root.iter("joint"):
        lim = j.find("limit")
        if j.get("type") in ("revolute", "prismatic", "continuous") and lim is not None:
            v = float(lim.get("velocity", "0"))
            vmax.append(v if v > 0 else math.inf)
    gear = [float(g) for g in cfg.get("gear_ratios", [1.0] * len(peak))]
    return gear, peak, speed, vmax[: len(peak)]


def brute_binding(part: Path, gear: list[float], peak: list[float], speed: list[float], vmax: list[float]) -> dict:
    """The (kind, sample, joint, usage) of largest usage over every sample and joint, by loops."""
    f = pl.read_parquet(part)
    n = len(peak)
    best = ("", -1, -1, -1.0)
    for r in f.iter_rows(named=True):
        for j in range(n):
            w = abs(gear[j] * r[f"qd{j + 1}"])  # rotor speed of a diagonal transmission
            tau = abs(r[f"torque{j + 1}"])
            cands = [("motor speed", w / speed[j])]
            if w <= speed[j]:
                cap = max(peak[j] * (1 - w / speed[j]), 0.0)  # the linear speed–torque curve
                cands.append(("torque", tau / cap if cap > 0 else (0.0 if tau == 0 else math.inf)))
            if math.isfinite(vmax[j]):
                cands.append(("joint speed", abs(r[f"qd{j + 1}"]) / vmax[j]))
            for kind, u in cands:
                if u > best[3]:
                    best = (kind, r["sample"], j + 1, u)
    return {"kind": best[0], "sample": best[1], "joint": best[2], "usage": best[3]}


def test_an_infeasible_fast_pick_names_its_binding_constraint_first(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    traj = faster(TRAJ / "puma560_pick.csv", 3.0, tmp_path / "fast.csv")
    argv = ["check", "puma560", traj, "--payload", 1, "--actuators", "original", "--no-figure", "--no-recording"]
    code, text = check_cli(capsys, *argv, "--out", tmp_path / "o", "--json")
    assert code == 1
    s = json.loads(text)["sets"][0]
    want = brute_binding(tmp_path / "o" / "check" / "part-original-000000.parquet", *limits("puma560"))
    b = s["binding"]
    assert (b["kind"], b["sample"], b["joint"]) == (want["kind"], want["sample"], want["joint"])
    assert b["usage"] == pytest.approx(want["usage"], rel=1e-9) and b["violated"] is True
    # the cause at the given timing is not what limits the slower runs (what check used to print)
    lim = s["time_scale_limit"]
    assert (lim["joint"], lim["kind"]) != (b["joint"], b["kind"])
    code, text = check_cli(capsys, *argv, "--out", tmp_path / "p")
    line = text.splitlines()[1]
    head = f"original: NOT feasible at {s['infeasible_samples']} of 151 samples"
    assert line.startswith(head), line
    said = f"binding as given: joint {b['joint']} {b['kind']} at {b['usage']:.1%} of its "
    assert said in line and f"(sample {b['sample']}, t = " in line
    assert line.index(said) < line.index("largest feasible time scale below 1")
    if b["kind"] == "torque":
        assert "holding 1 kg" in line


def test_a_feasible_run_names_the_limit_it_comes_closest_to(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """The Panda reach 1.6x faster: its URDF joint speed limits count too."""
    traj = faster(TRAJ / "panda_reach.csv", 1.6, tmp_path / "reach.csv")
    argv = ["check", "panda", traj, "--no-figure", "--no-recording", "--out", tmp_path / "o", "--json"]
    _, text = check_cli(capsys, *argv)
    s = json.loads(text)["sets"][0]
    gear, peak, speed, vmax = limits("panda")
    assert any(math.isfinite(v) for v in vmax)
    want = brute_binding(tmp_path / "o" / "check" / f"part-{s['actuator_set']}-000000.parquet", gear, peak, speed, vmax)
    b = s["binding"]
    assert (b["kind"], b["sample"], b["joint"]) == (want["kind"], want["sample"], want["joint"])
    assert b["usage"] == pytest.approx(want["usage"], rel=1e-9)
    kinds = {c["kind"] for c in s["constraints"]}
    assert kinds == {"torque", "motor speed", "joint speed"}
    assert [c["usage"] for c in s["constraints"]] == sorted((c["usage"] for c in s["constraints"]), reverse=True)

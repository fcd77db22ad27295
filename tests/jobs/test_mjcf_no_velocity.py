"""MJCF has no speed limits (issue 34): ``init --mjcf`` without ``--max-speed`` is refused in one line
naming ``--no-velocity``; with ``--no-velocity`` it writes ``[run] velocity = false`` (the comment says
why), no speed level and no moving point, and the config maps without velocity terms (``dce_C_v`` and
``dce_C_w`` null, the manifest's ``velocity`` false) and verifies. The stand-in ``max_speed`` changes
no value: the same arm with every max_speed divided by 1000 maps to the same numbers."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import polars as pl
import tomllib

from pipeline.model.config import load_config
from tests.helpers import run_cli
from tests.helpers.mjcf import ARM3_MJCF as MODEL


def _init(tmp: Path, *extra: str) -> tuple[int, str, Path]:
    xml = tmp / "arm3.xml"
    xml.write_text(MODEL)
    to = tmp / "arm3.toml"
    code, _, err = run_cli(["init", "--mjcf", xml, "--frame", "tip", "--to", to, "--samples", "30", *extra])
    return code, err, to


def _floats(out: Path) -> pl.DataFrame:
    df = pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort("config_id")
    return df.select([c for c in df.columns if df[c].dtype in (pl.Float64, pl.Float32)])


def test_without_speeds_refused_in_one_line_naming_no_velocity(tmp_path):
    code, err, to = _init(tmp_path)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: --max-speed: "), err
    assert "no speed limits" in lines[0] and "--no-velocity" in lines[0]
    code, err, _ = _init(tmp_path, "--max-speed", "2", "--no-velocity")
    assert code == 2 and "not both" in err
    assert not to.exists() and not (tmp_path / "arm3.from-mjcf.urdf").exists()


def test_no_velocity_config_maps_without_velocity_terms(tmp_path):
    code, err, to = _init(tmp_path, "--no-velocity")
    assert code == 0, err
    assert "note: --no-velocity: no speed limits" in err
    text = to.read_text()
    raw = tomllib.loads(text)
    assert raw["run"]["velocity"] is False
    assert re.search(r"# The arm has no speed limits.*\n# the map runs without velocity terms", text)
    assert "levels" not in raw and all("vel_lin" not in p and "vel_ang" not in p for p in raw.get("points", []))
    cfg = load_config(str(to))
    assert cfg.velocity is False and not cfg.levels
    np.testing.assert_allclose(cfg.robot.actuators.peak_torque, [30.0, 30.0, 20.0])  # min(30, 20 * 1)
    out = tmp_path / "out"
    code, _, err = run_cli(["map", to, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    cap = pl.read_parquet(sorted((out / "capability").glob("part-*.parquet")))
    assert cap.height == 30 and cap["dce_C_v"].null_count() == 30 and cap["dce_C_w"].null_count() == 30
    assert json.loads((out / "manifest.json").read_text())["options"]["velocity"] is False
    code, stdout, err = run_cli(["verify", to, "--out", out])
    assert code == 0 and stdout.startswith("ok: "), err
    # the stand-in max_speed: a thousand times slower drives give the same numbers
    slow = tmp_path / "slow.toml"
    slow.write_text(re.sub(r"max_speed = ([0-9.e+]+)", lambda m: f"max_speed = {float(m[1]) / 1000!r}", text))
    assert "max_speed = 100.0" in slow.read_text()
    code, _, err = run_cli(["map", slow, "--out", tmp_path / "slow", "--scheduler", "sync", "-q"])
    assert code == 0, err
    a, b = _floats(out), _floats(tmp_path / "slow")
    assert a.columns == b.columns
    for c in a.columns:
        np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy(), err_msg=c)

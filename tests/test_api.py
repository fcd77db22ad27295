"""The Python API (pipeline.api via ``import pipeline``): objects in, objects out, the same rows as a map."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import polars as pl
import pytest

import pipeline as dc
from tests.helpers import ROOT, small_config
from tests.tolerance import assert_close, assert_frames_close


@pytest.fixture(scope="module")
def small_map(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("api")
    cfg = dc.load_config(small_config(tmp))
    return cfg, dc.run_map(cfg, tmp / "out", scheduler="sync")


def map_rows(result, set_name: str) -> pl.DataFrame:
    return result.open().capability.filter(pl.col("actuator_set") == set_name).sort("config_id").collect()


def regular(rows: pl.DataFrame) -> dict:
    """cond_j is compared off the singular rows (there it is round-off; ``singular`` itself is
    compared exactly)."""
    return {"cond_j": ~rows["singular"].to_numpy()}


def test_evaluate_with_the_config_equals_the_map_rows(small_map):
    cfg, result = small_map
    rows = map_rows(result, "original")
    q = rows.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    df = dc.evaluate(
        cfg.robot,
        q,
        cfg.actuator_set("original"),
        velocity=True,
        levels=cfg.levels,
        points=cfg.points,
        payload_capacity=cfg.payload_capacity,
    ).to_polars()
    assert cfg.payload_capacity is not None and "payload_max_hold" in df.columns
    assert df.columns == rows.columns
    assert df.schema == rows.schema
    assert_frames_close(df, rows, [c for c in df.columns if c != "config_id"], where=regular(rows))


def test_evaluate_sets_equals_the_map_rows_of_every_set(small_map):
    cfg, result = small_map
    names = [s.name for s in cfg.actuator_sets]
    rows = {s: map_rows(result, s) for s in names}
    q = rows[names[0]].select([f"q{i}" for i in range(1, 7)]).to_numpy()
    caps = dc.evaluate_sets(
        cfg.robot,
        q,
        [cfg.actuator_set(s) for s in names],
        velocity=True,
        levels=cfg.levels,
        points=cfg.points,
        payload_capacity=cfg.payload_capacity,
    )
    assert [c.actuators.name for c in caps] == names
    for s, cap in zip(names, caps):
        df = cap.to_polars()
        assert df.columns == rows[s].columns
        assert_frames_close(df, rows[s], [c for c in df.columns if c != "config_id"], where=regular(rows[s]))


def test_evaluate_with_defaults_equals_the_map_on_static_columns(small_map):
    cfg, result = small_map
    rows = map_rows(result, "original")
    q = rows.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    df = dc.evaluate(dc.load_robot("puma560"), q).to_polars()
    # Columns that depend on velocity, levels or points: the Coriolis bounds and every level/point column.
    tags = [lv.tag for lv in cfg.levels] + [f"point_{p.name}" for p in cfg.points] + ["payload_"]
    # The robot's own actuators are the set "default"; the config names the same motors "original".
    assert set(df["actuator_set"]) == {"default"}
    static = [
        c
        for c in df.columns
        if c not in ("config_id", "actuator_set") and not c.startswith("dce_C_") and not any(t in c for t in tags)
    ]
    assert len(static) > 30 and set(static) <= set(rows.columns)
    assert_frames_close(df, rows, static, where=regular(rows))
    # velocity=True by default, as dce.capability.evaluate and the map: the Coriolis terms are the map's
    assert df["dce_C_v"].null_count() == 0
    assert_frames_close(df, rows, ["dce_C_v", "dce_C_w"], where=regular(rows))
    rest = dc.evaluate(dc.load_robot("puma560"), q[:3], velocity=False).to_polars()
    assert rest["dce_C_v"].null_count() == len(rest)  # no velocity terms asked for


def test_to_arrow_carries_the_units(small_map):
    cfg, _ = small_map
    tab = dc.evaluate(cfg.robot, np.zeros(6)).to_arrow()
    unit = {f.name: f.metadata[b"unit"].decode() for f in tab.schema}
    assert unit["acc_lin_max"] == "m/s^2" and unit["acc_ang_max"] == "rad/s^2" and unit["q1"] == "rad"


def test_open_run_and_hypersurface(small_map):
    cfg, result = small_map
    run = dc.open_run(result.out)
    assert run.complete and run.stats is None
    n = run.capability.select(pl.len()).collect().item()
    assert n == result.summary.configurations * 2 == 48
    assert run.dcc.select(pl.len()).collect().item() > 0
    stats = dc.hypersurface(run, scheduler="sync")
    assert set(stats["actuator_set"]) == {"original", "redesign_j3_half"}
    assert dc.open_run(result.out).stats.select(pl.len()).collect().item() == len(stats)


def brute_force_scale(robot, q, actuators, point) -> float:
    """The largest α with which every direction of the static acceleration ``point`` (one of
    ‖v̇‖, ‖ω̇‖ nonzero) is within the torque box: E and g from RNEA (tests/independent.py),
    20 000 directions. An upper bound of the true scale, within ~1e-3 of it."""
    from tests.independent import fibonacci_sphere, torque_map

    E, g, _ = torque_map(robot, q, actuators)
    r = 3
    cols, size = (E[:, :r], point.acc_lin) if point.acc_lin else (E[:, r:], point.acc_ang)
    a = size * (fibonacci_sphere(20000) @ cols.T)  # (directions, n) torque per unit α
    ups = actuators.peak_torque
    with np.errstate(divide="ignore"):
        bound = np.where(a > 0, (ups - g) / a, np.where(a < 0, (-ups - g) / a, np.inf))
    return float(bound.min())


def test_select_returns_the_result(small_map):
    """The heuristic at the [selection] configuration (seed 001 §3): status, mode and the point
    scales before and after, the static ones against a brute force over directions in torque space."""
    cfg, _ = small_map
    res = dc.select(cfg, method="heuristic")
    assert isinstance(res, dc.SelectionResult)
    assert (res.status, res.mode) == ("ok", "single")
    assert len(res.alpha_after) == len(cfg.points) == 3
    assert np.all(res.alpha_after >= 1.0) and np.all(res.alpha_before[[0, 2]] < 1.0)  # p1, p3 were missed
    assert res.actuators.names != cfg.robot.actuators.names  # motors of the catalogue were chosen
    q = np.deg2rad([0, 0, 45, 0, 45, 0])
    for k in (0, 1):  # p1 (‖v̇‖ = 9.8 m/s²), p2 (‖ω̇‖ = 75 rad/s²): static
        for acts, got in ((cfg.robot.actuators, res.alpha_before[k]), (res.actuators, res.alpha_after[k])):
            ref = brute_force_scale(cfg.robot, q, acts, cfg.points[k])
            assert got <= ref * (1 + 1e-9) and ref <= got * (1 + 2e-3), (k, got, ref)
    # p3 (‖v‖ = 1 m/s): the same scale as evaluate of the chosen set at q
    cap = dc.evaluate(cfg.robot, q[None], res.actuators, velocity=True, points=cfg.points)
    assert_close(cap.to_polars()["point_p3_scale"][0], res.alpha_after[2])


def test_import_is_light_and_lists_the_api():
    code = (
        "import sys, pipeline; print(sorted(m for m in ('pinocchio', 'polars', 'dask', 'rerun') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert json.loads(out.replace("'", '"')) == []
    for name in (
        "load_robot",
        "load_config",
        "evaluate",
        "run_map",
        "open_run",
        "hypersurface",
        "select",
        "Capability",
        "InputError",
        "SCHEMA_VERSION",
    ):
        assert name in dc.__all__ and getattr(dc, name) is not None


@pytest.mark.parametrize("script", sorted(p.name for p in (ROOT / "examples").glob("*.py")))
def test_examples_run(script, tmp_path):
    res = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), str(tmp_path / "out")],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    assert "acc_lin_max" in res.stdout

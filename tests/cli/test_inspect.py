"""The inspect command: its JSON keys, units and values agree with the capability table."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import run_cli


def test_inspect_keys_and_values_agree_with_table(tmp_path, capsys):
    out = tmp_path / "o"
    run_map("puma560", out=out, options=MapOptions(actuator_sets=["original"], scheduler="sync", progress=False))
    row = pl.read_parquet(out / "capability" / "*.parquet").filter(pl.col("config_id") == 7).to_dicts()[0]
    q = ",".join(repr(row[f"q{i}"]) for i in range(1, 7))
    code, text, _ = run_cli(["inspect", "puma560", "--q", q, "--json", "--point", "9.8,0,0,0,0,0"], capsys)
    assert code == 0
    d = json.loads(text)
    for key in (
        "q",
        "mass_matrix",
        "gravity",
        "jacobian",
        "transmission",
        "op_point",
        "actuators",
        "E",
        "dce",
        "dcc",
        "acc_lin_max",
        "acc_ang_max",
        "force_max",
        "moment_max",
        "alpha_pct",
        "limiting_lin",
        "limiting_ang",
        "worst_case",
        "point",
    ):
        assert key in d
    for key in ("acc_lin_max", "acc_ang_max", "force_max", "moment_max", "alpha_pct", "limiting_lin", "limiting_ang"):
        assert d[key] == pytest.approx(row[key], rel=1e-12)
    assert np.allclose(np.array(d["dce"]["A"]).ravel(), row["dce_A"])
    assert np.allclose([v[0] for v in d["dcc"]["vertices"]], row["dcc_x"])
    assert [s["actuator"] for s in d["dcc"]["segments"]] == row["dcc_actuator"]
    assert (
        d["point"]["scale"] == pytest.approx(row["point_p1_scale"])
        and d["point"]["satisfied"] == row["point_p1_satisfied"]
    )
    assert d["actuators"]["peak_torque"] == [1.46, 1.69, 1.62, 0.3, 0.26, 0.26]
    assert set(d["dcc"]["segments"][0]) == {"x0", "y0", "x1", "y1", "m", "c", "actuator", "bound"}


@pytest.mark.parametrize(
    "argv,expect",
    [
        (["inspect", "puma560", "--q", "0,0,0", "--json"], "--q"),
        (["inspect", "puma560", "--q", "0,0,0,0,0,x", "--json"], "--q"),
        (["inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--point", "1,2", "--json"], "--point"),
        (["inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--point", "-1,0,0,0,0,0", "--json"], "--point"),
        (["inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--actuators", "zzz", "--json"], "zzz"),
        (["inspect", "nobot", "--q", "0", "--json"], "unknown robot"),
    ],
)
def test_inspect_bad_input(capsys, argv, expect):
    code, out, err = run_cli(argv, capsys)
    assert code == 2 and expect in err and err.strip().count("\n") == 0 and out == ""


def test_inspect_panda_redundant_arm(capsys):
    """A 7-joint arm with a 6-row task: J is 6 x 7, A is 7 x 7, 42 facet rows, alpha null,
    the limiting actuator among the saturated ones; the same numbers as evaluate."""
    from pipeline.dce.capability import evaluate
    from pipeline.model.robot import load_robot

    q = [0.0, -0.7854, 0.0, -2.3562, 0.0, 1.5708, 0.7854]
    code, text, _ = run_cli(["inspect", "panda", "--q", ",".join(map(str, q)), "--json"], capsys)
    assert code == 0
    d = json.loads(text)
    assert np.array(d["jacobian"]).shape == (6, 7) and np.array(d["mass_matrix"]).shape == (7, 7)
    assert np.array(d["dce"]["A"]).shape == (42, 2) and np.array(d["E"]).shape == (21, 6)
    assert d["alpha_pct"] is None and d["redundancy"] == "exact" and len(d["row_actuator"]) == 42
    assert d["limiting_lin"] in [abs(j) for j in d["saturated_lin"]]
    assert d["limiting_ang"] in [abs(j) for j in d["saturated_ang"]]
    cap = evaluate(load_robot("panda"), np.array([q]))
    assert d["acc_lin_max"] == pytest.approx(cap.acc.x_intercept[0], rel=1e-12)
    assert d["acc_ang_max"] == pytest.approx(cap.acc.y_intercept[0], rel=1e-12)
    assert sum(1 for v in d["row_actuator"] if v == 0) == 10  # 5 duplicate facets x 2 signs

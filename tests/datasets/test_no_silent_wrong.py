"""No silent wrong answer (issue 23): outputs in the wrong place, names, non-finite values that
`verify` must report."""

from __future__ import annotations

import shutil

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from tests.helpers import run_cli, small_config, small_run


@pytest.mark.parametrize(
    "out, expected",
    [
        ("s3:bucket/prefix", "expected s3://BUCKET/PREFIX"),
        ("gs:bucket/p", "expected gs://BUCKET/PREFIX"),
        ("file:relative", "expected file:///absolute/path"),
        ("http:host/x", "unknown URL scheme 'http'"),
    ],
)
def test_scheme_like_out_that_is_not_a_url_is_refused(tmp_path, capsys, monkeypatch, out, expected):
    monkeypatch.chdir(tmp_path)
    cfg = small_config(tmp_path)
    code, _, err = run_cli(["map", "puma560", "--config", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    assert code == 2 and err.startswith("error: ") and expected in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]  # nothing written


@pytest.mark.parametrize("name", ["../../../somewhere/ESCAPED", "/tmp/abs", "a b", "x.y", ""])
def test_robot_names_are_simple(tmp_path, capsys, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    cfg = small_config(tmp_path, robot={"name": name})
    code, _, err = run_cli(["map", cfg, "--scheduler", "sync", "-q"], capsys)
    assert code == 2 and "robot.name" in err and "simple name" in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.toml"]
    assert not (tmp_path.parent / "somewhere").exists()


def test_verify_reports_a_non_finite_value_in_an_unflagged_row(tmp_path, capsys):
    """Huge finite torques gave inf/null alpha_pct and null acc_lin_max on rows neither singular
    nor gravity-infeasible, and verify passed them (issue 23)."""
    _, out = small_run(tmp_path)
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 0, err
    part = sorted((out / "capability").glob("part-*.parquet"))[0]
    tab = pq.read_table(part)
    plain = pc.and_(pc.invert(tab["singular"]), tab["gravity_feasible"]).to_pylist()
    i = plain.index(True)
    for c, v in (("acc_lin_max", None), ("alpha_pct", float("inf"))):
        vals = tab[c].to_pylist()
        vals[i] = v
        tab = tab.set_column(tab.schema.get_field_index(c), tab.schema.field(c), pa.array(vals, pa.float64()))
    damaged = tmp_path / "damaged"
    shutil.copytree(out, damaged)
    pq.write_table(tab, damaged / "capability" / part.name)
    code, _, err = run_cli(["verify", "puma560", "--out", damaged], capsys)
    assert code == 1
    assert "1 row(s) neither singular nor gravity-infeasible with a null or infinite acc_lin_max" in err, err
    assert "with a null or infinite alpha_pct" in err

"""SQL over the datasets: the README's queries, formats, and errors."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import run_cli

README_QUERIES = {
    "worst_alpha": "SELECT config_id, actuator_set, alpha_pct, acc_lin_max FROM capability ORDER BY alpha_pct, "
    "config_id LIMIT 10",
    "limiting": "SELECT actuator_set, limiting_lin, COUNT(*) AS n FROM capability GROUP BY actuator_set, "
    "limiting_lin ORDER BY actuator_set, n DESC",
    "percentiles": (
        "SELECT actuator_set, QUANTILE_CONT(acc_lin_max, 0.05) AS p05, QUANTILE_CONT(acc_lin_max, 0.5) AS p50, "
        "QUANTILE_CONT(acc_lin_max, 0.95) AS p95 FROM capability GROUP BY actuator_set ORDER BY actuator_set"
    ),
    "payload": (
        "SELECT round(op_x, 3) AS x, round(op_z, 3) AS z, COUNT(*) AS configs, round(MIN(payload_max_p1), 2) AS "
        "m_max_min, "
        "round(MAX(payload_max_p1), 2) AS m_max_max FROM capability WHERE actuator_set = 'original' AND "
        "payload_min_p1 <= 1 "
        "AND payload_max_p1 >= 1 GROUP BY x, z ORDER BY configs DESC, x"
    ),
    "join": "SELECT c.config_id, COUNT(*) AS segments FROM capability c JOIN dcc d ON c.config_id = d.config_id AND "
    "c.actuator_set = d.actuator_set WHERE d.level = 'rest' GROUP BY c.config_id ORDER BY c.config_id LIMIT 5",
}


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    o = tmp_path_factory.mktemp("q") / "puma560"
    run_map("puma560", out=o, options=MapOptions(scheduler="sync", progress=False))
    return o


def test_readme_queries_match_polars(out, capsys):
    df = pl.read_parquet(out / "capability" / "*.parquet")
    code, text, _ = run_cli(["query", README_QUERIES["worst_alpha"], "--out", str(out), "--format", "json"], capsys)
    assert code == 0
    rows = json.loads(text)
    expected = df.sort(["alpha_pct", "config_id"]).head(10)
    assert [r["config_id"] for r in rows] == expected["config_id"].to_list()
    assert [r["alpha_pct"] for r in rows] == pytest.approx(expected["alpha_pct"].to_list(), rel=1e-12)
    code, text, _ = run_cli(["query", README_QUERIES["limiting"], "--out", str(out), "--format", "csv"], capsys)
    got = pl.read_csv(text.encode())
    counts = df.group_by("actuator_set", "limiting_lin").len()
    for row in got.iter_rows(named=True):
        want = counts.filter(
            (pl.col("actuator_set") == row["actuator_set"]) & (pl.col("limiting_lin").eq_missing(row["limiting_lin"]))
        )["len"].item()
        assert row["n"] == want, row
    assert got["n"].sum() == df.height
    code, text, _ = run_cli(["query", README_QUERIES["percentiles"], "--out", str(out), "--format", "json"], capsys)
    assert code == 0
    for r in json.loads(text):
        x = df.filter(pl.col("actuator_set") == r["actuator_set"])["acc_lin_max"].drop_nulls().to_numpy()
        for key, qv in (("p05", 0.05), ("p50", 0.5), ("p95", 0.95)):
            assert r[key] == pytest.approx(float(np.quantile(x, qv)), rel=1e-9), (r["actuator_set"], key)
    code, text, _ = run_cli(["query", README_QUERIES["join"], "--out", str(out), "--format", "json"], capsys)
    assert code == 0
    dcc = pl.read_parquet(out / "dcc" / "*.parquet").filter(pl.col("level") == "rest")
    seg = dcc.group_by("config_id").len().sort("config_id").head(5)
    assert [(r["config_id"], r["segments"]) for r in json.loads(text)] == list(zip(seg["config_id"], seg["len"]))


def test_query_parquet_output(out, tmp_path, capsys):
    target = tmp_path / "r.parquet"
    sql = "SELECT config_id, actuator_set, acc_lin_max FROM capability WHERE singular OR acc_lin_max > 5"
    code, _, _ = run_cli(["query", sql, "--out", str(out), "--format", "parquet", "--output", str(target)], capsys)
    df = pl.read_parquet(out / "capability" / "*.parquet")
    want = df.filter(pl.col("singular") | (pl.col("acc_lin_max") > 5))
    got = pl.read_parquet(target)
    assert code == 0 and got.height == want.height > 0
    assert sorted(zip(got["config_id"], got["actuator_set"])) == sorted(zip(want["config_id"], want["actuator_set"]))


@pytest.mark.parametrize(
    "sql",
    [
        "SELEC nonsense",
        "SELECT nope FROM capability",
        "SELECT * FROM missing_table",
        "DELETE FROM capability",
        "DROP TABLE capability",
    ],
)
def test_sql_errors_are_one_line_exit_2(out, capsys, sql):
    code, _, err = run_cli(["query", sql, "--out", str(out)], capsys)
    assert code == 2 and err.strip().count("\n") == 0 and err.startswith("error: query")


def test_query_without_datasets(tmp_path, capsys):
    code, _, err = run_cli(["query", "SELECT 1", "--out", str(tmp_path)], capsys)
    assert code == 2 and "run `python -m pipeline map" in err


def test_csv_of_list_columns_is_refused_clearly(out, capsys):
    code, text, err = run_cli(["query", "SELECT dce_A FROM capability", "--out", str(out), "--format", "csv"], capsys)
    assert code == 2 and "list columns" in err and err.strip().count("\n") == 0 and text == ""
    code, text, _ = run_cli(
        ["query", "SELECT config_id, dce_A FROM capability LIMIT 2", "--out", str(out), "--format", "json"], capsys
    )
    assert code == 0 and len(json.loads(text)[0]["dce_A"]) == 24


def test_readme_payload_query_matches_polars(out, capsys):
    df = pl.read_parquet(out / "capability" / "*.parquet")
    code, text, _ = run_cli(["query", README_QUERIES["payload"], "--out", str(out), "--format", "json"], capsys)
    assert code == 0
    rows = json.loads(text)
    ok = df.filter(
        (pl.col("actuator_set") == "original") & (pl.col("payload_min_p1") <= 1) & (pl.col("payload_max_p1") >= 1)
    )
    assert sum(r["configs"] for r in rows) == ok.height > 0

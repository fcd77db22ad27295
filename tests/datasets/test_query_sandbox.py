"""`query` reads only the run: Polars' file-reading table functions and COPY are refused however
they are spelled, none of a file's bytes outside the run reach stdout or stderr, the partial and
stale refusals hold for every table, and `--output` never lands inside a run folder."""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl
import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import planar2_config, run_cli

SECRET = "TOPSECRET-7f3a9c"


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("sandbox")
    out = tmp / "run"
    run_map(planar2_config(tmp), out=out, options=MapOptions(scheduler="sync", progress=False))
    outside = tmp / "outside dir"  # a space in the path
    outside.mkdir()
    (outside / "secret.csv").write_text(f"column_1,b\n{SECRET},2\n")
    pl.DataFrame({"column_1": [SECRET]}).write_parquet(outside / "secret.parquet")
    return {"out": out, "csv": outside / "secret.csv", "parquet": outside / "secret.parquet", "tmp": tmp}


ATTACKS = [
    "SELECT column_1 FROM read_csv('{csv}')",
    "SELECT column_1 FROM   read_csv  (  '{csv}'  )",
    "SELECT * FROM read_parquet('{parquet}')",
    "SELECT config_id FROM capability WHERE config_id IN (SELECT 1 FROM read_csv('{csv}'))",
    "SELECT c.config_id FROM capability c JOIN read_parquet('{parquet}') s ON TRUE",
    "WITH s AS (SELECT * FROM read_csv('{csv}')) SELECT * FROM s",
    "SELECT * FROM '{csv}'",
    'SELECT * FROM "{csv}"',
    "SELECT * FROM READ_CSV('{csv}')",
]


@pytest.mark.parametrize("sql", ATTACKS)
def test_query_cannot_read_a_file_outside_the_run(run, sql, capsys):
    code, out, err = run_cli(["query", run["out"], sql.format(**run)], capsys)
    assert code == 2, (out, err)
    assert SECRET not in out and SECRET not in err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err


def test_query_cannot_copy_a_table_to_a_file(run, capsys):
    target = run["tmp"] / "copied.csv"
    code, out, err = run_cli(["query", run["out"], f"COPY capability TO '{target}'"], capsys)
    assert code == 2 and not target.exists()
    assert err.startswith("error: ") and err.count("\n") == 1


def test_a_refused_file_read_is_one_line_naming_the_rule(run, capsys):
    code, _, err = run_cli(["query", run["out"], "SELECT * FROM read_csv('{csv}')".format(**run)], capsys)
    assert code == 2 and "reads only this run's tables" in err and "In the SQL statement" not in err


def test_the_run_tables_still_answer(run, capsys):
    code, out, _ = run_cli(["query", run["out"], "SELECT COUNT(*) AS n FROM capability", "--format", "json"], capsys)
    assert code == 0 and json.loads(out) == [{"n": 12}]


@pytest.mark.parametrize("inside", ["manifest.json", "capability/x.parquet", "sub/dir/x.parquet"])
def test_query_output_is_refused_inside_a_run_folder(run, inside, capsys):
    man = (run["out"] / "manifest.json").read_bytes()
    target = run["out"] / inside
    code, _, err = run_cli(
        ["query", run["out"], "SELECT * FROM capability", "--format", "parquet", "--output", target], capsys
    )
    assert code == 2 and "inside the map run folder" in err and err.count("\n") == 1
    assert (run["out"] / "manifest.json").read_bytes() == man
    assert inside == "manifest.json" or not target.exists()


def test_query_output_is_refused_inside_a_run_folder_through_a_symlink(run, capsys):
    link = run["tmp"] / "link-to-run"
    link.symlink_to(run["out"], target_is_directory=True)
    code, _, err = run_cli(
        ["query", run["out"], "SELECT 1 AS x FROM capability", "--format", "parquet", "--output", link / "m.parquet"],
        capsys,
    )
    assert code == 2 and "inside the map run folder" in err


def test_query_output_outside_the_run_is_written_whole(run, capsys):
    target = run["tmp"] / "result.parquet"
    code, out, _ = run_cli(
        ["query", run["out"], "SELECT config_id FROM capability", "--format", "parquet", "--output", target], capsys
    )
    assert code == 0 and pl.read_parquet(target).height == 12


@pytest.mark.parametrize("bad", [" /tmp/x.parquet", "s:bucket/x.parquet", "a:b/c", "ftp://h/x.parquet"])
def test_query_output_goes_through_the_input_gate(run, bad, capsys):
    code, _, err = run_cli(
        ["query", run["out"], "SELECT 1 AS x FROM capability", "--format", "parquet", "--output", bad], capsys
    )
    assert code == 2 and err.startswith("error: ") and "--output" in err


def test_a_partial_run_is_refused_for_every_table(run, capsys, tmp_path):
    import shutil

    part = tmp_path / "part"
    shutil.copytree(run["out"], part)
    doc = json.loads((part / "manifest.json").read_text())
    doc["status"] = "interrupted"
    (part / "manifest.json").write_text(json.dumps(doc))
    for table in ("capability", "dcc"):
        code, _, err = run_cli(["query", part, f"SELECT COUNT(*) FROM {table}"], capsys)
        assert code == 2 and "not complete" in err, (table, err)


def test_stale_stats_are_refused_however_the_table_is_named(run, capsys, tmp_path):
    import shutil

    from pipeline.jobs.stats import run_stats

    copy = tmp_path / "copy"
    shutil.copytree(run["out"], copy)
    run_stats(str(copy), None, "sync", None)
    prov = json.loads((copy / "stats" / "provenance.json").read_text())
    prov["map_fingerprint"] = "0" * 16
    (copy / "stats" / "provenance.json").write_text(json.dumps(prov))
    for sql in ("SELECT COUNT(*) FROM stats", 'SELECT COUNT(*) FROM "stats"'):
        code, _, err = run_cli(["query", copy, sql], capsys)
        assert code == 2 and "stale" in err, (sql, err)
    code, _, _ = run_cli(["query", copy, "SELECT COUNT(*) FROM capability"], capsys)
    assert code == 0

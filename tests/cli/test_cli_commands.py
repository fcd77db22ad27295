"""The smaller promises of the command line, through the real CLI: robots, init, query's target
and tables and column names, resume refusals that say what differs, select's default optimiser
catalogue, show's failed viewer, progress bars."""

from __future__ import annotations

import json
import os
import pty
import re
import subprocess
from pathlib import Path

import polars as pl
import pyarrow.parquet as pq
import pytest

from tests.helpers import copy_run, ok, one_line_refusal, small_config, small_run, tracked_robot_names

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A small planar3 map (2 actuator sets, a level, a point) with stats."""
    d = tmp_path_factory.mktemp("run")
    return small_run(d, "planar3", derived=("stats",))


def test_robots_lists_every_builtin_robot_on_one_line(cli):
    r = ok(cli("robots"))
    lines = r.stdout.strip().splitlines()
    names = tracked_robot_names()
    assert [ln.split()[0] for ln in lines] == names
    puma = next(ln for ln in lines if ln.startswith("puma560 "))
    assert "6 joints" in puma and "480 configurations" in puma and "redesign_j3_half" in puma


def test_init_writes_an_annotated_config_that_maps_from_anywhere(cli, tmp_path):
    cfg = tmp_path / "sub" / "mine.toml"
    r = ok(cli("init", "puma560", "--to", cfg))
    assert str(cfg) in r.stdout
    text = cfg.read_text()
    assert text.startswith("# dcmap run configuration") and 'kind = "random"' in text
    assert re.search(r'^urdf = "/', text, re.M) and re.search(r'^catalog = "/', text, re.M)  # absolute paths
    one_line_refusal(cli("init", "puma560", "--to", cfg))  # exists: refused
    ok(cli("init", "puma560", "--to", cfg, "--force"))
    text = re.sub(r"^count = \d+", "count = 20", text, flags=re.M)
    cfg.write_text(text)
    r = ok(
        cli("map", cfg, "--out", tmp_path / "o", "--scheduler", "sync", "--actuators", "original", cwd=tmp_path / "sub")
    )
    assert "mapped 20 configurations" in r.stdout


def test_query_target_first_old_form_and_no_default(cli, run):
    _, out = run
    sql = "SELECT actuator_set, COUNT(*) AS n FROM capability GROUP BY actuator_set ORDER BY actuator_set"
    want = [{"actuator_set": "half", "n": 300}, {"actuator_set": "original", "n": 300}]
    assert json.loads(ok(cli("query", out, sql, "--format", "json")).stdout) == want
    assert json.loads(ok(cli("query", sql, "--out", out, "--format", "json")).stdout) == want
    line = one_line_refusal(cli("query", sql))
    assert "no target" in line and 'query ROBOT "SELECT' in line


def test_stats_is_a_table_and_level_columns_need_no_quoting(cli, run):
    _, out = run
    st = pl.read_parquet(sorted((out / "stats").glob("part-*.parquet")))
    got = json.loads(
        ok(
            cli(
                "query",
                out,
                "SELECT actuator_set, COUNT(*) AS n, MAX(dist_max) AS m FROM stats "
                "GROUP BY actuator_set ORDER BY actuator_set",
                "--format",
                "json",
            )
        ).stdout
    )
    assert [g["n"] for g in got] == [st.filter(pl.col("actuator_set") == s).height for s in ("half", "original")]
    assert got[1]["m"] == pytest.approx(st.filter(pl.col("actuator_set") == "original")["dist_max"].max(), rel=1e-12)
    cap = pl.read_parquet(sorted((out / "capability").glob("part-*.parquet")))
    assert "acc_lin_max_v0p1_w0_f0_m0" in cap.columns and all(
        re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", c) for c in cap.columns
    )
    sql = (
        "SELECT SUM(acc_lin_max_v0p1_w0_f0_m0) AS s, COUNT(limiting_lin_v0p1_w0_f0_m0) AS k, SUM(point_p1_scale) AS p "
        "FROM capability WHERE actuator_set = 'original'"
    )
    got = json.loads(ok(cli("query", out, sql, "--format", "json")).stdout)[0]
    orig = cap.filter(pl.col("actuator_set") == "original")
    assert got["s"] == pytest.approx(orig["acc_lin_max_v0p1_w0_f0_m0"].sum(), rel=1e-12)
    assert got["k"] == orig["limiting_lin_v0p1_w0_f0_m0"].count()
    levels = json.loads(
        ok(cli("query", out, "SELECT DISTINCT level FROM dcc ORDER BY level", "--format", "json")).stdout
    )
    assert [x["level"] for x in levels] == ["rest", "v0p1_w0_f0_m0"]


def test_older_schema_output_gets_a_clear_message(cli, run, tmp_path):
    _, out = run
    old = tmp_path / "old"
    for p in ("capability", "dcc"):
        (old / p).mkdir(parents=True)
    for f in sorted((out / "capability").glob("part-*.parquet")):
        t = pq.read_table(f)
        pq.write_table(
            t.rename_columns([c.replace("v0p1", "v0.1") for c in t.column_names]), old / "capability" / f.name
        )
    (old / "manifest.json").write_text((out / "manifest.json").read_text())
    line = one_line_refusal(cli("query", old, "SELECT acc_lin_max_v0p1_w0_f0_m0 FROM capability"))
    assert "older schema" in line and "--overwrite" in line


def test_resume_refusal_names_what_differs(cli, run, tmp_path):
    cfg, copy = copy_run(run, tmp_path / "copy")
    line = one_line_refusal(cli("map", cfg, "--out", copy, "--scheduler", "sync", "--actuators", "original"))
    assert "option --actuators (was original,half, now original)" in line
    line = one_line_refusal(cli("map", cfg, "--out", copy, "--scheduler", "sync", "--chunk", "50"))
    assert "option --chunk (was 100, now 50)" in line
    changed = small_config(tmp_path, "planar3", grid={"seed": 5}, name="p3c.toml")
    line = one_line_refusal(cli("map", changed, "--out", copy, "--scheduler", "sync"))
    assert "p3c.toml: grid.seed (was 1, now 5)" in line and "--overwrite" in line


def test_select_optimize_works_with_its_defaults(cli, tmp_path):
    r = cli("select", "puma560", "--method", "optimize", "--out", tmp_path / "sel", timeout=600)
    assert r.returncode == 0, r.stderr
    assert "seed001_table2_new_monotone.csv" in r.stdout and "status: ok" in r.stdout
    doc = json.loads((tmp_path / "sel" / "optimize_single.json").read_text())
    assert doc["provenance"]["map_fingerprint"] and doc["provenance"]["settings"]["method"] == "optimize"


def test_select_optimize_non_monotonic_catalogue_names_the_way_out(cli, tmp_path):
    line = one_line_refusal(
        cli(
            "select",
            "puma560",
            "--method",
            "optimize",
            "--catalog",
            ROOT / "catalogs" / "seed001_table2.csv",
            "--out",
            tmp_path / "sel",
        )
    )
    assert "monotonic" in line and "--catalog" in line and "optimize_catalog" in line


def test_show_detects_a_viewer_that_fails_to_start(cli, run, tmp_path):
    _, out = copy_run(run, tmp_path / "run")
    ok(cli("record", "planar3", "--out", out))
    r = cli("show", "planar3", "--out", out, env={"DISPLAY": ":97", "WAYLAND_DISPLAY": ""})
    line = one_line_refusal(r)
    rrd = (out / "planar3.rrd").resolve()
    assert "did not start" in line and str(rrd) in line and f"`rerun {out / 'planar3.rrd'}`" in line
    r = ok(cli("show", "planar3", "--out", out, env={"DISPLAY": "", "WAYLAND_DISPLAY": ""}))
    assert "no display" in r.stdout and str(rrd) in r.stdout


def test_progress_bar_on_a_terminal_counts_configurations(proc_cli, tmp_path):
    cfg = small_config(tmp_path, "planar3", grid={"count": 400}, run={"chunk": 100})
    master, slave = pty.openpty()
    p = subprocess.Popen(
        proc_cli.argv("map", cfg, "--out", tmp_path / "o", "--scheduler", "sync"),
        cwd=proc_cli.cwd,
        env=proc_cli.env,
        stdout=subprocess.PIPE,
        stderr=slave,
        text=True,
    )
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 4096)
        except OSError:
            break
        if not chunk:
            break
        err += chunk
    p.wait(timeout=120)
    os.close(master)
    text = err.decode(errors="replace")
    assert p.returncode == 0, text
    assert "400/400 cfg" in text and "ETA" in text and "800" not in text and ".0/" not in text
    # --quiet: nothing on the terminal
    master, slave = pty.openpty()
    p = subprocess.run(
        proc_cli.argv("map", cfg, "--out", tmp_path / "o2", "--scheduler", "sync", "--quiet"),
        cwd=proc_cli.cwd,
        env=proc_cli.env,
        stdout=subprocess.PIPE,
        stderr=slave,
        timeout=120,
    )
    os.close(slave)
    os.set_blocking(master, False)
    try:
        quiet = os.read(master, 4096)
    except OSError:
        quiet = b""
    os.close(master)
    assert p.returncode == 0 and b"cfg" not in quiet

"""Derived outputs (pipeline/datasets/derived.py) through the real command line: provenance,
`--overwrite` removing them, stale outputs refused by record/plot/show, `verify` reporting them."""

from __future__ import annotations

import json
import shutil

import pyarrow.parquet as pq
import pytest

from tests.helpers import copy_run, ok, one_line_refusal, small_config, small_run


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A map with every derived output: stats, figures, recording (built once, never changed)."""
    return small_run(tmp_path_factory.mktemp("derived"), "planar3", derived=("stats", "record", "plot"))


@pytest.fixture
def built(base, tmp_path):
    """This test's own copy of :func:`base` (config and outputs), to change."""
    return copy_run(base, tmp_path / "run")


def test_every_derived_output_records_the_map_fingerprint_and_its_settings(cli, built):
    cfg, out = built
    fp = json.loads((out / "manifest.json").read_text())["fingerprint"]
    meta = pq.read_schema(sorted((out / "stats").glob("part-*.parquet"))[0]).metadata
    assert meta[b"dcmap.fingerprint"].decode() == fp and len(meta[b"dcmap.settings_hash"]) == 16
    for prov in (out / "figures" / "provenance.json", out / "planar3.rrd.provenance.json"):
        doc = json.loads(prov.read_text())
        assert doc["map_fingerprint"] == fp and len(doc["settings_hash"]) == 16
    r = ok(cli("verify", "planar3", "--out", out))
    assert "derived outputs current" in r.stdout


def test_overwrite_removes_derived_outputs_and_stale_ones_are_refused(cli, built, tmp_path):
    cfg, out = built
    keep = tmp_path / "old"
    for p in ("stats", "figures"):
        shutil.copytree(out / p, keep / p)
    for p in ("planar3.rrd", "planar3.rrd.provenance.json"):
        shutil.copy(out / p, keep / p)
    cfg2 = small_config(tmp_path, "planar3", grid={"seed": 2}, name="p3b.toml")
    ok(cli("map", cfg2, "--out", out, "--scheduler", "sync", "--overwrite"))
    assert not any((out / p).exists() for p in ("stats", "figures", "planar3.rrd", "planar3.rrd.provenance.json"))
    # the old run's derived outputs put back: every consumer refuses them
    for p in keep.iterdir():
        (shutil.copytree if p.is_dir() else shutil.copy)(p, out / p.name)
    line = one_line_refusal(cli("record", "planar3", "--out", out))
    assert f"{out / 'stats'}: stale" in line and f"`python -m pipeline stats planar3 --out {out}`" in line
    line = one_line_refusal(cli("plot", "planar3", "--out", out))
    assert f"{out / 'stats'}: stale" in line
    line = one_line_refusal(cli("show", "planar3", "--out", out))
    assert f"{out / 'planar3.rrd'}: stale" in line and "`python -m pipeline record planar3" in line
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1
    for name in ("stats", "figures", "planar3.rrd"):
        assert f"{out / name}: stale derived output" in r.stderr, r.stderr
    # stats rebuilds its own output; then the others can be rebuilt
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync"))
    ok(cli("record", "planar3", "--out", out))
    ok(cli("plot", "planar3", "--out", out))
    ok(cli("verify", "planar3", "--out", out))


def test_unstamped_outputs_of_an_older_version_are_stale(cli, built):
    _, out = built
    (out / "planar3.rrd.provenance.json").unlink()
    line = one_line_refusal(cli("show", "planar3", "--out", out))
    assert "has no manifest" in line


def test_editing_stats_settings_does_not_invalidate_the_map(cli, built):
    cfg, out = built
    cfg.write_text(cfg.read_text() + "\n[stats]\nrays = 600\n")
    r = ok(cli("map", cfg, "--out", out, "--scheduler", "sync"))
    assert "already complete" in r.stdout
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1 and "[stats] settings other than the config's" in r.stderr
    # query reads those stats (whole, from this run's parts) and says what verify says, on stderr
    r = ok(cli("query", out, "SELECT count(*) AS n FROM stats", "--format", "csv"))
    (warning,) = [ln for ln in r.stderr.splitlines() if ln.startswith("warning:")]
    assert f"{out / 'stats'}: built with [stats] settings other than the config's" in warning
    r = ok(cli("query", out, "SELECT count(*) AS n FROM capability", "--format", "csv"))
    assert "warning:" not in r.stderr  # only a query that reads the stats is told

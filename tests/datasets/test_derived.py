"""Derived outputs (pipeline/datasets/derived.py) through the real command line: provenance,
`--overwrite` removing them, stale outputs refused by record/plot/show, `verify` reporting them."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pyarrow.parquet as pq
import pytest

LEVELS = """
[[levels]]
vel_lin = 0.1

[[points]]
name = "p1"
acc_lin = 2.0
"""


def small_config(cli, tmp_path: Path, count: int = 300, chunk: int = 100, seed: int = 1, name: str = "p3.toml") -> Path:
    cfg = tmp_path / name
    assert cli("init", "planar3", "--to", cfg, "--force").returncode == 0
    text = cfg.read_text()
    text = re.sub(r"^count = \d+", f"count = {count}", text, flags=re.M)
    text = re.sub(r"^seed = \d+", f"seed = {seed}", text, flags=re.M)
    text = re.sub(r"^chunk = \d+", f"chunk = {chunk}", text, flags=re.M)
    text = text.replace(
        '[[actuator_sets]]\nname = "original"\n',
        '[[actuator_sets]]\nname = "original"\n\n'
        '[[actuator_sets]]\nname = "half"\nscale_peak_torque = [0.5, 0.5, 0.5]\n',
        1,
    )
    cfg.write_text(text + LEVELS)
    return cfg


def ok(r):
    assert r.returncode == 0, r.stderr
    return r


def one_line_refusal(r) -> str:
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert line.startswith("error: ") and "\n" not in line and "Traceback" not in line, r.stderr
    return line


def small_run(cli, tmp_path: Path, derived: tuple[str, ...] = ("stats", "record", "plot")) -> tuple[Path, Path]:
    """(config, out) of a :func:`small_config` planar3 map in ``tmp_path/out`` (sync scheduler),
    with the ``derived`` outputs built after it, in that order (stats, record, plot)."""
    cfg = small_config(cli, tmp_path)
    out = tmp_path / "out"
    ok(cli("map", cfg, "--out", out, "--scheduler", "sync"))
    for cmd in derived:
        ok(cli(cmd, "planar3", "--out", out, *(("--scheduler", "sync") if cmd == "stats" else ())))
    return cfg, out


@pytest.fixture
def built(cli, tmp_path):
    """A map with every derived output: stats, figures, recording."""
    return small_run(cli, tmp_path)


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
    cfg2 = small_config(cli, tmp_path, seed=2, name="p3b.toml")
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

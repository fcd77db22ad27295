"""Derived outputs whole or absent (issue 23): each derived command writes its own manifest last,
naming every file; readers and `verify` check every file against it; a command cut short
(fault injection, not timing) leaves an output that is refused, never a mix of two runs."""

from __future__ import annotations

import json
import os
import shutil
import signal

import pyarrow.parquet as pq
import pytest

from tests.helpers import copy_run, ok, one_line_refusal, small_config, small_run


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A planar3 map (two actuator sets) with stats, a recording and figures: built once."""
    tmp = tmp_path_factory.mktemp("whole")
    return small_run(tmp, "planar3", derived=("stats", "record", "plot"))


@pytest.fixture
def built(base, tmp_path):
    """This test's own copy of :func:`base`."""
    return copy_run(base, tmp_path / "run")


def test_each_derived_output_has_a_manifest_naming_every_file(built):
    _, out = built
    fp = json.loads((out / "manifest.json").read_text())["fingerprint"]
    stats = json.loads((out / "stats" / "provenance.json").read_text())
    assert stats["map_fingerprint"] == fp and len(stats["settings_hash"]) == 16
    assert sorted(stats["files"]) == ["stats/part-half.parquet", "stats/part-original.parquet"]
    for rel, rec in stats["files"].items():
        assert rec["bytes"] == (out / rel).stat().st_size and len(rec["crc32"]) == 8
    figs = json.loads((out / "figures" / "provenance.json").read_text())
    on_disk = sorted(f"figures/{p.name}" for p in (out / "figures").iterdir() if p.name != "provenance.json")
    assert sorted(figs["files"]) == on_disk and on_disk
    rec = json.loads((out / "planar3.rrd.provenance.json").read_text())
    assert list(rec["files"]) == ["planar3.rrd"]


def test_stats_cut_between_sets_is_refused_not_mixed(cli, proc_cli, built):
    """The issue's finding: stats killed between its per-set writes left one set new and one old,
    and verify said current. Now the old manifest is gone first: the stats are absent."""
    cfg, out = built
    (out / "manifest.json").write_text(
        (out / "manifest.json").read_text().replace(str(cfg), str(out.parent / "own.toml"))
    )  # a config of this copy only (the map's fingerprint does not cover [stats])
    cfg = out.parent / "own.toml"
    shutil.copy(built[0], cfg)
    cfg.write_text(cfg.read_text() + "\n[stats]\nrays = 66\n")
    r = proc_cli(
        "stats", "planar3", "--out", out, "--scheduler", "sync", env={"DCMAP_FAULT": "stats.between-sets:kill"}
    )
    assert r.returncode == -signal.SIGKILL, r.stderr
    assert (out / "stats" / "part-half.parquet").exists() and not (out / "stats" / "provenance.json").exists()
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1 and f"{out / 'stats'}: stale derived output: has no manifest" in r.stderr, r.stderr
    line = one_line_refusal(cli("record", "planar3", "--out", out))
    assert f"{out / 'stats'}: stale" in line and "python -m pipeline stats planar3" in line
    line = one_line_refusal(cli("query", out, "SELECT COUNT(*) AS n FROM stats"))
    assert "stale" in line
    ok(cli("query", out, "SELECT COUNT(*) AS n FROM capability"))  # the map itself is fine
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync"))
    r = cli("verify", "planar3", "--out", out)  # the figures and recording were built from the old stats
    assert r.returncode == 1 and "figures: stale derived output: its input stats was rebuilt" in r.stderr, r.stderr
    ok(cli("plot", "planar3", "--out", out))
    ok(cli("record", "planar3", "--out", out))
    assert "derived outputs current" in ok(cli("verify", "planar3", "--out", out)).stdout


def test_stats_disk_full_between_sets_is_one_line_and_absent(cli, built):
    _, out = built
    r = cli("stats", "planar3", "--out", out, "--scheduler", "sync", env={"DCMAP_FAULT": "stats.between-sets:fail"})
    line = one_line_refusal(r)
    assert "no space left" in line
    assert not (out / "stats" / "provenance.json").exists()


def test_a_changed_or_unlisted_file_is_stale(cli, built):
    _, out = built
    part = out / "stats" / "part-half.parquet"
    data = bytearray(part.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, other bytes: only the CRC sees it
    part.write_bytes(bytes(data))
    line = one_line_refusal(cli("plot", "planar3", "--out", out))
    assert "stats/part-half.parquet differs from its manifest" in line
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync"))
    shutil.copy(out / "stats" / "part-half.parquet", out / "stats" / "part-extra.parquet")
    line = one_line_refusal(cli("record", "planar3", "--out", out))
    assert "stats/part-extra.parquet is not in its manifest" in line
    (out / "stats" / "part-extra.parquet").unlink()
    (out / "figures" / "provenance.json").unlink()  # an older version's figures: no manifest
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1 and f"{out / 'figures'}: stale derived output: has no manifest" in r.stderr, r.stderr


def test_partial_stats_are_stale_once_the_map_has_more_parts(cli, built):
    """The issue's finding: stats --allow-partial of 62 of 100 parts, then the map completed and
    verify said ok. The stats record the parts they read."""
    cfg, out = built
    man = json.loads((out / "manifest.json").read_text())
    removed = sorted((out / "capability").glob("part-half-*.parquet"))[-1]
    removed.rename(out / "kept.parquet")
    man["status"] = "interrupted"
    (out / "manifest.json").write_text(json.dumps(man))
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync", "--allow-partial"))
    prov = json.loads((out / "stats" / "provenance.json").read_text())
    read = [k.split("/", 1)[1] for k in prov["inputs"] if k.startswith("capability/")]
    assert removed.name not in read and len(read) == 5
    (out / "kept.parquet").rename(removed)  # the map run completes
    man["status"] = "complete"
    (out / "manifest.json").write_text(json.dumps(man))
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1 and "built from 5 capability parts; the map now has 6" in r.stderr
    assert "stale" in one_line_refusal(cli("record", "planar3", "--out", out))


def test_killed_record_leaves_a_temp_file_reported_then_cleaned(cli, built):
    _, out = built
    dead = os.fork()
    if dead == 0:
        os._exit(0)
    os.waitpid(dead, 0)  # a pid that is surely dead now
    tmp = out / f".planar3.rrd.tmp-{dead}"
    tmp.write_bytes(b"\0" * 1000)
    figtmp = out / "figures" / f".dcc_x.png.tmp-{dead}"
    figtmp.write_bytes(b"\0")
    r = cli("verify", "planar3", "--out", out)
    assert r.returncode == 1 and f"{tmp}: leftover temporary file" in r.stderr and f"{figtmp}: leftover" in r.stderr
    ok(cli("record", "planar3", "--out", out))
    ok(cli("plot", "planar3", "--out", out))
    assert not tmp.exists() and not figtmp.exists()
    ok(cli("verify", "planar3", "--out", out))


def test_stats_of_a_part_with_only_singular_rows(tmp_path):
    """The issue's finding: `cannot reshape array of size 0 into shape (0,newaxis,2)`."""
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map
    from pipeline.jobs.stats import run_stats

    cfg = small_config(tmp_path, grid={"values": [[0], [45, -90], [0, 90], [0, 90], [0], [0]]})
    run_map("puma560", str(cfg), tmp_path / "out", options=MapOptions(scheduler="sync", progress=False))
    s = run_stats(tmp_path / "out", scheduler="sync")
    assert s.rows > 0 and all(v == 8 for v in s.excluded.values())
    tab = pq.read_table(tmp_path / "out" / "stats" / f"part-{s.sets[0]}.parquet")
    assert set(tab["n_configs"].to_pylist()) == {0} and set(tab["n_excluded"].to_pylist()) == {8}


def test_select_writes_its_report_last_naming_its_recording(cli, proc_cli, tmp_path):
    ok(cli("select", "puma560", "--method", "heuristic", "--out", tmp_path / "selection"))
    doc = json.loads((tmp_path / "selection" / "heuristic_single.json").read_text())
    rrd = tmp_path / "selection" / "heuristic_single.rrd"
    assert doc["provenance"]["files"] == {
        rrd.name: {"bytes": rrd.stat().st_size, "crc32": doc["provenance"]["files"][rrd.name]["crc32"]}
    }
    rrd.write_bytes(rrd.read_bytes()[:-10])  # cut short after the report was written
    from pipeline import SCHEMA_VERSION
    from pipeline.datasets.derived import problems
    from pipeline.datasets.manifest import Manifest

    man = Manifest(
        status="complete",
        fingerprint=doc["provenance"]["map_fingerprint"],
        schema_version=SCHEMA_VERSION,
        options={},
        robot="puma560",
    )
    msgs = problems(tmp_path, man)
    assert msgs and "heuristic_single.rrd differs from its manifest" in msgs[0]
    r = proc_cli(
        "select",
        "puma560",
        "--method",
        "heuristic",
        "--out",
        tmp_path / "selection",
        env={"DCMAP_FAULT": "select.before-report:kill"},
    )
    assert r.returncode == -signal.SIGKILL and not (tmp_path / "selection" / "heuristic_single.json").exists()

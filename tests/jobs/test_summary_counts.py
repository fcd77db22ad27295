"""The map summary counts the whole run (issue 33): after a resume that wrote only the parts that
were missing, the run's line gives rows, singular, gravity-infeasible and outside-limits rows over
every part on disk (checked against a direct Polars count of the capability dataset), and what
this call wrote is on a line of its own (checked against the rows of the parts it rewrote)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import polars as pl
import pytest
import tomllib

from pipeline.datasets.counts import RunCounts, part_counts, run_counts
from tests.helpers import small_config

#: joint 2's peak torque at 15 %: some configurations cannot be held against gravity.
WEAK = '[[actuator_sets]]\nname = "weak_j2"\nscale_peak_torque = [1, 0.15, 1, 1, 1, 1]\n\n'


def map_cli(capsys: pytest.CaptureFixture[str], cfg: Path, out: Path) -> list[str]:
    from pipeline.cli import main

    capsys.readouterr()
    try:
        main(["map", "puma560", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "-q"])
    except SystemExit as e:
        assert e.code in (0, None), capsys.readouterr().err
    return capsys.readouterr().out.strip().splitlines()


def direct(out: Path) -> dict[str, int]:
    """The whole run's counts from the Parquet files themselves."""
    cap = pl.read_parquet(str(out / "capability" / "*.parquet"))
    return {
        "rows": cap.height,
        "singular": int(cap["singular"].sum()),
        "gravity_infeasible": int((~cap["gravity_feasible"]).sum()),
        "outside_limits": int((~cap["within_limits"]).sum()),
    }


@pytest.fixture
def config(tmp_path: Path) -> Path:
    cfg = small_config(tmp_path)
    head, rest = cfg.read_text().split("[[actuator_sets]]", 1)
    cfg.write_text(head + WEAK + "[[actuator_sets]]" + rest)
    return cfg


def test_a_resumed_map_reports_the_whole_run(capsys: pytest.CaptureFixture[str], config: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    first = map_cli(capsys, config, out)
    want = direct(out)
    assert want["rows"] == 3 * 24 and want["gravity_infeasible"] > 0 and want["singular"] > 0
    # drop the last two parts of the weak set (both datasets): the resume writes only those
    parts = sorted((out / "capability").glob("part-weak_j2-*.parquet"))[-2:]
    dropped = [part_counts(p) for p in parts]
    for p in parts:
        p.unlink()
        (out / "dcc" / p.name).unlink()
    lines = map_cli(capsys, config, out)
    assert direct(out) == want  # the resume rebuilt the same rows
    rows = sum(c.rows for c in dropped)
    infeasible = sum(c.gravity_infeasible for c in dropped)
    assert lines[0] == (
        f"mapped 24 configurations x 3 actuator sets: {want['rows']} rows in 15 capability parts; flagged: "
        f"{want['singular']} singular, {want['gravity_infeasible']} gravity-infeasible, "
        f"{want['outside_limits']} outside the joint limits"
    )
    assert lines[0] == first[0]  # the first call and the resume say the same of the run
    assert lines[1].startswith(f"this call: 15 parts (13 already complete), {rows} rows written in ")
    assert f"{sum(c.singular for c in dropped)} singular, {infeasible} gravity-infeasible;" in lines[1]
    assert infeasible < want["gravity_infeasible"]  # what the summary said before issue 33


def test_run_counts_equal_a_direct_count_and_colliding_is_absent_until_mapped(config: Path, tmp_path: Path) -> None:
    from pipeline.api import load_config, run_map
    from pipeline.jobs.mapping import MapOptions

    out = tmp_path / "o"
    s = run_map(load_config("puma560", config), out=out, scheduler="sync", progress=False).summary
    got = run_counts(out)
    assert s.run is not None and dataclasses.replace(s.run, sets=got.sets) == got
    assert s.run.sets == tuple(t["name"] for t in tomllib.loads(config.read_text())["actuator_sets"])  # config order
    assert {k: getattr(got, k) for k in direct(out)} == direct(out)
    assert got.sets == ("original", "redesign_j3_half", "weak_j2") and got.parts == 15
    assert got.colliding is None  # no `colliding` column in these parts
    assert run_counts(tmp_path / "empty") == RunCounts()
    assert MapOptions  # the same options type the CLI passes

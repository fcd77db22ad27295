"""The API is the CLI's engine: it accepts what the CLI accepts (URLs, in-memory configs), writes
what the CLI writes when asked, and its results print short."""

from __future__ import annotations

import inspect
import json
from dataclasses import replace

import numpy as np
import polars as pl

import pipeline as dc
from pipeline.dce import capability


def _small_planar2():
    cfg = dc.load_config("planar2")
    return replace(cfg, grid=replace(cfg.grid, count=40))  # the file says 2000


def test_run_map_honours_an_in_memory_config_edit(tmp_path):
    cfg = _small_planar2()
    assert cfg.fingerprint() != dc.load_config("planar2").fingerprint()
    res = dc.run_map(cfg, tmp_path / "o", scheduler="sync")
    assert res.summary.rows == 40
    run = res.open()
    assert run.capability.select(pl.len()).collect().item() == 40
    assert run.manifest.fingerprint == cfg.fingerprint()
    assert repr(run) == f"Run({str(tmp_path / 'o')!r}, robot='planar2', status='complete', rows=40)"


def test_run_map_takes_urls_as_the_cli_does(tmp_path, monkeypatch):
    res = dc.run_map(_small_planar2(), f"file://{tmp_path}/u", scheduler="sync")
    assert res.out == tmp_path / "u" and (tmp_path / "u" / "manifest.json").is_file()
    assert dc.open_run(f"file://{tmp_path}/u").complete

    import pipeline.jobs.maps as maps  # the map job's entry point for every kind of grid

    seen = {}
    monkeypatch.setattr(maps, "run_map", lambda cfg, **kw: seen.setdefault("out", kw["out"]))
    dc.run_map("planar2", "s3://bucket/prefix", scheduler="sync")
    assert str(seen["out"]) == "s3://bucket/prefix"  # not Path("s3:/bucket/prefix")


def test_evaluate_velocity_default_is_the_dce_one():
    api_default = inspect.signature(dc.evaluate).parameters["velocity"].default
    assert api_default is inspect.signature(capability.evaluate).parameters["velocity"].default is True
    assert inspect.signature(dc.evaluate_sets).parameters["velocity"].default is True


def test_select_writes_what_the_cli_writes_when_asked(tmp_path):
    cfg = dc.load_config("puma560")
    res = dc.select(cfg, method="heuristic", out=tmp_path / "sel")
    doc = json.loads((tmp_path / "sel" / "heuristic_single.json").read_text())
    assert doc["provenance"]["command"] == "select" and doc["status"] == res.status
    assert (tmp_path / "sel" / "heuristic_single.rrd").is_file()
    text = repr(res)
    assert text.startswith("SelectionResult(method='heuristic', mode='single', status=") and "\n" not in text
    assert len(text) < 300 and "history" not in text


def test_capability_conversions_are_on_the_api_result():
    cap = dc.evaluate(dc.load_robot("planar2"), np.zeros(2))
    assert isinstance(cap, dc.Capability) and isinstance(cap, capability.Capability)
    assert not hasattr(capability.Capability, "to_arrow")  # dce imports no layer above it
    assert cap.to_polars().height == 1 and cap.to_arrow().schema.field("acc_lin_max").metadata[b"unit"] == b"m/s^2"

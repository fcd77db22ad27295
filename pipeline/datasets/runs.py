"""Reading a finished run: its manifest and its derived datasets."""

from __future__ import annotations

import json
from pathlib import Path

import pyarrow.parquet as pq

from pipeline.errors import OutputError
from pipeline.surfaces.settings import StatsConfig


def read_run(out: Path) -> dict:
    """The manifest of a complete map run in ``out``, else OutputError."""
    m = out / "manifest.json"
    if not m.is_file():
        raise OutputError("no map output here (manifest.json missing); run `python -m pipeline map ROBOT --out DIR` first", str(out))
    man = json.loads(m.read_text())
    if man.get("status") != "complete":
        raise OutputError(f"the map run is {man.get('status')!r}, not complete; finish `pipeline map` first", str(out), "manifest.json")
    if not sorted((out / "capability").glob("part-*.parquet")):
        raise OutputError("no capability parts", str(out / "capability"))
    return man


def read_stats(out: Path):
    """The ``stats/`` dataset of ``out`` and the settings it was computed with, or None if the
    stats stage has not run: ``(polars.DataFrame, StatsConfig)``."""
    import polars as pl

    parts = sorted((Path(out) / "stats").glob("part-*.parquet"))
    if not parts:
        return None
    meta = pq.read_schema(parts[0]).metadata or {}
    return pl.read_parquet([str(p) for p in parts]), StatsConfig.from_json(meta[b"dcmap.stats"])

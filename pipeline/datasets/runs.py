"""Reading a finished run: its manifest and its derived datasets."""

from __future__ import annotations

import json

import pyarrow.parquet as pq

from pipeline.datasets.storage import Location, open_input, out_location, scan_parts
from pipeline.errors import OutputError
from pipeline.surfaces.settings import StatsConfig


def read_run(out: Location) -> dict:
    """The manifest of a complete map run in ``out`` (a path or object-store location), else OutputError."""
    m = out / "manifest.json"
    if not m.is_file():
        raise OutputError("no map output here (manifest.json missing); run `python -m pipeline map ROBOT --out DIR` first", str(out))
    man = json.loads(m.read_text())
    if man.get("status") != "complete":
        raise OutputError(f"the map run is {man.get('status')!r}, not complete; finish `pipeline map` first", str(out), "manifest.json")
    if not sorted((out / "capability").glob("part-*.parquet")):
        raise OutputError("no capability parts", str(out / "capability"))
    return man


def read_stats(out: Location):
    """The ``stats/`` dataset of ``out`` and the settings it was computed with, or None if the
    stats stage has not run: ``(polars.DataFrame, StatsConfig)``."""
    parts = sorted((out_location(out) / "stats").glob("part-*.parquet"))
    if not parts:
        return None
    with open_input(parts[0]) as src:
        meta = pq.read_schema(src).metadata or {}
    return scan_parts(parts).collect(), StatsConfig.from_json(meta[b"dcmap.stats"])

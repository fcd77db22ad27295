"""Reading a finished run: its manifest and its derived datasets."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow.parquet as pq

from pipeline.datasets.storage import Location, open_input, out_location, scan_parts
from pipeline.errors import OutputError
from pipeline.surfaces.settings import StatsConfig

if TYPE_CHECKING:
    import polars as pl

    from pipeline.datasets.manifest import Manifest


def read_run(out: Location, allow_partial: bool = False) -> Manifest:
    """The manifest of a complete map run in ``out``, else OutputError; an incomplete run only
    with ``allow_partial`` (the warning is printed on stderr, see
    :func:`pipeline.datasets.derived.require_complete`)."""
    import sys

    from pipeline.datasets.derived import require_complete

    man, warning = require_complete(out, allow_partial)
    if warning:
        print(warning, file=sys.stderr)
    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    if not parts:
        raise OutputError("no capability parts", str(out / "capability"))
    return man


def read_stats(out: Location) -> tuple[pl.DataFrame, StatsConfig] | None:
    """The ``stats/`` dataset of ``out`` and the settings it was computed with, or None if the
    stats stage has not run: ``(polars.DataFrame, StatsConfig)``."""
    parts: list[Location] = sorted((out_location(out) / "stats").glob("part-*.parquet"))
    if not parts:
        return None
    with open_input(parts[0]) as src:
        meta = pq.read_schema(src).metadata or {}
    return scan_parts(parts).collect(), StatsConfig.from_json(meta[b"dcmap.stats"])

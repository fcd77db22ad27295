"""Reading a finished run: its manifest and its derived datasets."""

from __future__ import annotations

from pathlib import Path

import pyarrow.parquet as pq

from pipeline.errors import OutputError
from pipeline.hypersurface.settings import StatsConfig


def read_run(out: Path, allow_partial: bool = False) -> dict:
    """The manifest of a complete map run in ``out``, else OutputError; an incomplete run only
    with ``allow_partial`` (the warning is printed on stderr, see
    :func:`pipeline.datasets.derived.require_complete`)."""
    import sys

    from pipeline.datasets.derived import require_complete

    man, warning = require_complete(Path(out), allow_partial)
    if warning:
        print(warning, file=sys.stderr)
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

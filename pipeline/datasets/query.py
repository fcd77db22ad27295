"""SQL over the datasets (``python -m pipeline query``), with Polars lazy scans."""

from __future__ import annotations

import io
from pathlib import Path

import polars as pl

from pipeline.errors import QueryError
from pipeline.datasets.storage import DATASETS, default_out

FORMATS = ("table", "csv", "json", "parquet")


def resolve_out(out: str) -> Path:
    """A robot name (``outputs/<name>``) or a path to an output directory."""
    p = Path(out)
    if not p.is_dir():
        p = default_out(out)
    if not (p / "capability").is_dir():
        raise QueryError("no datasets here; run `python -m pipeline map ROBOT` first", str(p), "--out")
    return p


def scan(out: Path) -> dict[str, pl.LazyFrame]:
    frames = {}
    for ds in DATASETS:
        files = sorted((out / ds).glob("part-*.parquet"))
        if files:
            frames[ds] = pl.scan_parquet([str(f) for f in files])
    return frames


def run_query(sql: str, out: str, fmt: str = "table", output: Path | None = None) -> str:
    """Run ``sql`` against the tables ``capability`` and ``dcc`` and render it as ``fmt``."""
    if fmt not in FORMATS:
        raise QueryError(f"expected one of {', '.join(FORMATS)}, got {fmt!r}", "--format")
    if fmt == "parquet" and output is None:
        raise QueryError("--format parquet needs --output FILE", "--output")
    words = sql.split(None, 1)
    if not words or words[0].upper() not in ("SELECT", "WITH", "(SELECT", "("):
        raise QueryError("only SELECT (or WITH ... SELECT) queries are supported: the datasets are read-only", "query")
    frames = scan(resolve_out(out))
    try:
        ctx = pl.SQLContext(frames=frames, eager=False)
        df = ctx.execute(sql).collect()
    except Exception as exc:  # polars raises SQLInterfaceError, ColumnNotFoundError, ComputeError...
        msg = " ".join(str(exc).split())
        raise QueryError(f"{type(exc).__name__}: {msg[:300]}", "query") from None
    if fmt == "parquet":
        try:
            df.write_parquet(output)
        except OSError as exc:
            raise QueryError(f"cannot write ({exc.strerror or exc})", str(output), "--output") from None
        return f"wrote {df.height} rows to {output}\n"
    if fmt == "csv":
        nested = [c for c, t in df.schema.items() if t.is_nested()]
        if nested:
            raise QueryError(f"CSV cannot hold list columns ({', '.join(nested[:5])}); select scalar columns or use --format json|parquet", "--format")
        return df.write_csv()
    if fmt == "json":
        return df.write_json() + "\n"
    with pl.Config(tbl_rows=50, tbl_cols=20, fmt_str_lengths=40, tbl_width_chars=200):
        return str(df) + "\n"


def schema_markdown(robot: str) -> str:
    """Markdown tables of the datasets' columns (name, type, unit, meaning) for a robot's config."""
    from pipeline.model.config import load_config
    from pipeline.datasets.schema import capability_columns, dcc_columns

    cfg = load_config(robot)
    buf = io.StringIO()
    for title, cols in (("capability", capability_columns(cfg.robot.n, cfg.robot.n_linear, cfg.levels, cfg.points, m=cfg.robot.n_task)), ("dcc", dcc_columns())):
        buf.write(f"\n`{title}/` ({cfg.robot.name})\n\n| column | type | unit | meaning |\n|---|---|---|---|\n")
        for c in cols:
            buf.write(f"| `{c.name}` | {c.type} | {c.unit} | {c.description} |\n")
    return buf.getvalue()

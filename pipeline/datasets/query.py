"""SQL over the datasets (``python -m pipeline query``), with Polars lazy scans."""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import TYPE_CHECKING, cast

import polars as pl

from pipeline.datasets.storage import (
    DATASETS,
    Location,
    default_out,
    out_location,
    reads_output,
    scan_parts,
    storage_errors,
    write_atomic,
)
from pipeline.errors import OutputError, QueryError
from pipeline.model.config import RunConfig
from pipeline.model.robot import SIMPLE_NAME

if TYPE_CHECKING:
    from pipeline.model.taskgrid import TaskGrid

FORMATS = ("table", "csv", "json", "parquet")


TABLES = (*DATASETS, "stats", "taskspace", "voxels")  # the last two: task-space maps (pipeline.datasets.taskspace)

#: A column name that Polars SQL and DuckDB accept without quotes.
PLAIN_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def resolve_out(out: str) -> Location:
    """A robot name (``outputs/<name>``), a path to an output directory, or an object-store URL."""
    p = out_location(out)
    if isinstance(p, Path) and not p.is_dir() and (SIMPLE_NAME.fullmatch(out) or out.endswith(".toml")):
        p = default_out(out)
    if not (p / "capability").is_dir():
        raise QueryError(
            "no datasets here; run `python -m pipeline map ROBOT` first (or give an output directory)", str(p)
        )
    return p


def _check_complete(out: Location, allow_partial: bool) -> None:
    """Refuse an incomplete map (exit 2, how complete it is) unless ``allow_partial``."""
    import sys

    from pipeline.datasets.derived import require_complete

    _, warning = require_complete(out, allow_partial)
    if warning:
        print(warning, file=sys.stderr)


def _stats_current(where: Location, frames: dict, sql: str) -> dict[str, OutputError]:
    """Refuse (one line, exit 2) a query naming the ``stats`` table when the stats are stale or
    incomplete (:func:`pipeline.datasets.derived.require_fresh`); otherwise a stale ``stats``
    is left out of the tables, and the refusal returned (``{"stats": error}``), raised when the
    query fails on the missing table however it was spelled."""
    from pipeline.datasets.derived import require_fresh, stale_reason
    from pipeline.datasets.manifest import Manifest

    man = Manifest.load(where)
    if man is None or stale_reason(where / "stats", man, out=where) is None:  # None: refused by _check_complete
        return {}
    del frames["stats"]
    try:
        require_fresh(where, man, [where / "stats"])
    except OutputError as exc:
        if re.search(r"\bstats\b", sql, re.I):
            raise
        return {"stats": exc}
    return {}


def _warn_other_stats_settings(where: Location) -> None:
    """A warning line on stderr when the ``stats`` a query reads were built with ``[stats]``
    settings other than the run's config's (:func:`pipeline.datasets.derived.stats_settings_problem`,
    which ``verify`` reports): whole and from this run's parts, so not refused, but said."""
    import sys

    from pipeline.datasets.derived import stats_hash, stats_settings_problem
    from pipeline.datasets.manifest import Manifest
    from pipeline.errors import DcmapError
    from pipeline.model.config import load_config

    man = Manifest.load(where)
    if man is None:
        return
    try:
        want = stats_hash(load_config(*man.robot_config()).stats)
    except DcmapError:  # the config is gone or changed beyond loading: verify says so
        return
    line = stats_settings_problem(where, man.robot or "ROBOT", want)
    if line:
        print(f"warning: {line}", file=sys.stderr)


#: Polars' refusal of a file-reading table function or COPY in a sandboxed :class:`pl.SQLContext`.
FILES_DISABLED = re.compile(r"(reading|writing) files is disabled", re.I)


def sandboxed(frames: dict[str, pl.LazyFrame]) -> pl.SQLContext:
    """A SQL context over ``frames`` only: Polars' file-reading table functions (``read_csv``,
    ``read_parquet``, ``read_json``, ``read_ipc``, quoted file paths as tables) and ``COPY ... TO``
    are disabled by Polars itself (``allow_file_reads=False, allow_file_writes=False``), however the
    query spells them (spaces, subqueries, joins, CTEs): no string matching."""
    return pl.SQLContext(frames=frames, eager=False, allow_file_reads=False, allow_file_writes=False)


def error_line(exc: BaseException) -> str:
    """One line of a Polars error: its first paragraph (Polars appends the SQL statement and a
    caret diagram; the query is the user's own, not worth repeating)."""
    text = str(exc).split("\n\n")[0]
    text = re.split(r"\s*(In the SQL statement:|SQL at line \d)", text)[0]
    return " ".join(text.split())


def output_file(output: str | Location, run: Location) -> Location:
    """The ``--output`` file, through the one input gate (:func:`out_location`): refused inside any
    map run folder (``run`` itself, or a folder with a ``manifest.json`` above it), where it could
    replace the run's manifest or a part."""
    from pipeline.datasets.storage import inside_run

    loc = out_location(output, "--output")
    holder = inside_run(loc, run)
    if holder is not None:
        raise QueryError(
            f"is inside the map run folder {holder}; write the result outside any run folder", str(loc), "--output"
        )
    return loc


def scan(out: Location) -> dict[str, pl.LazyFrame]:
    """Lazy frames of the tables ``capability``, ``dcc`` and (when computed) ``stats``; of a
    task-space map also ``taskspace`` and ``voxels``."""
    frames = {}
    for ds in TABLES:
        files: list[Location] = sorted((out / ds).glob("part-*.parquet"))
        if files:
            frames[ds] = scan_parts(files)
    return frames


def older_schema(frames: dict[str, pl.LazyFrame]) -> list[str]:
    """Column names that need quoting: written by an older schema (level tags with '.')."""
    bad = []
    for lf in frames.values():
        try:
            names = lf.collect_schema().names()
        except Exception:
            continue
        bad += [n for n in names if not PLAIN_NAME.fullmatch(n)]
    return bad


@storage_errors
@reads_output
def run_query(
    sql: str, out: str, fmt: str = "table", output: str | Location | None = None, allow_partial: bool = False
) -> str:
    """Run ``sql`` against the tables ``capability``, ``dcc`` and ``stats`` of the output
    ``out`` (robot name, directory or URL) and render it as ``fmt``. An incomplete map is
    refused unless ``allow_partial``."""
    _check_request(sql, fmt, output)
    where = resolve_out(out)
    _check_complete(where, allow_partial)
    frames = scan(where)
    stale = _stats_current(where, frames, sql) if "stats" in frames else {}
    if "stats" in frames and re.search(r"\bstats\b", sql, re.I):
        _warn_other_stats_settings(where)
    target = None if output is None else output_file(output, where)
    return _render(_execute(sql, frames, where, stale), fmt, target)


def _check_request(sql: str, fmt: str, output: str | Location | None) -> None:
    """A known ``fmt`` (parquet with an ``output`` file) and a read-only query (SELECT or WITH)."""
    if fmt not in FORMATS:
        raise QueryError(f"expected one of {', '.join(FORMATS)}, got {fmt!r}", "--format")
    if fmt == "parquet" and output is None:
        raise QueryError("--format parquet needs --output FILE", "--output")
    words = sql.split(None, 1)
    if not words or words[0].upper() not in ("SELECT", "WITH", "(SELECT", "("):
        raise QueryError("only SELECT (or WITH ... SELECT) queries are supported: the datasets are read-only", "query")


def _execute(sql: str, frames: dict, where: Location, stale: dict) -> pl.DataFrame:
    """``sql`` over the lazy ``frames`` in the sandbox (no file reads or writes); a Polars error as
    one QueryError (a file-reading function, a ``stale`` table the query names, an older schema)."""
    try:
        df = sandboxed(frames).execute(sql).collect()
    except Exception as exc:  # polars raises SQLInterfaceError, ColumnNotFoundError, ComputeError...
        msg = error_line(exc)
        if FILES_DISABLED.search(msg):
            raise QueryError(
                f"the query reads only this run's tables ({', '.join(sorted(frames))}); file-reading table "
                "functions (read_csv, read_parquet, ...), quoted file paths and COPY are refused",
                "query",
            ) from None
        if "stats" in stale and re.search(r"\bstats\b", msg):
            raise stale["stats"] from None
        old = older_schema(frames)
        if old:
            raise QueryError(
                f"this output was written by an older schema (columns such as {old[0]!r} need quoting); "
                f"rebuild it with `python -m pipeline map ROBOT --out {where} --overwrite` "
                f"({type(exc).__name__}: {msg[:150]})",
                str(where),
            ) from None
        raise QueryError(f"{type(exc).__name__}: {msg[:300]}", "query") from None
    return df


def _render(df: pl.DataFrame, fmt: str, target: Location | None) -> str:
    """``df`` as ``fmt`` text (table, csv, json), or written atomically to ``target`` (parquet)."""
    if fmt == "parquet":
        assert target is not None  # refused above: --format parquet needs --output
        write_atomic(df.to_arrow(), target)
        return f"wrote {df.height} rows to {target}\n"
    if fmt == "csv":
        nested = [c for c, t in df.schema.items() if t.is_nested()]
        if nested:
            raise QueryError(
                f"CSV cannot hold list columns ({', '.join(nested[:5])}); select scalar columns or use --format "
                "json|parquet",
                "--format",
            )
        return df.write_csv()
    if fmt == "json":
        return df.write_json() + "\n"
    with pl.Config(tbl_rows=50, tbl_cols=20, fmt_str_lengths=40, tbl_width_chars=200):
        return str(df) + "\n"


def _task_tables(cfg: RunConfig) -> list[tuple[str, list]]:
    """The ``taskspace`` and ``voxels`` columns of a task-space map's config (none otherwise)."""
    if cfg.grid.kind != "task":
        return []
    from pipeline.datasets.taskspace import taskspace_columns, voxel_columns

    rob = cfg.robot
    return [
        ("taskspace", taskspace_columns(rob.n, cast("TaskGrid", cfg.grid).position_only, rob.prismatic)),
        ("voxels", voxel_columns(rob.n_angular, cfg.points, cfg.payload_capacity is not None)),
    ]


def schema_markdown(robot: str | RunConfig) -> str:
    """Markdown tables of the datasets' columns (name, type, unit, meaning) for a robot's config (a
    name or path, or the loaded config): ``capability/``, ``dcc/``, the task-space tables of a
    task-space map, and ``check/`` and ``retime/`` of a trajectory of that arm (every unit as the
    arm's joints and motors give it: m, N for a prismatic joint and its linear motor), then the
    table of the quantities the code, the columns and the recording name differently."""
    from pipeline.datasets.schema import (
        arm_capability_columns,
        check_columns,
        dcc_columns,
        names_markdown,
        retime_columns,
    )
    from pipeline.model.config import load_config

    cfg = robot if isinstance(robot, RunConfig) else load_config(robot)
    buf = io.StringIO()
    for title, cols in (
        (
            "capability",
            arm_capability_columns(cfg.robot, cfg.levels, cfg.points, payload=cfg.payload_capacity is not None),
        ),
        ("dcc", dcc_columns()),
        *_task_tables(cfg),
        ("check", check_columns(cfg.robot.n, cfg.robot.prismatic, cfg.robot.linear_motors)),
        ("retime", retime_columns(cfg.robot.n, cfg.robot.prismatic, cfg.robot.linear_motors)),
    ):
        buf.write(f"\n`{title}/` ({cfg.robot.name})\n\n| column | type | unit | meaning |\n|---|---|---|---|\n")
        for c in cols:
            buf.write(f"| `{c.name}` | {c.type} | {c.unit} | {c.description} |\n")
    buf.write("\nOne quantity, three names (the code's result field, the column, the Rerun entity leaf)\n\n")
    buf.write(names_markdown())
    return buf.getvalue()

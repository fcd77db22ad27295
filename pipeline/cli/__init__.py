"""The command line: ``python -m pipeline`` / ``dcmap``.

Every usage mistake and user error ends in one line on stderr (``error: …``, at most one hint
line) and exit code 2, before anything is written; see :mod:`pipeline.cli.app` for every exit
code. Shell completion: ``dcmap --install-completion`` (bash, zsh, fish, PowerShell).
"""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline import jsonio
from pipeline.cli.app import allow_partial_option, app, flag, main, quiet, quiet_option
from pipeline.errors import InputError
from pipeline.model.config import parse_numbers

__all__ = ["app", "main"]

ROBOT_HELP = "built-in robot (see `robots`) or a path to a .toml"


def robot_arg(help: str = ROBOT_HELP):
    return typer.Argument(..., metavar="ROBOT", help=help, show_default=False)


@app.command("map")
def map_cmd(
    robot: str = robot_arg("built-in robot (configs/<ROBOT>.toml, see `robots`) or a path to a .toml"),
    config: Path | None = typer.Option(None, metavar="PATH", help="run config TOML (default: configs/<ROBOT>.toml)"),
    out: str | None = typer.Option(
        None,
        metavar="DIR|URL",
        help=(
            "output directory or object-store URL: s3://BUCKET/PREFIX, gs://, abfs://, file:// (default: "
            "outputs/<robot>)"
        ),
    ),
    actuators: list[str] | None = typer.Option(
        None, "--actuators", metavar="SET", help="actuator set to map, repeatable (default: all in the config)"
    ),
    scheduler: str = typer.Option(
        "processes",
        metavar="SCHED",
        help="processes | threads | sync | tcp://HOST:PORT (an existing dask distributed scheduler)",
    ),
    workers: int | None = typer.Option(None, metavar="N", help="local Dask workers (default: CPU count)"),
    chunk: int | None = typer.Option(
        None, metavar="N", help="configurations per task (default: the config's run.chunk)"
    ),
    no_velocity: bool = flag("do not compute the velocity terms C (Coriolis) per configuration", "--no-velocity"),
    columns: str = typer.Option(
        "full", metavar="full|summary", help="summary drops the list columns, for very large grids"
    ),
    overwrite: bool = flag(
        "replace an output directory that holds a different run (removes its derived outputs too)", "--overwrite"
    ),
    quiet_: bool = quiet_option(),
):
    """Map the DCE over the configuration grid x actuator sets; write Parquet datasets.

    Output (outputs/ROBOT/): capability/ (one row per configuration x actuator set), dcc/ (one row
    per DCC segment), manifest.json. Units: SI, in each Parquet field's metadata. A re-run resumes;
    Ctrl-C stops cleanly (exit 130) and the same command resumes.
    """
    from pipeline.jobs.mapping import run_map

    quiet(quiet_)
    if columns not in ("full", "summary"):
        raise InputError(f"expected full or summary, got {columns!r}", "--columns")
    if scheduler.startswith("tcp://") and (not out or "://" not in out or out.startswith("file://")):
        typer.echo(
            "warning: --out is a local path: on a cluster of several hosts every worker must see it (a shared file "
            "system); "
            "use an object store, e.g. --out s3://BUCKET/PREFIX",
            err=True,
        )
    s = run_map(
        robot,
        str(config) if config else None,
        out,
        actuators,
        scheduler,
        workers,
        chunk,
        not no_velocity,
        columns == "summary",
        overwrite,
        not quiet_,
    )
    if s.outside_limits:
        typer.echo(
            f"warning: {s.outside_limits} rows have joint angles outside the URDF limits (computed anyway; column "
            "within_limits = false)",
            err=True,
        )
    typer.echo(
        f"mapped {s.configurations} configurations: {s.tasks} parts ({s.skipped} already complete), {s.rows} rows "
        "written "
        f"in {s.seconds:.2f} s ({s.rate:,.0f} rows/s); {len(s.files)} part files; flagged: {s.singular} singular, "
        f"{s.gravity_infeasible} gravity-infeasible"
    )


@app.command("inspect")
def inspect_cmd(
    robot: str = robot_arg(),
    q: str = typer.Option(
        ..., "--q", metavar="Q1,...,QN", help="joint angles, comma-separated, rad", show_default=False
    ),
    actuators: str | None = typer.Option(
        None, "--actuators", metavar="SET", help="actuator set name from the config (default: the robot's)"
    ),
    point: str | None = typer.Option(
        None,
        "--point",
        metavar="VD,WD,F,M,V,W[,KG]",
        help="performance point (m/s^2, rad/s^2, N, N*m, m/s, rad/s), optionally carrying a payload (kg)",
    ),
    as_json: bool = flag("print JSON (the only format for now)", "--json"),
    quiet_: bool = quiet_option(),
):
    """Every intermediate of one configuration as JSON, SI units (A, g, J, G, E, DCE, DCC, alpha, ...;
    the payload capacity in kg when the config has a [payload_capacity] table)."""
    import numpy as np

    from pipeline.datasets.inspect_json import inspect_dict
    from pipeline.dce.capability import evaluate
    from pipeline.model.config import load_config, parse_point_text
    from pipeline.model.robot import load_robot, read_toml, spec_path

    rob = load_robot(robot)
    qv = np.array([parse_numbers(q, "--q", rob.n)])
    # The run config is needed only for a named actuator set or a [payload_capacity] table: load it once.
    needs_config = bool(actuators) or "payload_capacity" in read_toml(spec_path(robot))
    cfg = load_config(robot) if needs_config else None
    settings = cfg.payload_capacity if cfg is not None else None
    acts = cfg.actuator_set(actuators) if cfg is not None and actuators else rob.actuators
    points = (parse_point_text(point, "--point", "point", allow_zero=True),) if point else ()
    cap = evaluate(rob, qv, acts, velocity=True, points=points, payload_capacity=settings)
    typer.echo(jsonio.dumps(inspect_dict(cap, cap.payload, settings)))


@app.command("query")
def query_cmd(
    args: list[str] = typer.Argument(
        ...,
        metavar="TARGET SQL",
        show_default=False,
        help="TARGET: a robot name (outputs/ROBOT), an output directory or a URL; "
        "SQL: a SELECT over the tables capability, dcc and stats (Polars SQL)",
    ),
    out: str | None = typer.Option(None, "--out", metavar="TARGET", help="the older form: query SQL --out TARGET"),
    fmt: str = typer.Option("table", "--format", metavar="FORMAT", help="table | csv | json | parquet"),
    output: Path | None = typer.Option(None, "--output", metavar="FILE", help="file for --format parquet"),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
):
    """Run SQL over the datasets with Polars (lazy scans: large datasets are not loaded whole).

    Example: query puma560 "SELECT actuator_set, AVG(alpha_pct) FROM capability GROUP BY actuator_set"
    """
    from pipeline.datasets.query import run_query

    hint = 'give the target first: query ROBOT "SELECT ..." (ROBOT, an output directory or a URL)'
    if out is not None:
        if len(args) != 1:
            raise InputError(f"with --out, give only the SQL; {hint}", "query")
        target, sql = out, args[0]
    elif len(args) == 2:
        target, sql = args
    elif len(args) == 1:
        words = args[0].split(None, 1)
        looks_sql = bool(words) and words[0].upper().lstrip("(") in ("SELECT", "WITH", "")
        raise InputError(f"{'no target' if looks_sql or ' ' in args[0] else 'no SQL'}; {hint}", "query")
    else:
        raise InputError(f"expected TARGET and SQL, got {len(args)} arguments; {hint}", "query")
    typer.echo(run_query(sql, target, fmt, output, allow_partial=allow_partial), nl=False)


@app.command("schema")
def schema_cmd(robot: str = typer.Argument("puma560", metavar="ROBOT", help=ROBOT_HELP), quiet_: bool = quiet_option()):
    """Print the datasets' columns with types and units as Markdown tables (the docs' dataset reference)."""
    from pipeline.datasets.query import schema_markdown

    typer.echo(schema_markdown(robot))


@app.command("robots")
def robots_cmd(quiet_: bool = quiet_option()):
    """List the built-in robots, one line each: name, joints, task, grid size, actuator sets."""
    from pipeline.cli.starter import robots_lines

    for line in robots_lines():
        typer.echo(line)


@app.command("init")
def init_cmd(
    robot: str = robot_arg("built-in robot to start from (see `robots`)"),
    to: Path = typer.Option(..., "--to", metavar="FILE", help="the config file to write (.toml)", show_default=False),
    force: bool = flag("replace FILE if it exists", "--force"),
    quiet_: bool = quiet_option(),
):
    """Write an annotated run config to start from: the robot's spec, a random-grid example,
    actuator sets, levels and points. Map it with `map FILE`."""
    from pipeline.cli.starter import write_starter

    path = write_starter(robot, to, force)
    typer.echo(f"wrote {path}; edit it, then run `python -m pipeline map {path}`")


# The other command groups register on the same app, after the core commands (help order).
from pipeline.cli import check, compare, reliability, selection, visual  # noqa: E402,F401

"""The command line: ``python -m pipeline`` / ``dcmap``.

Every user error ends in one line on stderr and exit code 2, before anything is written.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import List, Optional

import typer

from pipeline.cli.app import app
from pipeline.model.config import parse_numbers
from pipeline import jsonio
from pipeline.errors import DcmapError, InputError


@app.command("map")
def map_cmd(
    robot: str = typer.Argument(..., help="built-in robot (configs/<ROBOT>.toml) or a path to a .toml"),
    config: Optional[Path] = typer.Option(None, help="run config TOML (default: configs/<ROBOT>.toml)"),
    out: Optional[str] = typer.Option(None, help="output directory or object-store URL: s3://BUCKET/PREFIX, gs://, abfs://, file:// (default: outputs/<robot>)"),
    actuators: Optional[List[str]] = typer.Option(None, "--actuators", help="actuator set name(s) to map (default: all in the config)"),
    scheduler: str = typer.Option("processes", help="processes | threads | sync | tcp://HOST:PORT (an existing dask distributed scheduler)"),
    workers: Optional[int] = typer.Option(None, help="local Dask workers (default: CPU count)"),
    chunk: Optional[int] = typer.Option(None, help="configurations per task (default: the config's run.chunk)"),
    velocity: bool = typer.Option(True, help="compute the velocity terms C (Coriolis) per configuration"),
    columns: str = typer.Option("full", help="full | summary (summary drops the list columns, for very large grids)"),
    overwrite: bool = typer.Option(False, help="replace an output directory that holds a different run"),
    quiet: bool = typer.Option(False, help="no progress bar"),
):
    """Map the DCE over the configuration grid x actuator sets; write Parquet datasets.

    Output (outputs/ROBOT/): capability/ (one row per configuration x actuator set), dcc/ (one row
    per DCC segment), manifest.json. Units: SI, in each Parquet field's metadata.
    """
    from pipeline.jobs.mapping import run_map

    if columns not in ("full", "summary"):
        raise InputError(f"expected full or summary, got {columns!r}", "--columns")
    if scheduler.startswith("tcp://") and (not out or "://" not in out or out.startswith("file://")):
        typer.echo("warning: --out is a local path: on a cluster of several hosts every worker must see it (a shared file system); "
                   "use an object store, e.g. --out s3://BUCKET/PREFIX", err=True)
    s = run_map(robot, str(config) if config else None, out, actuators, scheduler, workers, chunk, velocity,
                columns == "summary", overwrite, not quiet)
    if s.outside_limits:
        typer.echo(f"warning: {s.outside_limits} rows have joint angles outside the URDF limits (computed anyway; column within_limits = false)", err=True)
    typer.echo(
        f"mapped {s.configurations} configurations: {s.tasks} tasks ({s.skipped} already complete), {s.rows} rows written "
        f"in {s.seconds:.2f} s ({s.rate:,.0f} rows/s); {len(s.files)} part files; flagged: {s.singular} singular, "
        f"{s.gravity_infeasible} gravity-infeasible"
    )


@app.command("inspect")
def inspect_cmd(
    robot: str = typer.Argument(..., help="built-in robot or path to a .toml"),
    q: str = typer.Option(..., "--q", help="joint angles, comma-separated, rad"),
    actuators: Optional[str] = typer.Option(None, "--actuators", help="actuator set name from the config (default: the robot's)"),
    point: Optional[str] = typer.Option(None, "--point", help="performance point 'vd,wd,F,M,v,w[,payload]' (m/s^2, rad/s^2, N, N*m, m/s, rad/s, kg)"),
    as_json: bool = typer.Option(False, "--json", help="print JSON (the only format for now)"),
):
    """Every intermediate of one configuration as JSON, SI units (A, g, J, G, E, DCE, DCC, alpha, ...;
    the payload capacity in kg when the config has a [payload_capacity] table)."""
    import numpy as np

    from pipeline.dce.capability import evaluate
    from pipeline.model.config import load_config, parse_point_text
    from pipeline.datasets.inspect_json import inspect_dict
    from pipeline.model.robot import load_robot, read_toml, spec_path

    rob = load_robot(robot)
    qv = np.array([parse_numbers(q, "--q", rob.n)])
    acts = rob.actuators
    settings = load_config(robot).payload_capacity if "payload_capacity" in read_toml(spec_path(robot)) else None
    if actuators:
        acts = load_config(robot).actuator_set(actuators)
    points = (parse_point_text(point, "--point", "point", allow_zero=True),) if point else ()
    cap = evaluate(rob, qv, acts, velocity=True, points=points, payload_capacity=settings)
    typer.echo(jsonio.dumps(inspect_dict(cap, cap.payload, settings)))


@app.command("query")
def query_cmd(
    sql: str = typer.Argument(..., help="SQL over the tables 'capability' and 'dcc' (Polars SQL)"),
    out: str = typer.Option("puma560", "--out", help="robot name (outputs/ROBOT), a path to an output directory, or an s3:// (gs://, abfs://) URL"),
    fmt: str = typer.Option("table", "--format", help="table | csv | json | parquet"),
    output: Optional[Path] = typer.Option(None, "--output", help="file for --format parquet (default: stdout for text formats)"),
):
    """Run SQL over the datasets with Polars (lazy scans: large datasets are not loaded whole)."""
    from pipeline.datasets.query import run_query

    typer.echo(run_query(sql, out, fmt, output), nl=False)


@app.command("schema")
def schema_cmd(robot: str = typer.Argument("puma560")):
    """Print the datasets' columns with types and units as Markdown tables (for the README)."""
    from pipeline.datasets.query import schema_markdown

    typer.echo(schema_markdown(robot))


# The other command groups register on the same app, after the core commands (help order).
from pipeline.cli import reliability, selection, visual  # noqa: E402,F401


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the app, turning domain errors into one line and exit code 2."""
    try:
        app(args=argv, standalone_mode=False)
    except InputError as exc:
        typer.echo(f"error: {exc.one_line()}", err=True)
        sys.exit(2)
    except DcmapError as exc:
        typer.echo(f"error: {' '.join(str(exc).split())}", err=True)
        sys.exit(1)
    except SystemExit:
        raise
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.exceptions.UsageError):
            typer.echo(f"error: {' '.join(exc.format_message().split())}", err=True)
            sys.exit(2)
        if isinstance(exc, click.exceptions.Abort):
            sys.exit(130)
        raise

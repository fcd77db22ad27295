"""The command line: ``python -m pipeline`` / ``dcmap``.

Every usage mistake and user error ends in one line on stderr (``error: …``, at most one hint
line) and exit code 2, before anything is written; see :mod:`pipeline.cli.app` for every exit
code. Shell completion: ``dcmap --install-completion`` (bash, zsh, fish, PowerShell).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline import jsonio
from pipeline.cli.app import allow_partial_option, app, flag, main, quiet, quiet_option
from pipeline.errors import InputError
from pipeline.model.config import parse_numbers

if TYPE_CHECKING:
    from pipeline.jobs.mapping import Summary

__all__ = ["app", "main"]

ROBOT_HELP = "built-in robot (see `robots`) or a path to a .toml"


def robot_arg(help: str = ROBOT_HELP) -> Any:  # typer.Argument's parameter info
    return typer.Argument(..., metavar="ROBOT", help=help, show_default=False)


_MAP_OUT = (
    "output directory or object-store URL: s3://BUCKET/PREFIX, gs://, abfs://, file:// (default: outputs/<robot>)"
)
_MAP_SCHEDULER = "processes | threads | sync | tcp://HOST:PORT (an existing dask distributed scheduler)"
_MAP_OVERWRITE = (
    "replace an output directory that holds a different run: removes only dcmap's files there (parts, manifest, "
    "derived outputs); refused where other files are not verifiably dcmap's"
)
# map's options, one line each in map_cmd's signature
_MapRobot = Annotated[str, robot_arg("built-in robot (configs/<ROBOT>.toml, see `robots`) or a path to a .toml")]
_Config = Annotated[Path | None, typer.Option(metavar="PATH", help="run config TOML (default: configs/<ROBOT>.toml)")]
_Out = Annotated[str | None, typer.Option(metavar="DIR|URL", help=_MAP_OUT)]
_Actuators = Annotated[
    list[str] | None,
    typer.Option("--actuators", metavar="SET", help="actuator set to map, repeatable (default: all in the config)"),
]
_Scheduler = Annotated[str, typer.Option(metavar="SCHED", help=_MAP_SCHEDULER)]
_Workers = Annotated[int | None, typer.Option(metavar="N", help="local Dask workers (default: CPU count)")]
_Chunk = Annotated[
    int | None, typer.Option(metavar="N", help="configurations per task (default: the config's run.chunk)")
]
_NoVelocity = Annotated[
    bool,
    typer.Option(
        "--no-velocity", help="do not compute the velocity terms C (Coriolis) per configuration", show_default=False
    ),
]
_Columns = Annotated[
    str, typer.Option(metavar="full|summary", help="summary drops the list columns, for very large grids")
]
_Overwrite = Annotated[bool, typer.Option("--overwrite", help=_MAP_OVERWRITE, show_default=False)]


@app.command("map")
def map_cmd(
    robot: _MapRobot,
    config: _Config = None,
    out: _Out = None,
    actuators: _Actuators = None,
    scheduler: _Scheduler = "processes",
    workers: _Workers = None,
    chunk: _Chunk = None,
    no_velocity: _NoVelocity = False,
    columns: _Columns = "full",
    overwrite: _Overwrite = False,
    quiet_: bool = quiet_option(),
) -> None:
    """Map the DCE over the configuration grid x actuator sets; write Parquet datasets.

    Output (outputs/ROBOT/): capability/ (one row per configuration x actuator set), dcc/ (one row
    per DCC segment), manifest.json. Units: SI, in each Parquet field's metadata. A re-run resumes;
    Ctrl-C stops cleanly (exit 130) and the same command resumes.
    """
    from pipeline import api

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
    s = api.run_map(
        api.load_config(robot, config),
        out=out,
        scheduler=scheduler,
        workers=workers,
        actuator_sets=actuators,
        chunk=chunk,
        velocity=not no_velocity,
        columns=columns,
        overwrite=overwrite,
        progress=not quiet_,
    ).summary
    for line in s.warnings:
        typer.echo(f"warning: {line}", err=True)
    if s.outside_limits:
        typer.echo(
            f"warning: {s.outside_limits} rows have joint angles outside the URDF limits (computed anyway; column "
            "within_limits = false)",
            err=True,
        )
    for line in map_summary_lines(s):
        typer.echo(line)


def map_summary_lines(s: Summary) -> list[str]:
    """The stdout summary of ``dcmap map`` (a :class:`~pipeline.api` map summary): counts, time, flags,
    and the IK figures of a task-space map."""
    what = "target poses" if s.task is not None else "configurations"
    lines = [
        f"mapped {s.configurations} {what}: {s.tasks} parts ({s.skipped} already complete), {s.rows} rows "
        "written "
        f"in {s.seconds:.2f} s ({s.rate:,.0f} rows/s); {len(s.files)} part files; flagged: {s.singular} singular, "
        f"{s.gravity_infeasible} gravity-infeasible"
    ]
    if s.task is not None:  # a task-space map (pipeline.jobs.taskspace)
        t = s.task
        pct = 100 * t["reached_targets"] / t["targets"] if t["targets"] else 0.0
        lines.append(
            f"task space: {t['targets']} target poses solved this run, {t['reached_targets']} reached ({pct:.1f} %), "
            f"{t['solutions']} IK branches; IK {t['ik_seconds']:.2f} s, DCE {t['dce_seconds']:.2f} s (worker time)"
        )
    return lines


# inspect's options
_Robot = Annotated[str, robot_arg()]
_Q = Annotated[str, typer.Option("--q", metavar="Q1,...,QN", help="joint angles, comma-separated, rad")]
_ACTUATOR_SET = "actuator set name from the config (default: the robot's)"
_ActuatorSet = Annotated[str | None, typer.Option("--actuators", metavar="SET", help=_ACTUATOR_SET)]
_POINT = "performance point (m/s^2, rad/s^2, N, N*m, m/s, rad/s), optionally carrying a payload (kg)"
_Point = Annotated[str | None, typer.Option("--point", metavar="VD,WD,F,M,V,W[,KG]", help=_POINT)]


@app.command("inspect")
def inspect_cmd(
    robot: _Robot,
    q: _Q,
    actuators: _ActuatorSet = None,
    point: _Point = None,
    as_json: bool = flag("print JSON (the only format for now)", "--json"),
    quiet_: bool = quiet_option(),
) -> None:
    """Every intermediate of one configuration as JSON, SI units (A, g, J, G, E, DCE, DCC, alpha, ...;
    the payload capacity in kg when the config has a [payload_capacity] table)."""
    import numpy as np

    from pipeline.datasets.inspect_json import inspect_dict
    from pipeline.dce.capability import evaluate
    from pipeline.model.config import load_config, parse_point_text
    from pipeline.model.robot import load_robot, read_toml, spec_path

    rob = load_robot(robot)
    for line in rob.warnings:
        typer.echo(f"warning: {line}", err=True)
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
) -> None:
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
def schema_cmd(
    robot: str = typer.Argument("puma560", metavar="ROBOT", help=ROBOT_HELP), quiet_: bool = quiet_option()
) -> None:
    """Print the datasets' columns with types and units as Markdown tables (the docs' dataset reference)."""
    from pipeline.datasets.query import schema_markdown

    typer.echo(schema_markdown(robot))


@app.command("robots")
def robots_cmd(quiet_: bool = quiet_option()) -> None:
    """List the built-in robots, one line each: name, joints, task, grid size, actuator sets."""
    from pipeline.cli.starter import robots_lines

    for line in robots_lines():
        typer.echo(line)


@app.command("init")
def init_cmd(
    robot: str | None = typer.Argument(
        None, metavar="[ROBOT]", help="built-in robot or config to start from (see `robots`); or use --urdf"
    ),
    to: Path | None = typer.Option(
        None, "--to", metavar="FILE", help="the config file to write (.toml; with --urdf default ./<robot>.toml)"
    ),
    urdf: str | None = typer.Option(
        None, "--urdf", metavar="FILE", help="write a complete config for this URDF (a path or erd:PACKAGE/...)"
    ),
    frame: str | None = typer.Option(None, "--frame", metavar="NAME", help="with --urdf: the operational frame"),
    root: str | None = typer.Option(None, "--root", metavar="LINK", help="with --urdf: the chain's root link"),
    lock: list[str] | None = typer.Option(
        None, "--lock", metavar="NAME=VALUE", help="with --urdf: lock a joint at VALUE (rad or m), repeatable"
    ),
    free: list[str] | None = typer.Option(
        None, "--free", metavar="NAME", help="with --urdf: keep a joint above the root free, repeatable"
    ),
    samples: float | None = typer.Option(
        None,
        "--samples",
        metavar="N",
        help="with --urdf: configurations of the random grid, 1 to 1000000 (default ~10 s of map)",
    ),
    srdf: str | None = typer.Option(None, "--srdf", metavar="FILE", help="with --urdf: SRDF with rotor parameters"),
    mjcf: str | None = typer.Option(
        None, "--mjcf", metavar="FILE", help="write a complete config for this MJCF (MuJoCo) arm (with --frame)"
    ),
    max_speed: str | None = typer.Option(
        None,
        "--max-speed",
        metavar="V[,V...]",
        help="with --mjcf: joint speed limits (rad/s; m/s for a slide), one value or one per joint; with --urdf: "
        "for chain joints whose <limit velocity> is missing or 0",
    ),
    effort: str | None = typer.Option(
        None,
        "--effort",
        metavar="V[,V...]",
        help="with --urdf: peak torque (N*m; N for a prismatic joint) of chain joints whose <limit effort> is missing "
        "or 0, one value or one per chain joint",
    ),
    xacro_arg: list[str] | None = typer.Option(
        None, "--xacro-arg", metavar="NAME:=VALUE", help="with --urdf FILE.xacro: a xacro argument, repeatable"
    ),
    package_path: list[str] | None = typer.Option(
        None, "--package-path", metavar="NAME=DIR", help="with --urdf FILE.xacro: where package NAME is, repeatable"
    ),
    rotor: str = typer.Option(
        "srdf", "--rotor", metavar="srdf|none", help="with --urdf: rotor inertia from the SRDF (default) or none"
    ),
    repair_inertia: bool = flag(
        "with --urdf: repair invalid inertia tensors (clip the second moment of mass at 0; reported)",
        "--repair-inertia",
    ),
    force: bool = flag("replace FILE if it exists", "--force"),
    quiet_: bool = quiet_option(),
) -> None:
    """Write a run config to start from: `init ROBOT --to FILE` (a built-in robot's spec, a random-grid
    example), or `init --urdf FILE --frame NAME` (a complete config for any arm: the chain to the
    frame, the other joints locked, the URDF's effort/velocity limits as actuators). Map it with `map FILE`."""
    from pipeline.cli.starter import write_starter

    if urdf is None and mjcf is None:
        if robot is None or to is None:
            raise InputError("give ROBOT --to FILE, or --urdf FILE --frame NAME", "init")
        path = write_starter(robot, to, force)
        typer.echo(f"wrote {path}; edit it, then run `python -m pipeline map {path}`")
        return
    if robot is not None:
        raise InputError("give ROBOT or --urdf/--mjcf, not both", "init")
    if urdf is not None and mjcf is not None:
        raise InputError("give --urdf or --mjcf, not both", "init")
    opts = _init_options(locals())
    _print_init(_init_arm(opts, mjcf, max_speed, tuple(xacro_arg or ()), tuple(package_path or ())))


def _init_options(a: dict[str, Any]) -> Any:
    """The InitOptions record of ``init --urdf/--mjcf`` from the command's arguments ``a``."""
    from pipeline.jobs.init_urdf import MAX_SAMPLES, InitOptions

    form = "V[,V...]"
    efforts = tuple(parse_numbers(a["effort"], "--effort", None, "efforts", form)) if a["effort"] else ()
    speeds = (
        tuple(parse_numbers(a["max_speed"], "--max-speed", None, "speeds", form))
        if a["max_speed"] and not a["mjcf"]
        else ()
    )
    samples = a["samples"]
    if samples is not None and not (math.isfinite(samples) and samples == int(samples) and 1 <= samples <= MAX_SAMPLES):
        raise InputError(f"expected a number of configurations in [1, {MAX_SAMPLES}], got {samples:g}", "--samples")
    return InitOptions(
        a["urdf"] or "",
        a["frame"],
        a["to"],
        a["root"],
        tuple(_locks(a["lock"])),
        tuple(a["free"] or ()),
        None if samples is None else int(samples),
        a["srdf"],
        a["force"],
        a["repair_inertia"],
        a["rotor"],
        efforts,
        speeds,
    )


def _init_arm(opts: Any, mjcf: str | None, max_speed: str | None, xacro_arg: tuple, package_path: tuple) -> Any:
    """``init --urdf`` (a URDF or a .xacro file) or ``init --mjcf``: the jobs' result record."""
    from pipeline.jobs.init_urdf import write_urdf_starter

    if mjcf is not None:
        from pipeline.jobs.init_mjcf import write_mjcf_starter

        form = "V[,V...] (rad/s or m/s)"
        speeds = tuple(parse_numbers(max_speed, "--max-speed", None, "speeds", form)) if max_speed else ()
        return write_mjcf_starter(opts, mjcf, speeds)
    if opts.urdf.endswith(".xacro"):
        from pipeline.jobs.init_xacro import write_xacro_starter

        return write_xacro_starter(opts, xacro_arg, package_path)
    return write_urdf_starter(opts)


def _locks(lock: list[str] | None) -> list[tuple[str, float]]:
    """``--lock NAME=VALUE`` items as (name, value) pairs."""
    locks = []
    for item in lock or []:
        name, sep, value = item.partition("=")
        vals = parse_numbers(value, "--lock", 1, name, "NAME=VALUE (rad or m)") if sep else None
        if not vals:
            raise InputError(f"expected NAME=VALUE (rad or m), got {item!r}", "--lock")
        locks.append((name, vals[0]))
    return locks


def _print_init(res: Any) -> None:
    """The chain (stdout), the notes and warnings (stderr), and the summary line of ``init --urdf``."""
    for line in res.chain:
        typer.echo(line)
    for line in res.notes:
        typer.echo(f"note: {line}", err=True)
    for line in res.warnings:
        typer.echo(f"warning: {line}", err=True)
    typer.echo(f"wrote {res.path}: {res.summary}; map it: dcmap map {res.path}")


# The other command groups register on the same app, after the core commands (help order).
from pipeline.cli import check, compare, reliability, selection, taskspace, visual  # noqa: E402,F401

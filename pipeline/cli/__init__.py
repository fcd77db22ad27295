"""The command line: ``python -m pipeline`` / ``dcmap``.

Every usage mistake and user error ends in one line on stderr (``error: …``, at most one hint
line) and exit code 2, before anything is written; see :mod:`pipeline.cli.app` for every exit
code. Shell completion: ``dcmap --install-completion`` (bash, zsh, fish, PowerShell).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pipeline import api
from pipeline.api import parse_numbers
from pipeline.cli.app import allow_partial_option, app, flag, main, note, quiet, quiet_option
from pipeline.cli.options import TARGET_HELP, target
from pipeline.errors import InputError

if TYPE_CHECKING:
    from pipeline.api import Location, Summary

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
    yes: bool = typer.Option(
        False, "--yes", help="map even when the estimate is above 4 GiB of memory or 2 h", show_default=False
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """Map the DCE over the configuration grid x actuator sets; write Parquet datasets.

    Output (outputs/ROBOT/): capability/ (one row per configuration x actuator set), dcc/ (one row
    per DCC segment), manifest.json. Units: SI, in each Parquet field's metadata. A re-run resumes;
    Ctrl-C stops cleanly (exit 130) and the same command resumes.
    """
    quiet(quiet_)
    if columns not in ("full", "summary"):
        raise InputError(f"expected full or summary, got {columns!r}", "--columns")
    if scheduler.startswith("tcp://") and (not out or "://" not in out or out.startswith("file://")):
        typer.echo(f"warning: {LOCAL_OUT}", err=True)
    dest: str | Location | None = out
    if out is None and config is None:  # TARGET's config; a run's name, directory or URL: resume that run
        t = target(robot)
        cfg, dest = t.load_config(), None if t.kind in ("robot", "config") else t.out
    else:  # ROBOT [--config FILE] --out DIR: the config of TARGET (or FILE) mapped into DIR
        cfg = api.load_config(robot, config)
    s = api.run_map(
        cfg,
        out=dest,
        scheduler=scheduler,
        workers=workers,
        actuator_sets=actuators,
        chunk=chunk,
        velocity=not no_velocity,
        columns=columns,
        overwrite=overwrite,
        progress=True,  # drawn only on a terminal, and not with --quiet (the app's or the command's)
        yes=yes,
    ).summary
    for line in s.warnings:
        typer.echo(f"warning: {line}", err=True)
    for line in cfg.robot.notes if cfg.robot.description.in_memory else ():
        note(line)  # an MJCF read by the config: no `init` stated what it ignores (the armature)
    for line in (n for n in cfg.collision_notes() if n.startswith("collisions not checked")):
        note(line)  # once per map (pipeline.model.collision_geometry); not with --quiet
    outside, rows = (s.run.outside_limits, s.run.rows) if s.run is not None else (s.outside_limits, s.rows)
    if outside:
        typer.echo(f"warning: {outside_limits_line(outside, rows)}", err=True)
    for line in map_summary_lines(s):
        typer.echo(line)


#: The warning of a cluster map written to a local path: what it means, and whether to act.
LOCAL_OUT = (
    "--out is a local path: on a cluster of several hosts every worker writes there and must see it. No action "
    "needed on one host or on a shared file system; otherwise use an object store, e.g. --out s3://BUCKET/PREFIX"
)


def outside_limits_line(outside: int, rows: int) -> str:
    """The warning of a map whose grid reaches past the URDF joint limits: what it means, and
    whether to act."""
    return (
        f"{outside} of {rows} rows have joint angles outside the URDF joint limits: the grid spans angles the URDF "
        "does not allow; they are computed anyway and flagged (column within_limits = false). No action needed if "
        "the grid is meant to span them; otherwise narrow [grid] or filter on within_limits"
    )


def map_summary_lines(s: Summary) -> list[str]:
    """The stdout summary of ``dcmap map`` (a :class:`~pipeline.api` map summary): the whole run's
    counts (over every part on disk, also after a resume), then what this call wrote (parts, rows,
    time, flags), and the IK figures of a task-space map."""
    what = "target poses" if s.task is not None else "configurations"
    run = s.run
    lines = []
    if run is not None:
        colliding = "" if run.colliding is None else f", {run.colliding} colliding"
        lines.append(
            f"mapped {s.configurations} {what} x {len(run.sets)} actuator set{'' if len(run.sets) == 1 else 's'}: "
            f"{run.rows} rows in {run.parts} "
            f"capability parts; flagged: {run.singular} singular, {run.gravity_infeasible} gravity-infeasible, "
            f"{run.outside_limits} outside the joint limits{colliding}"
        )
    lines.append(
        f"this call: {s.tasks} parts ({s.skipped} already complete), {s.rows} rows written in {s.seconds:.2f} s "
        f"({s.rate:,.0f} rows/s); flagged: {s.singular} singular, {s.gravity_infeasible} gravity-infeasible; "
        f"{len(s.files)} part files in the run"
    )
    if s.task is not None:  # a task-space map (pipeline.jobs.taskspace)
        t = s.task
        pct = 100 * t["reached_targets"] / t["targets"] if t["targets"] else 0.0
        lines.append(
            f"task space: {t['targets']} target poses solved this run, {t['reached_targets']} reached ({pct:.1f} %), "
            f"{t['solutions']} IK branches; IK {t['ik_seconds']:.2f} s, DCE {t['dce_seconds']:.2f} s (worker time)"
        )
        if t.get("colliding_branches"):
            lines.append(
                f"collisions: {t['colliding_branches']} IK branches dropped, not proven collision-free "
                "(taskspace column collision_dropped)"
            )
    return lines


# inspect's options
_Robot = Annotated[str, typer.Argument(..., metavar="TARGET", help=TARGET_HELP, show_default=False)]
_Q = Annotated[str, typer.Option("--q", metavar="Q1,...,QN", help="joint angles, comma-separated, rad")]
_ACTUATOR_SET = "actuator set name from the config (default: its first [[actuator_sets]] entry)"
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
    the payload capacity in kg when the config has a [payload_capacity] table). The JSON names the
    actuator set used (its config name) and whether q is within the URDF joint limits (a warning
    line on stderr when not)."""
    pt = api.parse_point_text(point, "--point", "point", allow_zero=True) if point else None
    res = api.inspect(target(robot), q, actuators=actuators, point=pt)
    for line in res.warnings:
        typer.echo(f"warning: {line}", err=True)
    typer.echo(api.dumps(res.doc))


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
    output: str | None = typer.Option(
        None, "--output", metavar="FILE", help="file for --format parquet (outside any run folder)"
    ),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
) -> None:
    """Run SQL over the datasets with Polars (lazy scans: large datasets are not loaded whole).

    Example: query puma560 "SELECT actuator_set, AVG(alpha_pct) FROM capability GROUP BY actuator_set"
    """
    hint = 'give the target first: query ROBOT "SELECT ..." (ROBOT, an output directory or a URL)'
    if out is not None:
        if len(args) != 1:
            raise InputError(f"with --out, give only the SQL; {hint}", "query")
        text, sql = out, args[0]
    elif len(args) == 2:
        text, sql = args
    elif len(args) == 1:
        words = args[0].split(None, 1)
        looks_sql = bool(words) and words[0].upper().lstrip("(") in ("SELECT", "WITH", "")
        raise InputError(f"{'no target' if looks_sql or ' ' in args[0] else 'no SQL'}; {hint}", "query")
    else:
        raise InputError(f"expected TARGET and SQL, got {len(args)} arguments; {hint}", "query")
    typer.echo(api.query(target(text), sql, fmt=fmt, output=output, allow_partial=allow_partial), nl=False)
    if out is not None:  # after the result: an error stays one line
        note(f'`query SQL --out TARGET` is deprecated: give the target first, `query {out} "SQL"`')


@app.command("schema")
def schema_cmd(
    robot: str = typer.Argument("puma560", metavar="[TARGET]", help=TARGET_HELP), quiet_: bool = quiet_option()
) -> None:
    """Print the datasets' columns with types and units as Markdown tables (the docs' dataset reference)."""
    typer.echo(api.schema(target(robot)))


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
    no_velocity: bool = flag(
        "with --mjcf and no --max-speed: the arm has no speed limits; write a config that maps without velocity "
        "terms ([run] velocity = false)",
        "--no-velocity",
    ),
    force: bool = flag("replace FILE if it exists", "--force"),
    quiet_: bool = quiet_option(),
) -> None:
    """Write a run config to start from: `init ROBOT --to FILE` (a built-in robot's spec, a random-grid
    example), or `init --urdf FILE --frame NAME` (a complete config for any arm: the chain to the
    frame, the other joints locked, the URDF's effort/velocity limits as actuators). Map it with `map FILE`."""
    if urdf is None and mjcf is None:
        if robot is None or to is None:
            raise InputError("give ROBOT --to FILE, or --urdf FILE --frame NAME", "init")
        path = api.write_starter(robot, to, force)
        typer.echo(f"wrote {path}; edit it, then run `python -m pipeline map {path}`")
        return
    if robot is not None:
        raise InputError("give ROBOT or --urdf/--mjcf, not both", "init")
    if urdf is not None and mjcf is not None:
        raise InputError("give --urdf or --mjcf, not both", "init")
    a = locals()
    _print_init(_init_arm(a, xacro_arg=tuple(xacro_arg or ()), package_path=tuple(package_path or ())))


def _init_arm(a: dict[str, Any], *, xacro_arg: tuple[str, ...], package_path: tuple[str, ...]) -> Any:
    """``init --urdf`` (a URDF or a .xacro file) or ``init --mjcf`` from the command's arguments
    ``a``: the API's result record."""
    form = "V[,V...]"
    efforts = tuple(api.parse_numbers(a["effort"], "--effort", None, "efforts", form)) if a["effort"] else ()
    speeds = tuple(api.parse_numbers(a["max_speed"], "--max-speed", None, "speeds", form)) if a["max_speed"] else ()
    common = {
        "frame": a["frame"],
        "to": a["to"],
        "root": a["root"],
        "locks": tuple(_locks(a["lock"])),
        "free": tuple(a["free"] or ()),
        "samples": a["samples"],
        "force": a["force"],
        "repair_inertia": a["repair_inertia"],
        "effort": efforts,
        "max_speed": speeds,
    }
    if a["mjcf"] is not None:
        return api.init_mjcf(a["mjcf"], no_velocity=a["no_velocity"], **common)
    if a["no_velocity"]:
        raise InputError("--no-velocity is for --mjcf (a URDF gives the speed limits)", "--no-velocity")
    return api.init_urdf(
        a["urdf"], srdf=a["srdf"], rotor=a["rotor"], xacro_args=xacro_arg, package_paths=package_path, **common
    )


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
    """The chain (stdout), the notes (stderr, unless ``--quiet``) and warnings (stderr), and the
    summary line of ``init --urdf``."""
    for line in res.chain:
        typer.echo(line)
    for line in res.notes:
        note(line)
    for line in res.warnings:
        typer.echo(f"warning: {line}", err=True)
    typer.echo(f"wrote {res.path}: {res.summary}; map it: dcmap map {res.path}")


# The other command groups register on the same app, after the core commands (help order).
from pipeline.cli import check, compare, place, reliability, retime, selection, taskspace, visual  # noqa: E402,F401

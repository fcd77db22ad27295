"""Commands: statistical hypersurfaces, Rerun recordings, figures (stats, record, plot, show)."""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline import api
from pipeline.api import DEFAULT_MAX_CONFIGS
from pipeline.cli.app import allow_partial_option, app, note, quiet, quiet_option
from pipeline.cli.options import MapOut, MapRobot, target

_STATS_CONFIG = "TOML whose [stats] table to use (default: the map run's config)"
_RECORD_OUTPUT = "recording file or object-store URL (default: OUT/<robot>.rrd)"
_PLOT_CONFIG_ID = "render the arm of this configuration instead (OUT/figures/arm_<K>)"
_SHOW_CONFIG_ID = "print this configuration instead: pose, capabilities, worst-case directions"


@app.command("stats")
def stats_cmd(
    robot: MapRobot,
    out: MapOut = None,
    config: Path | None = typer.Option(None, "--config", metavar="PATH", help=_STATS_CONFIG),
    scheduler: str = typer.Option("threads", metavar="SCHED", help="Dask scheduler: threads | processes | sync"),
    workers: int | None = typer.Option(None, metavar="N", help="Dask workers (default: CPU count)"),
    allow_partial: bool = allow_partial_option(),
    include_colliding: bool = typer.Option(
        False, "--include-colliding", help="keep the configurations in proven collision (column colliding)"
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """Statistical Dynamic Capability Hypersurfaces over the configurations of a map run.

    Per actuator set and ray of the section (default |v'| m/s^2, |w'| rad/s^2, |v| m/s; each axis
    divided by its reference magnitude, config key stats.reference): min, max, weighted mean, std,
    mean +/- std, quantiles of the distance (dimensionless: the performance-point scale). Writes
    OUT/stats/part-<set>.parquet (units in the field metadata). A Dask tree reduction over the
    capability parts.
    """
    quiet(quiet_)
    s = api.compute_stats(
        target(robot, out),
        config=config,
        scheduler=scheduler,
        workers=workers,
        allow_partial=allow_partial,
        include_colliding=include_colliding,
    )
    excl = ", ".join(f"{k}: {v}" for k, v in s.excluded.items())
    coll = (
        ""
        if s.colliding is None
        else "; in collision excluded (" + ", ".join(f"{k}: {v}" for k, v in s.colliding.items()) + ")"
    )
    typer.echo(
        f"stats: {s.rows} rows ({len(s.sets)} actuator sets x {s.rays} rays) from {s.parts} parts in "
        f"{s.seconds:.2f} s; "
        f"singular excluded ({excl}){coll} -> {s.path}"
    )


@app.command("record")
def record_cmd(
    robot: MapRobot,
    out: MapOut = None,
    output: str | None = typer.Option(None, "--output", metavar="FILE|URL", help=_RECORD_OUTPUT),
    max_configs: int = typer.Option(
        DEFAULT_MAX_CONFIGS,
        "--max-configs",
        metavar="K",
        help="at most K configurations on the timeline: the worst and best per actuator set, then an even spread",
    ),
    all_configs: bool = typer.Option(
        False, "--all", help="record every configuration (ignores --max-configs)", show_default=False
    ),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
) -> None:
    """Write the Rerun recording OUT/<robot>.rrd offline (no viewer); on an object store, read
    the run from it and upload the recording next to the run (or to --output).

    The arm from its URDF (visual meshes or primitives, m) posed per configuration on the 'config'
    timeline, with the worst-case directions at the operational point coloured by limiting
    actuator; workspace clouds coloured by alpha (%) and |v'|_b (m/s^2) (every configuration);
    the DCC of the current configuration (|v'| m/s^2, |w'| rad/s^2 divided by the reference
    magnitudes); alpha/|v'|_b/|w'|_b time series; the statistical hypersurfaces (if `stats` ran).
    Big maps: at most --max-configs configurations go on the timeline (the worst and best alpha,
    |v'|_b, |w'|_b per actuator set, then evenly spaced config ids); it prints which.
    See pipeline/viz/recording.py for the entity paths.
    """
    from pipeline.errors import InputError

    quiet(quiet_)
    if max_configs < 1:
        raise InputError("expected a number >= 1", "--max-configs")
    s = api.record(
        target(robot, out),
        output=output,
        max_configs=None if all_configs else max_configs,
        allow_partial=allow_partial,
    )
    typer.echo(
        f"recorded {s.configs} configurations x {len(s.sets)} actuator sets, {len(s.entities)} entities in "
        f"{s.seconds:.2f} s "
        f"({s.configs / max(s.seconds, 1e-9):,.0f} cfg/s) -> {s.path}"
    )
    assert s.sample is not None  # run_record always sets it (a selection recording has none)
    typer.echo(f"timeline: {s.sample.describe()}")
    for line in s.notes:
        note(line)


@app.command("plot")
def plot_cmd(
    robot: MapRobot,
    out: MapOut = None,
    config_id: int | None = typer.Option(None, "--config-id", metavar="K", help=_PLOT_CONFIG_ID),
    actuators: str | None = typer.Option(
        None, "--actuators", metavar="SET", help="actuator set of the arrows with --config-id (default: the first)"
    ),
    allow_partial: bool = allow_partial_option(),
    include_colliding: bool = typer.Option(
        False, "--include-colliding", help="let the DCC figures pick configurations in proven collision"
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """Figures (PNG 200 dpi + SVG) in OUT/figures/ (uploaded there for an object-store OUT): DCCs
    at rest (|v'| m/s^2, |w'| rad/s^2) of the worst, median and best alpha configurations per
    actuator set (colour = limiting actuator, line style = actuator set), and plane sections of
    the statistical hypersurfaces in SI units (if `stats` ran). With --config-id K: the arm of
    configuration K (links as cylinders, m) and its worst-case arrows, coloured by limiting
    actuator."""
    quiet(quiet_)
    t = target(robot, out)
    if config_id is not None:
        files = api.plot_configuration(t, config_id, actuators=actuators)
        typer.echo(f"wrote {', '.join(str(f) for f in files)}")
        return
    files = api.plot(t, allow_partial=allow_partial, include_colliding=include_colliding)
    coll = "" if files.colliding_excluded is None else f" ({files.colliding_excluded} in proven collision left out)"
    typer.echo(f"wrote {len(files)} figure files -> {t.out / 'figures'}{coll}")


#: Seconds a starting viewer must survive to count as started (a viewer without a usable
#: display exits within a fraction of a second).
VIEWER_GRACE = 3.0


@app.command("show")
def show_cmd(
    robot: MapRobot,
    out: MapOut = None,
    config_id: int | None = typer.Option(None, "--config-id", metavar="K", help=_SHOW_CONFIG_ID),
    quiet_: bool = quiet_option(),
) -> None:
    """Open OUT/<robot>.rrd in the Rerun viewer when a display is available (an object-store OUT:
    downloaded to a temporary file first); otherwise print the file's path or URL (and how to
    open it) and exit 0. A viewer that fails to start is an error (exit 2).
    A recording of another map run is refused (exit 2): rebuild it with `record`. Units: SI (see
    the recording's 'about' entity).

    With --config-id K (no viewer needed): print configuration K's joint angles (deg) and
    operational point (m, world), and per actuator set alpha (%), |v'|_b (m/s^2), |w'|_b
    (rad/s^2), |F| (N), |M| (N*m) with each worst-case direction (unit vector, world axes), its
    limiting actuator and bound."""
    import re
    import shutil
    import subprocess
    import sys
    import tempfile
    import time

    from pipeline.errors import OutputError

    t = target(robot, out)
    o = t.out
    if config_id is not None:
        typer.echo(api.describe_configuration(t, config_id))
        return
    found = api.find_recording(t)
    rrd = found.path
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not (found.viewer and Path(exe).exists()):
        if found.remote:
            typer.echo(
                f"no display: the recording is {rrd}; on a machine with a display, `python -m pipeline show "
                f"{robot} --out {o}` downloads it and opens the viewer (or copy it to a local FILE and run "
                f"`rerun FILE`: rerun opens local files and http(s) URLs, not {str(rrd).split(':', 1)[0]}://)"
            )
        else:
            typer.echo(
                f"no display: the recording is {Path(str(rrd)).resolve()} (open it with `rerun {rrd}` on a machine "
                "with a display)"
            )
        return
    local = api.local_recording(rrd)
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen([exe, str(local)], start_new_session=True, stdout=subprocess.DEVNULL, stderr=log)
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < VIEWER_GRACE:
            time.sleep(0.05)
        if proc.returncode is not None:
            log.seek(0)
            lines = [ln for ln in log.read().decode(errors="replace").splitlines() if "error" in ln.lower()]
            why = (
                " ".join(re.sub(r"\x1b\[[0-9;]*m", "", lines[-1]).split())[:160]
                if lines
                else f"exit code {proc.returncode}"
            )
            raise OutputError(
                f"the Rerun viewer did not start ({why}); the recording is {local.resolve()}: "
                f"open it with `rerun {local}` where a display works",
                str(rrd),
            )
    copy = f", local copy {local}" if local != rrd else ""
    typer.echo(f"opened {rrd} in the Rerun viewer (pid {proc.pid}{copy})")

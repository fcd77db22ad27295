"""Commands: statistical hypersurfaces, Rerun recordings, figures (stats, record, plot, show)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from pipeline.datasets.storage import default_out
from pipeline.cli.app import allow_partial_option, app, quiet, quiet_option

OUT_HELP = "output directory of the map run (default: outputs/<ROBOT>)"


def _out(robot: str, out: Optional[Path]) -> Path:
    return out if out else default_out(robot)


@app.command("stats")
def stats_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR", help=OUT_HELP),
    config: Optional[Path] = typer.Option(None, "--config", metavar="PATH", help="TOML whose [stats] table to use (default: the map run's config)"),
    scheduler: str = typer.Option("threads", metavar="SCHED", help="Dask scheduler: threads | processes | sync"),
    workers: Optional[int] = typer.Option(None, metavar="N", help="Dask workers (default: CPU count)"),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
):
    """Statistical Dynamic Capability Hypersurfaces over the configurations of a map run.

    Per actuator set and ray of the section (default |v'| m/s^2, |w'| rad/s^2, |v| m/s; each axis
    divided by its reference magnitude, config key stats.reference): min, max, weighted mean, std,
    mean +/- std, quantiles of the distance (dimensionless: the performance-point scale). Writes
    OUT/stats/part-<set>.parquet (units in the field metadata). A Dask tree reduction over the
    capability parts.
    """
    from pipeline.jobs.stats import run_stats

    quiet(quiet_)
    s = run_stats(_out(robot, out), str(config) if config else None, scheduler, workers, allow_partial=allow_partial)
    excl = ", ".join(f"{k}: {v}" for k, v in s.excluded.items())
    typer.echo(f"stats: {s.rows} rows ({len(s.sets)} actuator sets x {s.rays} rays) from {s.parts} parts in {s.seconds:.2f} s; "
               f"singular excluded ({excl}) -> {s.path}")


@app.command("record")
def record_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR", help=OUT_HELP),
    output: Optional[Path] = typer.Option(None, "--output", metavar="FILE", help="recording file (default: OUT/<robot>.rrd)"),
    max_configs: Optional[int] = typer.Option(None, "--max-configs", metavar="N", help="record only the first N configurations on the timeline"),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
):
    """Write the Rerun recording OUT/<robot>.rrd offline (no viewer).

    Robot (m) per configuration on the 'config' timeline with worst-case directions, workspace
    clouds coloured by alpha (%) and |v'|_b (m/s^2), the DCC (|v'| m/s^2, |w'| rad/s^2 divided by
    the reference magnitudes), alpha/|v'|_b/|w'|_b time series, and the statistical hypersurfaces
    (if `stats` ran) as meshes. See pipeline/viz/recording.py for the entity paths.
    """
    from pipeline.errors import InputError
    from pipeline.viz.recording import run_record

    quiet(quiet_)
    if max_configs is not None and max_configs < 1:
        raise InputError("expected a number >= 1", "--max-configs")
    s = run_record(_out(robot, out), output, max_configs, allow_partial=allow_partial)
    typer.echo(f"recorded {s.configs} configurations x {len(s.sets)} actuator sets, {len(s.entities)} entities in {s.seconds:.2f} s -> {s.path}")


@app.command("plot")
def plot_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR", help=OUT_HELP),
    allow_partial: bool = allow_partial_option(),
    quiet_: bool = quiet_option(),
):
    """Figures (PNG + SVG) in OUT/figures/: DCCs at rest (|v'| m/s^2, |w'| rad/s^2) of the worst,
    median and best alpha configurations per actuator set, and plane sections of the statistical
    hypersurfaces in SI units (if `stats` ran)."""
    from pipeline.viz.figures import run_plot

    quiet(quiet_)
    files = run_plot(_out(robot, out), allow_partial=allow_partial)
    typer.echo(f"wrote {len(files)} figure files -> {_out(robot, out) / 'figures'}")


#: Seconds a starting viewer must survive to count as started (a viewer without a usable
#: display exits within a fraction of a second).
VIEWER_GRACE = 3.0


@app.command("show")
def show_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml"),
    out: Optional[Path] = typer.Option(None, "--out", metavar="DIR", help=OUT_HELP),
    quiet_: bool = quiet_option(),
):
    """Open OUT/<robot>.rrd in the Rerun viewer when a display is available; otherwise print the
    file's path (and how to open it) and exit 0. A viewer that fails to start is an error (exit 2).
    A recording of another map run is refused (exit 2): rebuild it with `record`."""
    import re
    import shutil
    import subprocess
    import sys
    import tempfile
    import time

    from pipeline.datasets import derived
    from pipeline.datasets.storage import read_manifest
    from pipeline.errors import OutputError
    from pipeline.viz.recording import can_open_viewer

    o = _out(robot, out)
    rrd = o / f"{Path(robot).stem}.rrd"
    if not rrd.is_file():
        found = sorted(o.glob("*.rrd")) if o.is_dir() else []
        if not found:
            raise OutputError("no recording; run `python -m pipeline record ROBOT` first", str(rrd))
        rrd = found[0]
    man = read_manifest(o)
    if man is not None:
        derived.require_fresh(o, man, [rrd])
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if not (can_open_viewer() and Path(exe).exists()):
        typer.echo(f"no display: the recording is {rrd.resolve()} (open it with `rerun {rrd}` on a machine with a display)")
        return
    with tempfile.TemporaryFile() as log:
        proc = subprocess.Popen([exe, str(rrd)], start_new_session=True, stdout=subprocess.DEVNULL, stderr=log)
        t0 = time.monotonic()
        while proc.poll() is None and time.monotonic() - t0 < VIEWER_GRACE:
            time.sleep(0.05)
        if proc.returncode is not None:
            log.seek(0)
            lines = [ln for ln in log.read().decode(errors="replace").splitlines() if "error" in ln.lower()]
            why = " ".join(re.sub(r"\x1b\[[0-9;]*m", "", lines[-1]).split())[:160] if lines else f"exit code {proc.returncode}"
            raise OutputError(f"the Rerun viewer did not start ({why}); the recording is {rrd.resolve()}: "
                              f"open it with `rerun {rrd}` where a display works", str(rrd))
    typer.echo(f"opened {rrd} in the Rerun viewer (pid {proc.pid})")

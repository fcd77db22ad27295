"""Commands: statistical hypersurfaces, Rerun recordings, figures (stats, record, plot, show)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from pipeline.datasets.storage import default_out, out_location
from pipeline.cli.app import app

OUT_HELP = "output directory (or s3://, gs://, abfs:// URL) of the map run (default: outputs/<ROBOT>)"


def _out(robot: str, out: Optional[str]):
    """The output location: ``--out`` (a path or an object-store URL) or ``outputs/<robot>``."""
    return out_location(out) if out else default_out(robot)


def _local_out(robot: str, out: Optional[str], command: str) -> Path:
    """The output directory of ``record``/``plot``/``show``, which write files next to the run:
    local only for now (one-line exit 2 for an object-store URL)."""
    from pipeline.errors import OutputError

    o = _out(robot, out)
    if not isinstance(o, Path):
        raise OutputError(f"`{command}` needs a local output directory for now; copy the run first "
                          f"(e.g. `aws s3 sync {o} DIR`) and pass --out DIR", str(o), "--out")
    return o


@app.command("stats")
def stats_cmd(
    robot: str = typer.Argument(..., help="robot name (its map output is outputs/<ROBOT>)"),
    out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
    config: Optional[Path] = typer.Option(None, "--config", help="TOML whose stats table to use (default: the map run's config)"),
    scheduler: str = typer.Option("threads", help="Dask scheduler: threads | processes | sync"),
    workers: Optional[int] = typer.Option(None, help="Dask workers (default: CPU count)"),
):
    """Statistical Dynamic Capability Hypersurfaces over the configurations of a map run.

    Per actuator set and ray of the section (default |v'| m/s^2, |w'| rad/s^2, |v| m/s; each axis
    divided by its reference magnitude, config key stats.reference): min, max, weighted mean, std,
    mean +/- std, quantiles of the distance (dimensionless: the performance-point scale). Writes
    OUT/stats/part-<set>.parquet (units in the field metadata). A Dask tree reduction over the
    capability parts.
    """
    from pipeline.jobs.stats import run_stats

    s = run_stats(_out(robot, out), str(config) if config else None, scheduler, workers)
    excl = ", ".join(f"{k}: {v}" for k, v in s.excluded.items())
    typer.echo(f"stats: {s.rows} rows ({len(s.sets)} actuator sets x {s.rays} rays) from {s.parts} parts in {s.seconds:.2f} s; "
               f"singular excluded ({excl}) -> {s.path}")


@app.command("record")
def record_cmd(
    robot: str = typer.Argument(..., help="robot name (its map output is outputs/<ROBOT>)"),
    out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
    output: Optional[Path] = typer.Option(None, "--output", help="recording file (default: OUT/<robot>.rrd)"),
    max_configs: Optional[int] = typer.Option(None, "--max-configs", help="record only the first N configurations on the timeline"),
):
    """Write the Rerun recording OUT/<robot>.rrd offline (no viewer).

    Robot (m) per configuration on the 'config' timeline with worst-case directions, workspace
    clouds coloured by alpha (%) and |v'|_b (m/s^2), the DCC (|v'| m/s^2, |w'| rad/s^2 divided by
    the reference magnitudes), alpha/|v'|_b/|w'|_b time series, and the statistical hypersurfaces
    (if `stats` ran) as meshes. See pipeline/recording.py for the entity paths.
    """
    from pipeline.errors import InputError
    from pipeline.viz.recording import run_record

    if max_configs is not None and max_configs < 1:
        raise InputError("expected a number >= 1", "--max-configs")
    s = run_record(_local_out(robot, out, 'record'), output, max_configs)
    typer.echo(f"recorded {s.configs} configurations x {len(s.sets)} actuator sets, {len(s.entities)} entities in {s.seconds:.2f} s -> {s.path}")


@app.command("plot")
def plot_cmd(
    robot: str = typer.Argument(..., help="robot name (its map output is outputs/<ROBOT>)"),
    out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
):
    """Figures (PNG + SVG) in OUT/figures/: DCCs at rest (|v'| m/s^2, |w'| rad/s^2) of the worst,
    median and best alpha configurations per actuator set, and plane sections of the statistical
    hypersurfaces in SI units (if `stats` ran)."""
    from pipeline.viz.figures import run_plot

    files = run_plot(_local_out(robot, out, "plot"))
    typer.echo(f"wrote {len(files)} figure files -> {_local_out(robot, out, 'plot') / 'figures'}")


@app.command("show")
def show_cmd(
    robot: str = typer.Argument(..., help="robot name (its map output is outputs/<ROBOT>)"),
    out: Optional[str] = typer.Option(None, "--out", help=OUT_HELP),
):
    """Open OUT/<robot>.rrd in the Rerun viewer when a display is available; otherwise print the
    file's path (and how to open it) and exit 0. Units: SI (see the recording's 'about' entity)."""
    import shutil
    import subprocess
    import sys

    from pipeline.errors import OutputError
    from pipeline.viz.recording import can_open_viewer

    o = _local_out(robot, out, "show")
    rrd = o / f"{Path(robot).stem}.rrd"
    if not rrd.is_file():
        found = sorted(o.glob("*.rrd")) if o.is_dir() else []
        if not found:
            raise OutputError("no recording; run `python -m pipeline record ROBOT` first", str(rrd))
        rrd = found[0]
    exe = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    if can_open_viewer() and Path(exe).exists():
        subprocess.Popen([exe, str(rrd)], start_new_session=True)
        typer.echo(f"opened {rrd} in the Rerun viewer")
    else:
        typer.echo(f"no display: the recording is {rrd.resolve()} (open it with `rerun {rrd}` on a machine with a display)")

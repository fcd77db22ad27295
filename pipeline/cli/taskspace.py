"""``python -m pipeline voxels ROBOT``: the pictures of a task-space map (pipeline.viz.taskspace)."""

from __future__ import annotations

import typer

from pipeline.cli.app import app, flag, quiet, quiet_option
from pipeline.datasets.storage import default_out, out_location


@app.command("voxels")
def voxels_cmd(
    robot: str = typer.Argument(..., metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml"),
    out: str | None = typer.Option(None, "--out", metavar="DIR|URL", help="the task-space map's output"),
    aggregate: str = typer.Option(
        "acc_lin_max_mean",
        "--aggregate",
        metavar="COLUMN",
        help="voxels/ column to colour by, e.g. acc_lin_max_min (m/s^2), force_max_mean (N), reachable_fraction",
    ),
    actuators: str | None = typer.Option(None, "--actuators", metavar="SET", help="actuator set (default: the first)"),
    y: float | None = typer.Option(None, "--y", metavar="M", help="y of the x-z slice, m (default: the middle layer)"),
    z: float | None = typer.Option(None, "--z", metavar="M", help="z of the x-y slice, m (default: the middle layer)"),
    no_record: bool = flag("figures only, no Rerun recording", "--no-record"),
    quiet_: bool = quiet_option(),
) -> None:
    """Heat maps of a voxel aggregate (x-z slice at y, x-y slice at z, colour bar in its unit) in
    OUT/figures/taskspace_*.png|svg, and the Rerun recording OUT/ROBOT_taskspace.rrd: the voxel
    cloud coloured by the aggregate, the arm at each voxel's best IK branch on the `voxel` timeline."""
    from pipeline.viz.taskspace import record_voxels, voxel_slices

    quiet(quiet_)
    o = out_location(out) if out else default_out(robot)
    files = voxel_slices(o, aggregate, actuator_set=actuators, y=y, z=z)
    if not no_record:
        files.append(record_voxels(o, aggregate, actuator_set=actuators))
    typer.echo(f"wrote {', '.join(str(f) for f in files)}")

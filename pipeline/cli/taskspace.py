"""``python -m pipeline voxels ROBOT``: the pictures of a task-space map (pipeline.viz.taskspace)."""

from __future__ import annotations

import typer

from pipeline import api
from pipeline.cli.app import app, flag, note, quiet, quiet_option
from pipeline.cli.options import MapOut, MapRobot, target


@app.command("voxels")
def voxels_cmd(
    robot: MapRobot,
    out: MapOut = None,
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
    quiet(quiet_)
    t = target(robot, out)
    files = api.voxel_figures(t, aggregate=aggregate, actuators=actuators, y=y, z=z, recording=not no_record)
    typer.echo(f"wrote {', '.join(str(f) for f in files)}")
    for line in () if no_record else api.recording_notes(t):
        note(line)

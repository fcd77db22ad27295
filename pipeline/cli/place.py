"""Command: ``place`` (where to bolt the robot down so that it can do the job)."""

from __future__ import annotations

import math
from pathlib import Path

import typer

from pipeline.cli.app import app, flag, note, quiet, quiet_option


def candidate_lines(rows: list[dict]) -> list[str]:
    """One line per candidate: base pose (m, deg), reached, margin, limiting pose and actuator."""
    out = []
    for r in rows:
        m = r["margin"]
        ms = "-" if m is None else f"{m:.4g}"
        act = r["limiting_actuator"]
        yaw = math.degrees(r["base_yaw"])
        out.append(
            f"  ({r['base_x']:.4g}, {r['base_y']:.4g}, {r['base_z']:.4g}) m, yaw {yaw:7.2f} deg:"
            f" reached {r['reached']:.0%}, margin {ms} (pose {r['limiting_pose']}, "
            f"actuator {'-' if act is None else act}){'' if r['verified'] else ' [estimate]'}"
        )
    return out


@app.command("place")
def place_cmd(
    config: str = typer.Argument(
        ..., metavar="CONFIG", help="built-in robot (see `robots`) or a path to a .toml with [place]"
    ),
    task: Path = typer.Argument(
        ...,
        metavar="TASK",
        show_default=False,
        help="CSV or Parquet of world task poses: x, y, z [m], qx, qy, qz, qw; optional acc_lin [m/s^2], acc_ang "
        "[rad/s^2], force [N], moment [N*m], vel_lin [m/s], vel_ang [rad/s], payload [kg], or point (a config point)",
    ),
    actuator_set: str | None = typer.Option(
        None, "--set", "--actuators", metavar="SET", help="actuator set of the config (default: its first)"
    ),
    out: str | None = typer.Option(
        None, "--out", metavar="DIR", help="output directory, local (default: outputs/place/<robot>-<TASK stem>)"
    ),
    top: int = typer.Option(10, "--top", metavar="K", min=1, help="verified best candidates (exact IK + DCE)"),
    no_figure: bool = flag("do not draw place.png/.svg and place.rrd", "--no-figure"),
    quiet_: bool = quiet_option(),
) -> int:
    """Where to put the robot's base: every candidate base pose of the config's [place] table (x, y [m], z [m],
    yaw [rad or deg]) scored by the fraction of TASK's poses it reaches (IK within the joint limits) and its margin
    (min over the poses of the best branch's point scale alpha, or m_max / m_req for a payload-only row).

    Writes OUT/place/ (Parquet, one row per candidate: base_x, base_y, base_z [m], base_yaw [rad], reached,
    margin, limiting_pose, limiting_actuator, verified), OUT/place/place.png/.svg (heat map of the best yaw's margin)
    and OUT/place/place.rrd. The best candidates are verified by direct IK + DCE at every task pose. Exit 0; 1: no
    candidate reaches every pose with margin >= 1 (one line naming the limiting pose and actuator); 2: bad input.
    """
    from pipeline.api import place

    quiet(quiet_)
    res = place(config, task, actuator_set=actuator_set, out=out, figure=not no_figure, top=top)
    st = res.placement.stats
    typer.echo(
        f"{st['candidates']} candidate bases x {st['poses']} task poses: {st['reach_all']} reach every pose, "
        f"{st['verified']} verified (IK {st['ik_seconds']:.3g} s, DCE {st['dce_seconds']:.3g} s on "
        f"{st['dce_configs']} configurations)"
    )
    best = res.best(top).to_dicts()
    if best:
        typer.echo(f"best {len(best)} (verified):")
        for line in candidate_lines(best):
            typer.echo(line)
    typer.echo(f"wrote {res.out}: {', '.join(str(p.relative_to(res.out)) for p in res.files)}")
    for line in res.notes:
        note(line)
    if not res.feasible:
        typer.echo(f"error: {res.reason}", err=True)
        return 1
    return 0

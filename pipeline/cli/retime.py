"""Command: ``retime`` (the fastest these actuators can run this path)."""

from __future__ import annotations

from pathlib import Path

import typer

from pipeline.cli.app import app, flag, quiet, quiet_option
from pipeline.cli.options import Payload, echo_result


def summary_lines(d: dict) -> list[str]:
    """The stdout summary of ``dcmap retime``: the times, then the limiting constraints."""
    uni = d["uniform_cycle_time"]
    uniform = (
        f"uniform scaling {uni:.4g} s (x{d['uniform_time_scale']:.4g})"
        if uni is not None
        else "no uniform scaling is feasible"
    )
    load = f"; payload {d['payload']:g} kg" if d["payload"] else ""
    method = (
        "" if d["speed_torque"] == "flat" else f"; linear speed-torque: {d['tangent_iterations']} tangent iterations"
    )
    lines = [
        f"{d['robot']} ({d['actuator_set']}): cycle time {d['cycle_time']:.4g} s; input {d['input_duration']:.4g} s; "
        f"{uniform} ({d['stages']} stages{load}{method})"
    ]
    lim = ", ".join(f"joint {x['joint']} {x['kind']} ({x['stages']} stages)" for x in d["limiting"][:4])
    lines.append(f"limited by: {lim or 'nothing (every stage below its limits)'}; largest usage {d['usage_max']:.4f}")
    th = d["thermal"]
    if th is not None:
        worst = max(u for u in th["usage"] if u == u)  # NaN: no continuous torque given
        lines.append(
            f"thermal {'ok' if th['ok'] else 'OVER'}: RMS up to {worst:.0%} of continuous torque over the cycle"
        )
    return lines


@app.command("retime")
def retime_cmd(
    config: str = typer.Argument(..., metavar="CONFIG", help="built-in robot (see `robots`) or a path to a .toml"),
    traj: Path = typer.Argument(
        ...,
        metavar="PATH",
        show_default=False,
        help="CSV or Parquet as `check` reads it: t [s], q1..qn [rad, m for a prismatic joint]; optional qd1..qdn "
        "[rad/s or m/s] (end velocities)",
    ),
    actuator_set: str | None = typer.Option(
        None, "--set", "--actuators", metavar="SET", help="actuator set of the config (default: its first)"
    ),
    payload: Payload = None,
    samples: int = typer.Option(1000, "--samples", metavar="N", help="number of path stages (uniform in arc length)"),
    acc_limit: str | None = typer.Option(
        None,
        "--acc-limit",
        metavar="A1,...,AN",
        help="joint acceleration limits [rad/s^2, m/s^2 for a prismatic joint] (default: [retime] acc_limit)",
    ),
    out: str | None = typer.Option(
        None, "--out", metavar="DIR", help="local output directory (default: outputs/retime/<robot>-<PATH stem>)"
    ),
    as_json: bool = flag("print the summary as JSON (cycle_time, input_duration, uniform_cycle_time, ...)", "--json"),
    no_figure: bool = flag("do not draw retime.png/.svg", "--no-figure"),
    quiet_: bool = quiet_option(),
) -> int:
    """The shortest time in which these actuators can run this path (time-optimal path parameterization).

    The path is the geometry of PATH (the cubic spline `check` uses, clamped to the end velocities:
    rest to rest unless qd is given), parameterised by joint-space arc length; its timing is not
    used. Constraints: motor torques G^-T (RNEA + G^T J_m G qdd) [N*m; N for the linear motor of a
    prismatic joint] within the speed-torque
    curve (linear curves by a conservative tangent-line method), rotor and joint speed limits,
    optional joint acceleration limits. Writes OUT/retime/ (Parquet, one row per stage, units in
    the field metadata; summary.json), OUT/retimed.csv (check's format: `check` reads it) and
    OUT/retime.png/.svg. Exit 0; 1: the path cannot be run at all (static overload); 2: bad input.
    """
    from pipeline.api import retime_file

    quiet(quiet_)
    res = retime_file(
        config,
        traj,
        actuator_set=actuator_set,
        stages=samples,
        payload=payload,
        acc_limit=acc_limit,
        out=out,
        figure=not no_figure,
    )
    summary = res.retime.summary()
    echo_result(summary, [] if as_json else summary_lines(summary), as_json=as_json, out=res.out, files=res.files)
    return 0

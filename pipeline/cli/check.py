"""Command: ``check`` (can the actuators execute a trajectory?)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from pipeline import api
from pipeline.cli.app import app, flag, note, quiet, quiet_option
from pipeline.cli.options import TARGET_HELP, Payload, echo_result, target

if TYPE_CHECKING:
    pass


def _scale_text(s: dict) -> str:
    hi, lo, lim = s["time_scale_max"], s["time_scale_min"], s["time_scale_limit"]
    by = f" (limited by joint {lim['joint']} {lim['kind']} at t = {lim['t']:.4g} s)" if lim else ""
    if s["feasible"] and lo is not None:
        top = "unbounded" if hi == float("inf") else f"{hi:.4g}x"
        return f"time scale s in [{lo:.4g}, {top}]{by}"
    if hi is None:
        return "no slower run is feasible either"
    return f"largest feasible time scale below 1: s = {hi:.4g}{by}"


def _constraint_text(c: dict, payload: float) -> str:
    """One limit at the given timing: joint, cause, usage, where, value of limit."""
    what = "its capacity" if c["kind"] == "torque" else "its limit"
    load = f" holding {payload:g} kg" if payload and c["kind"] == "torque" else ""
    usage = "no torque left" if c["usage"] == float("inf") else f"{c['usage']:.1%} of {what}"
    return (
        f"joint {c['joint']} {c['kind']} at {usage}{load} (sample {c['sample']}, t = {c['t']:.4g} s: "
        f"{c['value']:.4g} of {c['limit']:.4g} {c['unit']})"
    )


def binding_text(s: dict, payload: float) -> str:
    """The binding constraint of the trajectory as given (s = 1), then any other kind of limit it
    also exceeds (:mod:`pipeline.dce.binding`)."""
    b = s.get("binding")
    if b is None:
        return "no limit binds"
    also = [c for c in s["constraints"][1:] if c["violated"]]
    more = "".join(f"; also over: {_constraint_text(c, payload)}" for c in also)
    return f"binding as given: {_constraint_text(b, payload)}{more}"


def summary_lines(summary: dict) -> list[str]:
    """The stdout summary of ``dcmap check``: one line for the trajectory, one per actuator set:
    the verdict, the binding constraint of the trajectory as given (sample, joint, cause, usage),
    and only then what time scaling would allow."""
    d = summary
    spline = f"; {', '.join(d['derived'])} from the cubic spline of q" if d["derived"] else ""
    load = f"; payload {d['payload']:g} kg" if d["payload"] else ""
    lines = [
        f"{d['robot']}: {d['samples']} samples over {d['duration']:.4g} s (checked at the samples only{spline}{load})"
    ]
    for s in d["sets"]:
        verdict = (
            "feasible" if s["feasible"] else f"NOT feasible at {s['infeasible_samples']} of {d['samples']} samples"
        )
        th = s["thermal"]
        thermal = ""
        if th is not None:
            worst = max(u for u in th["usage"] if u == u)  # NaN: no continuous torque given
            verdict_t = "ok" if th["ok"] else "OVER"
            thermal = f"; thermal {verdict_t} (RMS {worst:.0%} of continuous, joint {th['limiting_joint']})"
        speed = f" ({s['over_speed_samples']} over a speed limit)" if s["over_speed_samples"] else ""
        lines.append(
            f"{s['actuator_set']}: {verdict}{speed}; {binding_text(s, d['payload'])}; {_scale_text(s)}{thermal}"
        )
    return lines


@app.command("check")
def check_cmd(
    robot: str = typer.Argument(..., metavar="TARGET", help=TARGET_HELP),
    traj: Path = typer.Argument(
        ...,
        metavar="TRAJ",
        show_default=False,
        help="CSV or Parquet: t [s], q1..qn [rad, m for a prismatic joint]; optional qd1..qdn [rad/s or m/s], "
        "qdd1..qddn [rad/s^2 or m/s^2]",
    ),
    actuators: list[str] | None = typer.Option(
        None, "--actuators", metavar="SET", help="actuator set of the config, repeatable (default: all)"
    ),
    payload: Payload = None,
    out: str | None = typer.Option(
        None, "--out", metavar="DIR", help="local output directory (default: outputs/check/<robot>-<TRAJ stem>)"
    ),
    start_velocity: str | None = typer.Option(
        None,
        "--start-velocity",
        metavar="V1,...,VN",
        help="clamped spline: joint velocities at the first sample [rad/s, m/s for a prismatic joint]",
    ),
    end_velocity: str | None = typer.Option(
        None,
        "--end-velocity",
        metavar="V1,...,VN",
        help="clamped spline: joint velocities at the last sample [rad/s, m/s for a prismatic joint]",
    ),
    as_json: bool = flag(
        "print the verdict as JSON (per set: feasible, time_scale_max, time_scale_min, ...)", "--json"
    ),
    no_figure: bool = flag("do not draw check.png/.svg", "--no-figure"),
    no_recording: bool = flag("do not write check.rrd", "--no-recording"),
    quiet_: bool = quiet_option(),
) -> int:
    """Can the actuators execute this trajectory, with what margin, and how much faster could it go?

    Per sample and actuator set: motor torques G^-T (RNEA + G^T J_m G qdd) [N*m; N and m/s for
    the linear motor of a prismatic joint], the torque the motor can give at its rotor speed
    (speed-torque curve), margins and the limiting joint; the
    exact time-scaling margin (the run s times faster: the component of feasible s containing 1);
    the RMS torque against a continuous torque where the catalogue gives one. Missing qd, qdd come
    from a not-a-knot cubic spline of q (clamped with --start/--end-velocity); a spline amplifies
    noise in q by about 1/dt^2 in qdd, and the check holds at the samples only. Writes OUT/check/
    (Parquet, units in the field metadata; summary.json), OUT/check.png/.svg, OUT/check.rrd.
    Exit 0: feasible for every set; 1: not for at least one; 2: bad input.
    """
    quiet(quiet_)
    res = api.check_file(
        target(robot),
        traj,
        actuator_sets=actuators,
        payload=payload,
        out=out,
        start_velocity=start_velocity,  # as typed: parsed against the arm's joint count
        end_velocity=end_velocity,
        figure=not no_figure,
        recording=not no_recording,
    )
    summary = res.check.summary()
    echo_result(summary, [] if as_json else summary_lines(summary), as_json=as_json, out=res.out, files=res.files)
    for line in res.notes:
        note(line)
    return 0 if res.check.feasible else 1

"""The trajectory check's figure and Rerun recording (``dcmap check``, :mod:`pipeline.dce.trajectory`).

- ``check.{png,svg}``: per actuator set, each joint's margin 1 − |τ_m| / capacity [-] over the
  trajectory's time t [s] (0: the motor is at its capacity; below 0: infeasible; clipped at −1),
  with the infeasible samples' spans shaded; the title gives the time-scaling margin.
- ``check.rrd``: the arm moving on the trajectory's own timeline ``t`` (a duration, s); per set
  the margins as time series (``margins/<set>/joint<j>``), a 0/1 series ``feasible/<set>``, and the
  limiting joint highlighted in 3-D (``robot/limiting/<set>``: a point at that joint's origin,
  labelled, red where the sample is infeasible, amber otherwise).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.storage import atomic_file

if TYPE_CHECKING:
    from pipeline.dce.trajectory import SetCheck, TrajectoryCheck
    from pipeline.model.robot import Robot

#: Margins are drawn and recorded clipped at this value (−1: twice the capacity needed, or more).
MARGIN_FLOOR = -1.0
RED, AMBER = np.array([214, 39, 40, 255], dtype=np.uint8), np.array([255, 160, 0, 255], dtype=np.uint8)


def margins(c: SetCheck) -> np.ndarray:
    """(N, n) 1 − usage of a :class:`~pipeline.dce.trajectory.SetCheck`, clipped at :data:`MARGIN_FLOOR`."""
    return np.maximum(1.0 - c.usage, MARGIN_FLOOR)


def check_figure(res: TrajectoryCheck, path: Path) -> list[Path]:
    """Draw ``path.png`` and ``path.svg`` (see the module docstring); returns the files."""
    from pipeline.viz.canvas import save, style

    plt = style()
    t = res.samples.t
    n = res.robot.n
    fig, axes = plt.subplots(len(res.sets), 1, figsize=(7.5, 2.4 * len(res.sets) + 0.4), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], res.sets):
        m = margins(c)
        for j in range(n):
            ax.plot(t, m[:, j], color=f"C{j % 10}", lw=1.2, label=f"joint {j + 1}")
        bad = ~c.sample_feasible
        if bad.any():
            ax.fill_between(t, 0, 1, where=bad, step="mid", color="red", alpha=0.15, lw=0,
                            transform=ax.get_xaxis_transform(), label="infeasible")  # fmt: skip
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_ylim(min(-0.1, float(m.min()) - 0.05), 1.05)
        ts = c.time_scale
        if ts.contains_one:
            scale = f"time scale s ≤ {ts.hi:.3g}"
        else:
            scale = f"largest feasible s < 1: {ts.slower:.3g}" if np.isfinite(ts.slower) else "no feasible s < 1"
        ax.set_title(f"{c.actuators.name}: {'feasible' if c.feasible else 'NOT feasible'}  {scale}", loc="left")
        ax.set_ylabel(r"margin $1 - |\tau_m|/\tau_{cap}$ [-]")
        ax.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(f"{res.robot.name}: joint margins over the trajectory (at the samples)", x=0.02, ha="left")
    try:
        return [Path(str(p)) for p in save(fig, path)]
    finally:
        plt.close(fig)


def _joint_origins(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(N, n, 3) world positions [m] of the independent joints' origins (Pinocchio forward kinematics)."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    out = np.empty((len(q), robot.n, 3))
    for k, qk in enumerate(q):
        pin.forwardKinematics(model, data, qk)
        out[k] = [data.oMi[i].translation for i in robot.dof_joints]
    return out


def check_recording(res: TrajectoryCheck, path: Path) -> Path:
    """Write the Rerun recording ``path`` (module docstring) atomically; returns it."""
    import rerun as rr

    from pipeline.viz.arm import load_arm, log_geometry, log_poses
    from pipeline.viz.stream import open_recording

    robot, s = res.robot, res.samples
    arm = load_arm(robot.description)
    origins = _joint_origins(robot, s.q)
    rows = np.arange(len(s.t))
    with atomic_file(path) as tmp:
        rec = open_recording(tmp, f"dcmap-check-{robot.name}", path=path)
        idx = [rr.TimeColumn("t", duration=s.t)]
        log_geometry(rec, arm)
        log_poses(rec, arm, robot.posed_joint_names, None, robot.posed(s.q), index=idx)
        for c in res.sets:
            name, m = c.actuators.name, margins(c)
            for j in range(robot.n):
                e = f"margins/{name}/joint{j + 1}"
                rec.log(e, rr.SeriesLines(names=f"joint {j + 1}", colors=[int(v) for v in _tab10(j)]), static=True)
                rec.send_columns(e, indexes=idx, columns=rr.Scalars.columns(scalars=m[:, j]))
            ok = c.sample_feasible
            rec.send_columns(f"feasible/{name}", indexes=idx, columns=rr.Scalars.columns(scalars=ok.astype(float)))
            lim = c.limiting
            e = f"robot/limiting/{name}"
            rec.log(e, rr.CoordinateFrame(arm.root), static=True)
            labels = [f"{name}: joint {j + 1}" for j in lim]
            cols = rr.Points3D.columns(
                positions=origins[rows, lim], colors=np.where(ok[:, None], AMBER, RED), radii=np.full(len(lim), 0.04),
                labels=labels,
            )  # fmt: skip
            rec.send_columns(e, indexes=idx, columns=cols)
        rec.flush()
        rec.disconnect()
    return path


def _tab10(j: int) -> np.ndarray:
    from pipeline.viz.recording import TAB10

    return TAB10[j % 10]

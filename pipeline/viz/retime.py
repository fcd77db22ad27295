"""The figure of ``dcmap retime``: ṡ(s) against the maximum velocity curve, and the usage of each
actuator over the retimed time."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.dce.retime import Retime


def path_units(res: Retime) -> tuple[str, str]:
    """The units of s and ṡ as the figure prints them: those of the ``s`` and ``sd`` columns of
    ``retime/`` (:func:`pipeline.datasets.schema.retime_columns`): rad and rad/s for a revolute
    arm, m and m/s for a prismatic one, both (naming the joints) where the path mixes them."""
    from pipeline.datasets.schema import retime_columns, unit_text

    cols = {c.name: c.unit for c in retime_columns(res.robot.n, res.robot.prismatic, res.robot.linear_motors)}
    return unit_text(cols["s"]), unit_text(cols["sd"])


def retime_figure(res: Retime, path: Path) -> list[Path]:
    """Draw ``path.png`` and ``path.svg``: top, ṡ over s with the maximum velocity curve, in the
    units of ``retime/``'s ``s`` and ``sd`` columns (:func:`path_units`); bottom, |τ_m|/capacity
    of each motor over t [s]. Returns the files."""
    import numpy as np

    from pipeline.viz.canvas import save, style

    s_unit, sd_unit = path_units(res)

    plt = style()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7.5, 5.6))
    s = res.path.s
    top.plot(s, res.sd_max, color="0.6", lw=1.0, label="maximum velocity curve")
    top.plot(s, res.sd, color="C0", lw=1.5, label="time-optimal $\\dot s$")
    top.set_xlabel(f"s, joint-space arc length [{s_unit}]")
    top.set_ylabel(f"$\\dot s$ [{sd_unit}]")
    top.set_ylim(
        0, 1.15 * float(np.nanmax(np.where(np.isfinite(res.sd_max), np.minimum(res.sd_max, 3 * res.sd.max()), 0)))
    )
    top.legend(loc="lower center", frameon=False)
    for j in range(res.robot.n):
        bottom.plot(res.t, res.usage[:, j], color=f"C{j % 10}", lw=1.1, label=f"motor {j + 1}")
    bottom.axhline(1.0, color="k", lw=0.8)
    bottom.set_xlabel("t [s]")
    bottom.set_ylabel("usage $|\\tau_m|/\\tau_{cap}$ [-]")
    bottom.set_ylim(0, 1.08)
    bottom.legend(loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    sm = res.summary()
    uni = sm["uniform_cycle_time"]
    uniform = f", uniform scaling {uni:.3g} s" if uni is not None else ""
    fig.suptitle(
        f"{res.robot.name} ({res.actuators.name}): cycle time {res.cycle_time:.3g} s "
        f"(input {res.input_duration:.3g} s{uniform})",
        x=0.02,
        ha="left",
    )
    fig.tight_layout()
    try:
        return [Path(str(p)) for p in save(fig, path)]
    finally:
        plt.close(fig)

"""The workspace clouds of a map recording (static): every operational point [m] of an actuator
set, coloured by α [%], by ‖v̇‖_b [m/s²] and by each payload case's m_max [kg]."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.viz.palette import GREY, colormap
from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import rerun as rr

#: Radius of a cloud point, m.
POINT_RADIUS = 0.008


def payload_label(case: str, v: float | None) -> str:
    return f"{case} m_max {v:.4g} kg" if v is not None else f"{case} m_max: no feasible payload"


def payload_cloud(pts: np.ndarray, values: list, case: str) -> rr.Points3D:
    """Points3D of a workspace cloud coloured by m_max [kg] (:func:`colormap`, grey where null)."""
    import rerun as rr

    v = np.array([np.nan if x is None else x for x in values], dtype=float)
    col = colormap(v)
    col[~np.isfinite(v)] = (*GREY, 255)
    return rr.Points3D(
        pts, colors=col, radii=POINT_RADIUS, labels=[payload_label(case, x) for x in values], show_labels=False
    )


def log_clouds(stream: Stream, set_name: str, pts: np.ndarray, alpha_pct: np.ndarray, acc_lin_b: np.ndarray) -> None:
    """Log the static clouds of one actuator set: ``workspace/SET/alpha_pct`` (viridis over α [%])
    and ``workspace/SET/acc_lin_b`` (plasma over ‖v̇‖_b [m/s²]). ``pts``: (N, 3) operational
    points [m]; ``alpha_pct``, ``acc_lin_b``: (N,) their values."""
    import rerun as rr

    stream.log(
        f"workspace/{set_name}/alpha_pct",
        rr.Points3D(pts, colors=colormap(alpha_pct), radii=POINT_RADIUS),
        static=True,
    )
    stream.log(
        f"workspace/{set_name}/acc_lin_b",
        rr.Points3D(pts, colors=colormap(acc_lin_b, "plasma"), radii=POINT_RADIUS),
        static=True,
    )


def log_payload_cloud(stream: Stream, set_name: str, pts: np.ndarray, column: str, values: list) -> None:
    """Log the static ``workspace/SET/payload_max_CASE`` of the payload column ``column``
    (``payload_max_CASE``): the points ``pts`` (N, 3) [m] coloured by ``values``, m_max [kg] or
    None per point (:func:`payload_cloud`)."""
    stream.log(f"workspace/{set_name}/{column}", payload_cloud(pts, values, column[len("payload_max_") :]), static=True)

"""The Dynamic Capability Curves of a map recording: per configuration and actuator set, the DCC
at rest in the 2-D view (seed 000 Fig. 4, 7c), and its static axes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.schema import symbol_of
from pipeline.viz.arrows import worst_labels
from pipeline.viz.palette import actuator_colors
from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import polars as pl
    from rerun import ComponentColumnList

#: The columns of a ``dcc`` part that a DCC at rest is drawn from.
DCC_COLUMNS = [
    "config_id",
    "level",
    "segment",
    "acc_lin_0",
    "acc_ang_0",
    "acc_lin_1",
    "acc_ang_1",
    "actuator",
    "bound",
]


def log_dcc_axes(stream: Stream, ref_x: float, ref_y: float) -> None:
    """Static ``dcc/axes``: the two axes of the 2-D view, labelled with their reference scales
    ``ref_x`` [m/s²] and ``ref_y`` [rad/s²]."""
    import rerun as rr

    stream.log(
        "dcc/axes",
        rr.LineStrips2D(
            [[[0.0, 0.0], [1.2, 0.0]], [[0.0, 0.0], [0.0, -1.2]]],
            colors=[(200, 200, 200)],
            labels=[f"|v'| [x {ref_x:g} m/s^2]", f"|w'| [x {ref_y:g} rad/s^2]"],
            radii=0.003,
        ),
        static=True,
    )


def dcc_columns(
    c: pl.DataFrame, d: pl.DataFrame | None, set_name: str, angular: bool, ref_x: float, ref_y: float, si: int
) -> ComponentColumnList:
    """LineStrips2D columns of the DCC at rest of the rows of ``c`` (one config each, sorted):
    the segments of ``d`` (sorted by config_id, segment), or without angular rows the interval
    [0, ‖v̇‖_b / ref_x] on the x axis, coloured by the limiting actuator."""
    import polars as pl
    import rerun as rr

    t = c["config_id"].to_numpy()
    radius = 0.006 if si == 0 else 0.003
    if not angular:
        x = c["acc_lin_max"].to_numpy() / ref_x
        strips = np.zeros((len(t), 2, 2))
        strips[:, 1, 0] = x
        lim = c["limiting_lin"].to_numpy()
        labels = worst_labels(c, set_name, symbol_of("acc_lin_max"), "limiting_lin", "limiting_lin_bound")
        return rr.LineStrips2D.columns(
            # rerun's LineStrip2DArrayLike admits float32 arrays only; it converts float64 ones
            strips=strips,  # type: ignore[arg-type]
            colors=actuator_colors(lim),
            labels=labels,
            radii=np.full(len(t), radius),
        )
    assert d is not None  # with angular rows: the segments at rest (viz.recording.rest_segments)
    d = d.filter(pl.col("config_id").is_between(int(t[0]), int(t[-1])) & pl.col("config_id").is_in(t.tolist()))
    cid = d["config_id"].to_numpy()
    lengths = np.searchsorted(cid, t, side="right") - np.searchsorted(cid, t, side="left")
    seg: np.ndarray = np.stack(
        [
            d["acc_lin_0"].to_numpy() / ref_x,
            -d["acc_ang_0"].to_numpy() / ref_y,
            d["acc_lin_1"].to_numpy() / ref_x,
            -d["acc_ang_1"].to_numpy() / ref_y,
        ],
        axis=1,
    ).reshape(-1, 2, 2)
    labels = d.select(pl.format(f"{set_name}: A{{}} {{}}", pl.col("actuator"), pl.col("bound")).alias("l"))[
        "l"
    ].to_list()
    return rr.LineStrips2D.columns(
        strips=seg, colors=actuator_colors(d["actuator"].to_numpy()), labels=labels, radii=np.full(len(seg), radius)
    ).partition(lengths)

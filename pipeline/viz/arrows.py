"""The worst-case directions of a map recording: per configuration and actuator set, one arrow
per task quantity (linear and angular acceleration, force, moment) from the operational point,
coloured and labelled by the limiting actuator (seed 001 Fig. 4)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pipeline.viz.palette import actuator_colors
from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import polars as pl

#: A row of :data:`WORST`.
Worst = tuple[str, str, str, str | None, bool]

ARROW_LENGTH = 0.25  # m
#: (entity name, direction column prefix, limiting-actuator column, bound column or None, angular?)
WORST = (
    ("acc_lin", "worst_acc_lin", "limiting_lin", "limiting_lin_bound", False),
    ("acc_ang", "worst_acc_ang", "limiting_ang", "limiting_ang_bound", True),
    ("force", "worst_force", "limiting_force", None, False),
    ("moment", "worst_moment", "limiting_moment", None, True),
)
OP_COLUMNS = ["op_x", "op_y", "op_z"]


def worst_rows(angular: bool) -> list[tuple]:
    """The rows of :data:`WORST` a robot has: the angular ones only with angular task rows."""
    return [w for w in WORST if angular or not w[4]]


def arrow_columns(worst: Sequence[Worst]) -> list[str]:
    """The capability columns the arrows of ``worst`` (rows of :data:`WORST`) read, besides the
    operational point: the three direction components, then the limiting actuator and bound."""
    return [
        *[f"{w}_{ax}" for _, w, _, _, _ in worst for ax in "xyz"],
        *[c for _, _, lim, bnd, _ in worst for c in (lim, bnd) if c],
    ]


def worst_labels(c: pl.DataFrame, set_name: str, name: str, lim: str, bnd: str | None) -> list[str]:
    """``SET name: actuator i (bound)`` per row of ``c`` (``SET name: -`` when nothing limits)."""
    import polars as pl

    ok = pl.col(lim).is_not_null() & (pl.col(lim) > 0)
    txt = (
        pl.format(f"{set_name} {name}: actuator {{}} ({{}})", pl.col(lim), pl.col(bnd))
        if bnd
        else pl.format(f"{set_name} {name}: actuator {{}}", pl.col(lim))
    )
    return c.select(pl.when(ok).then(txt).otherwise(pl.lit(f"{set_name} {name}: -")).alias("l"))["l"].to_list()


def send_arrows(stream: Stream, set_name: str, c: pl.DataFrame, worst: Sequence[Worst]) -> None:
    """Send ``robot/worst/SET/NAME`` for each row of ``worst`` over the configurations of the
    polars frame ``c`` (capability rows, one per config_id): the unit worst-case direction
    (NaN as 0) times :data:`ARROW_LENGTH` [m] from the operational point ``op_x, op_y, op_z``
    [m], coloured by the limiting actuator (:func:`actuator_colors`) and labelled
    (:func:`worst_labels`)."""
    import rerun as rr

    t = c["config_id"].to_numpy()
    pos = c.select(OP_COLUMNS).to_numpy()
    for name, w, lim, bnd, _ in worst:
        vec = np.nan_to_num(c.select([f"{w}_{ax}" for ax in "xyz"]).to_numpy()) * ARROW_LENGTH
        stream.send(
            f"robot/worst/{set_name}/{name}",
            t,
            rr.Arrows3D.columns(
                vectors=vec,
                origins=pos,
                colors=actuator_colors(c[lim].to_numpy()),
                labels=worst_labels(c, set_name, name, lim, bnd),
            ),
        )

"""The time series of a map recording: α [%], ‖v̇‖_b [m/s²] and ‖ω̇‖_b [rad/s²] of each actuator
set over the ``config`` timeline."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import polars as pl

#: (entity name, unit, capability column): ``timeseries/NAME/SET``.
SERIES = (
    ("alpha_pct", "%", "alpha_pct"),
    ("acc_lin_b", "m/s^2", "acc_lin_max"),
    ("acc_ang_b", "rad/s^2", "acc_ang_max"),
)


def series_names(angular: bool) -> list[str]:
    """The series a robot has: ``acc_ang_b`` only with angular task rows."""
    return [name for name, _, _ in SERIES[: 3 if angular else 2]]


def log_series_styles(stream: Stream, set_name: str, color: np.ndarray, angular: bool) -> None:
    """Static: the line style of each series of one actuator set (its name with the unit, ``color``)."""
    import rerun as rr

    for name, unit, _ in SERIES[: 3 if angular else 2]:
        stream.log(
            f"timeseries/{name}/{set_name}", rr.SeriesLines(names=f"{set_name} [{unit}]", colors=color), static=True
        )


def send_series(stream: Stream, set_name: str, c: pl.DataFrame, angular: bool) -> None:
    """Send the values of the polars frame ``c`` (capability rows, one per config_id) to the
    series of ``set_name`` (‖ω̇‖_b: NaN as 0)."""
    import rerun as rr

    t = c["config_id"].to_numpy()
    stream.send(f"timeseries/alpha_pct/{set_name}", t, rr.Scalars.columns(scalars=c["alpha_pct"].to_numpy()))
    stream.send(f"timeseries/acc_lin_b/{set_name}", t, rr.Scalars.columns(scalars=c["acc_lin_max"].to_numpy()))
    if angular:
        stream.send(
            f"timeseries/acc_ang_b/{set_name}",
            t,
            rr.Scalars.columns(scalars=np.nan_to_num(c["acc_ang_max"].to_numpy())),
        )

"""The time series of a map recording: α [%], ‖v̇‖_b [m/s²] and ‖ω̇‖_b [rad/s²] of each actuator
set over the ``config`` timeline."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.schema import HEADLINE, spec_of
from pipeline.viz.stream import Stream

if TYPE_CHECKING:
    import polars as pl

#: The capability columns drawn as series ``timeseries/ENTITY/SET`` (entity name and unit: the
#: column spec); ‖ω̇‖_b only with angular task rows.
SERIES = HEADLINE[:3]


def _entity(column: str) -> tuple[str, str]:
    """(Rerun entity leaf, unit) of a series column, from its spec entry."""
    s = spec_of(column)
    assert s is not None, column
    return s.entity or s.name, s.unit


def series_names(angular: bool) -> list[str]:
    """The series a robot has: ``acc_ang_b`` only with angular task rows."""
    return [_entity(c)[0] for c in SERIES[: 3 if angular else 2]]


def log_series_styles(stream: Stream, set_name: str, color: np.ndarray, angular: bool) -> None:
    """Static: the line style of each series of one actuator set (its name with the unit, ``color``)."""
    import rerun as rr

    for name, unit in (_entity(c) for c in SERIES[: 3 if angular else 2]):
        stream.log(
            f"timeseries/{name}/{set_name}", rr.SeriesLines(names=f"{set_name} [{unit}]", colors=color), static=True
        )


def send_series(stream: Stream, set_name: str, c: pl.DataFrame, angular: bool) -> None:
    """Send the values of the polars frame ``c`` (capability rows, one per config_id) to the
    series of ``set_name`` (‖ω̇‖_b: NaN as 0)."""
    import rerun as rr

    t = c["config_id"].to_numpy()
    for col in SERIES[: 3 if angular else 2]:
        v = c[col].to_numpy()
        v = np.nan_to_num(v) if col == "acc_ang_max" else v  # no angular rows on some sets: 0, not a gap
        stream.send(f"timeseries/{_entity(col)[0]}/{set_name}", t, rr.Scalars.columns(scalars=v))

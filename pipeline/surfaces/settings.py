"""The hypersurfaces' settings: the ``[stats]`` table (parsed with the config, in
:mod:`pipeline.model.stats_config`, and re-exported here), the axis symbols and the histogram
ranges of the quantiles."""

from __future__ import annotations

from pipeline.model.stats_config import (  # noqa: F401  (re-exported: the [stats] table is parsed with the config)
    AXIS_UNITS,
    DEFAULT_QUANTILES,
    DEFAULT_RAYS,
    DEFAULT_REFERENCE,
    DEFAULT_SECTION,
    DEFAULT_SECTION_LINEAR,
    StatsConfig,
    parse_stats_table,
)

AXIS_SYMBOLS = {
    "acc_lin": "|v'|",
    "acc_ang": "|w'|",
    "force": "|F|",
    "moment": "|M|",
    "vel_lin": "|v|",
    "vel_ang": "|w|",
}
HIST_LO, HIST_HI, HIST_BINS = -4.0, 4.0, 2048  # log10 range and bin count of the quantile histograms
STATS = ("min", "max", "mean", "std", "mean_minus_std", "mean_plus_std")
ACC_VEL = {"acc_lin", "acc_ang", "vel_lin", "vel_ang"}

"""The ``[stats]`` table of a run config: which section, which reference magnitudes, how many rays."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.levels import POINT_FIELDS, POINT_UNITS

AXIS_SYMBOLS = {
    "acc_lin": "|v'|",
    "acc_ang": "|w'|",
    "force": "|F|",
    "moment": "|M|",
    "vel_lin": "|v|",
    "vel_ang": "|w|",
}
AXIS_UNITS = dict(zip(POINT_FIELDS, POINT_UNITS))
DEFAULT_SECTION = ("acc_lin", "acc_ang", "vel_lin")  # seed 001 Fig. 3 and 5
DEFAULT_SECTION_LINEAR = ("acc_lin", "force", "vel_lin")  # robots without angular task rows
DEFAULT_REFERENCE = {"acc_lin": 10.0, "acc_ang": 100.0, "force": 100.0, "moment": 10.0, "vel_lin": 1.0, "vel_ang": 2.0}
DEFAULT_RAYS = 500
DEFAULT_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
HIST_LO, HIST_HI, HIST_BINS = -4.0, 4.0, 2048  # log10 range and bin count of the quantile histograms
STATS = ("min", "max", "mean", "std", "mean_minus_std", "mean_plus_std")
ACC_VEL = {"acc_lin", "acc_ang", "vel_lin", "vel_ang"}


@dataclass(frozen=True)
class StatsConfig:
    """The validated ``[stats]`` table."""

    section: tuple[str, ...] = DEFAULT_SECTION
    reference: dict = field(default_factory=lambda: {k: DEFAULT_REFERENCE[k] for k in DEFAULT_SECTION})
    rays: int = DEFAULT_RAYS
    quantiles: tuple[float, ...] = DEFAULT_QUANTILES
    weights: str = "uniform"

    @property
    def ref(self) -> np.ndarray:
        return np.array([self.reference[a] for a in self.section])

    def to_json(self) -> str:
        return json.dumps(
            {
                "section": list(self.section),
                "reference": self.reference,
                "rays": self.rays,
                "quantiles": list(self.quantiles),
                "weights": self.weights,
            }
        )

    @classmethod
    def from_json(cls, text: str | bytes) -> StatsConfig:
        """The inverse of :meth:`to_json` (the ``dcmap.stats`` schema metadata of ``stats/``)."""
        d = json.loads(text)
        return cls(tuple(d["section"]), d["reference"], d["rays"], tuple(d["quantiles"]), d["weights"])


def parse_stats_table(t: Any, src: str = "config", angular: bool = True) -> StatsConfig:
    """Validate a ``[stats]`` table::

        [stats]
        section = ["acc_lin", "acc_ang", "vel_lin"]   # 2 or 3 of acc_lin, acc_ang, force, moment, vel_lin, vel_ang
        reference = { acc_lin = 10.0, acc_ang = 100.0, vel_lin = 1.0 }   # SI, > 0, one per axis (defaults exist)
        rays = 500                 # >= 3; 3-axis sections round up to a full simplex lattice
        quantiles = [0.05, 0.5, 0.95]
        weights = "uniform"        # or a numeric column of the capability table, e.g. "alpha_pct"

    ``angular`` False (a robot without angular task rows): the default section is
    (acc_lin, force, vel_lin) and angular axes are refused.
    """
    default = DEFAULT_SECTION if angular else DEFAULT_SECTION_LINEAR
    if t is None:
        t = {}
    if not isinstance(t, dict):
        raise ConfigError("expected a table [stats]", src, "stats")
    extra = set(t) - {"section", "reference", "rays", "quantiles", "weights"}
    if extra:
        raise ConfigError(
            f"unknown key(s) {sorted(extra)}; expected section, reference, rays, quantiles, weights", src, "stats"
        )
    section = t.get("section", list(default))
    if (
        not isinstance(section, list)
        or not 2 <= len(section) <= 3
        or not all(isinstance(a, str) and a in POINT_FIELDS for a in section)
        or len(set(section)) != len(section)
    ):
        raise ConfigError(f"expected 2 or 3 distinct axes out of {', '.join(POINT_FIELDS)}", src, "stats.section")
    if not angular and set(section) & {"acc_ang", "moment", "vel_ang"}:
        raise ConfigError("the robot has no angular task rows: use acc_lin, force, vel_lin only", src, "stats.section")
    if "vel_lin" in section and "vel_ang" in section:
        raise ConfigError(
            "vel_lin and vel_ang together need the conservative mixed Coriolis bound per ray; use at most one speed "
            "axis",
            src,
            "stats.section",
        )
    ref_t = t.get("reference", {})
    if not isinstance(ref_t, dict) or set(ref_t) - set(section):
        raise ConfigError(
            f"expected a table of reference magnitudes for the section axes {section}", src, "stats.reference"
        )
    reference = {}
    for a in section:
        v = ref_t.get(a, DEFAULT_REFERENCE[a])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"expected a finite number > 0 ({AXIS_UNITS[a]}), got {v!r}", src, f"stats.reference.{a}")
        reference[a] = float(v)
    rays = t.get("rays", DEFAULT_RAYS)
    if isinstance(rays, bool) or not isinstance(rays, int) or not 3 <= rays <= 100_000:
        raise ConfigError(f"expected an integer number of rays in [3, 100000], got {rays!r}", src, "stats.rays")
    qs = t.get("quantiles", list(DEFAULT_QUANTILES))
    if (
        not isinstance(qs, list)
        or not all(not isinstance(x, bool) and isinstance(x, (int, float)) and 0 <= x <= 1 for x in qs)
        or len(set(qs)) != len(qs)
    ):
        raise ConfigError("expected a list of distinct numbers in [0, 1]", src, "stats.quantiles")
    weights = t.get("weights", "uniform")
    if not isinstance(weights, str) or not weights:
        raise ConfigError('expected "uniform" or a numeric column name of the capability table', src, "stats.weights")
    return StatsConfig(tuple(section), reference, rays, tuple(float(x) for x in qs), weights)

"""The ``[stats]`` table of a run config, validated when the config is loaded: which section of
the capability space, which reference magnitudes, how many rays (the hypersurfaces of
:mod:`pipeline.surfaces`)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.fields import integer, is_number, string, table
from pipeline.model.levels import POINT_FIELDS, POINT_UNITS

AXIS_UNITS = dict(zip(POINT_FIELDS, POINT_UNITS))
DEFAULT_SECTION = ("acc_lin", "acc_ang", "vel_lin")  # seed 001 Fig. 3 and 5
DEFAULT_SECTION_LINEAR = ("acc_lin", "force", "vel_lin")  # robots without angular task rows
DEFAULT_REFERENCE = {"acc_lin": 10.0, "acc_ang": 100.0, "force": 100.0, "moment": 10.0, "vel_lin": 1.0, "vel_ang": 2.0}
DEFAULT_RAYS = 500
DEFAULT_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
#: The keys of ``[stats]``.
STATS_KEYS = ("section", "reference", "rays", "quantiles", "weights")
ANGULAR_AXES = ("acc_ang", "moment", "vel_ang")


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


def _section(t: dict, angular: bool, src: str) -> tuple[str, ...]:
    section = t.get("section", list(DEFAULT_SECTION if angular else DEFAULT_SECTION_LINEAR))
    if (
        not isinstance(section, list)
        or not 2 <= len(section) <= 3
        or not all(isinstance(a, str) and a in POINT_FIELDS for a in section)
        or len(set(section)) != len(section)
    ):
        raise ConfigError(
            f"expected 2 or 3 distinct axes out of {', '.join(POINT_FIELDS)}, got {section!r}", src, "stats.section"
        )
    if not angular and set(section) & set(ANGULAR_AXES):
        raise ConfigError("the robot has no angular task rows: use acc_lin, force, vel_lin only", src, "stats.section")
    if "vel_lin" in section and "vel_ang" in section:
        raise ConfigError(
            "vel_lin and vel_ang together need the conservative mixed Coriolis bound per ray; use at most one speed "
            "axis",
            src,
            "stats.section",
        )
    return tuple(section)


def _reference(t: dict, section: tuple[str, ...], src: str) -> dict[str, float]:
    ref_t = t.get("reference", {})
    if not isinstance(ref_t, dict) or set(ref_t) - set(section):
        raise ConfigError(
            f"expected a table of reference magnitudes for the section axes {list(section)}", src, "stats.reference"
        )
    reference = {}
    for a in section:
        v = ref_t.get(a, DEFAULT_REFERENCE[a])
        if not is_number(v) or v <= 0:
            raise ConfigError(f"expected a finite number > 0 ({AXIS_UNITS[a]}), got {v!r}", src, f"stats.reference.{a}")
        reference[a] = float(v)
    return reference


def _quantiles(t: dict, src: str) -> tuple[float, ...]:
    qs = t.get("quantiles", list(DEFAULT_QUANTILES))
    if not isinstance(qs, list) or not all(is_number(x) and 0 <= x <= 1 for x in qs) or len(set(qs)) != len(qs):
        raise ConfigError(f"expected a list of distinct numbers in [0, 1], got {qs!r}", src, "stats.quantiles")
    return tuple(float(x) for x in qs)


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
    t = table(t, "stats", STATS_KEYS, src)
    section = _section(t, angular, src)
    return StatsConfig(
        section,
        _reference(t, section, src),
        integer(t, "rays", src, "stats", default=DEFAULT_RAYS, low=3, high=100_000),
        _quantiles(t, src),
        string(t, "weights", src, "stats", default="uniform", empty=False),
    )

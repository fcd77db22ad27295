"""The speed level and the moving point ``init`` writes, chosen so that they discriminate (issue 34).

- **Speed level** ‖v‖ [m/s]: the DCE hold while every joint is within its speed limit,
  ‖R_j,v‖ ‖v‖ <= θ̇_max,j with R = G J⁺ (:func:`pipeline.dce.velocity.speed_ratio`), so each
  configuration allows up to v_max(q) = 1 / max_j ratio_j(‖v‖ = 1). The level is the 10th
  percentile of v_max over the probe configurations, rounded *down* to two significant digits:
  within the speed limits in at least 90 % of them (a singular configuration counts as beyond).
- **Moving point** (‖v̇‖ [m/s²] at that speed): a quantile of the level's ‖v̇‖_b over the probe,
  rounded to two digits, tried from the median outwards until the point is met (scale >= 1,
  :func:`pipeline.dce.capability.point_capability`) in 25–75 % of the probe configurations.

Both fractions are measured on the probe and written in the config's comments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pipeline.model.actuators import ActuatorSet
    from pipeline.model.robot import Robot

#: Fraction of the probe within the speed limits at the level.
LEVEL_WITHIN = 0.90
#: Band of the fraction of the probe meeting the moving point.
POINT_BAND = (0.25, 0.75)
#: Quantiles of the level's ‖v̇‖_b tried for the moving point, in order.
POINT_QUANTILES = (0.5, 0.4, 0.6, 0.3, 0.7, 0.2, 0.8)


def floor2(x: float) -> float:
    """``x`` > 0 rounded down to two significant digits (0 for x <= 0 or not finite)."""
    if not (x > 0 and math.isfinite(x)):
        return 0.0
    step = 10.0 ** (math.floor(math.log10(x)) - 1)
    return math.floor(x / step + 1e-9) * step


def round2(x: float) -> float:
    """Two significant digits (levels and points are round numbers); 0 for x <= 0."""
    return float(f"{x:.2g}") if x > 0 else 0.0


@dataclass(frozen=True)
class Choice:
    """A chosen value and the fraction of the probe configurations it holds in (or is met in)."""

    value: float
    fraction: float


def speed_level(robot: Robot, actuators: ActuatorSet, J_inv: np.ndarray, singular: np.ndarray) -> Choice | None:
    """The level ‖v‖ [m/s] (module docstring) from the probe's J⁺ (N, n, m); None without linear rows."""
    from pipeline.dce.velocity import speed_ratio, speed_ratio_per_unit

    r = robot.n_linear
    if r == 0:
        return None
    ratio = speed_ratio(speed_ratio_per_unit(J_inv, robot.transmission, actuators.max_speed, r), 1.0, 0.0)  # per m/s
    worst = np.max(ratio, axis=1)
    vmax = np.where(singular | ~np.isfinite(worst), 0.0, 1.0 / np.maximum(worst, 1e-300))
    v = floor2(float(np.quantile(vmax, 1.0 - LEVEL_WITHIN)))
    if v <= 0:
        return None
    return Choice(v, float(np.mean(vmax >= v)))


def moving_point(robot: Robot, q: np.ndarray, actuators: ActuatorSet, level_acc: np.ndarray, v: float) -> Choice | None:
    """The moving point's ‖v̇‖ [m/s²] at speed ``v`` (module docstring) from the level's ‖v̇‖_b
    (N,) over the probe ``q``; None if no quantile lands in the band (the closest is not kept)."""
    from pipeline.dce.capability import point_capability
    from pipeline.model.levels import PerformancePoint

    for qt in POINT_QUANTILES:
        a = round2(float(np.quantile(level_acc, qt)))
        if a <= 0:
            continue
        pt = PerformancePoint(acc_lin=a, vel_lin=v, name="moving")
        met = float(np.mean(point_capability(robot, q, actuators, points=(pt,)).point_results[0].satisfied))
        if POINT_BAND[0] <= met <= POINT_BAND[1]:
            return Choice(a, met)
    return None

"""Value types of a run's specification: velocity/force levels and performance points.

They sit below both the maths (:mod:`pipeline.dce`) and the configuration (:mod:`pipeline.model.config`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

POINT_FIELDS = ("acc_lin", "acc_ang", "force", "moment", "vel_lin", "vel_ang")
POINT_UNITS = ("m/s^2", "rad/s^2", "N", "N*m", "m/s", "rad/s")


@dataclass(frozen=True)
class PerformancePoint:
    """p = (‖v̇‖ m/s², ‖ω̇‖ rad/s², ‖𝓕‖ N, ‖𝓜‖ N·m, ‖v‖ m/s, ‖ω‖ rad/s) (seed 001 eq. 5)."""

    acc_lin: float = 0.0
    acc_ang: float = 0.0
    force: float = 0.0
    moment: float = 0.0
    vel_lin: float = 0.0
    vel_ang: float = 0.0
    name: str = "p"

    @property
    def values(self) -> np.ndarray:
        return np.array([getattr(self, f) for f in POINT_FIELDS])

    @property
    def mixed_velocity(self) -> bool:
        """Both speeds nonzero: ℂ uses the conservative mixed bound (flagged in results)."""
        return self.vel_lin > 0 and self.vel_ang > 0


@dataclass(frozen=True)
class Level:
    """A velocity and force level at which the DCC is drawn: ‖v‖ m/s, ‖ω‖ rad/s, ‖𝓕‖ N, ‖𝓜‖ N·m."""

    vel_lin: float = 0.0
    vel_ang: float = 0.0
    force: float = 0.0
    moment: float = 0.0

    @property
    def tag(self) -> str:
        return f"v{self.vel_lin:g}_w{self.vel_ang:g}_f{self.force:g}_m{self.moment:g}"

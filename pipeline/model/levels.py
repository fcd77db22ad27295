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
        """``v<‖v‖>_w<‖ω‖>_f<‖𝓕‖>_m<‖𝓜‖>`` (m/s, rad/s, N, N·m), each number as :func:`tag_number`:
        ``vel_lin = 0.1`` → ``v0p1_w0_f0_m0``. Column names and ``dcc.level`` values built from it
        need no quoting in SQL."""
        return f"v{tag_number(self.vel_lin)}_w{tag_number(self.vel_ang)}_f{tag_number(self.force)}_m{tag_number(self.moment)}"


def tag_number(x: float) -> str:
    """A number as it appears in a level tag: Python's ``{:g}`` with ``.`` → ``p``, ``e-`` → ``em``
    and ``e+`` → ``e``: 0.1 → ``0p1``, 2 → ``2``, 2.5 → ``2p5``, 1e-05 → ``1em05``, 1e+06 → ``1e06``.
    Only letters and digits: a column name built from it is a plain SQL identifier."""
    return f"{x:g}".replace(".", "p").replace("e-", "em").replace("e+", "e")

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
    """p = (‖v̇‖ m/s², ‖ω̇‖ rad/s², ‖𝓕‖ N, ‖𝓜‖ N·m, ‖v‖ m/s, ‖ω‖ rad/s) (seed 001 eq. 5), optionally
    met while carrying ``payload`` kg (beyond the seeds; the body of :class:`PayloadGeometry`)."""

    acc_lin: float = 0.0
    acc_ang: float = 0.0
    force: float = 0.0
    moment: float = 0.0
    vel_lin: float = 0.0
    vel_ang: float = 0.0
    payload: float = 0.0  # kg carried by the payload body (pipeline.dce.payload) while meeting the point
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
        v, w, f, m = (tag_number(x) for x in (self.vel_lin, self.vel_ang, self.force, self.moment))
        return f"v{v}_w{w}_f{f}_m{m}"


def tag_number(x: float) -> str:
    """A number as it appears in a level tag: Python's ``{:g}`` with ``.`` → ``p``, ``e-`` → ``em``
    and ``e+`` → ``e``: 0.1 → ``0p1``, 2 → ``2``, 2.5 → ``2p5``, 1e-05 → ``1em05``, 1e+06 → ``1e06``.
    Only letters and digits: a column name built from it is a plain SQL identifier."""
    return f"{x:g}".replace(".", "p").replace("e-", "em").replace("e+", "e")


@dataclass(frozen=True)
class PayloadGeometry:
    """A payload body at the operational frame whose inertia scales with its mass m [kg].

    ``com`` (3,) [m]: its centre of mass in the operational frame; ``inertia_per_kg``
    (ixx, iyy, izz, ixy, ixz, iyz) [m² = kg·m² per kg]: its inertia about the com is m times this
    (a radius of gyration ρ gives ρ² I₃). The default is a point mass at the operational point.
    """

    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_per_kg: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    @property
    def inertia_matrix(self) -> np.ndarray:
        """(3, 3) [m²] inertia per kg about the com."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia_per_kg
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


@dataclass(frozen=True)
class PayloadCapacity:
    """The ``[payload_capacity]`` settings: payload geometry, search bound [kg], tolerance [kg]."""

    geometry: PayloadGeometry = PayloadGeometry()
    bound: float = 20.0
    tolerance: float = 1e-3

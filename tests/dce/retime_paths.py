"""Paths for the retime tests (tests/dce/test_retime_*.py, tests/cli/test_retime_cli.py)."""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.model.actuators import ActuatorSet


def curved(robot, N: int = 31, T: float = 2.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A rest-to-rest joint path that bends: a minimum-jerk move plus a lateral wave, within the
    joint limits; samples t (N,) [s], q (N, n) [rad]."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, T, N)
    u = t / T
    a, b = rng.uniform(-0.8, 0.8, robot.n), rng.uniform(-0.3, 0.3, robot.n)
    mj = 10 * u**3 - 15 * u**4 + 6 * u**5
    mid = np.where(np.isfinite(robot.lower + robot.upper), (robot.lower + robot.upper) / 2, 0.0)
    q = mid + a * mj[:, None] + b * (np.sin(np.pi * u) ** 2 * np.sin(2 * np.pi * u))[:, None]
    return t, np.clip(q, robot.lower + 1e-3, robot.upper - 1e-3)


def flat(acts: ActuatorSet) -> ActuatorSet:
    """``acts`` with the flat speed–torque model (full torque up to the rotor speed limit)."""
    return ActuatorSet(acts.name, tuple(dataclasses.replace(a, speed_torque="flat") for a in acts.actuators))

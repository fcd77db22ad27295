"""Configurations of a robot for property tests."""

from __future__ import annotations

import numpy as np


def random_q(robot, n: int, seed: int = 0) -> np.ndarray:
    """Random configurations inside ±π (well inside every built-in robot's joint range)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, size=(n, robot.n))

"""Shared fixtures: the built-in robots, loaded once per session."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.robots import load_robot

ROBOTS = ("puma560", "ur5", "ur10", "planar3", "planar2")


@pytest.fixture(scope="session", params=ROBOTS)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="session")
def puma():
    return load_robot("puma560")


def random_q(robot, n: int, seed: int = 0) -> np.ndarray:
    """Random configurations inside ±π (well inside every built-in robot's joint range)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-np.pi, np.pi, size=(n, robot.n))

"""Shared fixtures: the built-in robots, loaded once per session."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from pipeline.model import load_robot

# Property tests: derandomised (the same examples every run) so that CI is reproducible;
# DCMAP_HYPOTHESIS=explore draws new examples, for hunting bugs locally.
settings.register_profile("ci", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile("explore" if os.environ.get("DCMAP_HYPOTHESIS") == "explore" else "ci")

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


def run_cli(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``python -m pipeline ARGV`` in-process: (exit code, stdout, stderr)."""
    from pipeline.cli import main

    try:
        main(argv)
        code = 0
    except SystemExit as e:
        code = e.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err

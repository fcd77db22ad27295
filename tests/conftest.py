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

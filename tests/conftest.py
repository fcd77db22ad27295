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


def run_cli(argv: list, capsys) -> tuple[int, str, str]:
    """Run ``python -m pipeline ARGV`` in-process: (exit code, stdout, stderr). The one in-process
    runner; the ``cli`` fixture below runs the real command in a subprocess."""
    from pipeline.cli import main

    capsys.readouterr()
    try:
        main([str(a) for a in argv])
        code = 0
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    cap = capsys.readouterr()
    return code, cap.out, cap.err


# ---------------------------------------------------------------------------------------------
# The real command line, in a subprocess (real exit codes, real signals, real files).

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class CLI:
    """Runs ``python -m pipeline ARGS`` in a subprocess from ``cwd`` (default: the repo)."""

    def __init__(self, cwd):
        import sys

        self.cwd = str(cwd)
        self.python = sys.executable
        self.env = dict(os.environ, PYTHONPATH=REPO + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def argv(self, *args) -> list[str]:
        return [self.python, "-m", "pipeline", *map(str, args)]

    def __call__(self, *args, timeout: float = 300, env: dict | None = None, cwd=None, **kw):
        """Run to completion (in ``cwd`` if given): a CompletedProcess with text stdout/stderr."""
        import subprocess

        return subprocess.run(
            self.argv(*args),
            cwd=str(cwd or self.cwd),
            env={**self.env, **(env or {})},
            capture_output=True,
            text=True,
            timeout=timeout,
            **kw,
        )

    def start(self, *args, env: dict | None = None, **kw):
        """Start without waiting: a Popen with stdout/stderr pipes, in its own session (so that a
        signal can be sent to the whole process group, as a terminal's Ctrl-C is)."""
        import subprocess

        return subprocess.Popen(
            self.argv(*args),
            cwd=self.cwd,
            env={**self.env, **(env or {})},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            **kw,
        )


@pytest.fixture
def cli(tmp_path):
    """The shared CLI runner: ``cli("map", "planar3", ...)`` runs in ``tmp_path``."""
    return CLI(tmp_path)

"""Shared fixtures (helpers live in tests/helpers/, and nothing is imported from here)."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from pipeline.model import load_robot
from tests.helpers.cli import CLI, InProcessCLI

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


@pytest.fixture
def cli(tmp_path):
    """The command line in-process (:class:`tests.helpers.cli.InProcessCLI`): ``cli("map",
    "planar3", ...)`` runs in ``tmp_path`` and returns a CompletedProcess."""
    return InProcessCLI(tmp_path)


@pytest.fixture
def proc_cli(tmp_path):
    """The command line in a subprocess (:class:`tests.helpers.cli.CLI`), for the tests about
    processes: kills, signals, fault actions ``kill``/``pause``, ``start`` without waiting."""
    return CLI(tmp_path)

"""Helpers shared by several test modules (fixtures live in conftest.py; nothing is imported
from conftest). ``from tests.helpers import X`` reads every name below; the modules group them:

- :mod:`tests.helpers.paths`: ``ROOT``, the tracked robots;
- :mod:`tests.helpers.configs`: run configurations as data (dict -> TOML), the small configs;
- :mod:`tests.helpers.runs`: the small runs, built once by a fixture, copied by a test that changes one;
- :mod:`tests.helpers.cli`: the in-process CLI (:func:`run_cli`), the subprocess CLI (:class:`CLI`);
- :mod:`tests.helpers.events`: waiting for events, never durations;
- :mod:`tests.helpers.servers`: a Dask scheduler, a moto S3 server on free loopback ports;
- :mod:`tests.helpers.robots`: random configurations;
- :mod:`tests.helpers.mjcf_models`, :mod:`tests.helpers.mujoco_reference`: the MJCF test models, MuJoCo as the
  reference (contacts, M and g);
- :mod:`tests.helpers.kinematics`, :mod:`tests.helpers.recordings`, :mod:`tests.helpers.reference`:
  independent FK, Rerun recordings read back, the reference Coriolis forms (import them from there).
"""

from __future__ import annotations

from tests.helpers.cli import CLI, InProcessCLI, ok, one_line_refusal, run_cli
from tests.helpers.configs import (
    SMALL,
    merged,
    planar2_config,
    planar3_config,
    robot_config,
    small_config,
    task_config,
    write_config,
)
from tests.helpers.events import pause_at, wait_for, wait_for_path
from tests.helpers.paths import ROOT, tracked_robot_names
from tests.helpers.robots import random_q
from tests.helpers.runs import Run, copy_run, small_run
from tests.helpers.servers import DASK, PY, dask_scheduler_argv, free_port, moto_s3, moto_server, scheduler_address

__all__ = [
    "CLI",
    "DASK",
    "PY",
    "InProcessCLI",
    "ROOT",
    "SMALL",
    "Run",
    "copy_run",
    "dask_scheduler_argv",
    "free_port",
    "merged",
    "moto_s3",
    "moto_server",
    "ok",
    "one_line_refusal",
    "pause_at",
    "planar2_config",
    "planar3_config",
    "random_q",
    "robot_config",
    "run_cli",
    "scheduler_address",
    "small_config",
    "small_run",
    "task_config",
    "tracked_robot_names",
    "wait_for",
    "wait_for_path",
    "write_config",
]

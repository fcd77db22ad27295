"""The map job's entry point for every kind of grid: a joint-space grid (:mod:`pipeline.jobs.mapping`)
or a task-space grid of target poses (``[grid] kind = "task"``, :mod:`pipeline.jobs.taskspace`:
inverse kinematics, then the DCE per solution). ``pipeline.run_map`` and ``dcmap map`` call it."""

from __future__ import annotations

from dataclasses import replace

from pipeline.datasets.plan import require_affordable
from pipeline.datasets.storage import Location, storage_errors
from pipeline.jobs.mapping import run_joint_map
from pipeline.jobs.maprun import MapOptions, Summary
from pipeline.jobs.taskspace import run_task_map
from pipeline.model.config import RunConfig, load_config


@storage_errors
def run_map(
    robot: str | RunConfig,
    config: str | None = None,
    out: str | Location | None = None,
    options: MapOptions | None = None,
    yes: bool = False,
) -> Summary:
    """Run (or resume) the map of ``robot`` (a built-in name or spec path, with ``config``; or a
    :class:`RunConfig` as it is), whatever its grid, with ``options`` (default :class:`MapOptions`;
    ``chunk``: configurations, or target poses for a task grid, per task). ``out``: a path or a
    ``file://``, ``s3://``, ``gs://``, ``abfs://`` URL (default ``outputs/<robot>``). Before anything
    is allocated the map is estimated (:func:`pipeline.datasets.plan.require_affordable`): above the
    stated memory or time it is refused unless ``yes``. ``[run] velocity = false`` in the config maps
    without the velocity terms whatever ``options.velocity``."""
    cfg = robot if isinstance(robot, RunConfig) else load_config(robot, config)
    opts = options or MapOptions()
    if not cfg.velocity:  # [run] velocity = false: as --no-velocity
        opts = replace(opts, velocity=False)
    require_affordable(cfg, opts.actuator_sets, opts.chunk, yes)
    if cfg.grid.kind != "task":
        return run_joint_map(cfg, out, opts)
    return run_task_map(cfg, out, opts)

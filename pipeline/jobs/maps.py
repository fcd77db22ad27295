"""The map job's entry point for every kind of grid: a joint-space grid (:mod:`pipeline.jobs.mapping`)
or a task-space grid of target poses (``[grid] kind = "task"``, :mod:`pipeline.jobs.taskspace`:
inverse kinematics, then the DCE per solution). ``pipeline.run_map`` and ``dcmap map`` call it."""

from __future__ import annotations

from pipeline.datasets.storage import Location, storage_errors
from pipeline.jobs.mapping import Summary, map_options
from pipeline.jobs.mapping import run_map as run_joint_map
from pipeline.jobs.taskspace import default_workers, run_task_map
from pipeline.model.config import RunConfig, load_config


@storage_errors
def run_map(
    robot: str | RunConfig,
    config: str | None = None,
    out: str | Location | None = None,
    *,
    actuator_sets: list[str] | None = None,
    scheduler: str = "processes",
    workers: int | None = None,
    chunk: int | None = None,
    velocity: bool = True,
    summary_columns: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Summary:
    """Run (or resume) the map of ``robot`` (a name or spec path with ``config``, or a
    :class:`RunConfig`), whatever its grid; arguments as :func:`pipeline.jobs.mapping.run_map`
    (``chunk``: configurations, or target poses for a task grid, per task)."""
    cfg = robot if isinstance(robot, RunConfig) else load_config(robot, config)
    if cfg.grid.kind != "task":
        return run_joint_map(
            cfg, out=out, actuator_sets=actuator_sets, scheduler=scheduler, workers=workers, chunk=chunk,
            velocity=velocity, summary_columns=summary_columns, overwrite=overwrite, progress=progress,
        )  # fmt: skip
    sets, chunk = map_options(cfg, actuator_sets, scheduler, chunk)
    return run_task_map(
        cfg, out=out, sets=sets, scheduler=scheduler, workers=default_workers(workers), chunk=chunk,
        velocity=velocity, summary_columns=summary_columns, overwrite=overwrite, progress=progress,
    )  # fmt: skip

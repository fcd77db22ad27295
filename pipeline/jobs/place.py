"""``dcmap place CONFIG TASK``: read the task file and the ``[place]`` table, search the candidate
base poses (:mod:`pipeline.dce.place`) and write the place output (the I/O).

Writes under OUT (default ``outputs/place/<robot>-<TASK stem>``), through the derived-output
protocol (:func:`pipeline.datasets.derived.rewrite_output`: locked, nothing foreign touched, the
old output removed first, the manifest ``place/provenance.json`` last): ``place/part-000000.parquet``
(:mod:`pipeline.datasets.place_io`), ``place/place.png``/``.svg`` (the heat map) and ``place/place.rrd`` (the
Rerun recording), drawn by the callables the API passes (:mod:`pipeline.viz.place`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.dce.place import BranchFilter, Placement, Settings, TaskPoses, place_search
from pipeline.errors import ConfigError
from pipeline.model.config import RunConfig, load_config
from pipeline.model.place import PlaceSpace

#: The verified top count (the issue's "verified top 10").
TOP = 10


@dataclass(frozen=True)
class PlaceOptions:
    """``dcmap place``'s options: actuator set (None: the config's first), output folder (None:
    the default), the collision filter on IK branches (None: none), the verified top count."""

    actuator_set: str | None = None
    out: str | Path | None = None
    branch_filter: BranchFilter | None = None
    top: int = TOP


@dataclass(frozen=True)
class PlaceRun:
    """What :func:`place_file` did: the search, the task, its robot, whether some candidate
    reaches every pose with margin ≥ 1 and else the one-line reason, the folder and its files."""

    placement: Placement
    task: TaskPoses
    cfg: RunConfig
    feasible: bool
    reason: str
    out: Path
    files: list[Path]


def place_space(cfg: RunConfig) -> PlaceSpace:
    """The config's ``[place]`` table, parsed (:func:`pipeline.model.place.place_from_table`), and
    checked against the robot: a yaw range needs gravity along world z (then the yaw leaves the
    dynamics unchanged, :mod:`pipeline.dce.place`)."""
    src = str(cfg.path)
    space = cfg.place
    if space is None:
        raise ConfigError("expected a [place] table (x, y, step, z, yaw, yaw_step) for `place`", src, "place")
    g = np.asarray(cfg.robot.model.gravity.linear)
    g_norm = float(np.linalg.norm(g))
    if space.yaw[1] > space.yaw[0] and float(np.linalg.norm(g[:2])) > 1e-9 * max(g_norm, 1.0):
        raise ConfigError("a yaw range needs gravity along the world z axis (the model's is not)", src, "place.yaw")
    return space


def _settings(cfg: RunConfig, space: PlaceSpace, kin: object, opts: PlaceOptions) -> Settings:
    from pipeline.dce.ik import Kinematics
    from pipeline.model.levels import PayloadCapacity
    from pipeline.model.taskgrid import TaskGrid

    assert isinstance(kin, Kinematics)
    rob = cfg.robot
    d = rob.n - rob.n_task
    fixed = tuple(range(rob.n - d, rob.n)) if d > 0 else ()
    fv = TaskGrid("task", rob.n, continuum_joints=fixed).continuum_values(kin.lower, kin.upper) if fixed else None
    pc = cfg.payload_capacity or PayloadCapacity()
    geometry = cfg.payload_capacity.geometry if cfg.payload_capacity else None
    return Settings(seeds=space.seeds, seed=space.seed, fixed=fixed, fixed_values=fv, payload=pc, geometry=geometry,
                    top=opts.top, branch_filter=opts.branch_filter,
                    collision_filter=collision_filter(cfg))  # fmt: skip


def collision_filter(cfg: RunConfig) -> BranchFilter | None:
    """The check of IK branches against the robot's own body and the scene at each candidate base
    (:func:`pipeline.dce.collision.check_collisions` with the robot's base moved to the candidate:
    a branch is kept when proven collision-free), or None when the model has no collision geometry."""
    from pipeline.dce.collision import check_collisions
    from pipeline.dce.place import per_base_filter

    cm = cfg.collision()
    if cm is None:
        return None
    model = cfg.robot.model

    def clear(q: np.ndarray, T: np.ndarray) -> np.ndarray:
        return check_collisions(cm, model, q, base=T).collision_free  # the shapes' geometry built once

    return per_base_filter(clear)


def place_target(out: str | Path | None, robot: str, task: str | Path) -> Path:
    """The folder ``place`` writes: ``out`` through the one input gate
    (:func:`pipeline.datasets.storage.out_location`), a local folder only (an object-store URL is
    one line, as for ``check``); default ``outputs/place/<robot>-<TASK stem>``."""
    from pipeline.datasets.storage import local_out

    return local_out(out, "place", Path("outputs") / "place" / f"{robot}-{Path(task).stem}")


def verdict(res: Placement, P: int) -> tuple[bool, str]:
    """(some candidate reaches every pose with margin ≥ 1, else the one-line reason naming the
    limiting pose and actuator)."""
    if res.best < 0:
        k = int(np.argmax(res.reached))
        b = res.bases[k]
        return False, (
            f"no candidate base reaches every task pose: the best, base ({b[0]:.4g}, {b[1]:.4g}, {b[2]:.4g}) m, "
            f"yaw {np.degrees(b[3]):.4g} deg, reaches {round(res.reached[k] * P)}/{P}; pose "
            f"{res.limiting_pose[k]} is not reached"
        )
    i = res.best
    m = res.margin[i]
    if m >= 1:
        return True, ""
    b = res.bases[i]
    act = int(res.limiting_actuator[i])
    by = f"actuator {act}" if act > 0 else "a joint speed limit (no torque bound)"
    return False, (
        f"no candidate base meets every requirement: the best margin is {m:.4g} (< 1) at base ({b[0]:.4g}, "
        f"{b[1]:.4g}, {b[2]:.4g}) m, yaw {np.degrees(b[3]):.4g} deg, limited at pose {res.limiting_pose[i]} by {by}"
    )


def place_file(
    config: str | Path | RunConfig,
    task: str | Path,
    opts: PlaceOptions,
    draw: Callable[[PlaceRun, Path], list[Path]] | None = None,
) -> PlaceRun:
    """Read ``task`` (:func:`pipeline.datasets.place_io.read_task`), search the config's
    ``[place]`` candidates and write the place output (module docstring); ``draw(run, folder)``
    writes the figure and the recording into the folder and returns them. Bad input raises
    InputError before anything is written."""
    from pipeline.datasets import derived
    from pipeline.datasets.place_io import read_task, write_place
    from pipeline.datasets.schema import dataset_metadata
    from pipeline.datasets.storage import file_crc32
    from pipeline.dce.ik import Kinematics

    cfg = config if isinstance(config, RunConfig) else load_config(str(config))
    rob = cfg.robot
    acts = cfg.actuator_set(opts.actuator_set) if opts.actuator_set else cfg.actuator_sets[0]
    space = place_space(cfg)
    position_only = not any(r >= 3 for r in rob.task_rows)
    tp = read_task(task, position_only, cfg.points)
    target = place_target(opts.out, rob.name, task)
    kin = Kinematics.of(rob)
    res = place_search(rob, acts, kin, tp, space.candidates(), _settings(cfg, space, kin, opts))
    ok, reason = verdict(res, tp.size)
    settings = {"task": str(task), "task_crc32": file_crc32(Path(task)), "actuator_set": acts.name,
                "place": cfg.written("place"), "top": opts.top, "figure": draw is not None}  # fmt: skip
    prov = derived.provenance(cfg.fingerprint(), settings, "place")
    meta = dataset_metadata(rob.name, "place", cfg.fingerprint(), task=str(task), actuator_set=acts.name)
    planned = [target / "place" / "part-000000.parquet"]
    planned += [target / "place" / f"place.{e}" for e in ("png", "svg", "rrd")] if draw is not None else []
    run = PlaceRun(res, tp, cfg, ok, reason, target, [])
    with derived.rewrite_output(target, target / "place", prov, planned, "place") as files:
        files += write_place(res, target, meta)
        if draw is not None:
            files += draw(run, target / "place")
    return PlaceRun(res, tp, cfg, ok, reason, target, [Path(str(f)) for f in files])

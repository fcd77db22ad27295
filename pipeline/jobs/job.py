"""The job spec and the worker entry of a joint map: what travels to a worker, and what it runs.

This module owns :class:`Job` (the run resolved once by the client: the robot as a
:class:`RobotSpec` with its URDF *text*, every actuator set with its catalogue rows already looked
up, the grid spec, levels, points, options, fingerprint, the client's code hash and the output
URL), :func:`make_job`, the per-process robot cache :func:`job_robot`, the code check
:func:`check_code` and :func:`run_chunk`, the task a worker runs: one grid chunk, the
``capability`` and ``dcc`` parts of all its actuator sets, which share the dynamics, written
atomically (temp + rename locally, one PUT on an object store) and returned with their checksums.
The job travels with each task (a few kB plus the URDF text), so that a task re-run after its
worker died needs nothing that died with it. No task opens a config, URDF or catalogue path, so
workers need only the installed package (and, for object-store outputs, credentials); a worker
whose package source differs from the client's refuses its tasks. A ``file`` grid's rows travel
with each task (8·n bytes per configuration); the other grids are generated on the worker.
It may import ``pipeline.model``, ``pipeline.dce``, ``pipeline.datasets`` and
:mod:`pipeline.faults`; nothing of the scheduler (Dask), of the output protocol or of the UI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline import faults
from pipeline.datasets.plan import Task
from pipeline.datasets.schema import dataset_metadata
from pipeline.datasets.storage import DATASETS, Location, out_location, part_name, write_atomic
from pipeline.datasets.tables import capability_table, dcc_table
from pipeline.dce.capability import evaluate_sets
from pipeline.dce.collision import check_collisions
from pipeline.errors import WorkerError
from pipeline.model.actuators import ActuatorSet
from pipeline.model.code import code_hash
from pipeline.model.collision_geometry import CollisionModel
from pipeline.model.config import RunConfig
from pipeline.model.description import Description
from pipeline.model.grid import Grid
from pipeline.model.levels import Level, PayloadCapacity, PerformancePoint
from pipeline.model.robot import Payload, Robot


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """A resolved robot, rebuilt on a worker without any file: its description (the URDF text,
    :class:`pipeline.model.description.Description`, read or derived on the client), the
    operational frame, task rows, transmission G (n × n), the default actuators, the payload
    table (kg, m, kg·m²) of the spec, the redundancy mode, the locked joints (rad or m) and whether
    invalid inertia tensors that matter to the chain are repaired (``robot.repair_inertia``)."""

    name: str
    description: Description
    frame: str
    task_rows: tuple[int, ...]
    transmission: tuple[tuple[float, ...], ...]
    actuators: ActuatorSet
    payload: Payload | None
    source: str
    redundancy: str = "exact"
    locked_joints: tuple[tuple[str, float], ...] = ()
    frame_type: str | None = None
    repair_inertia: bool = False

    @classmethod
    def of(cls, robot: Robot) -> RobotSpec:
        return cls(
            name=robot.name,
            description=robot.description,
            frame=robot.frame_name,
            task_rows=tuple(robot.task_rows),
            transmission=tuple(map(tuple, np.asarray(robot.transmission, dtype=float).tolist())),
            actuators=robot.actuators,
            payload=robot.payload,
            source=robot.source,
            redundancy=robot.redundancy,
            locked_joints=tuple(robot.locked_joints),
            frame_type=robot.frame_type,
            repair_inertia=robot.repair_inertia,
        )

    def build(self) -> Robot:
        """The :class:`Robot`: Pinocchio model from the URDF text (read and checked as on the
        client, :func:`pipeline.model.robot.urdf_model`), payload added."""
        from pipeline.model.mimic import dof_joint_names
        from pipeline.model.robot import urdf_model, with_payload
        from pipeline.model.urdf_load import resolve_frame

        desc = self.description
        model, _, info, mimic = urdf_model(
            desc.xml, str(desc.file), dict(self.locked_joints), self.source, repair=self.repair_inertia
        )
        frame_id = resolve_frame(model, self.frame, self.frame_type, self.source)
        if self.payload is not None:
            model = with_payload(model, frame_id, self.payload)
        names = dof_joint_names(model)
        return Robot(
            name=self.name,
            model=model,
            frame_id=frame_id,
            task_rows=self.task_rows,
            transmission=np.array(self.transmission),
            actuators=self.actuators,
            catalog=None,
            source=self.source,
            frame_name=self.frame,
            description=self.description,
            redundancy=self.redundancy,
            locked_joints=self.locked_joints,
            frame_type=self.frame_type,
            continuous_joints=tuple(j for j in names if j in info.continuous),
            mimic=mimic,
        )


@dataclass(frozen=True, kw_only=True)
class Job:
    """Everything a task needs, resolved once by the client (picklable, a few kB + the URDF).

    ``grid`` generates rows for ``sets``/``ranges``/``random`` grids; for a ``file`` grid the rows
    travel with each task (see the module docstring). ``code`` is the client's package source
    hash: a worker with other code refuses the task. ``out`` is the output location's URL or
    absolute path."""

    robot: RobotSpec
    actuator_sets: tuple[ActuatorSet, ...]
    grid: Grid
    levels: tuple[Level, ...]
    points: tuple[PerformancePoint, ...]
    velocity: bool
    summary_columns: bool
    fingerprint: str
    code: str
    out: str
    metadata: dict[str, dict[str, str]]
    payload_capacity: PayloadCapacity | None = None
    #: the collision geometry, as data (pipeline.model.collision_geometry); None: not checked
    collision: CollisionModel | None = None

    def actuator_set(self, name: str) -> ActuatorSet:
        return next(s for s in self.actuator_sets if s.name == name)


def make_job(cfg: RunConfig, sets: list[str], out: Location, *, velocity: bool, summary_columns: bool) -> Job:
    """Resolve ``cfg`` into a :class:`Job` (reads the URDF; validates the actuator sets)."""
    grid = cfg.grid if cfg.grid.kind != "file" else Grid("file", cfg.grid.n, path=cfg.grid.path)
    return Job(
        robot=RobotSpec.of(cfg.robot),
        actuator_sets=tuple(cfg.actuator_set(s) for s in sets),
        grid=grid,
        levels=cfg.levels,
        points=cfg.points,
        velocity=velocity,
        summary_columns=summary_columns,
        fingerprint=cfg.fingerprint(),
        code=code_hash(),
        out=str(out),
        metadata={ds: metadata(cfg, ds) for ds in DATASETS},
        payload_capacity=cfg.payload_capacity,
        collision=cfg.collision(),
    )


_ROBOTS: dict[str, Robot] = {}  # per worker process: fingerprint -> robot built from the job


def job_robot(job: Job) -> Robot:
    """The job's robot, built once per worker process."""
    rob = _ROBOTS.get(job.fingerprint)
    if rob is None:
        if len(_ROBOTS) >= 4:
            _ROBOTS.clear()
        rob = _ROBOTS[job.fingerprint] = job.robot.build()
    return rob


def check_code(job: Job) -> None:
    """Refuse a task of a client whose package source differs from this worker's (:class:`WorkerError`)."""
    if job.code != code_hash():
        raise WorkerError(
            f"this worker's dcmap package differs from the client's (source hash {code_hash()[:12]} vs "
            f"{job.code[:12]}): install the same version on every worker"
        )


#: Configurations evaluated at once inside a task: bounds a worker's memory whatever the chunk.
EVAL_BLOCK = 4096


def run_chunk(job: Job, tasks: tuple[Task, ...], q: np.ndarray | None = None) -> dict:
    """Evaluate and write the parts of one grid chunk, one per actuator set of ``tasks`` (runs
    on a Dask worker; the tasks share chunk, start and stop). The sets are evaluated together
    (:func:`pipeline.dce.capability.evaluate_sets`: the dynamics once, and what does not depend
    on the peak torques once per rotor inertia). ``q`` (rad, (rows, n)): the chunk's rows of a
    file grid, else None (generated from ``job.grid``). Returns the counts summed over the parts."""
    import pyarrow as pa

    check_code(job)
    faults.at("map.task-start")
    task = tasks[0]
    if q is None:
        q = job.grid.chunk(task.start, task.stop, task.chunk)
    ids = np.arange(task.start, task.stop)
    rob = job_robot(job)
    sets = [job.actuator_set(t.actuator_set) for t in tasks]
    within = rob.within_limits(q)
    meta_cap, meta_dcc = job.metadata["capability"], job.metadata["dcc"]
    caps: list[list] = [[] for _ in tasks]
    dccs: list[list] = [[] for _ in tasks]
    singular = infeasible = 0
    collisions = None if job.collision is None else check_collisions(job.collision, rob.model, q)
    for s in range(0, len(q), EVAL_BLOCK):
        b = slice(s, s + EVAL_BLOCK)
        results = evaluate_sets(
            rob,
            q[b],
            sets,
            velocity=job.velocity,
            levels=job.levels,
            points=job.points,
            payload_capacity=job.payload_capacity,
        )
        for k, cap in enumerate(results):
            caps[k].append(
                capability_table(
                    cap,
                    ids[b],
                    within[b],
                    meta_cap,
                    summary=job.summary_columns,
                    payload=cap.payload,
                    collisions=None if collisions is None else collisions.rows(b),
                )
            )
            dccs[k].append(dcc_table(cap, ids[b], meta_dcc))
            singular += int(cap.dce.singular.sum())
            infeasible += int((~cap.dce.gravity_feasible).sum())
        del results, cap
    outp = out_location(job.out)
    sums = {}
    for k, t in enumerate(tasks):
        name = part_name(t.actuator_set, t.chunk)
        faults.at("map.write-part")
        sums[f"dcc/{name}"] = write_atomic(pa.concat_tables(dccs[k]), outp / "dcc" / name, durable=False)
        sums[f"capability/{name}"] = write_atomic(pa.concat_tables(caps[k]), outp / "capability" / name, durable=False)
        caps[k] = dccs[k] = []  # free this set's tables before the next set's are written
    return {
        "checksums": sums,
        "rows": len(ids) * len(tasks),
        "singular": singular,
        "gravity_infeasible": infeasible,
        "outside_limits": int((~within).sum()) * len(tasks),
    }


def metadata(cfg: RunConfig, dataset: str) -> dict[str, str]:
    """Parquet schema metadata of a map dataset (:func:`pipeline.datasets.schema.dataset_metadata`)."""
    return dataset_metadata(cfg.robot.name, dataset, cfg.fingerprint())

"""The plan of a run: one part per actuator set × grid chunk.

Both the map job (which writes the parts) and :mod:`pipeline.datasets.verify` (which checks them)
derive the expected parts from here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from pipeline.model.config import MAX_CHUNK, RunConfig


@dataclass(frozen=True)
class Task:
    """One part: configurations [start, stop) of the grid for one actuator set."""

    actuator_set: str
    chunk: int
    start: int
    stop: int


def plan(cfg: RunConfig, sets: list[str], chunk: int) -> list[Task]:
    """Every part of a run, in order: actuator sets outer, grid chunks inner."""
    return [Task(s, k, a, b) for s in sets for k, a, b in cfg.grid.chunks(chunk)]


# ---------------------------------------------------------------------------------------------
# The estimate of a map, before anything is allocated

#: Measured end-to-end rates on 2 cores (docs/performance.md): rows (configurations × actuator
#: sets) per second of a joint map with full columns, and target poses × sets of a task map.
JOINT_ROWS_PER_S = 2.0e4
TASK_POSES_PER_S = 1.6e4
#: Bytes written per row (capability + dcc, full columns; docs/performance.md: 1.2 kB).
DISK_BYTES_PER_ROW = 1200
#: Worker memory per row of a chunk in flight: the DCE's (n, n, rows) arrays, the Arrow tables
#: and the Parquet buffers (a generous 16 kB; the evaluation itself is blocked, the tables are not).
WORKER_BYTES_PER_ROW = 16_000
#: Client memory per task in the plan: the task's record, its future and the job it carries.
CLIENT_BYTES_PER_TASK = 8_000
#: Above these, ``map`` refuses unless ``--yes`` (stated in docs/reliability.md).
MEMORY_LIMIT = 4 * 2**30
TIME_LIMIT_S = 2 * 3600.0


@dataclass(frozen=True, kw_only=True)
class Estimate:
    """What a map will take, estimated from its size alone (nothing allocated): ``rows``
    (configurations or target poses × actuator sets), ``tasks``, peak ``memory`` [bytes] (the
    client's plan plus every worker's chunk in flight), ``disk`` [bytes] and ``seconds`` [s]."""

    rows: int
    tasks: int
    memory: float
    disk: float
    seconds: float

    def refusal(self, memory_limit: float = MEMORY_LIMIT, time_limit: float = TIME_LIMIT_S) -> str | None:
        """The one-line refusal of a map above the limits (naming both figures), or None."""
        if self.memory <= memory_limit and self.seconds <= time_limit:
            return None
        return (
            f"this map is large: {self.rows:.3g} rows in {self.tasks:.3g} tasks, about {_bytes(self.memory)} of "
            f"memory and {_duration(self.seconds)} on 2 cores ({_bytes(self.disk)} on disk); above "
            f"{_bytes(memory_limit)} or {_duration(time_limit)} map asks first: pass --yes to proceed, or use a "
            "coarser grid or a smaller chunk"
        )


def _bytes(x: float) -> str:
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if x >= size:
            return f"{x / size:.3g} {unit}"
    return f"{x / 2**10:.3g} KiB"


def _duration(s: float) -> str:
    return f"{s / 3600:.3g} h" if s >= 3600 else f"{s:.3g} s"


def estimate(cfg: RunConfig, sets: int, chunk: int, workers: int = 2) -> Estimate:
    """The :class:`Estimate` of mapping ``cfg``'s grid (its ``size``: configurations, or target
    poses of a task grid) for ``sets`` actuator sets in tasks of ``chunk`` rows on ``workers``
    workers. Pure arithmetic on the sizes, with the stated per-row figures above:
    memory = tasks × CLIENT_BYTES_PER_TASK + workers × min(chunk, size) × sets × WORKER_BYTES_PER_ROW,
    seconds = rows / rate. Raises :class:`~pipeline.errors.ConfigError` for a chunk outside
    [1, :data:`MAX_CHUNK`]."""
    import math

    from pipeline.errors import ConfigError

    if not 1 <= chunk <= MAX_CHUNK:
        raise ConfigError(f"expected a chunk from 1 to {MAX_CHUNK} (rows per task), got {chunk}", "--chunk")
    size = cfg.grid.size
    rows = size * sets
    tasks = math.ceil(size / chunk) * sets
    memory = tasks * CLIENT_BYTES_PER_TASK + workers * min(chunk, size) * sets * WORKER_BYTES_PER_ROW
    rate = TASK_POSES_PER_S if cfg.grid.kind == "task" else JOINT_ROWS_PER_S
    return Estimate(rows=rows, tasks=tasks, memory=float(memory), disk=float(rows * DISK_BYTES_PER_ROW),
                    seconds=rows / rate)  # fmt: skip


def require_affordable(cfg: RunConfig, sets: Sequence[str] | None, chunk: int | None, yes: bool = False) -> Estimate:
    """The map start's check (one line in :func:`pipeline.jobs.maps.run_map`): the estimate of the
    map, refused (:class:`~pipeline.errors.ConfigError`, exit 2, naming memory and time and
    ``--yes``) above :data:`MEMORY_LIMIT` or :data:`TIME_LIMIT_S` unless ``yes``."""
    from pipeline.errors import ConfigError

    est = estimate(cfg, len(sets) if sets else len(cfg.actuator_sets), chunk or cfg.chunk)
    why = est.refusal()
    if why and not yes:
        raise ConfigError(why, str(cfg.path), "grid")
    return est

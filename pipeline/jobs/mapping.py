"""The map job: configuration grid × actuator sets → Dask tasks → Parquet parts.

Each task is one chunk of the grid for one actuator set: it evaluates the DCE
(:func:`pipeline.dce.capability.evaluate`) and writes its own ``capability`` and ``dcc`` parts
atomically (:mod:`pipeline.datasets.storage`). Tasks are submitted in a bounded window, so memory is flat
in the grid size. A re-run with the same fingerprint skips complete parts (resume); a run whose
fingerprint differs from the directory's manifest is refused (use another ``--out`` or
``--overwrite``), never mixed.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline import __version__
from pipeline.dce.capability import evaluate
from pipeline.model.config import RunConfig, load_config
from pipeline.errors import ConfigError, OutputError
from pipeline.datasets.storage import (
    DATASETS,
    OUTPUTS,
    check_writable,
    clean_temp_files,
    part_complete,
    part_name,
    read_manifest,
    run_lock,
    write_atomic,
    write_json_atomic,
)
from pipeline.datasets.plan import Task, plan
from pipeline.datasets.tables import capability_table, dcc_table

SCHEDULERS = ("processes", "threads", "sync")
MAX_TASKS = 10**7  # the plan is a list of tasks held by the client


@dataclass
class Summary:
    configurations: int = 0
    tasks: int = 0
    skipped: int = 0
    rows: int = 0
    singular: int = 0
    gravity_infeasible: int = 0
    outside_limits: int = 0
    seconds: float = 0.0
    files: list[str] = field(default_factory=list)

    @property
    def rate(self) -> float:
        return self.rows / self.seconds if self.seconds > 0 else float("nan")


@functools.lru_cache(maxsize=8)
def _config(robot: str, config: str | None) -> RunConfig:
    return load_config(robot, config)


#: glibc's trim threshold in local worker processes, bytes (see :func:`dask_client`).
WORKER_MALLOC_TRIM = 1 << 30
#: glibc's mmap threshold there, bytes (its maximum): setting the trim threshold switches off
#: glibc's adaptive mmap threshold, which would leave every temporary above 128 KiB to mmap.
WORKER_MALLOC_MMAP = 32 << 20

#: Configurations evaluated at once inside a task: bounds a worker's memory whatever the chunk.
EVAL_BLOCK = 4096


def run_task(robot: str, config: str | None, out: str, task: Task, velocity: bool, summary_columns: bool) -> dict:
    """Evaluate and write one chunk (runs on a Dask worker). Returns its counts."""
    import pyarrow as pa

    cfg = _config(robot, config)
    q = cfg.grid.chunk(task.start, task.stop, task.chunk)
    ids = np.arange(task.start, task.stop)
    rob = cfg.robot
    acts = cfg.actuator_set(task.actuator_set)
    within = np.all((q >= rob.lower - 1e-12) & (q <= rob.upper + 1e-12), axis=1)
    meta_cap, meta_dcc = metadata(cfg, "capability"), metadata(cfg, "dcc")
    caps, dccs = [], []
    singular = infeasible = 0
    for s in range(0, len(q), EVAL_BLOCK):
        b = slice(s, s + EVAL_BLOCK)
        cap = evaluate(rob, q[b], acts, velocity=velocity, levels=cfg.levels, points=cfg.points)
        caps.append(capability_table(cap, ids[b], within[b], meta_cap, summary=summary_columns))
        dccs.append(dcc_table(cap, ids[b], meta_dcc))
        singular += int(cap.dce.singular.sum())
        infeasible += int((~cap.dce.gravity_feasible).sum())
        del cap
    name = part_name(task.actuator_set, task.chunk)
    outp = Path(out)
    write_atomic(pa.concat_tables(dccs), outp / "dcc" / name)
    write_atomic(pa.concat_tables(caps), outp / "capability" / name)
    return {"rows": len(ids), "singular": singular, "gravity_infeasible": infeasible, "outside_limits": int((~within).sum())}


def metadata(cfg: RunConfig, dataset: str) -> dict[str, str]:
    return {
        "dcmap.version": __version__,
        "dcmap.robot": cfg.robot.name,
        "dcmap.dataset": dataset,
        "dcmap.fingerprint": cfg.fingerprint(),
        "dcmap.units": "SI; per-column unit in field metadata 'unit'",
    }


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, timeout=5).stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("pin", "numpy", "polars", "pyarrow", "dask", "distributed", "rerun-sdk"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "missing"
    return out


class Progress:
    """A progress line on stderr: tasks, configurations, rate, ETA."""

    def __init__(self, total_rows: int, total_tasks: int, enabled: bool = True):
        self.total_rows, self.total_tasks, self.enabled = total_rows, total_tasks, enabled
        self.rows = self.tasks = 0
        self.t0 = self.last = time.perf_counter()
        self.tty = sys.stderr.isatty()

    def update(self, rows: int) -> None:
        self.rows += rows
        self.tasks += 1
        now = time.perf_counter()
        if not self.enabled or (not self.tty and now - self.last < 2.0 and self.tasks < self.total_tasks):
            return
        self.last = now
        el = now - self.t0
        rate = self.rows / el if el > 0 else 0.0
        eta = (self.total_rows - self.rows) / rate if rate > 0 else float("nan")
        frac = self.rows / self.total_rows if self.total_rows else 1.0
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        line = f"[{bar}] {self.tasks}/{self.total_tasks} tasks {self.rows}/{self.total_rows} cfg {rate:,.0f} cfg/s ETA {eta:,.1f} s"
        sys.stderr.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and self.tasks >= self.total_tasks:
            sys.stderr.write("\n")
        sys.stderr.flush()


def check_scheduler(scheduler: str) -> None:
    """Refuse anything but the documented schedulers (one-line InputError, exit 2)."""
    if scheduler not in SCHEDULERS and not scheduler.startswith("tcp://"):
        raise ConfigError(f"expected one of {', '.join(SCHEDULERS)} or tcp://HOST:PORT, got {scheduler!r}", "--scheduler")


def dask_client(scheduler: str, workers: int):
    """A dask.distributed client for ``scheduler`` (not ``sync``): of an existing scheduler
    (tcp://), or owning a local cluster of worker processes (or threads) that it shuts down when
    closed."""
    from dask.distributed import Client

    check_scheduler(scheduler)

    if scheduler.startswith("tcp://"):
        try:
            return Client(scheduler, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f"cannot reach the Dask scheduler ({exc})", "--scheduler", scheduler) from None
    import dask

    processes = scheduler == "processes"
    # Dask's nanny makes glibc return freed memory to the OS at 64 KiB; the DCE's per-block
    # temporaries are larger, so every block paid its page faults again (~25 % of a task). Both
    # thresholds are set: with the trim threshold alone, glibc's mmap threshold stays at 128 KiB
    # and every larger temporary is mapped and faulted in anew.
    env = "distributed.nanny.pre-spawn-environ."
    with dask.config.set({env + "MALLOC_TRIM_THRESHOLD_": WORKER_MALLOC_TRIM, env + "MALLOC_MMAP_THRESHOLD_": WORKER_MALLOC_MMAP}):
        return Client(n_workers=workers if processes else 1, threads_per_worker=1 if processes else workers,
                      processes=processes, dashboard_address=":0", silence_logs=40)


def run_map(
    robot: str,
    config: str | None = None,
    out: str | Path | None = None,
    actuator_sets: list[str] | None = None,
    scheduler: str = "processes",
    workers: int | None = None,
    chunk: int | None = None,
    velocity: bool = True,
    summary_columns: bool = False,
    overwrite: bool = False,
    progress: bool = True,
) -> Summary:
    """Run (or resume) the map of ``robot``; see the module docstring."""
    cfg = load_config(robot, config)
    config = str(Path(config).resolve()) if config else None
    check_scheduler(scheduler)
    sets = actuator_sets or [s.name for s in cfg.actuator_sets]
    for s in sets:
        cfg.actuator_set(s)
    chunk = chunk or cfg.chunk
    if chunk < 1:
        raise ConfigError("expected a chunk size >= 1", "--chunk")
    ntasks = len(sets) * -(-cfg.grid.size // chunk)
    if ntasks > MAX_TASKS:
        raise ConfigError(f"{cfg.grid.size} configurations x {len(sets)} actuator sets in chunks of {chunk} make {ntasks} tasks; "
                          f"at most {MAX_TASKS} are supported: use a larger --chunk or a smaller grid", str(cfg.path), "grid")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ConfigError("expected at least 1 worker", "--workers")
    out = Path(out) if out else OUTPUTS / cfg.robot.name
    fp = cfg.fingerprint()
    options = {"actuator_sets": sets, "chunk": chunk, "velocity": velocity, "columns": "summary" if summary_columns else "full"}
    if out.exists() and not out.is_dir():
        raise OutputError("exists and is not a directory", str(out), "--out")
    old = read_manifest(out) if out.exists() else None
    _refuse_mix(old, fp, options, overwrite, out)
    check_writable(out)
    summary = Summary(configurations=cfg.grid.size)
    with run_lock(out):
        # Re-read under the lock: another run may have finished (or started) since the check above.
        old = read_manifest(out)
        _refuse_mix(old, fp, options, overwrite, out)
        if old is None and not overwrite and any(next((out / ds).glob("part-*.parquet"), None) is not None for ds in DATASETS):
            raise OutputError("holds part files but no manifest.json; refusing to mix with an unknown run. "
                              "Use another --out, or --overwrite to replace it", str(out), "manifest.json")
        clean_temp_files(out)  # hidden .part-*.tmp-PID of killed runs/workers
        if overwrite and (old is None or old.get("fingerprint") != fp or old.get("options") != options):
            for ds in DATASETS:
                shutil.rmtree(out / ds, ignore_errors=True)
            (out / "manifest.json").unlink(missing_ok=True)
        t0 = time.perf_counter()
        manifest = {
            "status": "running", "fingerprint": fp, "robot": cfg.robot.name, "config": str(cfg.path),
            "options": options, "grid": {"kind": cfg.grid.kind, "size": cfg.grid.size},
            "version": __version__, "git_commit": git_commit(), "packages": _versions(),
            "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        }
        write_json_atomic(manifest, out / "manifest.json")
        tasks = plan(cfg, sets, chunk)
        todo = [t for t in tasks if not task_complete(out, t, fp)]
        summary.tasks, summary.skipped = len(tasks), len(tasks) - len(todo)
        bar = Progress(sum(t.stop - t.start for t in todo), len(todo), progress)
        args = (robot, config, str(out))
        counts = []
        if scheduler == "sync" or not todo:
            for t in todo:
                counts.append(run_task(*args, t, velocity, summary_columns))
                bar.update(counts[-1]["rows"])
        else:
            counts = _run_dask(scheduler, workers, args, todo, velocity, summary_columns, bar)
        summary.seconds = time.perf_counter() - t0
        for c in counts:
            summary.rows += c["rows"]
            summary.singular += c["singular"]
            summary.gravity_infeasible += c["gravity_infeasible"]
            summary.outside_limits += c["outside_limits"]
        clean_temp_files(out)  # e.g. left by a worker killed mid-write whose task was re-run elsewhere
        summary.files = sorted(str(p) for ds in DATASETS for p in (out / ds).glob("part-*.parquet"))
        manifest.update(status="complete", finished=time.strftime("%Y-%m-%dT%H:%M:%S%z"), seconds=summary.seconds,
                        rows={"capability": cfg.grid.size * len(sets)}, parts=len(tasks),
                        parts_written_this_run=len(todo), rate_cfg_per_s=summary.rate)
        write_json_atomic(manifest, out / "manifest.json")
    return summary


def _refuse_mix(old: dict | None, fp: str, options: dict, overwrite: bool, out: Path) -> None:
    if old is not None and (old.get("fingerprint") != fp or old.get("options") != options) and not overwrite:
        raise OutputError("holds a run of a different config, code version or options; refusing to mix. "
                          "Use another --out, or --overwrite to replace it", str(out), "manifest.json")


def task_complete(out: Path, t: Task, fingerprint: str | None = None) -> bool:
    """Both parts of task ``t`` are on disk and complete (resume skips it). The dcc part is
    renamed into place before the capability part, so a complete capability part implies a dcc
    part; both are checked anyway (a hand-deleted dcc part is rewritten)."""
    name = part_name(t.actuator_set, t.chunk)
    return part_complete(out / "capability" / name, t.stop - t.start, fingerprint) and part_complete(
        out / "dcc" / name, None, fingerprint)


def _run_dask(scheduler, workers, args, todo, velocity, summary_columns, bar) -> list[dict]:
    from dask.distributed import as_completed

    client = dask_client(scheduler, workers)
    try:
        window = 2 * max(1, len(client.scheduler_info().get("workers", {})) or workers) + 2
        it = iter(todo)
        ac = as_completed()
        for t in [t for _, t in zip(range(window), it)]:
            ac.add(client.submit(run_task, *args, t, velocity, summary_columns, key=f"dcmap-{t.actuator_set}-{t.chunk}-{os.getpid()}", retries=2, pure=False))
        counts = []
        for fut in ac:
            res = fut.result()
            counts.append(res)
            bar.update(res["rows"])
            fut.release()
            nxt = next(it, None)
            if nxt is not None:
                ac.add(client.submit(run_task, *args, nxt, velocity, summary_columns, key=f"dcmap-{nxt.actuator_set}-{nxt.chunk}-{os.getpid()}", retries=2, pure=False))
        return counts
    finally:
        client.close()

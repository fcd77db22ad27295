"""The local or remote Dask runner of the map jobs: where and how the tasks run.

This module owns the schedulers (:data:`SCHEDULERS`, :func:`check_scheduler`), the cluster
(:func:`dask_client`: an existing scheduler at ``tcp://``, or a local cluster of worker processes
or threads, started again when a worker fails to start), the glibc malloc tuning of local
workers (:data:`WORKER_MALLOC_TRIM`, :data:`WORKER_MALLOC_MMAP`), the routing of the
``distributed`` logs to a file (:func:`worker_log_path`, :func:`route_worker_logs`), the bounded
submission window (:func:`run_windowed`), retries of a task lost with its worker, and the
mapping of a cluster failure to one :class:`RunFailed` line (:func:`run_dask`). :func:`run_items`
is what both maps call (the joint map, :mod:`pipeline.jobs.mapping`, and the task-space map,
:mod:`pipeline.jobs.taskspace`): it knows nothing of grids, parts or manifests, only of a
:class:`Work` (a function, its arguments per item, a key). It may import Dask, ``distributed``,
:mod:`pipeline.jobs.interrupt` and :mod:`pipeline.errors`; nothing of the datasets but the
:class:`~pipeline.datasets.storage.Location` type.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

from pipeline import faults
from pipeline.errors import ConfigError, RunFailed
from pipeline.jobs import interrupt

if TYPE_CHECKING:
    from distributed import Client, Future, Worker

    from pipeline.datasets.storage import Location

#: A work item of :func:`run_windowed`.
Item = TypeVar("Item")

SCHEDULERS = ("processes", "threads", "sync")

#: glibc's trim threshold in local worker processes, bytes (see :func:`dask_client`).
WORKER_MALLOC_TRIM = 1 << 30
#: glibc's mmap threshold there, bytes (its maximum): setting the trim threshold switches off
#: glibc's adaptive mmap threshold, which would leave every temporary above 128 KiB to mmap.
WORKER_MALLOC_MMAP = 32 << 20


def check_scheduler(scheduler: str) -> None:
    """Refuse anything but the documented schedulers (one-line InputError, exit 2)."""
    if scheduler not in SCHEDULERS and not scheduler.startswith("tcp://"):
        raise ConfigError(
            f"expected one of {', '.join(SCHEDULERS)} or tcp://HOST:PORT, got {scheduler!r}", "--scheduler"
        )


def dask_client(scheduler: str, workers: int) -> Client:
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
    with dask.config.set(
        {env + "MALLOC_TRIM_THRESHOLD_": WORKER_MALLOC_TRIM, env + "MALLOC_MMAP_THRESHOLD_": WORKER_MALLOC_MMAP}
    ):
        client = _start_local_cluster(workers, processes)
    if processes:
        interrupt.silence_workers(client)
    return client


#: Attempts at starting the local cluster (a worker killed while it starts: "Nanny failed to start").
CLUSTER_STARTS = 3


def _start_local_cluster(workers: int, processes: bool) -> Client:
    """A client owning a local cluster; started again (up to :data:`CLUSTER_STARTS` times) when a
    worker fails to start. Still failing: :class:`RunFailed`."""
    from dask.distributed import Client

    last: BaseException | None = None
    for _ in range(CLUSTER_STARTS):
        try:
            faults.at("map.cluster-start")
            return Client(
                n_workers=workers if processes else 1,
                threads_per_worker=1 if processes else workers,
                processes=processes,
                dashboard_address=":0",
                silence_logs=40,
            )
        except (OSError, RuntimeError, TimeoutError) as exc:
            last = exc
    raise RunFailed(
        f"the local Dask cluster did not start ({CLUSTER_STARTS} attempts): {type(last).__name__}: "
        f"{' '.join(str(last).split())[:200]}"
    )


#: Local workers' log (``distributed.*`` loggers) in a local output: next to its parts, named
#: in the manifest (``worker_log``); for an object-store output, in the temporary directory.
WORKER_LOG = "map-workers.log"


def worker_log_path(out: Location) -> Path:
    """Where the local Dask workers of a map of ``out`` log (:data:`WORKER_LOG`)."""
    import tempfile

    return (
        out / WORKER_LOG if isinstance(out, Path) else Path(tempfile.gettempdir()) / f"dcmap-{os.getpid()}-{WORKER_LOG}"
    )


def log_distributed_to(path: str) -> list:
    """Send this process's ``distributed`` log records to ``path`` (appended; a failed write of a
    log line is dropped, as on a full disk); returns what :func:`restore_distributed_log` needs."""
    import logging

    class QuietFileHandler(logging.FileHandler):
        def handleError(self, record: logging.LogRecord) -> None:  # a full disk: lose the log line, not the error line
            pass

    handler = QuietFileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(process)d %(name)s %(levelname)s %(message)s"))
    lg = logging.getLogger("distributed")
    saved = [lg.handlers[:], lg.propagate, handler]
    lg.handlers, lg.propagate = [handler], False
    return saved


def restore_distributed_log(saved: list) -> None:
    import logging

    lg = logging.getLogger("distributed")
    lg.handlers, lg.propagate = saved[0], saved[1]
    saved[2].close()


def route_worker_logs(client: Client, path: Path) -> None:
    """Send the local workers' ``distributed`` log records to ``path``, not the terminal: a
    failing task would otherwise print its traceback once per worker before the one ``error:``
    line. A worker plugin, so that a worker started again later logs there too."""
    from distributed.diagnostics.plugin import WorkerPlugin

    class WorkerLog(WorkerPlugin):
        name = "dcmap-worker-log"

        def __init__(self, file: str) -> None:
            self.file = file
            self.saved: list = []

        def setup(self, worker: Worker) -> None:
            self.saved = log_distributed_to(self.file)

        def teardown(self, worker: Worker) -> None:
            if self.saved:
                restore_distributed_log(self.saved)

    try:
        client.register_plugin(WorkerLog(str(path)))
    except Exception:  # logging is not worth failing the run for
        pass


@dataclass(frozen=True, kw_only=True)
class Work:
    """What the runner submits for each work item: ``fn(*args_of(item))`` (a task on a worker,
    returning a result dict), under the Dask key ``dcmap-<key_of(item)>-<token>``; the local
    workers log to ``log`` (:func:`worker_log_path`)."""

    fn: Callable[..., dict]
    args_of: Callable[[Any], tuple]
    key_of: Callable[[Any], str]
    log: Path


def run_items(
    scheduler: str, workers: int, work: Work, todo: Iterator[Item], on_result: Callable[[dict], None]
) -> None:
    """Run the items of ``todo`` (``work``), passing each result to ``on_result``: in this process
    for ``sync`` (or when there is nothing to do: no cluster is started), else on Dask
    (:func:`run_dask`)."""
    first = next(todo, None)
    if first is None:
        return
    items = itertools.chain([first], todo)
    if scheduler == "sync":
        for it in items:
            on_result(work.fn(*work.args_of(it)))
        return
    run_dask(scheduler, workers, work, items, on_result)


def _wait_for_workers(client: Client, scheduler: str) -> None:
    if not client.scheduler_info().get("workers"):
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            raise ConfigError(
                "the Dask scheduler has no workers (waited 60 s); start `dask worker ADDRESS`",
                "--scheduler",
                scheduler,
            ) from None


def run_dask(scheduler: str, workers: int, work: Work, todo: Iterator[Item], on_result: Callable[[dict], None]) -> None:
    """Submit ``todo`` in a bounded window (``2 × workers + 2`` tasks in flight): the scheduler
    never holds more, whatever the grid size. The job travels with each task (its arguments, never
    scattered): a task lost with its worker is re-run elsewhere (``retries=2``). The local
    scheduler and workers log to ``work.log``, not the terminal. A run that cannot go on (tasks
    that killed every worker they ran on, the workers gone) is :class:`RunFailed`."""
    import uuid

    import distributed  # noqa: F401  (its import sets up its loggers: before they are sent to the log file)

    log = str(work.log)
    saved = log_distributed_to(log) if not scheduler.startswith("tcp://") else None  # the local scheduler's too
    try:
        client = dask_client(scheduler, workers)
    except BaseException:
        if saved:
            restore_distributed_log(saved)
        raise
    if saved:
        route_worker_logs(client, Path(log))
    try:
        _wait_for_workers(client, scheduler)
        token = uuid.uuid4().hex[:8]

        def submit(item: Item) -> Future:
            key = f"dcmap-{work.key_of(item)}-{token}"
            return client.submit(work.fn, *work.args_of(item), key=key, retries=2, pure=False)

        run_windowed(client, workers, todo, submit, on_result)
    except interrupt.Interrupted:
        interrupt.quiet_cluster_logs(client)
        raise
    except Exception as exc:
        if not _cluster_failure(exc):
            raise
        interrupt.quiet_cluster_logs()
        raise RunFailed(f"the map run failed: {type(exc).__name__}: {' '.join(str(exc).split())[:200]}") from None
    finally:
        client.close()
        if saved:
            restore_distributed_log(saved)


def run_windowed(
    client: Client,
    workers: int,
    todo: Iterator[Item],
    submit: Callable[[Item], Future],
    on_result: Callable[[dict], None],
) -> None:
    """Submit the items of ``todo`` (``submit(item)``: a future) in a bounded window of
    ``2 × workers + 2`` in flight (workers: the cluster's, else ``workers``), passing each result to
    ``on_result`` as it completes: the scheduler never holds more, whatever the grid size."""
    from dask.distributed import as_completed

    window = 2 * max(1, len(client.scheduler_info().get("workers", {})) or workers) + 2
    ac = as_completed([submit(t) for _, t in zip(range(window), todo)])
    for fut in ac:
        res = fut.result()
        fut.release()
        on_result(res)
        nxt = next(todo, None)
        if nxt is not None:
            ac.add(submit(nxt))


def _cluster_failure(exc: BaseException) -> bool:
    """An exception of the Dask cluster itself (a task that killed every worker it ran on, a
    cancelled future, a lost connection), not of a task's own code or storage."""
    import concurrent.futures

    mod = type(exc).__module__.split(".")[0]
    return mod == "distributed" or isinstance(exc, (concurrent.futures.CancelledError, TimeoutError))

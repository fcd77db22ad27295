"""Ctrl-C and SIGTERM: a clean stop that a re-run resumes.

The command line runs each command within :func:`installed`: SIGINT and SIGTERM then raise :class:`Interrupted`
in the main thread (a ``BaseException``, so no ``except Exception`` swallows it). A second signal
while cleaning up exits at once (``os._exit``), as users expect from a second Ctrl-C.

The map jobs (:func:`pipeline.jobs.maprun.execute`) catch it through :func:`on_interrupt`: it closes the
Dask cluster, removes the temporary files, sets the manifest's ``status`` to ``interrupted`` and
re-raises with the count of complete parts. The CLI prints one line on stderr and exits with
``128 + signal``: 130 for SIGINT, 143 for SIGTERM::

    interrupted: K of M parts complete; run the same command again to resume

Local Dask worker processes share the terminal's process group, so a Ctrl-C reaches them too;
:func:`silence_workers` makes them ignore SIGINT (the client shuts them down), so they print no
``KeyboardInterrupt`` traceback.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from types import FrameType

    from distributed import Client

    from pipeline.datasets.manifest import Manifest
    from pipeline.datasets.storage import Location

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(BaseException):
    """The run was stopped by a signal. ``exit_code`` = 128 + signal number (130, 143).

    ``done``/``total``: complete parts of the map when known (for the message)."""

    def __init__(self, signum: int, done: int | None = None, total: int | None = None) -> None:
        self.signum, self.done, self.total = signum, done, total
        super().__init__(signal.Signals(signum).name)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    def one_line(self) -> str:
        if self.done is not None and self.total is not None:
            return f"interrupted: {self.done} of {self.total} parts complete; run the same command again to resume"
        return f"interrupted ({signal.Signals(self.signum).name})"


_state = {"raised": False}


def _handler(signum: int, frame: FrameType | None) -> None:
    if _state["raised"]:  # second signal while cleaning up: stop now
        os._exit(128 + signum)
    _state["raised"] = True
    raise Interrupted(signum)


@contextmanager
def installed() -> Iterator[None]:
    """Within the block, SIGINT and SIGTERM raise :class:`Interrupted` (main thread only; elsewhere
    a no-op). The caller's handlers are restored when the block exits, however it exits, so that a
    command run as a library call (the API, an in-process CLI test) leaves them as they were."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["raised"] = False
    old = {s: signal.getsignal(s) for s in SIGNALS}
    for s in SIGNALS:
        signal.signal(s, _handler)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def silence_workers(client: Client) -> None:
    """Local worker processes ignore SIGINT (the terminal sends it to the whole process group)."""
    try:
        client.run(_ignore_sigint)
    except Exception:  # a worker that cannot run it simply keeps its default
        pass


def _quiet_logs() -> None:
    import logging

    for name in ("distributed", "tornado", "asyncio"):
        logging.getLogger(name).setLevel(logging.CRITICAL)


def quiet_cluster_logs(client: Client | None = None) -> None:
    """After a signal, the cluster's complaints are noise: only the one ``interrupted:`` line is
    printed. Here, the local scheduler's about the tasks it is told to forget ("Couldn't gather
    keys"); on the workers of ``client`` (local worker processes share the terminal), their
    heartbeat and connection errors while the cluster shuts down under them."""
    _quiet_logs()
    if client is not None:
        try:
            client.run(_quiet_logs, wait=True, on_error="ignore")
        except Exception:  # a worker already gone has nothing left to print
            pass


@contextmanager
def on_interrupt(
    out: Location, manifest: Manifest, total: int, done: Callable[[], int], clean: Callable[[Location], object]
) -> Iterator[None]:
    """Around the map's work: on :class:`Interrupted`, remove temp files (``clean(out)``), mark the
    manifest ``interrupted`` (saved in ``out``, best effort) and re-raise with
    ``done()`` of ``total`` parts complete. The caller's own ``finally`` (cluster shutdown) has
    run by then."""
    try:
        yield
    except Interrupted as exc:
        k = done()
        clean(out)
        manifest.status, manifest.parts, manifest.parts_complete = "interrupted", total, k
        try:
            manifest.save(out)
        except Exception:
            pass
        exc.done, exc.total = k, total
        raise

"""Waiting for events, never for durations: a file, a manifest status, a marker of
:mod:`pipeline.faults`; deadlines only bound a hang."""

from __future__ import annotations

from pathlib import Path


def wait_for(event, what: str, deadline: float = 120.0, poll: float = 0.01) -> None:
    """Poll ``event()`` until it is true: tests wait for events (a file, a manifest status, a
    marker of :mod:`pipeline.faults`), never for durations; ``deadline`` [s] only bounds a hang."""
    import time

    t0 = time.monotonic()
    while not event():
        assert time.monotonic() - t0 < deadline, f"timed out after {deadline} s waiting for {what}"
        time.sleep(poll)


def wait_for_path(path: Path, proc, what: str, deadline: float = 120.0, poll: float = 0.01) -> None:
    """Wait until ``path`` exists or the child ``proc`` (a Popen) has exited."""
    wait_for(lambda: path.exists() or proc.poll() is not None, what, deadline, poll)


def pause_at(marks: Path, step: str, k: int) -> dict[str, str]:
    """Environment that makes a child process pause at the ``k``-th ``step`` (pipeline.faults):
    the marker ``marks/STEP.K`` appears, then the process blocks until signalled or killed."""
    return {"DCMAP_FAULT": f"{step}@{k}:pause", "DCMAP_FAULT_DIR": str(marks)}

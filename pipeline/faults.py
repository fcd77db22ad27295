"""Fault injection at named steps: a testing aid, off (and free) unless ``DCMAP_FAULT`` is set.

Tests that must stop, fail, crash or observe a command at an exact moment (a race, a kill
mid-run, a signal while worker threads compute, a full disk between two writes) do it by event,
never by sleeping and hoping. The code calls :func:`at` at a few named steps (the callers list
them: ``grep -rn "faults.at(" pipeline``); the environment says what happens there::

    DCMAP_FAULT="STEP[@K]:ACTION[,STEP[@K]:ACTION...]"

- ``@K``: only the K-th time this process reaches the step (1-based; default: every time);
- ``mark``: write the empty file ``$DCMAP_FAULT_DIR/STEP.N`` (N: how many times the step was
  reached) and go on;
- ``pause``: write that marker and the line ``dcmap-fault: paused at STEP (pid N)`` on stderr,
  then block in this thread until the file named by ``DCMAP_FAULT_RESUME`` exists (default: until
  the process is signalled or killed). A test waits for the marker or the line, then acts;
- ``fail``: raise :class:`InjectedFault`, an ``OSError(ENOSPC)``, as a full disk would, through
  the normal error paths;
- ``kill``: SIGKILL this process at once (a crash: no clean-up, no ``finally``);
- ``ACTION-once`` (``kill-once``, ``fail-once``): ACTION in the first process to get there only
  (the one that creates the file named by ``DCMAP_FAULT_ONCE``; e.g. one Dask worker of several,
  or the first of several attempts).

Unset, :func:`at` costs one dictionary look-up. Nothing here is for production use.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import threading
import time
from pathlib import Path

FAULT_ENV = "DCMAP_FAULT"
_counts: dict[str, int] = {}
_lock = threading.Lock()


class InjectedFault(OSError):
    """Raised at a step whose action is ``fail``: ``errno.ENOSPC``, like a full disk."""


def _actions(spec: str, step: str, count: int) -> list[str]:
    got = []
    for item in spec.split(","):
        name, _, action = item.strip().partition(":")
        name, _, k = name.partition("@")
        if name == step and (not k or int(k) == count):
            got.append(action or "fail")
    return got


def _first_process() -> bool:
    """This process is the first to claim ``DCMAP_FAULT_ONCE`` (exclusive create)."""
    try:
        os.close(os.open(os.environ["DCMAP_FAULT_ONCE"], os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return False
    return True


def _mark(step: str, count: int) -> None:
    d = os.environ.get("DCMAP_FAULT_DIR")
    if d:
        Path(d).mkdir(parents=True, exist_ok=True)
        (Path(d) / f"{step}.{count}").touch()


def at(step: str) -> None:
    """The named step ``step`` is reached: do what ``DCMAP_FAULT`` says there (module docstring)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    with _lock:
        count = _counts[step] = _counts.get(step, 0) + 1
    for action in _actions(spec, step, count):
        if action.endswith("-once"):
            if not _first_process():
                continue
            action = action[: -len("-once")]
        if action in ("mark", "pause"):
            _mark(step, count)
        if action == "pause":
            print(f"dcmap-fault: paused at {step} (pid {os.getpid()})", file=sys.stderr, flush=True)
            resume = os.environ.get("DCMAP_FAULT_RESUME")
            while not (resume and os.path.exists(resume)):  # until resumed, signalled or killed
                time.sleep(0.05)
        elif action == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        elif action == "fail":
            raise InjectedFault(errno.ENOSPC, f"No space left on device (injected at {step})")

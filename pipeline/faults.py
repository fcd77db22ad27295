"""Fault injection at named steps: a testing aid, off (and free) unless ``DCMAP_FAULT`` is set.

Tests that must stop, fail or observe a command at an exact moment (a race, a kill mid-run, a
signal while worker threads compute) do it by event, never by sleeping and hoping. The code calls
:func:`at` at a few named steps; the environment says what happens there::

    DCMAP_FAULT="STEP[@K]:ACTION[,STEP[@K]:ACTION...]"   DCMAP_FAULT_DIR=DIR

- ``STEP``: a step name (the callers list them: ``grep -rn "faults.at(" pipeline``);
- ``@K``: only at the K-th time the step is reached in this process (1-based; default every time);
- ``ACTION``: ``mark`` writes the empty file ``DIR/STEP.N`` (N = how many times the step was reached)
  and goes on; ``pause`` writes it and then blocks in this thread until the process is signalled or
  killed (a test waits for the file, then acts); ``fail`` raises :class:`InjectedFault`.

Unset, :func:`at` costs one dictionary look-up. Nothing here is for production use.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

FAULT_ENV = "DCMAP_FAULT"
FAULT_DIR_ENV = "DCMAP_FAULT_DIR"
_counts: dict[str, int] = {}
_lock = threading.Lock()


class InjectedFault(OSError):
    """Raised at a step whose action is ``fail`` (an ``OSError``: it stands for an I/O failure)."""


def _actions(spec: str, step: str, count: int) -> list[str]:
    got = []
    for item in spec.split(","):
        name, _, action = item.strip().partition(":")
        name, _, k = name.partition("@")
        if name == step and (not k or int(k) == count):
            got.append(action or "mark")
    return got


def at(step: str) -> None:
    """The named step ``step`` is reached: do what ``DCMAP_FAULT`` says there (module docstring)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    with _lock:
        count = _counts[step] = _counts.get(step, 0) + 1
    for action in _actions(spec, step, count):
        if action in ("mark", "pause"):
            d = Path(os.environ.get(FAULT_DIR_ENV, "."))
            d.mkdir(parents=True, exist_ok=True)
            (d / f"{step}.{count}").touch()
        if action == "pause":
            while True:  # until a signal's handler raises here, or the process is killed
                time.sleep(0.05)
        if action == "fail":
            raise InjectedFault(f"injected fault at step {step!r} ({FAULT_ENV})")

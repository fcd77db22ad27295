"""Fault injection at named steps: a testing aid, free when unused.

``DCMAP_FAULT=STEP:ACTION[,STEP:ACTION...]`` makes :func:`point` act when the run reaches
``STEP`` (e.g. ``stats.between-sets``, ``overwrite.before-remove``):

- ``fail``: raise ``OSError(ENOSPC)``, as a full disk would, through the normal error paths;
- ``kill``: SIGKILL the process at once (a crash: no cleanup, no ``finally``);
- ``ACTION-once`` (``kill-once``, ``fail-once``): ACTION in the first process only to get there,
  once (the one that creates the file named by ``DCMAP_FAULT_ONCE``; e.g. one Dask worker of
  several, or the first of several attempts);
- ``pause``: print ``dcmap-fault: paused at STEP (pid N)`` on stderr and wait until the file
  named by ``DCMAP_FAULT_RESUME`` exists (default: wait until killed). Tests wait for that line,
  never for a duration.

Unset (the normal case), :func:`point` is one dictionary lookup. Only the reliability tests set it.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import time


def _action(step: str) -> str | None:
    spec = os.environ.get("DCMAP_FAULT")
    if not spec:
        return None
    for item in spec.split(","):
        name, _, action = item.strip().partition(":")
        if name == step:
            return action or "fail"
    return None


def point(step: str) -> None:
    """A named step where ``DCMAP_FAULT`` may inject a failure (module docstring)."""
    action = _action(step)
    if action is None:
        return
    if action.endswith("-once"):
        try:
            os.close(os.open(os.environ["DCMAP_FAULT_ONCE"], os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            return
        action = action[: -len("-once")]
    if action == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if action == "pause":
        print(f"dcmap-fault: paused at {step} (pid {os.getpid()})", file=sys.stderr, flush=True)
        resume = os.environ.get("DCMAP_FAULT_RESUME")
        while not (resume and os.path.exists(resume)):
            time.sleep(0.05)
        return
    raise OSError(errno.ENOSPC, f"No space left on device (injected at {step})")

"""The command line in tests: in-process by default, a subprocess when a process is the point.

- :func:`run_cli` runs ``python -m pipeline ARGV`` in this process and returns a
  :class:`subprocess.CompletedProcess` (``returncode``, ``stdout``, ``stderr``), exactly what the
  subprocess runner returns, so that a test reads the same either way. It isolates what a command
  changes in the process: the environment (``env=`` is applied for the call and restored; a
  value ``None`` unsets a variable), the working directory (``cwd=``), the fault counters of
  :mod:`pipeline.faults`, the progress setting of :mod:`pipeline.jobs.progress`, the levels of the
  cluster's loggers, and the SIGINT/SIGTERM handlers (the CLI installs its own within
  :func:`pipeline.jobs.interrupt.installed`, which restores the caller's; this runner checks
  that it did).
- :class:`InProcessCLI` is the ``cli`` fixture: ``cli("map", cfg, "--out", out)`` in ``tmp_path``.
- :class:`CLI` runs the real command in a subprocess (real exit codes, real signals, a real
  SIGKILL): the ``proc_cli`` fixture, for the tests about processes (interrupts, kills, installed
  packages, clusters, fault actions ``kill``/``pause``).
- :func:`ok` and :func:`one_line_refusal` read either runner's result.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import signal
import subprocess
import sys
from collections.abc import Iterator, Mapping
from pathlib import Path

from tests.helpers.paths import ROOT

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_LOGGERS = ("distributed", "tornado", "asyncio")


@contextlib.contextmanager
def _isolated(env: Mapping[str, str | None] | None, cwd: str | Path | None) -> Iterator[None]:
    """Apply ``env`` and ``cwd`` for the block; restore them, the fault counters and the progress
    setting after it, and check that the signal handlers are the caller's again."""
    from pipeline import faults
    from pipeline.jobs import progress

    saved_env = dict(os.environ)
    saved_cwd = os.getcwd()
    saved_quiet = dict(progress._state)
    handlers = {s: signal.getsignal(s) for s in _SIGNALS}
    levels = {n: logging.getLogger(n).level for n in _LOGGERS}
    faults._counts.clear()
    for k, v in (env or {}).items():  # None: unset
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = str(v)
    if cwd is not None:
        os.chdir(cwd)
    try:
        yield
    finally:
        os.chdir(saved_cwd)
        os.environ.clear()
        os.environ.update(saved_env)
        faults._counts.clear()
        for n, level in levels.items():  # an interrupted command quietens them (pipeline.jobs.interrupt)
            logging.getLogger(n).setLevel(level)
        progress._state.clear()
        progress._state.update(saved_quiet)
        leaked = {s: h for s, h in handlers.items() if signal.getsignal(s) is not h}
        for s, h in leaked.items():
            signal.signal(s, h)
        assert not leaked, f"the command left signal handlers installed: {leaked}"


def run_cli(
    argv: list | tuple,
    capsys: object = None,
    *,
    env: Mapping[str, str | None] | None = None,
    cwd: str | Path | None = None,
) -> subprocess.CompletedProcess:
    """Run ``python -m pipeline ARGV`` in-process: a CompletedProcess (returncode, stdout, stderr).

    ``capsys`` is accepted (and unused) for the callers of the former ``run_cli(argv, capsys)``; a
    result also unpacks as ``code, out, err``."""
    from pipeline.cli import main

    args = [str(a) for a in argv]
    out, err = io.StringIO(), io.StringIO()
    with _isolated(env, cwd), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(args)
            code = 0
        except SystemExit as e:
            code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    return Result(["python", "-m", "pipeline", *args], code, out.getvalue(), err.getvalue())


class Result(subprocess.CompletedProcess):
    """A CompletedProcess that also reads as the tuple ``(returncode, stdout, stderr)``: unpacked,
    indexed or sliced, as the former in-process runner returned."""

    def _tuple(self) -> tuple[int, str, str]:
        return (self.returncode, self.stdout, self.stderr)

    def __iter__(self) -> Iterator:
        return iter(self._tuple())

    def __getitem__(self, i: int | slice) -> object:
        return self._tuple()[i]

    def __len__(self) -> int:
        return 3


class InProcessCLI:
    """``cli("map", "planar3", ...)``: :func:`run_cli` from ``cwd`` (the ``cli`` fixture's
    ``tmp_path``). The same call signature as :class:`CLI`, without ``start`` (a process)."""

    def __init__(self, cwd: str | Path) -> None:
        self.cwd = str(cwd)

    def __call__(
        self, *args: object, env: dict | None = None, cwd: str | Path | None = None, timeout: float | None = None
    ) -> Result:
        """Run in-process (``timeout`` is the subprocess runner's; a hang here fails the test by
        pytest's own means). A fault that kills or pauses the process needs a process: refused."""
        action = (env or {}).get("DCMAP_FAULT", "")
        assert ":kill" not in action and ":pause" not in action, f"{action}: use the proc_cli fixture (a subprocess)"
        return run_cli(list(args), env=env, cwd=cwd or self.cwd)


class CLI:
    """Runs ``python -m pipeline ARGS`` in a subprocess from ``cwd`` (default: the repo)."""

    def __init__(self, cwd: str | Path) -> None:
        self.cwd = str(cwd)
        self.python = sys.executable
        self.env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))

    def argv(self, *args: object) -> list[str]:
        return [self.python, "-m", "pipeline", *map(str, args)]

    def __call__(self, *args: object, timeout: float = 300, env: dict | None = None, cwd=None, **kw):
        """Run to completion (in ``cwd`` if given): a CompletedProcess with text stdout/stderr."""
        return subprocess.run(
            self.argv(*args),
            cwd=str(cwd or self.cwd),
            env={**self.env, **(env or {})},
            capture_output=True,
            text=True,
            timeout=timeout,
            **kw,
        )

    def start(self, *args: object, env: dict | None = None, **kw) -> subprocess.Popen:
        """Start without waiting: a Popen with stdout/stderr pipes, in its own session (so that a
        signal can be sent to the whole process group, as a terminal's Ctrl-C is)."""
        return subprocess.Popen(
            self.argv(*args),
            cwd=self.cwd,
            env={**self.env, **(env or {})},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            **kw,
        )


def ok(r: subprocess.CompletedProcess) -> subprocess.CompletedProcess:
    """``r`` exited 0 (else fail showing its stderr)."""
    assert r.returncode == 0, r.stderr
    return r


def one_line_refusal(r: subprocess.CompletedProcess) -> str:
    """``r`` was refused with exit 2 and exactly one ``error:`` line on stderr: that line."""
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert line.startswith("error: ") and "\n" not in line and "Traceback" not in line, r.stderr
    return line

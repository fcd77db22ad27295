"""Helpers shared by several test modules (fixtures live in conftest.py)."""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map

ROOT = Path(__file__).resolve().parents[1]


# A small PUMA 560 grid (AKB angles, deg): 2 x 2 x 2 x 3 = 24 configurations, q5 = 0 is the wrist
# singularity (8 singular configurations per actuator set).
SMALL_GRID = """
[grid]
kind = "sets"
unit = "deg"
values = [[0], [45, -90], [0, 90], [0, 90], [0, 45, 90], [0]]
"""


def tracked_robot_names() -> list[str]:
    """The built-in robots as the repository tracks them (``git ls-files configs/*.toml``), not as
    the working tree's glob sees them (a stray hidden or untracked ``.toml`` there is not one)."""
    import subprocess

    out = subprocess.run(
        ["git", "ls-files", "--", "configs/*.toml"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    names = sorted(Path(p).stem for p in out if Path(p).parent == Path("configs"))
    assert names, "no tracked configs/*.toml: not a git checkout?"
    return names


def small_config(tmp: Path, stats: str = "") -> Path:
    """configs/puma560.toml with absolute paths, a 24-configuration grid and an optional [stats] table."""
    src = (ROOT / "configs" / "puma560.toml").read_text()
    head = src.split("[grid]")[0]
    rest = src.split("[[actuator_sets]]", 1)[1]
    head = head.replace('urdf = "urdf/puma560.urdf"', f'urdf = "{ROOT / "configs" / "urdf" / "puma560.urdf"}"')
    head = head.replace(
        'catalog = "../catalogs/seed001_table2.csv"', f'catalog = "{ROOT / "catalogs" / "seed001_table2.csv"}"'
    )
    assert str(ROOT / "configs" / "urdf") in head and str(ROOT / "catalogs") in head, (
        "configs/puma560.toml layout changed"
    )
    rest = re.sub(r"chunk\s*=\s*\d+", "chunk = 5", rest)
    p = tmp / "small.toml"
    p.write_text(head + SMALL_GRID + "\n[[actuator_sets]]" + rest + "\n" + stats)
    return p


def make_small_run(tmp: Path, stats: str = "") -> tuple[Path, Path]:
    """Map the small grid into tmp/out (5 parts per actuator set); returns (out, config)."""
    cfg = small_config(tmp, stats)
    out = tmp / "out"
    run_map("puma560", str(cfg), out, options=MapOptions(scheduler="sync", progress=False))
    return out, cfg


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


def scheduler_address(sched_file: Path, timeout: float = 30.0) -> str:
    """The address in a ``dask scheduler --scheduler-file`` file, once it is whole (the scheduler
    writes it non-atomically: an early read can see a partial file)."""
    import json
    import time

    t0 = time.monotonic()
    while True:
        try:
            return json.loads(sched_file.read_text())["address"]
        except (OSError, ValueError, KeyError):
            if time.monotonic() - t0 > timeout:
                raise
            time.sleep(0.05)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that is free now."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dask_scheduler_argv(dask: str, sched_file: Path) -> list[str]:
    """``dask scheduler`` on a free loopback port, without dashboard, writing ``sched_file``
    (read it with :func:`scheduler_address`)."""
    return [
        dask,
        "scheduler",
        "--host",
        "127.0.0.1",
        "--port",
        str(free_port()),
        "--no-dashboard",
        "--scheduler-file",
        str(sched_file),
    ]


@contextmanager
def moto_server(log_dir: Path, env: dict[str, str] | None = None) -> Iterator[str]:
    """A moto S3 server (a separate process) on a free 127.0.0.1 port, logging to
    ``log_dir/moto.log``; yields its endpoint URL and kills it after the block. ``env``: extra
    environment of the server (``INITIAL_NO_AUTH_ACTION_COUNT=0``: it checks credentials)."""
    import socket
    import subprocess
    import sys

    port = free_port()
    exe = Path(sys.executable).parent / "moto_server"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "moto.server"]
    log = open(log_dir / "moto.log", "w")
    proc = subprocess.Popen(
        [*cmd, "-H", "127.0.0.1", "-p", str(port)], stdout=log, stderr=log, env={**os.environ, **(env or {})}
    )

    def listening() -> bool:
        assert proc.poll() is None, f"the moto server exited (see {log_dir / 'moto.log'})"
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return True
        except OSError:
            return False

    try:
        wait_for(listening, "the moto server to listen", deadline=30, poll=0.05)
        yield f"http://127.0.0.1:{port}"
    finally:
        proc.kill()
        proc.wait()
        log.close()


@contextmanager
def moto_s3(log_dir: Path, bucket: str) -> Iterator[dict[str, str]]:
    """A moto S3 server (:func:`moto_server`) holding an empty ``bucket``, with this process's
    environment pointing at it while the block runs (restored after); yields that environment."""
    with moto_server(log_dir) as endpoint:
        aws = {
            "AWS_ENDPOINT_URL": endpoint,
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_EC2_METADATA_DISABLED": "true",
        }
        saved = {k: os.environ.get(k) for k in aws}
        os.environ.update(aws)
        try:
            import fsspec

            fsspec.filesystem("s3", use_listings_cache=False, skip_instance_cache=True).mkdir(bucket)
            yield aws
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

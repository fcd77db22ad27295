"""Real servers on loopback for the tests about clusters and object stores: a Dask scheduler
on a free port, a moto S3 server (separate processes; every port is picked free, so that two
xdist workers never collide)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.helpers.events import wait_for
from tests.helpers.paths import ROOT

#: The Python of the checkout's .venv (else this interpreter), and its ``dask`` command.
PY = str(ROOT / ".venv" / "bin" / "python")
if not Path(PY).exists():
    PY = sys.executable
DASK = str(Path(PY).parent / "dask")

#: The bucket of the tests on a moto S3 server (each server is its own: no two workers share one).
BUCKET = "dcmap-test"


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

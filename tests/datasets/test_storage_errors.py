"""One-line storage errors with the right advice, exit 2 (issue 23): endpoint unreachable, no
credentials, wrong credentials (a real moto S3 server that checks them), a full disk (a file
size limit) in record, stats and plot."""

from __future__ import annotations

import os
import resource

import pytest

from tests.helpers import free_port, moto_server, ok, one_line_refusal, small_config

pytest.importorskip("s3fs")
pytest.importorskip("moto")


S3 = {"AWS_DEFAULT_REGION": "us-east-1", "AWS_EC2_METADATA_DISABLED": "true", "AWS_MAX_ATTEMPTS": "2"}
COMMANDS = [
    ("map", "planar3", "--out", "s3://bucket/run", "--scheduler", "sync"),
    ("query", "s3://bucket/run", "SELECT 1"),
    ("verify", "planar3", "--out", "s3://bucket/run"),
    ("stats", "planar3", "--out", "s3://bucket/run", "--scheduler", "sync"),
    ("record", "planar3", "--out", "s3://bucket/run"),
]


def _no_traceback(r) -> str:
    line = one_line_refusal(r)
    assert "--overwrite" not in line and "Traceback" not in r.stderr
    return line


def test_unreachable_endpoint(cli):
    env = {**S3, "AWS_ENDPOINT_URL": f"http://127.0.0.1:{free_port()}", "AWS_ACCESS_KEY_ID": "k"}
    env["AWS_SECRET_ACCESS_KEY"] = "s"
    for args in COMMANDS:
        assert "cannot reach the storage endpoint" in _no_traceback(cli(*args, env=env)), args


def test_no_credentials(cli, tmp_path):
    env = {k: None for k in os.environ if k.startswith("AWS_")}
    env |= {**S3, "AWS_ENDPOINT_URL": f"http://127.0.0.1:{free_port()}", "AWS_SHARED_CREDENTIALS_FILE": "/dev/null"}
    env["AWS_CONFIG_FILE"] = str(tmp_path / "none")
    for args in COMMANDS[:3]:
        assert "no credentials" in _no_traceback(cli(*args, env=env)), args


@pytest.fixture
def moto_with_auth(tmp_path):
    """A moto S3 server that checks credentials (INITIAL_NO_AUTH_ACTION_COUNT=0)."""
    with moto_server(tmp_path, {"INITIAL_NO_AUTH_ACTION_COUNT": "0"}) as endpoint:
        yield endpoint


def test_wrong_credentials_say_so_not_use_overwrite(cli, moto_with_auth):
    env = {**S3, "AWS_ENDPOINT_URL": moto_with_auth, "AWS_ACCESS_KEY_ID": "wrong", "AWS_SECRET_ACCESS_KEY": "wrong"}
    for args in COMMANDS[:3]:
        line = _no_traceback(cli(*args, env=env))
        assert "access denied: the credentials are wrong" in line, (args, line)


def test_full_disk_in_record_stats_plot_is_one_line(proc_cli, tmp_path):
    """RLIMIT_FSIZE (EFBIG, as ENOSPC: the write fails) in the derived commands (set in the child
    process: ``proc_cli``)."""
    cli = proc_cli
    cfg = small_config(tmp_path, "planar3", grid={"count": 1000}, run={"chunk": 1000})
    out = tmp_path / "out"
    ok(cli("map", cfg, "--out", out, "--scheduler", "sync"))

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (65536, 65536))

    for args, what in (
        (("record", "planar3", "--out", out), "cannot write the recording"),
        (("plot", "planar3", "--out", out), "File too large"),
        (("stats", "planar3", "--out", out, "--scheduler", "sync"), "File too large"),
    ):
        line = one_line_refusal(cli(*args, preexec_fn=limit))
        assert what in line and "Traceback" not in line, (args, line)
    leftovers = [p for p in out.rglob("*") if ".tmp-" in p.name]
    assert leftovers == []


def test_worker_failures_go_to_the_worker_log_not_the_terminal(proc_cli, tmp_path):
    """Worker-side failures printed 50+ lines of `distributed.worker - ERROR` before the right
    final line (issue 23). A fault injected where a worker writes its part: one line on stderr,
    the tracebacks in OUT/map-workers.log (named in the manifest). What reaches the terminal of a
    real command with local worker processes: ``proc_cli``."""
    cli = proc_cli
    cfg = small_config(tmp_path, "planar3", grid={"count": 600}, run={"chunk": 100})
    out = tmp_path / "out"
    r = cli("map", cfg, "--out", out, "--workers", "2", env={"DCMAP_FAULT": "map.write-part:fail"})
    line = one_line_refusal(r)
    assert "no space left on the device" in line
    log = (out / "map-workers.log").read_text()
    assert "Compute Failed" in log and "injected at map.write-part" in log
    ok(cli("map", cfg, "--out", out, "--workers", "2"))
    man = __import__("json").loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and man["worker_log"] == "map-workers.log"

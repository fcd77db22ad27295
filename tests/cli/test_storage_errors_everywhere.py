"""Every storage error is one line on every command: `report`, `compare` and `voxels` (which
printed botocore tracebacks on an unreachable endpoint) go through the one `storage_errors` path,
as `map`, `query`, `verify`, `stats` and `record` do (tests/test_storage_errors.py)."""

from __future__ import annotations

import pytest

from tests.helpers import free_port

pytest.importorskip("s3fs")

S3 = {"AWS_DEFAULT_REGION": "us-east-1", "AWS_EC2_METADATA_DISABLED": "true", "AWS_MAX_ATTEMPTS": "1"}
COMMANDS = [
    ("report", "s3://bucket/run"),
    ("compare", "s3://bucket/run", "--sets", "a,b"),
    ("compare", "s3://bucket/run", "s3://bucket/run2"),
    ("voxels", "planar3", "--out", "s3://bucket/run"),
    ("plot", "planar3", "--out", "s3://bucket/run"),
]


@pytest.mark.parametrize("args", COMMANDS, ids=lambda a: "-".join(a[:2]))
def test_an_unreachable_endpoint_is_one_line_on_every_command(cli, args):
    env = {**S3, "AWS_ENDPOINT_URL": f"http://127.0.0.1:{free_port()}", "AWS_ACCESS_KEY_ID": "k"}
    env["AWS_SECRET_ACCESS_KEY"] = "s"
    r = cli(*args, env=env, timeout=120)
    assert r.returncode == 2, (r.stdout, r.stderr)
    line = r.stderr.strip()
    assert line.startswith("error: ") and "\n" not in line and "Traceback" not in r.stderr, r.stderr
    assert "cannot reach the storage endpoint" in line, line

"""Readers and `map --overwrite` of the same output do not race (issue 23): each refuses the
other with one line. Races by fault injection (a pause at a named step), not timing."""

from __future__ import annotations

import select
import time

import pytest

from tests.helpers import ok, one_line_refusal, small_config


@pytest.fixture
def cli(proc_cli):
    """This module is about processes (two commands racing, one paused at a fault marker):
    its command line runs in a subprocess."""
    return proc_cli


def wait_paused(proc, step: str, deadline: float = 120.0) -> None:
    """Read ``proc``'s stderr until ``dcmap-fault: paused at STEP``."""
    t0 = time.monotonic()
    seen = []
    while time.monotonic() - t0 < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 1.0)
        if ready:
            line = proc.stderr.readline()
            if not line and proc.poll() is not None:
                break
            seen.append(line)
            if f"dcmap-fault: paused at {step}" in line:
                return
    raise AssertionError(f"never paused at {step}: {''.join(seen)}")


def test_overwrite_refused_while_a_reader_reads(cli, tmp_path):
    cfg = small_config(tmp_path, "planar3")
    out = tmp_path / "out"
    ok(cli("map", cfg, "--out", out, "--scheduler", "sync"))
    go = tmp_path / "go"
    env = {"DCMAP_FAULT": "reader.locked:pause", "DCMAP_FAULT_RESUME": str(go)}
    reader = cli.start("stats", "planar3", "--out", out, "--scheduler", "sync", env=env)
    try:
        wait_paused(reader, "reader.locked")
        cfg2 = small_config(tmp_path, "planar3", grid={"seed": 2}, name="p3b.toml")
        line = one_line_refusal(cli("map", cfg2, "--out", out, "--scheduler", "sync", "--overwrite"))
        assert "a reader (stats, query, record or plot) is reading this output" in line
        go.touch()
        _, err = reader.communicate(timeout=300)
        assert reader.returncode == 0, err
    finally:
        if reader.poll() is None:
            reader.kill()
    ok(cli("verify", "planar3", "--out", out))


def test_readers_refused_while_overwrite_replaces_the_output(cli, tmp_path):
    cfg = small_config(tmp_path, "planar3")
    out = tmp_path / "out"
    ok(cli("map", cfg, "--out", out, "--scheduler", "sync"))
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync"))
    go = tmp_path / "go"
    cfg2 = small_config(tmp_path, "planar3", grid={"seed": 2}, name="p3b.toml")
    env = {"DCMAP_FAULT": "overwrite.before-remove:pause", "DCMAP_FAULT_RESUME": str(go)}
    writer = cli.start("map", cfg2, "--out", out, "--scheduler", "sync", "--overwrite", env=env)
    try:
        wait_paused(writer, "overwrite.before-remove")
        for args in (
            ("stats", "planar3", "--out", out, "--scheduler", "sync"),
            ("query", out, "SELECT COUNT(*) FROM capability"),
            ("record", "planar3", "--out", out),
            ("plot", "planar3", "--out", out),
        ):
            line = one_line_refusal(cli(*args))
            assert "a `map --overwrite` is replacing this output; wait for it to finish" in line, (args, line)
        go.touch()
        _, err = writer.communicate(timeout=300)
        assert writer.returncode == 0, err
    finally:
        if writer.poll() is None:
            writer.kill()
    ok(cli("stats", "planar3", "--out", out, "--scheduler", "sync"))
    ok(cli("verify", "planar3", "--out", out))

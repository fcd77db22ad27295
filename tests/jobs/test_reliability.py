"""Reliability of `map`: SIGKILL at random moments, a killed dask worker, concurrent runs,
an output directory that becomes unwritable, code/config changes between interruption and
resume, and `verify` (validation on read).

Small planar3 grids with small chunks (many parts) keep this fast; the same code paths run
for 10^7-configuration maps.
"""

from __future__ import annotations

import json
import os
import random
import resource
import shutil
import signal
import socket
import subprocess
import time
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from polars.testing import assert_frame_equal

import pipeline.jobs.mapping as mapping
from pipeline.datasets.storage import DATASETS, run_lock
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import (
    DASK,
    PY,
    ROOT,
    dask_scheduler_argv,
    pause_at,
    planar3_config,
    scheduler_address,
    wait_for_path,
)
from tests.helpers import run_cli as cli

#: Subprocesses, kills and clusters: the slow tier (`make test-fast` leaves it out).
pytestmark = pytest.mark.slow


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    return e


def map_args(cfg: Path, out: Path, chunk: int, scheduler: str = "sync") -> list[str]:
    return [
        PY,
        "-m",
        "pipeline",
        "map",
        "planar3",
        "--config",
        str(cfg),
        "--out",
        str(out),
        "--scheduler",
        scheduler,
        "--chunk",
        str(chunk),
        "--quiet",
    ]


def frames(out: Path) -> dict[str, pl.DataFrame]:
    keys = {"capability": ["config_id", "actuator_set"], "dcc": ["config_id", "actuator_set", "level", "segment"]}
    return {ds: pl.read_parquet(sorted((out / ds).glob("part-*.parquet"))).sort(keys[ds]) for ds in DATASETS}


def assert_same_data(out: Path, ref: Path) -> None:
    a, b = frames(out), frames(ref)
    for ds in DATASETS:
        assert_frame_equal(a[ds], b[ds])
    keys = a["capability"].select("config_id", "actuator_set")
    assert keys.n_unique() == keys.height  # no duplicates


def part_files(out: Path) -> list[Path]:
    return [p for ds in DATASETS if (out / ds).is_dir() for p in (out / ds).iterdir() if not p.name.startswith(".")]


def temp_files(out: Path) -> list[Path]:
    return [p for d in (out, out / "capability", out / "dcc") if d.is_dir() for p in d.glob(".*.tmp-*")]


def assert_no_partial_parts(out: Path, chunk: int, size: int) -> None:
    """Every visible part is a complete Parquet file; a capability part implies its dcc part."""
    for p in part_files(out):
        assert p.is_file(), p
        md = pq.read_metadata(p)  # raises on a partial file
        if p.parent.name == "capability":
            k = int(p.stem.rsplit("-", 1)[1])
            assert md.num_rows == min(chunk, size - k * chunk), p
            assert (out / "dcc" / p.name).is_file(), p


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A config of 240 configurations x 2 actuator sets and its uninterrupted reference runs."""
    d = tmp_path_factory.mktemp("ref")
    cfg = planar3_config(d, 240)
    refs = {}
    for chunk in (3, 4, 6, 24):
        refs[chunk] = d / f"ref{chunk}"
        run_map("planar3", str(cfg), refs[chunk], options=MapOptions(scheduler="sync", chunk=chunk, progress=False))
    return cfg, refs


# 1. SIGKILL at random moments --------------------------------------------------------------


def test_sigkill_at_random_moments_then_resume_equals_uninterrupted(small, tmp_path, capsys):
    cfg, refs = small
    chunk, size = 3, 240
    out = tmp_path / "out"
    total = 2 * 2 * (size // chunk)  # visible part files when complete
    rng = random.Random(20240611)
    marks = tmp_path / "marks"
    # Kill moments, each an event, never a duration: as soon as the run holds its lock, as soon as
    # its manifest is written, then ten runs paused (pipeline.faults) after 1-3 more chunks (a
    # deterministic kill count) and ten killed as soon as a random number of part files is visible
    # (mid-write moments; those may race with the run, so they are not counted).
    runs: list[tuple[str, int]] = [("lock", 0), ("manifest", 0)]
    runs += [kind for _ in range(10) for kind in (("pause", rng.randint(1, 3)), ("files", rng.randint(1, 6)))]
    paused, seen_tmp = 0, 0
    for kind, k in runs:
        extra = pause_at(marks, "map.chunk_done", k) if kind == "pause" else {}
        want = len(part_files(out)) + k
        proc = subprocess.Popen(
            map_args(cfg, out, chunk),
            cwd=ROOT,
            env={**env(), **extra},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        try:
            if kind in ("lock", "manifest"):
                wait_for_path(out / (".lock" if kind == "lock" else "manifest.json"), proc, kind, poll=0.001)
            elif kind == "pause":
                wait_for_path(marks / f"map.chunk_done.{k}", proc, "the paused run")
                assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
                (marks / f"map.chunk_done.{k}").unlink()
                paused += 1
            else:
                t0 = time.monotonic()
                while len(part_files(out)) < want and proc.poll() is None:
                    assert time.monotonic() - t0 < 120, "no parts written"
                    time.sleep(0.001)
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
            proc.wait()
        seen_tmp += len(temp_files(out))
        assert_no_partial_parts(out, chunk, size)  # what a reader globbing part-*.parquet would see
    assert paused == 10
    assert len(part_files(out)) < total, "the killed runs finished the map: the kills proved nothing"
    r = subprocess.run(map_args(cfg, out, chunk), cwd=ROOT, env=env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "already complete" in r.stdout
    assert temp_files(out) == []  # stale temp files of the killed runs were removed
    assert not (out / ".lock").exists()
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    assert_same_data(out, refs[chunk])
    code, o, e = cli(["verify", "planar3", "--out", str(out)], capsys)
    assert code == 0 and o.startswith("ok: "), e


def test_stale_temp_files_removed_at_next_run_start(small, tmp_path):
    cfg, refs = small
    out = tmp_path / "out"
    shutil.copytree(refs[4], out)
    for ds in DATASETS:
        (out / ds / ".part-original-000001.parquet.tmp-999999").write_bytes(b"PAR1 partial")
    (out / "capability" / "part-original-000002.parquet").write_bytes(b"truncated")  # e.g. a disk glitch
    (out / "dcc" / "part-original-000003.parquet").write_bytes(b"")  # a power loss: parts are not fsynced
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    from pipeline.datasets.verify import verify

    problems, _ = verify("planar3", out)
    assert any("000002" in p for p in problems) and any("000003" in p for p in problems)  # under "complete"
    s = run_map("planar3", str(cfg), out, options=MapOptions(scheduler="sync", chunk=4, progress=False))
    assert s.skipped == s.tasks - 2  # only the bad parts are redone
    assert temp_files(out) == []
    assert_same_data(out, refs[4])


# 2. A dask distributed worker killed mid-run -----------------------------------------------


def test_dask_worker_killed_mid_run(small, tmp_path):
    cfg, _ = small
    big = planar3_config(tmp_path, 480, seed=11, name="big.toml")
    ref = tmp_path / "ref"
    run_map("planar3", str(big), ref, options=MapOptions(scheduler="sync", chunk=3, progress=False))
    out = tmp_path / "out"
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []
    log = open(tmp_path / "dask.log", "w")
    try:
        procs.append(
            subprocess.Popen(
                dask_scheduler_argv(DASK, sched_file),
                cwd=ROOT,
                env=env(),
                stdout=log,
                stderr=log,
            )
        )
        address = scheduler_address(sched_file)
        assert address.startswith("tcp://127.0.0.1:")
        workers = [
            subprocess.Popen(
                [
                    DASK,
                    "worker",
                    "--scheduler-file",
                    str(sched_file),
                    "--no-nanny",
                    "--nthreads",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                ],
                cwd=ROOT,
                env=env(),
                stdout=log,
                stderr=log,
            )
            for _ in range(2)
        ]
        procs += workers
        from dask.distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        total = 2 * 2 * 160
        run = subprocess.Popen(
            map_args(big, out, 3, address),
            cwd=ROOT,
            env=env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(run)
        t0 = time.monotonic()
        while run.poll() is None and len(part_files(out)) < total // 4 and time.monotonic() - t0 < 120:
            time.sleep(0.01)
        assert run.poll() is None, "the map finished before a worker could be killed"
        killed_at = len(part_files(out))
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait()
        o, e = run.communicate(timeout=180)
        assert run.returncode == 0, e
        assert killed_at < total
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGKILL)
            p.wait()
        log.close()
    assert temp_files(out) == []
    assert_same_data(out, ref)  # no missing, no duplicated rows


# 3. Two runs on one output directory -------------------------------------------------------


def test_concurrent_run_refused_and_dead_runs_lock_taken_over(tmp_path, capsys):
    cfg = planar3_config(tmp_path, 240)
    out = tmp_path / "out"
    first = subprocess.Popen(
        map_args(cfg, out, 2), cwd=ROOT, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        t0 = time.monotonic()
        while not (len(part_files(out)) > 4) and first.poll() is None and time.monotonic() - t0 < 30:
            time.sleep(0.01)
        assert first.poll() is None
        before = sorted(p.name for p in part_files(out))
        code, o, e = cli(
            [
                "map",
                "planar3",
                "--config",
                str(cfg),
                "--out",
                str(out),
                "--scheduler",
                "sync",
                "--chunk",
                "2",
                "--quiet",
            ],
            capsys,
        )
        assert code == 2
        assert (
            len(e.strip().splitlines()) == 1
            and "another map run (pid" in e
            and str(first.pid) in e
            and "Traceback" not in e
        )
        assert set(before) <= {p.name for p in part_files(out)}  # the refused run deleted nothing
    finally:
        first.send_signal(signal.SIGKILL)  # a crash: its .lock file stays behind
        first.wait()
    assert (out / ".lock").exists() and json.loads((out / ".lock").read_text())["pid"] == first.pid
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "2", "--quiet"],
        capsys,
    )
    assert code == 0, e
    assert "already complete" in o and not (out / ".lock").exists()
    assert cli(["verify", "planar3", "--out", str(out)], capsys)[0] == 0


@pytest.mark.parametrize("content", ["dead-pid", "empty", "garbage", "other-host"])
def test_stale_lock_files_taken_over(small, tmp_path, content):
    cfg, refs = small
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen(["true"])
    dead.wait()
    text = {
        "dead-pid": json.dumps({"pid": dead.pid, "host": socket.gethostname(), "started": 0}),
        "empty": "",
        "garbage": "{not json",
        "other-host": json.dumps({"pid": 1, "host": "elsewhere", "started": 0}),
    }[content]
    (out / ".lock").write_text(text)  # no process holds its flock: it is stale, whatever it says
    run_map("planar3", str(cfg), out, options=MapOptions(scheduler="sync", chunk=24, progress=False))
    assert not (out / ".lock").exists()
    assert_same_data(out, refs[24])


def test_lock_is_exclusive_in_process(tmp_path):
    from pipeline.errors import OutputError

    with run_lock(tmp_path):
        with pytest.raises(OutputError, match="another map run"):
            with run_lock(tmp_path):
                pass
    with run_lock(tmp_path):  # released
        pass


# 4. The output directory becomes unwritable mid-run ----------------------------------------


def _sabotage(monkeypatch, after: int, action):
    calls = {"n": 0}
    orig = mapping.run_chunk

    def wrapped(*a, **k):
        calls["n"] += 1
        if calls["n"] == after:
            action()
        return orig(*a, **k)

    monkeypatch.setattr(mapping, "run_chunk", wrapped)
    return calls


def _assert_clean_failure(out: Path, e: str, chunk: int = 6, size: int = 240) -> None:
    lines = e.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "cannot write" in lines[0] and "Traceback" not in e, e
    assert temp_files(out) == []
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "failed" and "cannot write" in man["failure"]  # a run that stopped says so
    assert not (out / ".lock").exists()


def test_part_path_taken_by_a_directory_mid_run(small, tmp_path, monkeypatch, capsys):
    cfg, refs = small
    out = tmp_path / "out"
    blocker = out / "capability" / "part-original-000006.parquet"
    _sabotage(monkeypatch, 4, lambda: blocker.mkdir(parents=True))
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "6", "--quiet"],
        capsys,
    )
    assert code == 2
    _assert_clean_failure(out, e)
    assert "Is a directory" in e and "part-original-000006" in e
    for p in part_files(out):
        if p != blocker:
            pq.read_metadata(p)
    monkeypatch.undo()
    blocker.rmdir()  # fixed
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "6", "--quiet"],
        capsys,
    )
    assert code == 0, e
    assert_same_data(out, refs[6])


def test_dataset_folder_replaced_by_a_file_mid_run(small, tmp_path, monkeypatch, capsys):
    cfg, refs = small
    out = tmp_path / "out"

    def replace():
        (out / "dcc").rename(tmp_path / "dcc-moved")
        (out / "dcc").write_text("not a folder")

    _sabotage(monkeypatch, 5, replace)
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "6", "--quiet"],
        capsys,
    )
    assert code == 2
    _assert_clean_failure(out, e)
    monkeypatch.undo()
    (out / "dcc").unlink()
    (tmp_path / "dcc-moved").rename(out / "dcc")
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "6", "--quiet"],
        capsys,
    )
    assert code == 0, e
    assert_same_data(out, refs[6])


def test_file_size_limit_efbig(small, tmp_path):
    """RLIMIT_FSIZE in the map process: part writes fail with EFBIG (Python ignores SIGXFSZ)."""
    cfg, refs = small
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))  # the manifest fits, a part does not

    r = subprocess.run(
        map_args(cfg, out, 6), cwd=ROOT, env=env(), capture_output=True, text=True, timeout=60, preexec_fn=limit
    )
    assert r.returncode == 2, r.stderr
    _assert_clean_failure(out, r.stderr)
    assert "File too large" in r.stderr
    assert part_files(out) == []  # nothing partial is visible
    r = subprocess.run(map_args(cfg, out, 6), cwd=ROOT, env=env(), capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert_same_data(out, refs[6])


def test_unwritable_output_refused_before_work(tmp_path, small, capsys):
    cfg, _ = small
    f = tmp_path / "file"
    f.write_text("x")
    for out in (f, f / "sub"):
        code, o, e = cli(
            ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--quiet"], capsys
        )
        assert code == 2 and len(e.strip().splitlines()) == 1 and "Traceback" not in e, e
    assert f.read_text() == "x"


# 5. Code version or config changed between interruption and resume -------------------------


def _interrupted(cfg: Path, out: Path, monkeypatch) -> dict[str, float]:
    def boom():
        raise RuntimeError("simulated crash")

    _sabotage(monkeypatch, 6, boom)
    with pytest.raises(RuntimeError):
        run_map("planar3", str(cfg), out, options=MapOptions(scheduler="sync", chunk=6, progress=False))
    monkeypatch.undo()
    assert json.loads((out / "manifest.json").read_text())["status"] == "failed"  # stopped by an exception
    return {str(p): p.stat().st_mtime_ns for p in part_files(out)}


def test_changes_between_interruption_and_resume_are_refused(small, tmp_path, monkeypatch, capsys):
    cfg0, refs = small
    cfg = tmp_path / "cfg.toml"
    shutil.copy(cfg0, cfg)
    urdf = tmp_path / "planar3.urdf"
    shutil.copy(ROOT / "configs" / "urdf" / "planar3.urdf", urdf)
    cfg.write_text(cfg.read_text().replace(str(ROOT / "configs" / "urdf" / "planar3.urdf"), str(urdf)))
    out = tmp_path / "out"
    parts = _interrupted(cfg, out, monkeypatch)
    base = ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--quiet"]

    def refused(argv):
        code, o, e = cli(argv, capsys)
        assert code == 2 and "refusing to mix" in e and len(e.strip().splitlines()) == 1, e
        assert {str(p): p.stat().st_mtime_ns for p in part_files(out)} == parts  # untouched

    import pipeline.model.config

    monkeypatch.setattr(pipeline.model.config, "COMPUTE_VERSION", 999)  # an upgrade that changes the numbers
    refused(base + ["--chunk", "6"])
    monkeypatch.undo()
    refused(base + ["--chunk", "4"])  # another chunking
    refused(base + ["--chunk", "6", "--actuators", "original"])  # other options
    text = cfg.read_text()
    cfg.write_text(text.replace("seed = 7", "seed = 8"))  # a config edit
    refused(base + ["--chunk", "6"])
    cfg.write_text(text)
    urdf.write_text(urdf.read_text() + "\n<!-- edited -->\n")  # a model edit
    refused(base + ["--chunk", "6"])
    shutil.copy(ROOT / "configs" / "urdf" / "planar3.urdf", urdf)
    code, o, e = cli(base + ["--chunk", "6"], capsys)  # everything as before: resumes
    assert code == 0, e
    assert_same_data(out, refs[6])


def test_parts_without_manifest_are_not_mixed(small, tmp_path, capsys):
    cfg, refs = small
    out = tmp_path / "out"
    shutil.copytree(refs[6], out)
    (out / "manifest.json").unlink()
    code, o, e = cli(
        ["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--chunk", "6", "--quiet"],
        capsys,
    )
    assert code == 2 and "no manifest" in e


# verify -------------------------------------------------------------------------------------


def test_verify_ok_and_each_kind_of_damage(small, tmp_path, capsys):
    cfg, refs = small
    code, o, e = cli(["verify", "planar3", "--out", str(refs[24])], capsys)
    assert code == 0 and o.startswith("ok: ") and "480 capability rows" in o, e

    def damaged(edit, expect: str):
        out = tmp_path / f"d{len(list(tmp_path.iterdir()))}"
        shutil.copytree(refs[24], out)
        edit(out)
        code, o, e = cli(["verify", "planar3", "--out", str(out)], capsys)
        assert code == 1 and expect in e, e
        assert "Traceback" not in e

    cap = lambda out, k=2, s="original": out / "capability" / f"part-{s}-{k:06d}.parquet"  # noqa: E731
    damaged(lambda out: cap(out).unlink(), "missing")
    damaged(lambda out: (out / "dcc" / cap(out).name).unlink(), "missing")
    damaged(lambda out: cap(out).write_bytes(cap(out).read_bytes()[:500]), "unreadable Parquet")
    damaged(
        lambda out: shutil.copy(cap(out), out / "capability" / "part-original-000999.parquet"), "not in the run's plan"
    )

    def dup(out):
        t = pq.read_table(cap(out, 1))
        pq.write_table(
            t.set_column(0, t.schema.field(0), pa.array(pq.read_table(cap(out, 2)).column("config_id"))), cap(out, 1)
        )

    damaged(dup, "duplicate (config_id, actuator_set)")

    def unit(out):
        t = pq.read_table(cap(out))
        i = t.schema.get_field_index("acc_lin_max")
        f = t.schema.field(i).with_metadata({"unit": "ft/s^2", "description": "x"})
        pq.write_table(t.cast(t.schema.set(i, f)), cap(out))

    damaged(unit, "unit 'ft/s^2'")

    def nan(out):
        t = pq.read_table(cap(out))
        i = t.schema.get_field_index("alpha_pct")
        pq.write_table(t.set_column(i, t.schema.field(i), pa.array([float("nan")] * t.num_rows)), cap(out))

    damaged(nan, "NaN")

    def manifest(key, value):
        def edit(out):
            m = json.loads((out / "manifest.json").read_text())
            m[key] = value
            (out / "manifest.json").write_text(json.dumps(m))

        return edit

    damaged(manifest("status", "running"), "status is 'running'")
    damaged(manifest("rows", {"capability": 479}), "479")
    damaged(manifest("fingerprint", "0" * 64), "fingerprint differs")
    damaged(lambda out: (out / "manifest.json").write_text("{"), "unreadable manifest")
    code, o, e = cli(["verify", "planar3", "--out", str(tmp_path / "nothing")], capsys)
    assert code == 2 and len(e.strip().splitlines()) == 1

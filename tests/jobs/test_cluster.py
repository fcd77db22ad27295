"""Beyond one machine: outputs on an object store and a loopback Dask cluster.

A real S3-compatible server (``moto`` in server mode) runs as a separate process on 127.0.0.1;
the code reaches it exactly as it would reach AWS, through s3fs/botocore and the usual
``AWS_*`` environment variables. Covered against it: the map, SIGKILL then resume, verify,
query, stats, record, plot and show (the recording and figures uploaded to the bucket and read
back), stale derived outputs refused, refusal of a concurrent run, lock takeover and the lease. The cluster test starts
``dask scheduler`` and ``dask worker`` processes in an empty directory, with the config and URDF
removed from disk once the client has resolved the job: the workers see only the package.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import pytest
from polars.testing import assert_frame_equal

pytest.importorskip("s3fs")
pytest.importorskip("moto")

import pipeline.jobs.mapping as mapping  # noqa: E402
import pipeline.jobs.maprun as maprun  # noqa: E402
from pipeline.datasets.storage import DATASETS, ObjectPath, out_location, part_problem, scan_parts  # noqa: E402
from pipeline.errors import OutputError, WorkerError  # noqa: E402
from pipeline.jobs.mapping import MapOptions  # noqa: E402
from pipeline.jobs.maps import run_map  # noqa: E402
from tests.helpers import (  # noqa: E402
    DASK,
    PY,
    ROOT,
    dask_scheduler_argv,
    moto_s3,
    pause_at,
    planar3_config,
    robot_config,
    run_cli,  # noqa: E402
    scheduler_address,
    wait_for_path,
    write_config,
)
from tests.helpers.servers import BUCKET  # noqa: E402

#: Subprocesses, kills and clusters: the slow tier (`make test-fast` leaves it out).
pytestmark = pytest.mark.slow

KEYS = {"capability": ["config_id", "actuator_set"], "dcc": ["config_id", "actuator_set", "level", "segment"]}


@pytest.fixture(scope="module")
def s3(tmp_path_factory):
    """A moto S3 server on 127.0.0.1 (separate process) and the environment that points at it."""
    with moto_s3(tmp_path_factory.mktemp("moto"), BUCKET) as aws:
        yield aws


def child_env(s3: dict, **extra) -> dict:
    e = dict(os.environ)
    e.update(s3)
    e["PYTHONPATH"] = str(ROOT) + os.pathsep + e.get("PYTHONPATH", "")
    e.update(extra)
    return e


def frames(out) -> dict[str, pl.DataFrame]:
    loc = out_location(out)
    return {ds: scan_parts(sorted((loc / ds).glob("part-*.parquet"))).collect().sort(KEYS[ds]) for ds in DATASETS}


def assert_same_data(out, ref) -> None:
    a, b = frames(out), frames(ref)
    for ds in DATASETS:
        assert_frame_equal(a[ds], b[ds])
    keys = a["capability"].select("config_id", "actuator_set")
    assert keys.n_unique() == keys.height


def visible_parts(out: str) -> list[ObjectPath]:
    loc = out_location(out)
    return [p for ds in DATASETS for p in (loc / ds).glob("part-*.parquet")]


def manifest(out: str) -> dict:
    return json.loads((out_location(out) / "manifest.json").read_text())


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("ref")
    cfg = planar3_config(d, 240)
    refs = {c: d / f"ref{c}" for c in (8, 24)}
    for c, r in refs.items():
        run_map("planar3", str(cfg), r, options=MapOptions(scheduler="sync", chunk=c, progress=False))
    return cfg, refs


def map_argv(cfg: Path, out: str, chunk: int, scheduler: str = "sync") -> list[str]:
    return [
        "map",
        "planar3",
        "--config",
        str(cfg),
        "--out",
        out,
        "--scheduler",
        scheduler,
        "--chunk",
        str(chunk),
        "--quiet",
    ]


# map, verify, query ----------------------------------------------------------------------------


def test_map_verify_query_on_s3(s3, small, capsys):
    cfg, refs = small
    out = f"s3://{BUCKET}/runs/plain"
    code, o, e = run_cli(map_argv(cfg, out, 24, "threads") + ["--workers", "2"], capsys)
    assert code == 0, e
    assert "20 parts (0 already complete)" in o
    m = manifest(out)
    assert m["status"] == "complete" and m["out"] == out and m["rows"] == {"capability": 480}
    assert not (out_location(out) / ".lock").exists()
    assert_same_data(out, refs[24])
    code, o, e = run_cli(["verify", "planar3", "--out", out], capsys)
    assert code == 0 and o.startswith(f"ok: {out}: planar3, 20 parts") and "480 capability rows" in o, e
    sql = (
        "SELECT actuator_set, COUNT(*) AS n, MIN(alpha_pct) AS a FROM capability GROUP BY actuator_set ORDER BY "
        "actuator_set"
    )
    code, o, e = run_cli(["query", sql, "--out", out, "--format", "json"], capsys)
    assert code == 0, e
    ref = pl.read_parquet(sorted((refs[24] / "capability").glob("part-*.parquet")))
    want = (
        ref.group_by("actuator_set").agg(pl.len().alias("n"), pl.col("alpha_pct").min().alias("a")).sort("actuator_set")
    )
    assert json.loads(o) == want.to_dicts()
    code, o, e = run_cli(["stats", "planar3", "--out", out, "--scheduler", "sync"], capsys)
    assert code == 0 and f"-> {out}/stats" in o, e
    assert sorted(p.name for p in (out_location(out) / "stats").glob("part-*.parquet")) == [
        "part-half.parquet",
        "part-original.parquet",
    ]
    # a resume of the complete run writes nothing
    code, o, e = run_cli(map_argv(cfg, out, 24), capsys)
    assert code == 0 and "20 parts (20 already complete), 0 rows written" in o, e
    # verify sees damage on the store too
    p = out_location(out) / "capability" / "part-half-000003.parquet"
    p.write_bytes(p.read_bytes()[:300])
    code, o, e = run_cli(["verify", "planar3", "--out", out], capsys)
    assert code == 1 and "part-half-000003.parquet: unreadable Parquet" in e


def test_unknown_or_mangled_schemes_refused(s3, small, tmp_path, capsys, monkeypatch):
    cfg, _ = small
    monkeypatch.chdir(tmp_path)
    for out in ("ftp://host/run", "s3:/caps/run", "hdfs://nn/x", "s3://"):
        code, o, e = run_cli(map_argv(cfg, out, 24), capsys)
        assert code == 2 and len(e.strip().splitlines()) == 1 and "Traceback" not in e, (out, e)
    assert list(tmp_path.iterdir()) == []  # no local folder "s3:/caps/run" or "ftp:"
    code, o, e = run_cli(["verify", "planar3", "--out", "ftp://host/run"], capsys)
    assert code == 2 and "unknown URL scheme 'ftp'" in e
    code, o, e = run_cli(map_argv(cfg, "s3://no-such-bucket-here/run", 24), capsys)
    assert code == 2 and "not writable" in e and len(e.strip().splitlines()) == 1
    code, o, e = run_cli(map_argv(cfg, f"file://{tmp_path}/viaurl", 24), capsys)
    assert code == 0 and (tmp_path / "viaurl" / "manifest.json").is_file(), e


# record, plot, show ------------------------------------------------------------------------------


def _one_line(code: int, e: str) -> str:
    assert code == 2 and len(e.strip().splitlines()) == 1 and "Traceback" not in e, e
    return e.strip()


@pytest.fixture(scope="module")
def visual(s3, small, tmp_path_factory):
    """The same map and its stats on S3 and in a local directory."""
    from pipeline.jobs.stats import run_stats

    cfg, _ = small
    local = tmp_path_factory.mktemp("visual") / "local"
    out = f"s3://{BUCKET}/runs/visual"
    for o in (out, str(local)):
        run_map("planar3", str(cfg), o, options=MapOptions(scheduler="sync", chunk=24, progress=False))
        run_stats(out_location(o), scheduler="sync")
    return cfg, out, local


def test_record_on_s3_uploads_the_recording_of_the_local_one(visual, tmp_path, capsys):
    from pipeline.viz.recording import read_recording
    from tests.helpers.recordings import contents

    _, out, local = visual
    for o in (out, str(local)):
        code, text, e = run_cli(["record", "planar3", "--out", o], capsys)
        assert code == 0 and "recorded 240 configurations x 2 actuator sets" in text, e
        assert f"-> {o}/planar3.rrd" in text
    loc = out_location(out)
    got = tmp_path / "from-s3.rrd"
    got.write_bytes((loc / "planar3.rrd").read_bytes())
    r_s3, r_local = read_recording(got), read_recording(local / "planar3.rrd")
    assert set(r_s3) == set(r_local) and "/robot/op_point" in r_s3 and "/hypersurface/original/mean" in r_s3
    assert contents(r_s3) == contents(r_local)
    prov = json.loads((loc / "planar3.rrd.provenance.json").read_text())
    assert prov["map_fingerprint"] == manifest(out)["fingerprint"] and prov["command"] == "record"
    # --output: a URL (or a path) of its own
    code, text, e = run_cli(
        ["record", "planar3", "--out", out, "--output", f"s3://{BUCKET}/copies/k.rrd", "--max-configs", "6"], capsys
    )
    assert code == 0 and f"-> s3://{BUCKET}/copies/k.rrd" in text and "6 of 240 configurations" in text, e
    assert out_location(f"s3://{BUCKET}/copies/k.rrd").read_bytes()[:4] == (local / "planar3.rrd").read_bytes()[:4]
    code, text, e = run_cli(["record", "planar3", "--out", out, "--output", tmp_path / "k.rrd"], capsys)
    assert code == 0 and (tmp_path / "k.rrd").is_file() and (tmp_path / "k.rrd.provenance.json").is_file(), e
    line = _one_line(*run_cli(["record", "planar3", "--out", out, "--output", "ftp://host/k.rrd"], capsys)[::2])
    assert "--output" in line and "unknown URL scheme 'ftp'" in line
    line = _one_line(*run_cli(["record", "planar3", "--out", "ftp://host/run"], capsys)[::2])
    assert "unknown URL scheme 'ftp'" in line


def test_plot_on_s3_uploads_the_figures(visual, capsys):
    _, out, local = visual
    for o in (out, str(local)):
        code, text, e = run_cli(["plot", "planar3", "--out", o], capsys)
        assert code == 0 and f"-> {o}/figures" in text, e
    figs = out_location(out) / "figures"
    names = sorted(p.name for p in figs.iterdir())
    assert names == sorted(p.name for p in (local / "figures").iterdir())
    assert "provenance.json" in names and any(n.startswith("hypersurface_") for n in names)
    assert {n.rsplit(".", 1)[-1] for n in names} == {"png", "svg", "json"}
    assert (figs / "dcc_original_worst_alpha.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<svg" in (figs / "dcc_original_worst_alpha.svg").read_bytes()[:400]
    code, text, e = run_cli(["plot", "planar3", "--out", out, "--config-id", "17", "--actuators", "half"], capsys)
    assert code == 0 and f"{out}/figures/arm_17.png" in text, e
    assert (figs / "arm_17.png").read_bytes()[:4] == b"\x89PNG" and (figs / "arm_17.svg").is_file()


def test_report_on_s3_equals_the_local_one(visual, capsys):
    """`report` reads the run and its figures from the bucket and uploads report.html there."""
    from tests.helpers.html import Page

    _, out, local = visual
    for o in (out, str(local)):
        code, text, e = run_cli(["plot", "planar3", "--out", o], capsys)
        assert code == 0, e
        code, text, e = run_cli(["report", o], capsys)
        assert code == 0 and f"wrote {o}/report.html" in text, e
    pages = []
    for html in ((out_location(out) / "report.html").read_text(), (local / "report.html").read_text()):
        page = Page()
        page.feed(html)
        pages.append(page)
    assert pages[0].numbers == pages[1].numbers and len(pages[0].numbers) > 20
    assert (out_location(out) / "report.html.provenance.json").is_file()


def test_compare_on_s3_equals_the_local_one(visual, capsys):
    """`compare` reads both sets from the bucket and uploads compare/ there."""
    _, out, local = visual
    for o in (out, str(local)):
        code, text, e = run_cli(["compare", o, "--sets", "original,half", "--json"], capsys)
        assert code == 0, e
    remote = out_location(out) / "compare" / "part-original--half.parquet"
    got = pl.read_parquet(remote.read_bytes())
    want = pl.read_parquet(local / "compare" / "part-original--half.parquet")
    assert_frame_equal(got, want)
    names = {p.name for p in (out_location(out) / "compare").iterdir()}
    assert "summary-original--half.json" in names and "ratio_hist_original--half.png" in names


def test_show_on_s3(visual, capsys, monkeypatch):
    _, out, local = visual
    for o in (out, str(local)):  # a recording to show (the other tests may run alone)
        assert run_cli(["record", "planar3", "--out", o, "--max-configs", "10"], capsys)[0] == 0
    code, text, e = run_cli(["show", "planar3", "--out", out, "--config-id", "17"], capsys)
    assert code == 0, e
    assert text == run_cli(["show", "planar3", "--out", local, "--config-id", "17"], capsys)[1]
    assert "half" in text and "alpha" in text
    line = _one_line(*run_cli(["show", "planar3", "--out", out, "--config-id", "999"], capsys)[::2])
    assert "no configuration 999" in line
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    code, text, e = run_cli(["show", "planar3", "--out", out], capsys)
    assert code == 0 and text.startswith(f"no display: the recording is {out}/planar3.rrd;"), (text, e)
    assert f"show planar3 --out {out}` downloads it" in text and "not s3://" in text
    line = _one_line(*run_cli(["show", "planar3", "--out", f"s3://{BUCKET}/runs/none"], capsys)[::2])
    assert "no map output here" in line or "no recording" in line


def test_local_recording_downloads_an_object(visual, capsys):
    from pipeline.viz.recording import find_recording, local_recording

    _, out, local = visual
    assert run_cli(["record", "planar3", "--out", out, "--max-configs", "10"], capsys)[0] == 0
    rrd = find_recording(out_location(out), "planar3")
    assert str(rrd) == f"{out}/planar3.rrd"
    got = local_recording(rrd)
    try:
        assert got.name == "planar3.rrd" and got.read_bytes() == rrd.read_bytes()
        res = subprocess.run(
            [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(got)],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert res.returncode == 0, res.stderr
    finally:
        got.unlink()
        got.parent.rmdir()
    assert local_recording(local / "x.rrd") == local / "x.rrd"  # a local file is opened where it is


def test_stale_derived_outputs_on_s3_are_refused(s3, small, tmp_path, capsys):
    cfg, _ = small
    out = f"s3://{BUCKET}/runs/stale"
    loc = out_location(out)
    fs = loc.fs
    for argv in (
        map_argv(cfg, out, 24),
        ["stats", "planar3", "--out", out, "--scheduler", "sync"],
        ["record", "planar3", "--out", out, "--max-configs", "10"],
        ["plot", "planar3", "--out", out],
    ):
        code, _, e = run_cli(argv, capsys)
        assert code == 0, e
    keep = f"{BUCKET}/runs/stale-kept"
    for name in ("stats", "figures", "planar3.rrd", "planar3.rrd.provenance.json"):
        fs.copy(f"{loc.key}/{name}", f"{keep}/{name}", recursive=True)
    code, _, e = run_cli(map_argv(planar3_config(tmp_path, 240, seed=8), out, 24) + ["--overwrite"], capsys)
    assert code == 0, e
    assert not any((loc / n).exists() for n in ("stats", "figures", "planar3.rrd", "planar3.rrd.provenance.json"))
    for name in ("stats", "figures", "planar3.rrd", "planar3.rrd.provenance.json"):  # the old run's, put back
        fs.copy(f"{keep}/{name}", f"{loc.key}/{name}", recursive=True)
    rebuild = f"`python -m pipeline stats planar3 --out {out}`"
    for cmd in ("record", "plot"):
        line = _one_line(*run_cli([cmd, "planar3", "--out", out], capsys)[::2])
        assert f"{out}/stats: stale: built from another map run" in line and rebuild in line, line
    line = _one_line(*run_cli(["show", "planar3", "--out", out], capsys)[::2])
    assert f"{out}/planar3.rrd: stale" in line and f"`python -m pipeline record planar3 --out {out}`" in line
    code, _, e = run_cli(["verify", "planar3", "--out", out], capsys)
    assert code == 1 and all(f"{out}/{n}: stale derived output" in e for n in ("stats", "figures", "planar3.rrd")), e
    # an unstamped recording (an older version's) is stale too
    (loc / "planar3.rrd.provenance.json").unlink()
    line = _one_line(*run_cli(["show", "planar3", "--out", out], capsys)[::2])
    assert "has no manifest" in line
    # stats rebuilds its own output; then the recording can be rebuilt (the stale figures are
    # removed here: test_plot_on_s3_uploads_the_figures rebuilds figures), and verify is happy
    fs.rm(f"{loc.key}/figures", recursive=True)
    for argv in (
        ["stats", "planar3", "--out", out, "--scheduler", "sync"],
        ["record", "planar3", "--out", out, "--max-configs", "10"],
        ["verify", "planar3", "--out", out],
    ):
        code, _, e = run_cli(argv, capsys)
        assert code == 0, e


def test_select_on_s3(s3, capsys):
    out = f"s3://{BUCKET}/runs/select"
    code, text, e = run_cli(["select", "puma560", "--method", "heuristic", "--out", out], capsys)
    assert code == 0, e
    assert f"wrote {out}/heuristic_single.json" in text and f"wrote {out}/heuristic_single.rrd" in text, text
    doc = json.loads((out_location(out) / "heuristic_single.json").read_text())
    assert doc["provenance"]["command"] == "select"
    assert (out_location(out) / "heuristic_single.rrd").read_bytes()[:4] == b"RRF2"


def test_a_big_file_is_streamed_to_the_store(s3, monkeypatch):
    """Above STREAM_UPLOAD bytes atomic_file uploads from disk in parts (S3 multipart upload)."""
    import fsspec

    from pipeline.datasets.storage import atomic as storage  # its module reads STREAM_UPLOAD, UPLOAD_PART

    monkeypatch.setattr(storage, "STREAM_UPLOAD", 1 << 20)
    monkeypatch.setattr(storage, "UPLOAD_PART", 5 << 20)  # S3's smallest part
    data = os.urandom(1 << 16) * 192  # 12 MiB: three parts
    target = out_location(f"s3://{BUCKET}/big/blob.bin")
    storage.write_bytes_atomic(target, lambda fh: fh.write(data))
    assert target.read_bytes() == data
    s3fs = fsspec.filesystem("s3", use_listings_cache=False, skip_instance_cache=True)
    etag = s3fs.info(target.key)["ETag"].strip('"')
    assert etag.endswith("-3")  # a multipart upload of three parts
    with pytest.raises(RuntimeError):
        with storage.atomic_file(out_location(f"s3://{BUCKET}/big/never.bin")) as tmp:
            tmp.write_bytes(data)
            raise RuntimeError("the writer fails")
    assert not out_location(f"s3://{BUCKET}/big/never.bin").exists()


# SIGKILL then resume ----------------------------------------------------------------------------


def test_sigkill_mid_run_then_resume_on_s3(s3, small, capsys, tmp_path):
    cfg, refs = small
    chunk = 8  # 30 chunks (a task each) x 2 actuator sets x 2 datasets: 120 part files
    out = f"s3://{BUCKET}/runs/killed"
    argv = [PY, "-m", "pipeline", *map_argv(cfg, out, chunk)]
    kills = 0
    for k in (1, 9, 12):  # paused (pipeline.faults) after k more chunks: 4, 40 and 88 of 120 part files
        marks = tmp_path / f"marks{k}"
        env = child_env(s3, **pause_at(marks, "map.chunk_done", k))
        proc = subprocess.Popen(argv, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            wait_for_path(marks / f"map.chunk_done.{k}", proc, "the paused run")
        finally:
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                kills += 1
            proc.wait()
        assert manifest(out)["status"] == "running"
        for p in visible_parts(out):  # what resume or query would see: only complete parts
            rows = min(chunk, 240 - int(p.stem.rsplit("-", 1)[1]) * chunk) if p.parent.name == "capability" else None
            assert part_problem(p, rows) is None, p
        assert (out_location(out) / ".lock").exists()  # the killed run's lock object stays behind
    assert kills == 3
    code, o, e = run_cli(map_argv(cfg, out, chunk), capsys)  # a dead pid on this host: taken over at once
    assert code == 0, e
    assert "already complete" in o
    assert manifest(out)["status"] == "complete"
    assert not (out_location(out) / ".lock").exists()
    assert_same_data(out, refs[chunk])
    assert run_cli(["verify", "planar3", "--out", out], capsys)[0] == 0


# the run lock on an object store ----------------------------------------------------------------


def test_concurrent_run_refused_on_s3(s3, small, capsys, tmp_path):
    cfg, refs = small
    out = f"s3://{BUCKET}/runs/concurrent"
    marks = tmp_path / "marks"
    first = subprocess.Popen(
        [PY, "-m", "pipeline", *map_argv(cfg, out, 4)],
        cwd=ROOT,
        env=child_env(s3, **pause_at(marks, "map.chunk_done", 2)),  # holds the lock, 4 parts written
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        wait_for_path(marks / "map.chunk_done.2", first, "the paused first run")
        assert first.poll() is None
        before = {str(p) for p in visible_parts(out)}
        code, o, e = run_cli(map_argv(cfg, out, 4), capsys)
        assert code == 2 and len(e.strip().splitlines()) == 1, e
        assert f"another map run (pid {first.pid} on {socket.gethostname()})" in e and "Traceback" not in e
        assert before <= {str(p) for p in visible_parts(out)}  # the refused run deleted nothing
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    code, o, e = run_cli(map_argv(cfg, out, 4) + ["--scheduler", "threads", "--workers", "2"], capsys)
    assert code == 0, e
    assert run_cli(["verify", "planar3", "--out", out], capsys)[0] == 0


def test_lock_object_lease(s3, monkeypatch):
    from pipeline.datasets.storage import run_lock

    loc = out_location(f"s3://{BUCKET}/locks/a")
    lock = loc / ".lock"
    # a live lock on another host (lease not expired) is refused; an expired one is taken over
    lock.write_bytes(json.dumps({"owner": "x", "pid": 1, "host": "elsewhere", "expires": time.time() + 60}).encode())
    with pytest.raises(OutputError, match=r"another map run \(pid 1 on elsewhere\)"):
        with run_lock(loc):
            pass
    lock.write_bytes(json.dumps({"owner": "x", "pid": 1, "host": "elsewhere", "expires": time.time() - 1}).encode())
    monkeypatch.setenv("DCMAP_LOCK_LEASE_S", "3")  # renewed every second
    with run_lock(loc) as held:
        mine = json.loads(lock.read_text())
        assert mine["pid"] == os.getpid() and mine["owner"] != "x"
        t0 = time.monotonic()
        while json.loads(lock.read_text())["expires"] == mine["expires"]:  # the event: a renewal
            assert time.monotonic() - t0 < 60, "the lease was never renewed"
            time.sleep(0.05)
        again = json.loads(lock.read_text())
        assert again["owner"] == mine["owner"] and again["expires"] > mine["expires"]
        with pytest.raises(OutputError, match="another map run"):
            with run_lock(loc):
                pass
        held.check()
        # another run took the lock over (e.g. after this one was paused beyond its lease)
        lock.write_bytes(json.dumps({**again, "owner": "thief"}).encode())
        t0 = time.monotonic()
        while not held.lost.is_set():  # the event: the next renewal finds the thief's lock
            assert time.monotonic() - t0 < 60, "the lost lock was never noticed"
            time.sleep(0.05)
        with pytest.raises(OutputError, match="lost the run lock"):
            held.check()
    assert json.loads(lock.read_text())["owner"] == "thief"  # not deleted: not ours
    lock.unlink()
    with run_lock(loc):
        pass
    assert not lock.exists()


# a loopback cluster whose workers see only the package ------------------------------------------


def _start_cluster(tmp: Path, env: dict, nworkers: int = 2):
    """``dask scheduler`` and ``dask worker`` processes started in the empty directory ``tmp``."""
    sched_file = tmp / "scheduler.json"
    log = open(tmp / "dask.log", "w")
    procs = [
        subprocess.Popen(
            dask_scheduler_argv(DASK, sched_file),
            cwd=tmp,
            env=env,
            stdout=log,
            stderr=log,
        )
    ]
    address = scheduler_address(sched_file)
    procs += [
        subprocess.Popen(
            [
                DASK,
                "worker",
                address,
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
                "--local-directory",
                str(tmp),
            ],
            cwd=tmp,
            env=env,
            stdout=log,
            stderr=log,
        )
        for _ in range(nworkers)
    ]
    return address, procs, log


def test_loopback_cluster_from_empty_directory_writes_verified_s3_dataset(s3, small, tmp_path, monkeypatch, capsys):
    _, refs = small
    client_dir, empty = tmp_path / "client", tmp_path / "empty"
    (client_dir / "configs").mkdir(parents=True)
    empty.mkdir()
    (client_dir / "configs" / "planar3.urdf").write_bytes((ROOT / "configs" / "urdf" / "planar3.urdf").read_bytes())
    planar3_config(
        client_dir / "configs", 240, name="my.toml", urdf=Path("planar3.urdf")
    )  # relative paths, as a user writes them
    rows = pl.DataFrame({"q1": [0.1 * i for i in range(50)], "q2": [0.3] * 50, "q3": [-0.2] * 50})
    rows.write_csv(client_dir / "configs" / "rows.csv")
    robot = robot_config("planar3")["robot"] | {"urdf": "planar3.urdf"}
    write_config(client_dir / "configs" / "file.toml", {"robot": robot, "grid": {"kind": "file", "path": "rows.csv"}})
    hidden = tmp_path / ".moved-away"
    orig = maprun.make_job

    def make_job_then_hide(*a, **k):
        job = orig(*a, **k)
        (client_dir / "configs").rename(hidden)  # the workers could not open config, URDF or grid file now
        return job

    address, procs, log = _start_cluster(empty, child_env(s3, PYTHONPATH=str(ROOT)))
    try:
        from dask.distributed import Client

        with Client(address, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        monkeypatch.chdir(client_dir)
        monkeypatch.setattr(maprun, "make_job", make_job_then_hide)
        for name, out, chunk in (
            ("my", f"s3://{BUCKET}/cluster/random", 24),
            ("file", f"s3://{BUCKET}/cluster/file", 7),
        ):
            code, o, e = run_cli(
                [
                    "map",
                    "planar3",
                    "--config",
                    f"configs/{name}.toml",
                    "--out",
                    out,
                    "--scheduler",
                    address,
                    "--chunk",
                    str(chunk),
                    "--quiet",
                ],
                capsys,
            )
            hidden.rename(client_dir / "configs")
            assert code == 0, e
            assert manifest(out)["status"] == "complete"
            code, o, e = run_cli(["verify", "planar3", "--out", out], capsys)
            assert code == 0, e
        assert_same_data(f"s3://{BUCKET}/cluster/random", refs[24])
        got = frames(f"s3://{BUCKET}/cluster/file")["capability"].filter(pl.col("actuator_set") == "original")
        assert got["q1"].to_list() == rows["q1"].to_list() and got.height == 50
        assert (
            sorted(
                p.name for p in empty.iterdir() if not p.name.startswith(("dask-scratch", "scheduler.json", "dask.log"))
            )
            == []
        )
    finally:
        for p in procs:
            p.send_signal(signal.SIGKILL)
            p.wait()
        log.close()


def test_worker_with_other_code_refuses(s3, small, tmp_path):
    cfg, _ = small
    from pipeline.datasets.plan import Task
    from pipeline.model.config import load_config

    c = load_config("planar3", str(cfg))
    job = maprun.make_job(c, ["original"], tmp_path, velocity=True, summary_columns=False)
    import dataclasses

    with pytest.raises(WorkerError, match="differs from the client's"):
        mapping.run_chunk(dataclasses.replace(job, code="0" * 64), (Task("original", 0, 0, 3),))
    assert mapping.run_chunk(job, (Task("original", 0, 0, 3),))["rows"] == 3
    assert sys.modules["pipeline.jobs.mapping"] is mapping


def test_overwrite_on_s3_removes_only_dcmaps_objects(s3, tmp_path, capsys):
    """`--overwrite` on an object-store prefix (issue 23): a prefix of the user's objects is
    refused and untouched; in a dcmap output, the user's objects stay."""
    import fsspec

    fs = fsspec.filesystem("s3", use_listings_cache=False, skip_instance_cache=True)
    out = f"s3://{BUCKET}/runs/ow"
    fs.pipe_file(f"{BUCKET}/runs/ow/notes/todo.txt", b"keep")
    cfg = planar3_config(tmp_path, 240)
    line = _one_line(*run_cli(map_argv(cfg, out, 24) + ["--overwrite"], capsys)[::2])
    assert f"{out}/notes/todo.txt: not a file dcmap wrote" in line
    fs.rm(f"{BUCKET}/runs/ow/notes/todo.txt")
    code, _, e = run_cli(map_argv(cfg, out, 24), capsys)
    assert code == 0, e
    fs.pipe_file(f"{BUCKET}/runs/ow/notes/todo.txt", b"keep")
    code, _, e = run_cli(
        map_argv(planar3_config(tmp_path, 240, seed=9, name="cfg9.toml"), out, 24) + ["--overwrite"], capsys
    )
    assert code == 0, e
    assert fs.cat_file(f"{BUCKET}/runs/ow/notes/todo.txt") == b"keep"
    man = json.loads(fs.cat_file(f"{BUCKET}/runs/ow/manifest.json"))
    assert man["status"] == "complete" and all("md5" in v for v in man["checksums"].values())
    code, o, e = run_cli(["verify", "planar3", "--out", out], capsys)
    assert code == 0, e

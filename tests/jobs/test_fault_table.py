"""Every writing command through one fault table (issue 32): kill mid-write, a full disk, a foreign
file in the way, a concurrent writer; and the output protocol's promises that go with them.

- The map (joint and task-space, :data:`WRITERS`): killed and on a full disk between two part
  writes, then resumed equal to a clean run; a foreign file in the way of ``--overwrite``; a
  concurrent writer; an unchanged ``--overwrite`` touches nothing; three flipped bytes are
  caught; a worker SIGKILLed mid-run is survived.
- The derived outputs (:data:`DERIVED`: stats, record, plot, plot --config-id, report, compare,
  select, voxels, check, place, retime) at ``derived.before-manifest`` (every file written, the
  lock held, no manifest yet), on one small planar3 map built once (copied per test): killed, the
  output is whole or absent (its manifest checked against the files' CRC-32 here; ``verify`` says
  so) and the same command completes it, ``verify`` calling it current; a full disk is one
  ``error:`` line, exit 2, no half output with a manifest; a user's file in the way is refused,
  every byte untouched, and so is a user's file of the very name ``record``, ``report``,
  ``select`` and ``plot --config-id`` write (no dcmap manifest lists it); a second writer is
  refused naming the first's pid.
- The named files (:data:`NAMED`: ``init ROBOT --to F --force``, ``init --urdf``, ``query
  --output``) killed or full before their rename keep the old bytes and re-run to the new file
  (``init`` leaving no temporary file);
  ``init`` without ``--force`` and ``query --output`` inside a run refuse, touching nothing. A
  named file is one rename: no concurrent column.

Faults are events (``DCMAP_FAULT``), never
sleeps; a killed or paused writer runs in its own process (``proc_cli``), the others in-process.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
from polars.testing import assert_frame_equal

from pipeline.jobs.maprun import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import (
    ROOT,
    Run,
    copy_run,
    one_line_refusal,
    run_cli,
    small_config,
    small_run,
    task_config,
    wait_for_path,
)
from tests.helpers.placement import place_config

pytestmark = pytest.mark.slow

TASK_GRID = (
    '[grid]\nkind = "task"\nbox = { x = [0.3, 0.5], y = [-0.1, 0.1], z = [0.0, 0.2], step = 0.1 }\n'
    'orientations = "any"\norientation_count = 2\nseeds = 4\n'
)


@pytest.fixture
def cli(proc_cli):
    """The writers of the fault table run as real processes (kills, pauses, a concurrent holder)."""
    return proc_cli


@dataclass(frozen=True)
class Writer:
    """A writing command of the fault table.

    ``build(tmp)``: its config, written into ``tmp``; ``clean(cfg, out)``: writes its complete
    output in-process, with no fault (the reference); ``prepare(ref, out)``: what ``out`` holds
    before the command runs (its inputs: a map for a derived output); ``argv(cfg, out)``: the
    command; ``verify``: the robot name ``verify`` takes; ``keys``: per dataset it writes, the
    columns that order its rows (compared with the reference); ``write_step``: the
    ``pipeline.faults`` step it reaches between two part writes, ``fault_at`` the time it reaches
    it there; ``state(out)``: what its output says; ``after``: per fault of :data:`FAULTS` it
    goes through, the ``state`` its output must then be in. A map (``kind == "map"``) also has
    ``hold_step``, a step reached while it holds its lock after its first task, and
    ``replace``, extra arguments that make it another run (so that ``--overwrite`` replaces)."""

    name: str
    kind: str
    build: Callable[[Path], Path]
    clean: Callable[[Path, Path], None]
    prepare: Callable[[Path, Path], None]
    argv: Callable[[Path, Path], list]
    verify: str
    keys: dict[str, list[str]]
    write_step: str
    fault_at: int
    state: Callable[[Path], str]
    after: dict[str, str]
    hold_step: str = ""
    replace: tuple[str, ...] = ()


def _joint_config(tmp: Path) -> Path:
    return small_config(tmp)  # PUMA 560, 24 configurations, chunk 5: 5 chunks x 2 sets


def _task_config(tmp: Path) -> Path:
    return task_config(tmp, TASK_GRID)  # 27 voxels x 2 orientations


def _map(robot: str, chunk: int) -> Callable[[Path, Path], None]:
    def clean(cfg: Path, out: Path) -> None:
        run_map(robot, str(cfg), out, options=MapOptions(scheduler="sync", chunk=chunk, progress=False))

    return clean


def _nothing(ref: Path, out: Path) -> None:
    pass


def _map_status(out: Path) -> str:
    return json.loads((out / "manifest.json").read_text())["status"]


def _map_writer(
    name: str, build: Callable[[Path], Path], robot: str, chunk: int, keys: dict[str, list[str]], other_chunk: int
) -> Writer:
    """A row of the map command (``--chunk chunk``; ``--chunk other_chunk`` is another run)."""
    return Writer(
        name=name,
        kind="map",
        build=build,
        clean=_map(robot, chunk),
        prepare=_nothing,
        argv=lambda cfg, out: ["map", cfg, "--out", out, "--scheduler", "sync", "--chunk", str(chunk), "--quiet"],
        verify=robot,
        keys=keys,
        write_step="map.write-part",
        fault_at=4,
        state=_map_status,
        after={"kill mid-write": "running", "full disk": "failed"},
        hold_step="map.chunk_done",
        replace=("--chunk", str(other_chunk)),
    )


BY_CONFIG = ["actuator_set", "config_id"]

WRITERS = [
    _map_writer("map-joint", _joint_config, "puma560", 5, {"capability": BY_CONFIG, "dcc": BY_CONFIG}, 4),
    _map_writer(
        "map-task",
        _task_config,
        "puma560_task",
        18,
        {"capability": BY_CONFIG, "voxels": ["actuator_set", "voxel_id"], "taskspace": ["pose_id", "branch"]},
        24,
    ),
]
MAPS = [w for w in WRITERS if w.kind == "map"]


@dataclass(frozen=True)
class Fault:
    """A fault of the table: ``action`` (of ``pipeline.faults``) at the writer's ``write_step``;
    ``returncode`` is what the writer then exits with (-9: SIGKILLed); ``line`` (if given) must be
    in its one ``error:`` line."""

    action: str
    returncode: int
    line: str | None = None

    def env(self, w: Writer) -> dict[str, str]:
        return {"DCMAP_FAULT": f"{w.write_step}@{w.fault_at}:{self.action}"}


FAULTS = {
    "kill mid-write": Fault(action="kill", returncode=-9),
    "full disk": Fault(action="fail", returncode=2, line="no space left on the device"),
}


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """Per writer: (its config, its complete output written in-process, with no fault)."""
    runs = {}
    for w in WRITERS:
        tmp = tmp_path_factory.mktemp(w.name)
        cfg = w.build(tmp)
        w.clean(cfg, tmp / "out")
        runs[w.name] = (cfg, tmp / "out")
    return runs


def _frames(w: Writer, out: Path) -> dict[str, pl.DataFrame]:
    return {ds: pl.read_parquet(sorted((out / ds).glob("part-*.parquet"))).sort(k) for ds, k in w.keys.items()}


def _tree(out: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every file under ``out`` (symlinks as links) but the run lock: its size, mtime (ns) and bytes."""
    got = {}
    for p in sorted(out.rglob("*")):
        if p.name != ".lock" and (p.is_symlink() or p.is_file()):  # .lock: each run's pid
            st = p.lstat()
            got[str(p.relative_to(out))] = (st.st_size, st.st_mtime_ns, b"" if p.is_symlink() else p.read_bytes())
    return got


def _temp_files(out: Path) -> list[Path]:
    return [p for p in out.rglob(".*") if ".tmp-" in p.name]


def _complete_and_verified(cli, w: Writer, out: Path, ref: Path) -> None:
    assert _map_status(out) == "complete"
    r = cli("verify", w.verify, "--out", out)
    assert r.returncode == 0, r.stderr
    for ds, frame in _frames(w, out).items():
        assert_frame_equal(frame, _frames(w, ref)[ds], check_exact=True)


@pytest.mark.parametrize(
    ("w", "fault"),
    [(w, f) for w in WRITERS for f in sorted(FAULTS) if f in w.after],
    ids=lambda x: getattr(x, "name", x),
)
def test_a_fault_mid_write_leaves_an_output_the_same_command_completes(cli, clean, tmp_path, w, fault):
    """A crash or a full disk between two part writes: the output says so (a map: ``running``
    when crashed, ``failed`` with the reason; a derived output: absent, never half new), no
    temporary file is left once re-run, and the same command completes it, equal to a run
    without the fault."""
    cfg, ref = clean[w.name]
    f = FAULTS[fault]
    out = tmp_path / "out"
    w.prepare(ref, out)
    r = cli(*w.argv(cfg, out), env=f.env(w))
    assert r.returncode == f.returncode, r.stderr
    if f.line is not None:
        assert f.line in one_line_refusal(r)
        assert _temp_files(out) == []
    assert w.state(out) == w.after[fault]
    r = cli(*w.argv(cfg, out))
    assert r.returncode == 0, r.stderr
    assert _temp_files(out) == []
    _complete_and_verified(cli, w, out, ref)


def _foreign_parquet(out: Path, w: Writer) -> Path:
    """A user's plain Polars Parquet file named like a part, where the map writes its parts."""
    p = out / "capability" / "part-mine-000000.parquet"
    pl.DataFrame({"a": [1.0, 2.0]}).write_parquet(p)
    return p


def _other_run_backup(out: Path, w: Writer) -> Path:
    """A user's backup of a part of another run (dcmap's metadata, another fingerprint)."""
    src = sorted((out / "capability").glob("part-*.parquet"))[0]
    t = pq.read_table(src)
    dst = out / "mybackup" / "part-original-000000.parquet"
    dst.parent.mkdir()
    pq.write_table(t.replace_schema_metadata(dict(t.schema.metadata) | {b"dcmap.fingerprint": b"0" * 64}), dst)
    return dst


def _symlinked_part(out: Path, w: Writer) -> Path:
    """A part replaced by a symlink to a file elsewhere (another run's part, the user's)."""
    part = sorted((out / "capability").glob("part-*.parquet"))[0]
    target = out.parent / "elsewhere.parquet"
    shutil.copyfile(part, target)
    part.unlink()
    part.symlink_to(target)
    return part


def _symlinked_dataset_folder(out: Path, w: Writer) -> Path:
    """A dataset folder that is a symlink to another directory (the map would write through it)."""
    folder = out / "capability"
    target = out.parent / "elsewhere"
    shutil.move(folder, target)
    folder.symlink_to(target, target_is_directory=True)
    return folder


PLANTS = [_foreign_parquet, _other_run_backup, _symlinked_part, _symlinked_dataset_folder]


@pytest.mark.parametrize("plant", PLANTS, ids=lambda f: f.__name__)
@pytest.mark.parametrize("w", MAPS, ids=lambda w: w.name)
def test_overwrite_with_a_foreign_file_in_the_way_refuses_and_touches_nothing(cli, clean, tmp_path, w, plant):
    """``--overwrite`` of another run removed a user's files it could not prove were dcmap's (a
    backup of another run's part; data lost). Now: one line naming the file, exit 2, every byte
    of the output as it was."""
    cfg, ref = clean[w.name]
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    foreign = plant(out, w)
    before, elsewhere = _tree(out), _tree(out.parent / "elsewhere") if (out.parent / "elsewhere").exists() else {}
    line = one_line_refusal(cli(*w.argv(cfg, out), *w.replace, "--overwrite"))
    assert str(foreign) in line and ("not a file dcmap wrote" in line or "symlink" in line), line
    assert _tree(out) == before
    assert (_tree(out.parent / "elsewhere") if elsewhere else {}) == elsewhere


def _pause_env(step: str, marks: Path, go: Path) -> dict[str, str]:
    """A writer that pauses at the first ``step`` (holding its lock) until ``go`` exists."""
    return {"DCMAP_FAULT": f"{step}@1:pause", "DCMAP_FAULT_DIR": str(marks), "DCMAP_FAULT_RESUME": str(go)}


def _refused_while_held(holder, mark: Path, go: Path, second: Callable[[], object]) -> str:
    """While ``holder`` (a paused writer process) holds its lock (``mark`` written), run
    ``second``: it must be one ``error:`` line, exit 2 (returned); then the holder resumes and
    completes undisturbed. The holder is killed if anything fails."""
    try:
        wait_for_path(mark, holder, "the first writer to hold its lock")
        assert holder.poll() is None, holder.communicate()
        line = one_line_refusal(second())
        go.touch()
        _, err = holder.communicate(timeout=300)
        assert holder.returncode == 0, err
        return line
    finally:
        if holder.poll() is None:
            os.killpg(holder.pid, signal.SIGKILL)
            holder.wait()


@pytest.mark.parametrize("w", MAPS, ids=lambda w: w.name)
def test_a_concurrent_writer_is_refused_naming_the_holder(cli, clean, tmp_path, w):
    """Two writers on one output: the second refuses at once, naming the first (pid), and the
    first completes undisturbed."""
    cfg, ref = clean[w.name]
    out, marks, go = tmp_path / "out", tmp_path / "marks", tmp_path / "go"
    marks.mkdir()
    holder = cli.start(*w.argv(cfg, out), env=_pause_env(w.hold_step, marks, go))
    line = _refused_while_held(holder, marks / f"{w.hold_step}.1", go, lambda: cli(*w.argv(cfg, out)))
    assert f"another map run (pid {holder.pid} " in line, line
    _complete_and_verified(cli, w, out, ref)


@pytest.mark.parametrize("w", MAPS, ids=lambda w: w.name)
def test_overwrite_of_an_unchanged_run_recomputes_nothing_and_deletes_nothing(cli, clean, tmp_path, w):
    """``map --overwrite`` of the same run deleted the derived outputs and kept the parts. Now it
    deletes nothing and rewrites no part: only the manifest is saved again."""
    cfg, ref = clean[w.name]
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    (out / "notes.txt").write_text("the user's")
    if w.name == "map-joint":  # a derived output too
        assert cli("stats", w.verify, "--out", out, "--scheduler", "sync").returncode == 0
    before = {k: v for k, v in _tree(out).items() if k != "manifest.json"}
    r = cli(*w.argv(cfg, out), "--overwrite")
    assert r.returncode == 0, r.stderr
    assert {k: v for k, v in _tree(out).items() if k != "manifest.json"} == before
    assert cli("verify", w.verify, "--out", out).returncode == 0


def _flip_three_bytes_in_a_value(part: Path, column: str) -> None:
    """Flip three consecutive bytes inside ``column``'s data so that the part still reads, same
    size and footer, with another value in that column only: what a bad disk or copy does."""
    good = part.read_bytes()
    ref = pq.read_table(part)
    meta = pq.ParquetFile(part).metadata.row_group(0)
    col = next(meta.column(i) for i in range(meta.num_columns) if meta.column(i).path_in_schema == column)
    start, end = col.data_page_offset, col.data_page_offset + col.total_compressed_size
    for i in range(end - 3, start + (end - start) // 2, -1):
        data = bytearray(good)
        for k in range(3):
            data[i + k] ^= 0x5A
        part.write_bytes(bytes(data))
        try:
            got = pq.read_table(part)
        except Exception:
            continue
        others = [c for c in ref.column_names if c != column]
        if not got.column(column).equals(ref.column(column)) and got.select(others).equals(ref.select(others)):
            return
    raise AssertionError(f"no readable damage found in {part}:{column}")


@pytest.mark.parametrize("w", MAPS, ids=lambda w: w.name)
def test_three_flipped_bytes_in_a_value_are_caught_by_verify_and_recomputed_by_resume(cli, clean, tmp_path, w):
    """Task-space maps recorded no checksums: three flipped bytes in ``acc_lin_max`` passed
    ``verify`` and resume kept the part. Now every part has a checksum in the manifest."""
    cfg, ref = clean[w.name]
    out = tmp_path / "out"
    shutil.copytree(ref, out)
    man = json.loads((out / "manifest.json").read_text())
    parts = sorted(str(p.relative_to(out)) for ds in w.keys for p in (out / ds).glob("part-*.parquet"))
    assert set(parts) <= set(man["checksums"])
    part = max(sorted((out / "capability").glob("part-*.parquet")), key=lambda p: pq.read_metadata(p).num_rows)
    good = part.read_bytes()
    _flip_three_bytes_in_a_value(part, "acc_lin_max")
    r = cli("verify", w.verify, "--out", out)
    assert r.returncode == 1 and f"{part}: bytes differ from those written (checksum mismatch)" in r.stderr, r.stderr
    r = cli(*w.argv(cfg, out))
    assert r.returncode == 0, r.stderr
    assert part.read_bytes() == good  # computed again, bit-identical
    _complete_and_verified(cli, w, out, ref)


@pytest.mark.parametrize("w", MAPS, ids=lambda w: w.name)
def test_a_worker_sigkilled_at_its_first_task_is_survived(cli, clean, tmp_path, w):
    """A SIGKILLed worker aborted a task-space map (exit 1, manifest left ``running``): its job was
    scattered, and lost with the worker. Both maps now send the job with each task."""
    cfg, ref = clean[w.name]
    out = tmp_path / "out"
    argv = [a for a in w.argv(cfg, out) if a not in ("--scheduler", "sync")]
    env = {"DCMAP_FAULT": "map.task-start:kill-once", "DCMAP_FAULT_ONCE": str(tmp_path / "killed")}
    r = cli(*argv, "--workers", "2", env=env, timeout=600)
    assert (tmp_path / "killed").exists(), "the fault did not fire"
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    _complete_and_verified(cli, w, out, ref)


# ---------------------------------------------------------------------------------------------
# The derived outputs and the named files: one small planar3 map (and its derived outputs) built
# once, copied per test. Each row reaches ``derived.before-manifest`` (every file written, its
# lock held, no manifest yet; ``pipeline.datasets.derived``) mid-write.

STEP = "derived.before-manifest"
PLACE = 'x = [-0.3, -0.2]\ny = [0.0, 0.1]\nstep = 0.1\nz = 0.0\nyaw = [0, 90]\nyaw_step = 90\nunit = "deg"'  # 8 bases


@dataclass(frozen=True)
class Derived:
    """A derived-output writer of the fault table: ``argv(inputs, out)`` its command on the
    folder ``out`` (the map run for ``in_run`` rows, else a folder of its own); ``manifest``: its
    manifest (relative to ``out``); ``foreign``: a user's file (relative to ``out``) where it
    writes, which it must refuse to touch (None: its output is one file, listed in its manifest:
    nothing else is in its way); ``same_name``: a file it writes (relative to ``out``) that a
    user's own file of the same name, with no dcmap manifest, may take (refused, untouched);
    ``killed``: what ``verify`` says of the output once the command was killed mid-write."""

    name: str
    argv: Callable[[dict, Path], list]
    manifest: str
    in_run: bool
    foreign: str | None
    robot: str = "planar3"  # the map it reads: planar3's, or the task-space map's (voxels)
    same_name: str | None = None
    killed: str | None = None


def _traj(path: Path) -> Path:
    t = np.linspace(0.0, 4.0, 21)  # slow: feasible for the original set
    q = np.column_stack([0.1 * np.sin(t / 2), 0.5 + 0.02 * t, -0.4 + 0.02 * t])
    pl.DataFrame({"t": t} | {f"q{j + 1}": q[:, j] for j in range(3)}).write_csv(path)
    return path


DERIVED = [
    Derived("stats", lambda i, o: ["stats", "planar3", "--out", o, "--scheduler", "sync", "-q"],
            "stats/provenance.json", True, "stats/part-my-experiment-2024.parquet"),
    Derived("record", lambda i, o: ["record", "planar3", "--out", o, "-q"],
            "planar3.rrd.provenance.json", True, None, same_name="planar3.rrd",
            killed="planar3.rrd: stale derived output: has no manifest"),
    Derived("plot", lambda i, o: ["plot", "planar3", "--out", o, "-q"],
            "figures/provenance.json", True, "figures/hypersurface_mine.png"),
    Derived("plot-config", lambda i, o: ["plot", "planar3", "--out", o, "--config-id", "4", "-q"],
            "figures/provenance.json", True, "figures/arm_mine.png", same_name="figures/arm_4.png",
            killed="figures: stale derived output: has no manifest"),
    Derived("report", lambda i, o: ["report", o, "-q"], "report.html.provenance.json", True, None,
            same_name="report.html", killed="report.html: stale derived output: has no manifest"),
    Derived("compare", lambda i, o: ["compare", o, "--sets", "original,half", "-q"],
            "compare/provenance.json", True, "compare/part-my-experiment-2024.parquet"),
    Derived("select", lambda i, o: ["select", i["cfg"], "--method", "heuristic", "--q", "0.3,0.5,-0.4", "--catalog",
                                    ROOT / "catalogs" / "seed001_table2.csv", "--out", o / "selection", "-q"],
            "selection/heuristic_single.json", True, "selection/heuristic_single.json",
            same_name="selection/heuristic_single.rrd",
            killed="selection/.heuristic_single.json.pending.json: a `select` was cut short"),
    Derived("voxels", lambda i, o: ["voxels", "puma560_task", "--out", o, "-q"], "figures/provenance.json", True,
            "figures/taskspace_mine.png", robot="puma560_task"),
    Derived("check", lambda i, o: ["check", i["cfg"], i["traj"], "--out", o, "--actuators", "original", "-q"],
            "check/provenance.json", False, "check/part-my-experiment-2024.parquet"),
    Derived("place", lambda i, o: ["place", i["place_cfg"], ROOT / "configs" / "place" / "puma560_cell_task.csv",
                                   "--out", o, "--no-figure", "-q"],
            "place/provenance.json", False, "place/part-my-experiment-2024.parquet"),
    Derived("retime", lambda i, o: ["retime", i["cfg"], i["traj"], "--out", o, "--samples", "50", "-q"],
            "retime/provenance.json", False, "retime/part-my-experiment-2024.parquet"),
]  # fmt: skip


@pytest.fixture(scope="module")
def base(tmp_path_factory, clean) -> dict:
    """The shared planar3 map with every in-run derived output, a copy of the task-space map (for
    ``voxels``), and the other rows' outputs."""
    tmp = tmp_path_factory.mktemp("derived")
    run = small_run(tmp, "planar3", derived=("stats",))
    task = copy_run(Run(*clean["map-task"]), tmp / "task")
    place_cfg = place_config(tmp, "puma560", PLACE, '[[points]]\nname = "transfer"\nacc_lin = 4.0\npayload = 1.0')
    inputs = {
        "run": run,
        "cfg": run.cfg,
        "traj": _traj(tmp / "traj.csv"),
        "tmp": tmp,
        "place_cfg": place_cfg,
        "task": task,
    }
    for d in DERIVED:
        o = (task.out if d.robot == "puma560_task" else run.out) if d.in_run else tmp / d.name
        r = run_cli(d.argv(inputs, o))
        assert r.returncode == 0, (d.name, r.stderr)
        assert (o / d.manifest).exists(), d.name
    return inputs


def _copy(base: dict, d: Derived, dest: Path) -> Path:
    """``dest``'s copy of the output ``d`` writes into (with ``d``'s old, complete output)."""
    if d.in_run:
        return copy_run(base["task" if d.robot == "puma560_task" else "run"], dest).out
    shutil.copytree(base["tmp"] / d.name, dest / "out")
    return dest / "out"


def _whole_or_absent(out: Path, d: Derived) -> str:
    """``absent`` (no manifest) or ``whole`` (every file its manifest lists has the listed size and
    CRC-32, recomputed here with zlib); anything else fails the test (a mix of old and new)."""
    p = out / d.manifest
    if not p.exists():
        return "absent"
    doc = json.loads(p.read_text())
    files = (doc.get("provenance") or doc)["files"]
    root = p.parent if "provenance" in doc else out
    for rel, rec in files.items():
        data = (root / rel).read_bytes()
        assert len(data) == rec["bytes"] and f"{zlib.crc32(data) & 0xFFFFFFFF:08x}" == rec["crc32"], (d.name, rel)
    return "whole"


def _current(base: dict, d: Derived, out: Path) -> None:
    """The same command (in-process) completes the output; ``verify`` calls an in-run one current."""
    r = run_cli(d.argv(base, out))
    assert r.returncode == 0, r.stderr
    assert _whole_or_absent(out, d) == "whole"
    if d.in_run:  # verify calls it current (an output drawn from it may be stale: plot -> report)
        r = run_cli(["verify", d.robot, "--out", out])
        output = str(out / d.manifest.replace(".provenance.json", "").replace("/provenance.json", ""))
        assert not [line for line in (r.stdout + r.stderr).splitlines() if output in line], r.stdout + r.stderr
        assert r.returncode == 0 or d.name.startswith("plot"), r.stdout + r.stderr


@pytest.mark.parametrize("d", DERIVED, ids=lambda d: d.name)
def test_a_derived_writer_killed_mid_write_leaves_it_whole_or_absent_and_reruns_to_current(proc_cli, base, tmp_path, d):
    """A kill between the last file and the manifest: the output is absent (its old manifest went
    first), never the old manifest over new files; the same command completes it."""
    out = _copy(base, d, tmp_path)
    r = proc_cli(*d.argv(base, out), env={"DCMAP_FAULT": f"{STEP}:kill"})
    assert r.returncode == -9, r.stderr
    assert _whole_or_absent(out, d) == "absent"
    if d.killed is not None:
        r = run_cli(["verify", d.robot, "--out", out])
        assert r.returncode == 1 and f"{out}/{d.killed}" in r.stdout + r.stderr, r.stdout + r.stderr
    _current(base, d, out)
    assert not {"kept", "folder"} & set(json.loads((out / d.manifest).read_text()))  # no journal keys in it


@pytest.mark.parametrize("d", DERIVED, ids=lambda d: d.name)
def test_a_derived_writer_on_a_full_disk_says_one_line_and_leaves_no_half_output(base, tmp_path, d):
    """ENOSPC mid-write: one ``error:`` line, exit 2, no manifest over a half-written output."""
    out = _copy(base, d, tmp_path)
    line = one_line_refusal(run_cli(d.argv(base, out), env={"DCMAP_FAULT": f"{STEP}:fail"}))
    assert "no space left on the device" in line, line
    assert _whole_or_absent(out, d) == "absent"
    _current(base, d, out)


@pytest.mark.parametrize("d", [d for d in DERIVED if d.foreign], ids=lambda d: d.name)
def test_a_derived_writer_refuses_a_foreign_file_in_its_way_and_touches_nothing(base, tmp_path, d):
    """A user's file where the command writes (not in its manifest, no dcmap metadata): one
    ``error:`` line naming it, exit 2, every byte of the folder as it was."""
    assert d.foreign is not None
    out = _copy(base, d, tmp_path)
    foreign = out / d.foreign
    foreign.parent.mkdir(parents=True, exist_ok=True)
    foreign.unlink(missing_ok=True)
    if foreign.suffix == ".parquet":
        pl.DataFrame({"a": [1.0, 2.0]}).write_parquet(foreign)
    else:
        foreign.write_bytes(b"the user's own file\n")
    before = _tree(out)
    line = one_line_refusal(run_cli(d.argv(base, out)))
    assert Path(d.foreign).name in line and "is not dcmap's" in line, line
    assert _tree(out) == before


@pytest.mark.parametrize("d", [d for d in DERIVED if d.same_name], ids=lambda d: d.name)
def test_a_users_file_of_the_same_name_without_a_manifest_is_refused_and_untouched(base, tmp_path, d):
    """``record``, ``report`` and ``select`` replaced a user's own ``planar3.rrd``, ``report.html``
    or ``heuristic_single.rrd`` (no dcmap manifest lists it, no cut-short run journalled it), and
    ``plot --config-id 4`` a user's ``figures/arm_4.png``. Now: one ``error:`` line naming it,
    exit 2, every byte of the folder as it was."""
    assert d.same_name is not None
    out = _copy(base, d, tmp_path)
    (out / d.manifest).unlink()
    mine = out / d.same_name
    mine.write_bytes(b"the user's own file\n")
    before = _tree(out)
    line = one_line_refusal(run_cli(d.argv(base, out)))
    assert f"{Path(d.same_name).name} " in line and "is not dcmap's" in line, line
    assert _tree(out) == before


@pytest.mark.parametrize("d", DERIVED, ids=lambda d: d.name)
def test_a_concurrent_derived_writer_is_refused_naming_the_holder(proc_cli, base, tmp_path, d):
    """Two writers of one output: the second refuses at once, naming the first (pid); the first
    completes, whole."""
    out, marks, go = _copy(base, d, tmp_path), tmp_path / "marks", tmp_path / "go"
    holder = proc_cli.start(*d.argv(base, out), env=_pause_env(STEP, marks, go))
    line = _refused_while_held(holder, marks / f"{STEP}.1", go, lambda: run_cli(d.argv(base, out)))
    assert f"(pid {holder.pid} " in line, line
    assert _whole_or_absent(out, d) == "whole"


def test_map_overwrite_knows_the_files_of_a_select_cut_short(proc_cli, base, tmp_path):
    """A ``select`` killed before its report leaves its recording and its journal in
    ``selection/``; the journal names them relative to that folder, and records where it lies, so
    ``map --overwrite`` of the run (rooted one folder up) knows them as dcmap's, and a changed map
    removes them with the rest of the old run (it used to read the journal's names from the run's
    folder, find nothing there, and leave the recording beside the new run as not dcmap's)."""
    d = next(x for x in DERIVED if x.name == "select")
    out = _copy(base, d, tmp_path)
    r = proc_cli(*d.argv(base, out), env={"DCMAP_FAULT": f"{STEP}:kill"})
    assert r.returncode == -9, r.stderr
    sel = out / "selection"
    assert (sel / ".heuristic_single.json.pending.json").exists() and (sel / "heuristic_single.rrd").exists()
    assert not (sel / "heuristic_single.json").exists()
    code, _, err = run_cli(["map", base["cfg"], "--out", out, "--overwrite", "--scheduler", "sync", "-q"])
    assert code == 0, err  # unchanged: nothing recomputed, nothing refused
    changed = base["cfg"].with_name("changed.toml")
    changed.write_text(base["cfg"].read_text().replace("seed = ", "seed = 1", 1))
    assert changed.read_text() != base["cfg"].read_text()
    code, _, err = run_cli(["map", changed, "--out", out, "--overwrite", "--scheduler", "sync", "-q"])
    assert code == 0, err
    assert not (sel / "heuristic_single.rrd").exists() and not (sel / ".heuristic_single.json.pending.json").exists()


def test_a_file_of_a_rewrite_cut_short_that_the_next_run_does_not_make_is_removed(proc_cli, base, tmp_path):
    """A ``check`` killed after writing its figure journals ``check.png``; the next ``check
    --no-figure`` completes without making it, so it removes it (it was left behind, out of the new
    manifest and journal, and the next ``check`` with its figure refused it as not dcmap's)."""
    d = next(x for x in DERIVED if x.name == "check")
    out = _copy(base, d, tmp_path)
    r = proc_cli(*d.argv(base, out), env={"DCMAP_FAULT": f"{STEP}:kill"})
    assert r.returncode == -9, r.stderr
    assert (out / "check.png").exists()
    code, _, err = run_cli([*d.argv(base, out), "--no-figure"])
    assert code == 0, err
    assert not (out / "check.png").exists()
    code, _, err = run_cli(d.argv(base, out))
    assert code == 0, err
    assert _whole_or_absent(out, d) == "whole" and (out / "check.png").exists()


def test_voxels_refuses_a_users_file_in_place_of_its_recording(base, tmp_path):
    """``voxels`` wrote ``ROBOT_taskspace.rrd`` by hand (manifest dropped, file replaced): a user's
    own file of that name, with no manifest listing it, was overwritten. Now it goes through the
    protocol: one ``error:`` line naming it, its bytes unchanged."""
    d = next(x for x in DERIVED if x.name == "voxels")
    out = _copy(base, d, tmp_path)
    (rrd,) = out.glob("*_taskspace.rrd")
    rrd.with_name(rrd.name + ".provenance.json").unlink()
    rrd.write_bytes(b"the user's own file\n")
    line = one_line_refusal(run_cli(d.argv(base, out)))
    assert f"{rrd.name} " in line and "is not dcmap's" in line, line
    assert rrd.read_bytes() == b"the user's own file\n"


def test_plot_and_voxels_share_the_lock_of_the_figures_they_both_write(proc_cli, base, tmp_path):
    """``voxels`` and ``plot --config-id`` both write ``figures/`` and its manifest: while one
    holds the output, the other is refused at once, naming the holder; the first completes, whole
    (they took a lock each before, and could interleave their manifests)."""
    d = next(x for x in DERIVED if x.name == "voxels")
    out, marks, go = _copy(base, d, tmp_path), tmp_path / "marks", tmp_path / "go"
    holder = proc_cli.start(*d.argv(base, out), env=_pause_env(STEP, marks, go))
    plot = ["plot", d.robot, "--out", out, "--config-id", "0", "-q"]
    line = _refused_while_held(holder, marks / f"{STEP}.1", go, lambda: run_cli(plot))
    assert f"(pid {holder.pid} " in line and "`plot` or `voxels`" in line, line
    assert _whole_or_absent(out, d) == "whole"


# ---------------------------------------------------------------------------------------------
# The named files: `init` (a config) and `query --output` (a Parquet file). A named file is one
# atomic replace, so a concurrent writer has nothing to mix (the last rename wins): no lock, no
# concurrent column. The fault step is the moment the new file is whole beside the old one.


@dataclass(frozen=True)
class Named:
    """A writer of one named file: ``argv(inputs, file)``, its fault ``step``, and ``loads(file)``
    (the complete new file is what the command promises: a config that loads, a Parquet file)."""

    name: str
    argv: Callable[[dict, Path], list]
    step: str
    loads: Callable[[Path], object]


def _load(p: Path) -> object:
    from pipeline.api import load_config

    return load_config(str(p))


NAMED = [
    Named("init", lambda i, f: ["init", "planar3", "--to", f, "--force"], "init.before-rename", _load),
    Named("init-urdf", lambda i, f: ["init", "--urdf", "erd:ur_description/urdf/ur3_robot.urdf", "--frame", "tool0",
                                     "--to", f, "--force", "-q"], "atomic.before-rename", _load),
    Named("query-output", lambda i, f: ["query", i["run"].out, "SELECT config_id FROM capability", "--format",
                                        "parquet", "--output", f.with_suffix(".parquet")], "atomic.before-rename",
          lambda f: pl.read_parquet(f.with_suffix(".parquet"))),
]  # fmt: skip


def _old_file(tmp: Path, n: Named) -> Path:
    """The file ``n`` replaces, with the user's old bytes (its name as ``n`` writes it)."""
    f = tmp / "precious.toml"
    target = f.with_suffix(".parquet") if n.name == "query-output" else f
    target.write_bytes(b"the user's old file\n")
    return f


@pytest.mark.parametrize("fault", ["kill", "fail"])
@pytest.mark.parametrize("n", NAMED, ids=lambda n: n.name)
def test_a_named_file_killed_or_full_keeps_the_old_file_and_reruns_to_the_new(proc_cli, base, tmp_path, n, fault):
    """``init --urdf … --to precious.toml --force`` that failed removed ``precious.toml``. Now a
    kill or a full disk while the new file is written leaves the old bytes, and the same command
    then replaces it whole."""
    f = _old_file(tmp_path, n)
    target = f.with_suffix(".parquet") if n.name == "query-output" else f
    r = proc_cli(*n.argv(base, f), env={"DCMAP_FAULT": f"{n.step}:{fault}"})
    if fault == "kill":
        assert r.returncode == -9, r.stderr
    else:
        assert "no space left on" in one_line_refusal(r).lower()
    assert target.read_bytes() == b"the user's old file\n"
    r = run_cli(n.argv(base, f))
    assert r.returncode == 0, r.stderr
    n.loads(f)
    if fault == "fail" or n.name.startswith("init"):  # a killed init's temporary file: removed by the next init
        assert [p.name for p in tmp_path.iterdir() if ".tmp-" in p.name] == []


@pytest.mark.parametrize("n", [n for n in NAMED if n.name.startswith("init")], ids=lambda n: n.name)
def test_init_refuses_an_existing_file_without_force_and_touches_nothing(base, tmp_path, n):
    f = _old_file(tmp_path, n)
    line = one_line_refusal(run_cli([a for a in n.argv(base, f) if a != "--force"]))
    assert "exists; use --force" in line, line
    assert f.read_bytes() == b"the user's old file\n"


def test_query_output_into_the_run_is_refused_and_touches_nothing(base, tmp_path):
    """``query … --output RUN/manifest.json`` replaced the run's manifest with Parquet."""
    run = copy_run(base["run"], tmp_path)
    before = _tree(run.out)
    argv = ["query", run.out, "SELECT config_id FROM capability", "--format", "parquet", "--output"]
    line = one_line_refusal(run_cli([*argv, run.out / "manifest.json"]))
    assert "inside the map run folder" in line, line
    assert _tree(run.out) == before

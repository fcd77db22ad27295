"""Derived outputs are fresh only against the exact inputs they read (the parts' checksums, the
stats they drew), and one writer per output: `stats --allow-partial` on 3 of 10 parts is stale
once the map has its 10 parts, figures of old stats are stale once the stats are rebuilt, and of
two `stats` runs on one folder the second refuses, naming the holder."""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import pause_at, planar2_config, run_cli, wait_for


@pytest.fixture(scope="module")
def full(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("inputs")
    out = tmp / "run"
    run_map(planar2_config(tmp, count=20, chunk=2), out=out, options=MapOptions(scheduler="sync", progress=False))
    return out


def ok(res: tuple[int, str, str]) -> str:
    code, out, err = res
    assert code == 0, err
    return out


def partial_copy(full: Path, dest: Path, keep: int) -> list[Path]:
    """A copy of the map with only its first ``keep`` parts and status "interrupted" (a map cut
    short); returns the parts held back (put them back to "finish" the map)."""
    shutil.copytree(full, dest)
    held = dest.parent / "held"
    held.mkdir()
    moved = []
    for ds in ("capability", "dcc"):
        (held / ds).mkdir()
        for p in sorted((dest / ds).glob("part-*.parquet"))[keep:]:
            moved.append(Path(shutil.move(p, held / ds / p.name)))
    doc = json.loads((dest / "manifest.json").read_text())
    doc["status"] = "interrupted"
    (dest / "manifest.json").write_text(json.dumps(doc))
    return moved


def finish(dest: Path, full: Path, moved: list[Path]) -> None:
    for p in moved:
        shutil.move(p, dest / p.parent.name / p.name)
    shutil.copy(full / "manifest.json", dest / "manifest.json")


def test_partial_stats_and_figures_are_stale_once_the_map_finishes(full, tmp_path, capsys):
    out = tmp_path / "run"
    moved = partial_copy(full, out, keep=3)
    ok(run_cli(["stats", "planar2", "--out", out, "--scheduler", "sync", "--allow-partial"], capsys))
    ok(run_cli(["plot", "planar2", "--out", out, "--allow-partial"], capsys))
    prov = json.loads((out / "stats" / "provenance.json").read_text())
    assert sorted(prov["inputs"]) == [f"capability/{p.name}" for p in sorted((out / "capability").iterdir())]
    finish(out, full, moved)  # the map completes: 10 parts
    code, _, err = run_cli(["verify", "planar2", "--out", out], capsys)
    assert code == 1 and "stats: stale derived output" in err and "figures: stale derived output" in err
    ok(run_cli(["stats", "planar2", "--out", out, "--scheduler", "sync"], capsys))
    code, _, err = run_cli(["verify", "planar2", "--out", out], capsys)  # the figures still read 3 parts
    assert code == 1 and "figures: stale derived output" in err and "stats: stale" not in err, err
    code, _, err = run_cli(["report", out], capsys)
    assert code == 2 and "figures: stale" in err and not (out / "report.html").exists()
    ok(run_cli(["plot", "planar2", "--out", out], capsys))
    assert "derived outputs current" in ok(run_cli(["verify", "planar2", "--out", out], capsys))


def test_a_part_rewritten_with_other_bytes_makes_its_stats_stale(full, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(full, out)
    ok(run_cli(["stats", "planar2", "--out", out, "--scheduler", "sync"], capsys))
    doc = json.loads((out / "manifest.json").read_text())
    key = sorted(k for k in doc["checksums"] if k.startswith("capability/"))[0]
    doc["checksums"][key]["crc32"] = "00000000"  # the map part was computed again, other bytes
    (out / "manifest.json").write_text(json.dumps(doc))
    code, _, err = run_cli(["query", out, "SELECT COUNT(*) FROM stats"], capsys)
    assert code == 2 and f"its input {key} changed since" in err


def test_a_second_stats_on_one_folder_is_refused_naming_the_holder(proc_cli, full, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(full, out)
    marks = tmp_path / "marks"
    marks.mkdir()
    first = proc_cli.start("stats", "planar2", "--out", out, "--scheduler", "sync",
                      env=pause_at(marks, "stats.part_done", 1))  # fmt: skip
    try:
        wait_for(lambda: (marks / "stats.part_done.1").exists() or first.poll() is not None, "the first stats")
        assert first.poll() is None, first.stderr.read() if first.stderr else ""
        code, _, err = run_cli(["stats", "planar2", "--out", out, "--scheduler", "sync"], capsys)
        assert code == 2 and err.count("\n") == 1
        assert f"another `stats` (pid {first.pid} on" in err and ".stats.lock" in err, err
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.wait()
    ok(run_cli(["stats", "planar2", "--out", out, "--scheduler", "sync"], capsys))  # the kernel dropped its lock
    assert "derived outputs current" in ok(run_cli(["verify", "planar2", "--out", out], capsys))


def test_a_part_checksummed_after_the_output_was_built_is_named_as_such_not_as_changed(full, tmp_path):
    """A derived output built while the map's manifest had no checksum of a part (a map killed
    before its checksum save records sizes only) is stale once the map records the checksum, and
    the line says why: the part cannot be shown to be the same, not that its bytes changed."""
    from pipeline.datasets.derived import input_records, inputs_problem
    from pipeline.datasets.manifest import Manifest

    run = tmp_path / "run"
    shutil.copytree(full, run)
    man = Manifest.load(run)
    doc = json.loads((run / "manifest.json").read_text())
    doc.pop("checksums", None)  # the manifest as a map killed before its checksum save leaves it
    (run / "manifest.json").write_text(json.dumps(doc))
    before = input_records(run, Manifest.load(run))
    part = sorted(before)[0]
    size = (run / part).stat().st_size  # the token is the part's size, read from the file itself
    assert before[part] == f"bytes:{size}"
    line = inputs_problem(run, man, before)  # the map's manifest with its checksums again
    assert line is not None and line.startswith(f"its input {part} had no checksum in the map's manifest"), line
    assert "changed since" not in line

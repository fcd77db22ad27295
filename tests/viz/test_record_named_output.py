"""``record --output FILE.rrd`` outside the run (issue 32): the file is a derived output of its own,
its manifest ``FILE.rrd.provenance.json`` and (while it is written) its journal beside it. A
user's own ``FILE.rrd`` there (no dcmap manifest lists it) is refused, untouched; the file a
killed ``record`` left (journalled) and the previous recording (listed) are replaced."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import ok, one_line_refusal, run_cli, small_run


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    return small_run(tmp_path_factory.mktemp("named"), "planar3")


def _record(run, rrd: Path) -> list:
    return ["record", "planar3", "--out", run.out, "--output", rrd, "--max-configs", "4", "-q"]


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_record_refuses_a_users_rrd_of_the_same_name_outside_the_run(run, tmp_path):
    rrd = tmp_path / "copies" / "mine.rrd"
    rrd.parent.mkdir()
    rrd.write_bytes(b"the user's own recording\n")
    line = one_line_refusal(run_cli(_record(run, rrd)))
    assert "mine.rrd is not dcmap's" in line, line
    assert rrd.read_bytes() == b"the user's own recording\n"
    assert sorted(p.name for p in rrd.parent.iterdir()) == ["mine.rrd"]


def test_record_output_replaces_its_own_recording_and_the_one_a_killed_record_left(run, tmp_path, proc_cli):
    rrd = tmp_path / "copies" / "k.rrd"
    ok(run_cli(_record(run, rrd)))
    prov = json.loads((tmp_path / "copies" / "k.rrd.provenance.json").read_text())
    assert list(prov["files"]) == ["k.rrd"] and prov["command"] == "record"
    ok(run_cli(_record(run, rrd)))  # its own, listed in its manifest
    r = proc_cli(*_record(run, rrd), env={"DCMAP_FAULT": "derived.before-manifest:kill"})
    assert r.returncode == -9, r.stderr
    assert not (tmp_path / "copies" / "k.rrd.provenance.json").exists()
    assert _hidden(rrd.parent) == [".k.rrd.provenance.json.pending.json"]  # the journal proves k.rrd is record's
    ok(run_cli(_record(run, rrd)))
    assert _hidden(rrd.parent) == [] and (tmp_path / "copies" / "k.rrd.provenance.json").exists()
    r = run_cli(["verify", "planar3", "--out", run.out])
    assert r.returncode == 0, r.stdout + r.stderr


def _recording(path: Path, application_id: str) -> None:
    """A real Rerun recording at ``path`` (one point), written by Rerun itself under ``application_id``."""
    import rerun as rr

    rec = rr.RecordingStream(application_id, send_properties=False)
    rec.save(str(path))
    rec.log("p", rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.flush()
    rec.disconnect()


def test_record_proves_a_recording_is_dcmaps_by_its_content_not_its_name(run, tmp_path):
    """Without a manifest, a recording is ``record``'s to replace only when its content says
    dcmap wrote it (Rerun's application id, read back with Rerun's reader): an older dcmap's
    recording is replaced, a user's own Rerun recording of the same name is refused, untouched."""
    from rerun.chunk import RrdReader

    rrd = tmp_path / "c" / "r.rrd"
    rrd.parent.mkdir()
    _recording(rrd, "my-own-app")
    assert [s.application_id for s in RrdReader(str(rrd)).recordings()] == ["my-own-app"]
    before = rrd.read_bytes()
    line = one_line_refusal(run_cli(_record(run, rrd)))
    assert "r.rrd is not dcmap's" in line, line
    assert rrd.read_bytes() == before
    _recording(rrd, "dcmap")  # as an older dcmap left it: no manifest beside it
    ok(run_cli(_record(run, rrd)))
    assert json.loads((rrd.parent / "r.rrd.provenance.json").read_text())["command"] == "record"
    assert RrdReader(str(rrd)).recordings()[0].recording_id.startswith("dcmap-planar3-")

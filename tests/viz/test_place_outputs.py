"""``dcmap place``'s figure and Rerun recording read back (the candidates, the task poses, the arm
at the best base on the ``task_pose`` timeline), its derived-output manifest, and ``report``'s
section on a run that has a ``place/``."""

from __future__ import annotations

import json
import shutil
from html.parser import HTMLParser

import numpy as np
import polars as pl
import pytest

import pipeline as dc
from pipeline.viz.recording import read_recording
from tests.helpers import ROOT, small_run
from tests.helpers.placement import place_config
from tests.helpers.recordings import rows
from tests.tolerance import assert_close

PLACE = 'x = [-0.3, 0.1]\ny = [-0.2, 0.2]\nstep = 0.1\nz = 0.0\nyaw = [0, 180]\nyaw_step = 90\nunit = "deg"'
TASK = ROOT / "configs" / "place" / "puma560_cell_task.csv"


@pytest.fixture(scope="module")
def placed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("place")
    cfg = place_config(tmp, "puma560", PLACE, '[[points]]\nname = "transfer"\nacc_lin = 4.0\npayload = 1.0')
    return dc.place(cfg, TASK, out=tmp / "out"), tmp / "out"


def test_recording_holds_the_candidates_the_task_and_the_arm_at_the_best_base(placed):
    res, out = placed
    rec = read_recording(out / "place" / "place.rrd")
    cand = [v for _, v in rows(rec["/candidates"], "Points3D:positions", None)][0]
    assert_close(np.array(cand), res.candidates.select(["base_x", "base_y", "base_z"]).to_numpy(), atol=1e-6)
    task = pl.read_csv(TASK)
    poses = [v for _, v in rows(rec["/task/poses"], "Points3D:positions", None)][0]
    assert_close(np.array(poses), task.select(["x", "y", "z"]).to_numpy(), atol=1e-6)
    best = res.best(1).to_dicts()[0]
    t = [v for _, v in rows(rec["/robot"], "Transform3D:translation", None)][0]
    assert_close(np.array(t), [best["base_x"], best["base_y"], best["base_z"]], atol=1e-6)
    joints = sorted(e for e in rec if e.startswith("/robot/joints/joint"))
    assert len(joints) == 6
    for e in joints:  # the arm posed at each task pose's best branch, on the task_pose timeline
        got = rows(rec[e], "Transform3D:quaternion", "task_pose")
        assert [k for k, _ in got] == list(range(task.height))
    moved = rows(rec[joints[0]], "Transform3D:quaternion", "task_pose")
    assert len({tuple(np.round(np.ravel(v), 9)) for _, v in moved}) > 1


def test_place_output_manifest_lists_every_file(placed):
    _, out = placed
    prov = json.loads((out / "place" / "provenance.json").read_text())
    files = ["place/part-000000.parquet", "place/place.png", "place/place.rrd", "place/place.svg"]
    assert sorted(prov["files"]) == files
    assert prov["command"] == "place"
    import pyarrow.parquet as pq

    from pipeline.datasets.schema import place_columns

    schema = pq.read_schema(out / "place" / "part-000000.parquet")
    assert schema.names == [c.name for c in place_columns()]
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units["base_x"] == units["base_y"] == units["base_z"] == "m" and units["base_yaw"] == "rad"
    assert units["margin"] == units["reached"] == "-"
    assert schema.metadata[b"dcmap.dataset"] == b"place"


class _Cells(HTMLParser):
    def __init__(self):
        super().__init__()
        self.numbers: dict[str, float | None] = {}

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "data-key" in a:
            self.numbers[a["data-key"]] = None if a["data-value"] == "null" else float(a["data-value"])


def test_report_has_a_placement_section_when_the_run_has_a_place(tmp_path, placed):
    from pipeline.cli import main

    out = small_run(tmp_path).out
    shutil.copytree(placed[1] / "place", out / "place")
    try:
        main(["report", str(out), "-q"])
    except SystemExit as e:
        assert not e.code
    html = (out / "report.html").read_text()
    assert "Base placement" in html
    p = _Cells()
    p.feed(html)
    best = placed[0].best(1).to_dicts()[0]
    assert_close(p.numbers[f"place/{best['candidate']}/margin"], best["margin"])
    try:  # a place/ in a map run is no problem for verify
        main(["verify", "puma560", "--out", str(out)])
    except SystemExit as e:
        assert not e.code

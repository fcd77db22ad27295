"""Missing mesh files do not stop a map (issue 34): ``init`` + ``map`` + ``record`` of an arm whose
``<visual><mesh filename>`` files are missing succeed; the recording draws the kinematic frames
(each link's axes, a line from each link's origin to its child joint's origin, read back from the
.rrd) instead, and ``record`` says so in exactly one ``note:`` line naming the count and the first
missing file. ``plot --config-id`` and ``show --config-id`` do not need the meshes at all."""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from pipeline.viz.recording import read_recording
from tests.helpers import run_cli

ROOT = Path(__file__).resolve().parents[2]


def _meshless_planar3(tmp: Path) -> Path:
    """planar3's URDF (efforts 40 N·m, speeds 2 rad/s) with its four boxes as missing mesh files."""
    text = (ROOT / "configs/urdf/planar3.urdf").read_text()
    text = re.sub(r'effort="[^"]*" velocity="[^"]*"', 'effort="40.0" velocity="2.0"', text)
    count = iter(range(1, 100))
    text = re.sub(
        r'<geometry><box size="[^"]*"/></geometry>',
        lambda _: f'<geometry><mesh filename="meshes/gone_{next(count)}.stl"/></geometry>',
        text,
    )
    p = tmp / "p.urdf"
    p.write_text(text)
    return p


def _points(batches: list) -> list:
    for b in batches:
        if "LineStrips3D:strips" in b.schema.names:
            return b.column("LineStrips3D:strips").to_pylist()[0][0]
    raise AssertionError("no LineStrips3D:strips")


def test_map_and_record_without_the_mesh_files(tmp_path):
    urdf = _meshless_planar3(tmp_path)
    to, out = tmp_path / "p.toml", tmp_path / "out"
    code, _, err = run_cli(["init", "--urdf", urdf, "--frame", "tip", "--to", to, "--samples", "20"])
    assert code == 0, err
    code, _, err = run_cli(["map", to, "--out", out, "--scheduler", "sync"])
    assert code == 0, err
    code, stdout, err = run_cli(["record", to, "--out", out])
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("note: "), err
    assert "4 visual mesh files not found" in lines[0] and "meshes/gone_1.stl" in lines[0]
    assert "kinematic frames" in lines[0]
    rec = read_recording(out / "p.rrd")
    root = ET.parse(urdf).getroot()
    links = [e.get("name") for e in root.iterfind("link")]
    for link in links:
        names = {n for b in rec[f"/robot/frames/{link}"] for n in b.schema.names}
        assert "TransformAxes3D:axis_length" in names and "CoordinateFrame:frame" in names, names
    for j in root.iterfind("joint"):
        parent, origin = j.find("parent").get("link"), j.find("origin").get("xyz")
        line = _points(rec[f"/robot/frames/{parent}/{j.get('name')}"])
        np.testing.assert_allclose(line, [[0, 0, 0], [float(v) for v in origin.split()]], atol=1e-6)
    assert not any("visual_geometries" in e and "visual_0" in e and "base_link" in e for e in rec)
    # the pose views draw links as cylinders: no meshes needed, no note
    for argv in (["plot", to, "--out", out, "--config-id", 3], ["show", to, "--out", out, "--config-id", 3]):
        code, _, err = run_cli(argv)
        assert code == 0 and "not found" not in err, err


def test_every_mesh_found_draws_no_frames(tmp_path):
    from pipeline.model.robot import load_robot
    from pipeline.viz.arm import load_arm

    arm = load_arm(load_robot("ur5").description)
    assert arm.note is None and arm.meshes


def test_check_recording_draws_frames_and_says_so(tmp_path):
    import polars as pl

    urdf = _meshless_planar3(tmp_path)
    to = tmp_path / "p.toml"
    assert run_cli(["init", "--urdf", urdf, "--frame", "tip", "--to", to, "--samples", "20"])[0] == 0
    t = np.linspace(0.0, 2.0, 21)
    traj = tmp_path / "move.csv"
    pl.DataFrame({"t": t, "q1": -1.5 + 0.1 * t, "q2": 0.2 * t, "q3": 0.1 - 0.1 * t}).write_csv(traj)
    code, _, err = run_cli(["check", to, traj, "--out", tmp_path / "chk", "--no-figure"])
    assert code in (0, 1), err
    lines = [x for x in err.strip().splitlines() if x.startswith(("note: ", "warning: ", "error: "))]
    assert len(lines) == 1 and "4 visual mesh files not found" in lines[0], err
    rec = read_recording(tmp_path / "chk" / "check.rrd")
    assert {"/robot/frames/link1", "/robot/frames/base_link/joint1"} <= set(rec)


def _task_grid(cfg: Path, to: Path) -> Path:
    """``cfg`` with a task-space grid (12 target poses in the x-z plane, one orientation) in ``to``."""
    import tomli_w
    import tomllib

    raw = tomllib.loads(cfg.read_text())
    box = {"x": [0.3, 0.9], "y": [0.0, 0.0], "z": [0.0, 0.4], "step": 0.2}
    raw["grid"] = {"kind": "task", "box": box, "orientations": [[0.0, 0.0, 0.0, 1.0]]}
    raw.pop("levels", None)
    raw["points"] = [p for p in raw.get("points", []) if "vel_lin" not in p]
    to.write_bytes(tomli_w.dumps(raw).encode())
    return to


def test_voxels_recording_says_so(tmp_path):
    urdf = _meshless_planar3(tmp_path)
    to = tmp_path / "p.toml"
    assert run_cli(["init", "--urdf", urdf, "--frame", "tip", "--to", to, "--samples", "20"])[0] == 0
    task, out = _task_grid(to, tmp_path / "t.toml"), tmp_path / "ot"
    code, _, err = run_cli(["map", task, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    code, _, err = run_cli(["voxels", task, "--out", out])
    assert code == 0, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("note: ") and "4 visual mesh files not found" in lines[0], err
    rrd = next(out.glob("*_taskspace.rrd"))
    assert "/robot/frames/link2" in read_recording(rrd)

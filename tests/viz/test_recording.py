"""The Rerun recording, read back with Rerun's own 0.41 reader (rerun.chunk.RrdReader) and the
``rerun rrd verify`` CLI, checked against the datasets."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from scipy.spatial.transform import Rotation

from pipeline.jobs.stats import run_stats
from pipeline.surfaces.rays import ray_directions
from pipeline.viz.recording import read_recording, run_record
from tests.helpers import small_run
from tests.helpers.recordings import (
    PUMA_URDF,
    ROOT,
    TAB10_HEX,
    compose,
    rgba,
    rows,
    urdf_joints,
    visual_specs,
    visuals,
)
from tests.tolerance import assert_close

SETS = ("original", "redesign_j3_half")
PAYLOAD = ("payload_max_hold", "payload_max_p1", "payload_max_p2", "payload_max_p3")


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    _, out = small_run(tmp)
    run_stats(out, scheduler="sync")
    s = run_record(out)
    return out, s, read_recording(s.path)


def test_entity_paths(rec):
    _, s, r = rec
    want = {"/about", "/dcc/axes", "/hypersurface/axes", "/robot/op_point"}
    want |= {f"/robot/joints/joint{j}" for j in range(1, 7)} | {"/robot/joints/wrist_center_joint"}
    want |= {f"/robot/puma560/visual_geometries/{link}/visual_{k}" for link, k in visuals(PUMA_URDF)}
    for set_ in SETS:
        want |= {f"/dcc/{set_}", f"/workspace/{set_}/alpha_pct", f"/workspace/{set_}/acc_lin_b"}
        want |= {f"/workspace/{set_}/{c}" for c in PAYLOAD}
        want |= {f"/robot/worst/{set_}/{k}" for k in ("acc_lin", "acc_ang", "force", "moment")}
        want |= {f"/timeseries/{k}/{set_}" for k in ("alpha_pct", "acc_lin_b", "acc_ang_b")}
        want |= {f"/hypersurface/{set_}/{k}" for k in ("min", "mean_minus_std", "mean", "mean_plus_std", "max")}
    assert want <= set(r)
    assert {"/" + e for e in s.entities} == want
    assert not [e for e in r if "collision" in e]
    assert s.path.name == "puma560.rrd" and s.configs == 24


def test_counts_and_values_match_the_datasets(rec):
    out, _, r = rec
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort(["actuator_set", "config_id"])
    dcc = pl.read_parquet(str(out / "dcc" / "part-*.parquet")).filter(pl.col("level") == "rest")
    ids = cap.filter(pl.col("actuator_set") == "original")["config_id"].to_list()
    for j in range(1, 7):  # one transform row per recorded configuration and actuated joint
        assert [k for k, _ in rows(r[f"/robot/joints/joint{j}"], "Transform3D:translation")] == ids
    for set_ in SETS:
        c = cap.filter(pl.col("actuator_set") == set_)
        alpha = rows(r[f"/timeseries/alpha_pct/{set_}"], "Scalars:scalars")
        assert [k for k, _ in alpha] == ids
        np.testing.assert_allclose([v[0] for _, v in alpha], c["alpha_pct"].to_numpy())
        acc = rows(r[f"/timeseries/acc_lin_b/{set_}"], "Scalars:scalars")
        np.testing.assert_allclose([v[0] for _, v in acc], c["acc_lin_max"].to_numpy())
        cloud = rows(r[f"/workspace/{set_}/alpha_pct"], "Points3D:positions", None)
        np.testing.assert_allclose(np.array(cloud[0][1]), c.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-6)
        strips = rows(r[f"/dcc/{set_}"], "LineStrips2D:strips")
        labels = dict(rows(r[f"/dcc/{set_}"], "LineStrips2D:labels"))
        colors = dict(rows(r[f"/dcc/{set_}"], "LineStrips2D:colors"))
        assert [k for k, _ in strips] == ids
        for (cid, segs), n_seg in zip(strips, c["n_segments"].to_list()):
            assert len(segs) == n_seg
            d = dcc.filter((pl.col("actuator_set") == set_) & (pl.col("config_id") == cid)).sort("segment")
            assert labels[cid] == [f"{set_}: A{a} {b}" for a, b in zip(d["actuator"], d["bound"])]
            np.testing.assert_allclose(
                np.array(segs).reshape(-1, 4),
                d.select(
                    pl.col("acc_lin_0") / 10,
                    -pl.col("acc_ang_0") / 100,
                    pl.col("acc_lin_1") / 10,
                    -pl.col("acc_ang_1") / 100,
                ).to_numpy(),
                rtol=1e-6,
                atol=1e-6,
            )
            assert colors[cid] == [rgba(TAB10_HEX[(a - 1) % 10]) for a in d["actuator"]]
        arrows = dict(rows(r[f"/robot/worst/{set_}/acc_lin"], "Arrows3D:labels"))
        arrow_colors = dict(rows(r[f"/robot/worst/{set_}/acc_lin"], "Arrows3D:colors"))
        for cid, lim, bnd in c.select("config_id", "limiting_lin", "limiting_lin_bound").iter_rows():
            if lim is not None and lim > 0:
                assert arrows[cid] == [f"{set_} acc_lin: actuator {lim} ({bnd})"]
                assert arrow_colors[cid] == [rgba(TAB10_HEX[(lim - 1) % 10])]


def test_payload_clouds(rec):
    """One static point per configuration, coloured by m_max (viridis, grey where null), labelled in kg."""
    out, _, r = rec
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort(["actuator_set", "config_id"])
    assert set(PAYLOAD) <= set(cap.columns)
    for set_ in SETS:
        c = cap.filter(pl.col("actuator_set") == set_)
        for col in PAYLOAD:
            e = r[f"/workspace/{set_}/{col}"]
            pos = np.array(rows(e, "Points3D:positions", None)[0][1])
            np.testing.assert_allclose(pos, c.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-6)
            colors = rows(e, "Points3D:colors", None)[0][1]
            labels = rows(e, "Points3D:labels", None)[0][1]
            m = c[col].to_list()
            assert len(colors) == len(labels) == c.height
            case = col[12:]
            assert labels == [
                f"{case} m_max {v:.4g} kg" if v is not None else f"{case} m_max: no feasible payload" for v in m
            ]
            grey = rgba("a0a0a0")
            assert [k for k, v in zip(colors, m) if v is None] == [grey] * m.count(None)
            fin = [(v, k) for v, k in zip(m, colors) if v is not None]
            if len({v for v, _ in fin}) < 2:
                continue
            # viridis runs dark purple -> yellow: the green channel grows with m_max
            fin.sort(key=lambda t: t[0])
            green = [(k >> 16) & 0xFF for _, k in fin]
            assert green == sorted(green) and green[0] < green[-1]


def test_the_recording_does_not_depend_on_parts_or_blocks(rec, tmp_path, monkeypatch):
    """record streams the map one part and at most BLOCK configurations at a time: the same grid
    mapped in one part, recorded in blocks of 7, holds the same rows as the fixture's (5 parts per
    actuator set); so does a sample. (Stats aside: their sums depend on the part layout.)"""
    import pipeline.viz.recording as recording
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map
    from tests.helpers import small_config
    from tests.helpers.recordings import assert_contents_close, contents

    out, s, r = rec
    assert len(list((out / "capability").glob("part-original-*.parquet"))) == 5
    one = tmp_path / "one"
    run_map("puma560", str(small_config(tmp_path)), one, options=MapOptions(scheduler="sync", chunk=24, progress=False))
    assert len(list((one / "capability").glob("part-original-*.parquet"))) == 1
    monkeypatch.setattr(recording, "BLOCK", 7)
    for k in (None, 9):
        a = contents(read_recording(run_record(one, tmp_path / f"one{k}.rrd", max_configs=k).path))
        b = contents(r if k is None else read_recording(run_record(out, tmp_path / f"five{k}.rrd", max_configs=k).path))
        b = {key: v for key, v in b.items() if not key[0].startswith("/hypersurface/")}
        assert {e for e, _ in a} == {e for e, _ in b}
        if k is not None:  # a sample: its extremes may differ on near-ties (the two maps round differently)
            common = samples_within_tie(one, out, k)
            a, b = only_configs(a, common), only_configs(b, common)
        assert_contents_close(a, b)


def _capability(out: Path) -> pl.DataFrame:
    return pl.read_parquet(str(out / "capability" / "part-*.parquet"))


def samples_within_tie(out_a: Path, out_b: Path, k: int) -> set[int]:
    """The samples of ``k`` configurations of two maps of the same grid: where their extremes
    (worst/best per set and column) differ, both configurations have the extreme value within the
    suite's tolerance. Returns the configurations in both samples."""
    from pipeline.datasets.schema import symbol_of
    from pipeline.viz.sampling import EXTREMES, choose

    ca, cb = _capability(out_a), _capability(out_b)
    sa, sb = choose(ca, k), choose(cb, k)
    col = {symbol_of(c): c for c in EXTREMES}
    for s, ext in sa.extremes.items():
        rows = ca.filter(pl.col("actuator_set") == s)
        for what, ia in ext.items():
            ib = sb.extremes[s][what]
            if ia != ib:
                c = col[what.split(" ", 1)[1]]
                va, vb = (rows.filter(pl.col("config_id") == i)[c].item() for i in (ia, ib))
                assert_close(va, vb, what=f"{s}: {what}: configurations {ia} and {ib}")
    return set(sa.ids.tolist()) & set(sb.ids.tolist())


def only_configs(c: dict, keep: set[int]) -> dict:
    """:func:`tests.helpers.recordings.contents` restricted to the rows of the configurations ``keep``
    (static rows, config None, are kept)."""
    return {key: [(i, v) for i, v in rows if i is None or i in keep] for key, rows in c.items()}


def test_joint_transforms_are_the_urdf_joints_at_q(rec):
    """Each recorded joint row = URDF origin (xyz, rpy) then a rotation q about the joint axis,
    rebuilt here from the URDF XML with scipy (not with Rerun's or Pinocchio's kinematics)."""
    out, _, r = rec
    cap = (
        pl.read_parquet(str(out / "capability" / "part-*.parquet"))
        .filter(pl.col("actuator_set") == "original")
        .sort("config_id")
    )
    joints = urdf_joints(PUMA_URDF)
    for j in range(1, 7):
        parent, child, xyz, rpy, axis = joints[f"joint{j}"]
        e = r[f"/robot/joints/joint{j}"]
        assert {v[0] for _, v in rows(e, "Transform3D:parent_frame")} == {parent}
        assert {v[0] for _, v in rows(e, "Transform3D:child_frame")} == {child}
        t = np.array([v[0] for _, v in rows(e, "Transform3D:translation")])
        quat = np.array([v[0] for _, v in rows(e, "Transform3D:quaternion")])
        q = cap[f"q{j}"].to_numpy()
        want = Rotation.from_euler("xyz", rpy) * Rotation.from_rotvec(np.outer(q, axis))
        np.testing.assert_allclose(t, np.tile(xyz, (len(q), 1)), atol=1e-6)
        np.testing.assert_allclose(Rotation.from_quat(quat).as_matrix(), want.as_matrix(), atol=1e-6)


def test_arrows_sit_at_the_operational_point_of_each_pose(rec):
    """Compose the recorded transforms from the root link to ``wrist_center`` at every config: the
    arrows' origins and the op point are there, and so are the map's op_x/op_y/op_z (Pinocchio)."""
    out, _, r = rec
    cap = (
        pl.read_parquet(str(out / "capability" / "part-*.parquet"))
        .filter(pl.col("actuator_set") == "original")
        .sort("config_id")
    )
    poses = compose(r, "wrist_center")
    ids = cap["config_id"].to_list()
    assert sorted(poses) == ids
    op = np.array([poses[i] for i in ids])
    np.testing.assert_allclose(op, cap.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-5)
    np.testing.assert_allclose(
        np.array([v[0] for _, v in rows(r["/robot/op_point"], "Points3D:positions")]), op, atol=1e-5
    )
    for set_ in SETS:
        for k in ("acc_lin", "acc_ang", "force", "moment"):
            e = r[f"/robot/worst/{set_}/{k}"]
            got = rows(e, "Arrows3D:origins")
            assert [c for c, _ in got] == ids
            np.testing.assert_allclose(np.array([v[0] for _, v in got]), op, atol=1e-5)
        frames = {v[0] for _, v in rows(r[f"/robot/worst/{set_}/acc_lin"], "CoordinateFrame:frame", None)}
        assert frames == {"base_link"}  # the URDF root: the 3-D view's target frame


def test_link_geometry_is_the_urdf_visuals(rec):
    """Every <visual> of the generated PUMA URDF is an entity carrying its primitive's sizes
    (cylinder radius and length, box half sizes) at its origin, in its link's frame."""
    _, _, r = rec
    for link, k, kind, size, xyz in visual_specs(PUMA_URDF):
        e = r[f"/robot/puma560/visual_geometries/{link}/visual_{k}"]
        assert rows(e, "CoordinateFrame:frame", None)[0][1] == [link]
        np.testing.assert_allclose(rows(e, "InstancePoses3D:translations", None)[0][1][0], xyz, atol=1e-6)
        if kind == "cylinder":
            assert rows(e, "Cylinders3D:radii", None)[0][1] == pytest.approx([size[0]], abs=1e-6)
            assert rows(e, "Cylinders3D:lengths", None)[0][1] == pytest.approx([size[1]], abs=1e-6)
        else:
            np.testing.assert_allclose(rows(e, "Boxes3D:half_sizes", None)[0][1][0], np.array(size) / 2, atol=1e-6)


def test_hypersurface_meshes(rec):
    out, _, r = rec
    st = pl.read_parquet(str(out / "stats" / "part-original.parquet")).sort("ray")
    d, tris = ray_directions(3, 500)
    for stat in ("min", "mean", "max"):
        b = r[f"/hypersurface/original/{stat}"]
        pos = np.array(rows(b, "Mesh3D:vertex_positions", None)[0][1])
        tri = np.array(rows(b, "Mesh3D:triangle_indices", None)[0][1])
        assert pos.shape == (st.height, 3) and tri.shape == tris.shape
        np.testing.assert_allclose(pos, st[f"dist_{stat}"].to_numpy()[:, None] * d, rtol=1e-6, atol=1e-7)
    labels = rows(r["/hypersurface/axes"], "Arrows3D:labels", None)[0][1]
    assert labels == ["|v'| [x 10 m/s^2]", "|w'| [x 100 rad/s^2]", "|v| [x 1 m/s]"]


def test_rerun_verify_and_blueprint(rec):
    _, s, _ = rec
    exe = Path(sys.executable).with_name("rerun")
    res = subprocess.run(
        [str(exe), "rrd", "verify", str(s.path)], capture_output=True, text=True, timeout=60, check=False
    )
    assert res.returncode == 0, res.stderr
    from rerun.chunk import RrdReader

    reader = RrdReader(str(s.path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_show_without_display_prints_the_path(rec, monkeypatch, capsys):
    from pipeline.cli import main

    out, s, _ = rec
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    main(["show", "puma560", "--out", str(out)])
    text = capsys.readouterr().out
    assert "no display" in text and str(s.path.resolve()) in text


def test_record_without_map_is_a_one_line_error(tmp_path, capsys):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["record", "puma560", "--out", str(tmp_path)])
    assert e.value.code == 2 and capsys.readouterr().err.count("\n") == 1


# --- example-robot-data meshes (UR5), big maps, the 1-D case -----------------------------------

UR5_GRID = """
[grid]
kind = "ranges"
unit = "deg"
ranges = [[0, 90, 2], [-150, -30, 2], [-135, 135, 2], [-90, 90, 1], [-135, 135, 2], [0, 0, 1]]
"""


def _map(tmp: Path, robot: str, grid: str | None = None) -> Path:
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map

    src = (ROOT / "configs" / f"{robot}.toml").read_text()
    if grid:
        src = src.split("[grid]")[0] + grid + "\n[[actuator_sets]]" + src.split("[[actuator_sets]]", 1)[1]
    src = src.replace('urdf = "urdf/', f'urdf = "{ROOT / "configs" / "urdf"}/')
    cfg = tmp / f"{robot}.toml"
    cfg.write_text(src)
    run_map(robot, str(cfg), tmp / "out", options=MapOptions(scheduler="sync", progress=False))
    return tmp / "out"


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    out = _map(tmp_path_factory.mktemp("ur5"), "ur5", UR5_GRID)
    s = run_record(out)
    return out, s, read_recording(s.path)


def collada_vertex_count(blob: bytes) -> int:
    """Vertices of a COLLADA document: the float count of its position sources / 3 (parsed here)."""
    root = ET.fromstring(blob)
    ns = root.tag.split("}")[0] + "}"
    return (
        sum(
            int(fa.get("count"))
            for src in root.iter(ns + "source")
            if "position" in (src.get("id") or "").lower()
            for fa in src.iter(ns + "float_array")
        )
        // 3
    )


def test_ur5_visual_meshes_carry_their_vertices(ur5):
    from pipeline.model.robot import load_robot

    out, s, r = ur5
    urdf = load_robot("ur5").description.file
    robots = urdf.parents[2]  # .../example-robot-data/robots/ur_description/urdf/ur5_robot.urdf -> .../robots
    specs = visual_specs(urdf)
    assert len(specs) == 7 and not [e for e in r if "collision" in e]
    for link, k, kind, uri, _ in specs:
        assert kind == "mesh" and uri.endswith(".dae")
        e = r[f"/robot/ur5/visual_geometries/{link}/visual_{k}"]
        blob = bytes(rows(e, "Asset3D:blob", None)[0][1][0])
        assert rows(e, "Asset3D:media_type", None)[0][1] == ["model/vnd.collada+xml"]
        assert blob == (robots / uri.split("robots/", 1)[1]).read_bytes()
        assert collada_vertex_count(blob) > 100
    # one transform row per configuration, arrows at the tool0 point of each pose
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort("config_id")
    poses = compose(r, "tool0")
    assert (
        sorted(poses)
        == cap["config_id"].to_list()
        == [k for k, _ in rows(r["/robot/joints/elbow_joint"], "Transform3D:quaternion")]
    )
    op = np.array([poses[i] for i in cap["config_id"]])
    np.testing.assert_allclose(op, cap.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-5)
    got = np.array([v[0] for _, v in rows(r["/robot/worst/original/force"], "Arrows3D:origins")])
    np.testing.assert_allclose(got, op, atol=1e-5)
    res = subprocess.run(
        [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(s.path)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert res.returncode == 0, res.stderr


def test_a_missing_mesh_is_one_note_and_frames(tmp_path, monkeypatch, capsys):
    """A missing visual mesh no longer refuses the recording (issue 34): load_arm leaves that visual out
    and its note names the mesh, the places tried and ROS_PACKAGE_PATH (tests/viz/test_missing_meshes.py
    records such an arm)."""
    from pipeline.model.robot import load_robot
    from pipeline.viz.arm import load_arm

    text = load_robot("ur5").description.text.replace("visual/forearm.dae", "visual/no_such_forearm.dae")
    bad = tmp_path / "ur5_bad.urdf"
    bad.write_text(text)
    arm = load_arm(bad)
    msg = arm.note or ""
    assert "1 visual mesh file not found" in msg and "no_such_forearm.dae" in msg and "ROS_PACKAGE_PATH" in msg
    assert str(bad) in msg and not any("no_such" in u for u in arm.meshes)
    monkeypatch.setenv(
        "ROS_PACKAGE_PATH", str(tmp_path)
    )  # an unrelated folder first: still found via example-robot-data
    good = load_arm(load_robot("ur5").description)
    assert good.root == "world" and good.note is None


def test_big_maps_record_the_extremes_and_a_spread(rec, tmp_path):
    from pipeline.viz.sampling import EXTREMES, choose

    out, _, _ = rec
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet"))
    s = run_record(out, tmp_path / "small.rrd", max_configs=8)
    r = read_recording(s.path)
    got = [k for k, _ in rows(r["/robot/joints/joint1"], "Transform3D:translation")]
    assert got == sorted(got) and len(got) == s.configs <= 8 and list(s.sample.ids) == got
    for set_ in SETS:  # brute force: the min and max of each column among the non-singular rows
        c = [row for row in cap.filter(pl.col("actuator_set") == set_).iter_rows(named=True) if not row["singular"]]
        for col in EXTREMES:
            vals = [(row[col], row["config_id"]) for row in c if row[col] is not None]
            assert min(vals)[1] in got and max(vals)[1] in got
    assert "of 24 configurations" in s.sample.describe()
    assert len(choose(cap, None).ids) == 24 == len(choose(cap, 100).ids)
    # the spread covers the whole range of config ids
    big = pl.DataFrame(
        {
            "config_id": np.arange(1000),
            "actuator_set": "a",
            "singular": False,
            "alpha_pct": np.arange(1000.0),
            "acc_lin_max": np.ones(1000),
            "acc_ang_max": np.ones(1000),
        }
    )
    ids = choose(big, 50).ids
    assert len(ids) == 50 and ids[0] == 0 and ids[-1] == 999 and np.diff(ids).max() <= 2 * 1000 / 49


def test_record_cli_prints_what_it_recorded(rec, tmp_path, capsys):
    from tests.helpers import run_cli

    out, _, _ = rec
    code, text, _ = run_cli(
        ["record", "puma560", "--out", str(out), "--output", str(tmp_path / "k.rrd"), "--max-configs", "6"], capsys
    )
    assert (
        code == 0 and "recorded 6 configurations" in text and "6 of 24 configurations" in text and "worst alpha" in text
    )


def test_planar2_records_the_1d_case(tmp_path):
    out = _map(tmp_path, "planar2", '[grid]\nkind = "random"\ncount = 30\nseed = 1\n')
    s = run_record(out)
    r = read_recording(s.path)
    assert "/robot/worst/original/acc_ang" not in r and "/timeseries/acc_ang_b/original" not in r
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort("config_id")
    strips = rows(r["/dcc/original"], "LineStrips2D:strips")
    assert [k for k, _ in strips] == cap["config_id"].to_list()
    for (_, v), a in zip(strips, cap["acc_lin_max"]):
        np.testing.assert_allclose(np.array(v), [[[0, 0], [a / 10, 0]]], rtol=1e-6, atol=1e-7)
    poses = compose(r, "tip")
    np.testing.assert_allclose(
        np.array([poses[i] for i in cap["config_id"]]), cap.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-5
    )

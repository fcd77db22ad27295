"""An arm brought as MJCF is collision-checked (issue 35 on issue 34): ``init --mjcf`` writes a
``<collision>`` for every colliding geom and the ``<contact><exclude>`` pairs into its URDF, and the
map's ``collision_free`` agrees with MuJoCo's own contacts (``mj_forward``, the independent
reference) on every configuration of the map's sample, in "convex" mode, leaving out the
configurations within 1e-4 m of contact.

The arm: a base box welded to the world, three hinges (z, y, y), a capsule link given by
``fromto``, a ``fromto`` box link carrying a large *visual* sphere (class ``visual``: contype =
conaffinity = 0; it would touch the base and the obstacle everywhere if it were converted), a last
link whose class (``childclass``) makes its geom a capsule, with a scaled, turned non-convex mesh
from ``meshdir`` and a sphere; an obstacle body (a box and a tilted cylinder) welded to the world
(a second body tree, which Pinocchio's parser does not read), a ball in the worldbody itself,
and ``<exclude body1="l1"
body2="l3"/>``: a pair that MuJoCo sees in contact without the exclude. On the 300 sampled
configurations (none within 1e-4 m of contact), MuJoCo has 46 in contact and the exclude hides 10.
The worldbody geom is a ball, not a thin shelf box: MuJoCo 3.17's capsule–box test misses a capsule
that passes through a thin box with both ends outside (measured: +0.0022 m where coal gives
−0.083 m and the capsule's axis point at the plate's mid-plane lies inside the box).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest

from pipeline.model.config import load_config
from pipeline.model.mjcf import read_mjcf
from tests.helpers import run_cli
from tests.helpers.mjcf_models import COLARM as MODEL
from tests.helpers.mjcf_models import EXCLUDE, write_colarm
from tests.helpers.mujoco_reference import mujoco_contacts

mujoco = pytest.importorskip("mujoco")


def _init_and_map(tmp: Path, xml: Path) -> tuple[Path, pl.DataFrame]:
    to = tmp / "arm.toml"
    args = ["--frame", "tip", "--to", to, "--samples", "300", "--max-speed", "3"]
    code, _, err = run_cli(["init", "--mjcf", xml, *args])
    assert code == 0, err
    code, _, err = run_cli(["map", to, "--out", tmp / "out", "--scheduler", "sync", "-q"])
    assert code == 0, err
    return to, pl.read_parquet(sorted((tmp / "out" / "capability").glob("part-*.parquet"))).sort("config_id")


def test_map_collision_free_agrees_with_mujoco_contacts(tmp_path):
    xml = write_colarm(tmp_path)
    _, df = _init_and_map(tmp_path, xml)
    q = df.select("q1", "q2", "q3").to_numpy()
    pairs = mujoco_contacts(mujoco.MjModel.from_xml_path(str(xml)), q)
    contact = np.array([bool(p) for p in pairs])
    free, dist = df["collision_free"].to_numpy(), df["min_distance"].to_numpy()
    clear = np.abs(dist) > 1e-4
    assert clear.sum() > 250
    assert contact[clear].any() and (~contact[clear]).any()
    assert np.array_equal(free[clear], ~contact[clear])
    # a contact's closest pair is one of the pairs MuJoCo has in contact
    for k in np.flatnonzero(clear & contact):
        assert frozenset(df["closest_pair"][int(k)].split("|")) in pairs[k]
    # the exclude matters: without it MuJoCo sees l1 against l3 where the map (and MuJoCo with it) sees none
    (tmp_path / "unexcluded.xml").write_text(MODEL.replace(EXCLUDE, ""))
    raw = mujoco_contacts(mujoco.MjModel.from_xml_path(str(tmp_path / "unexcluded.xml")), q)
    l13 = frozenset(("l1", "l3"))
    hidden = [k for k in np.flatnonzero(clear) if l13 in raw[k] and free[k]]
    assert len(hidden) >= 3
    assert all((raw[k] - {l13}) == pairs[k] for k in range(len(q)))


def test_collision_shapes_are_mujocos_geoms(tmp_path):
    """Each converted shape, placed by dcmap's model at a configuration, is MuJoCo's compiled geom:
    sizes (capsule radius and cylinder part 2h, box full extents) and world poses; the mesh's hull
    spans MuJoCo's mesh vertices (scaled) in the world."""
    xml = write_colarm(tmp_path)
    to, _ = _init_and_map(tmp_path, xml)
    cfg = load_config("arm", to)
    cm = cfg.collision()
    assert cm is not None
    by_name = {}
    for s in cm.shapes:
        by_name.setdefault(s.name, []).append(s)
    assert sorted((n, [s.kind for s in v]) for n, v in by_name.items()) == [
        ("base", ["box"]),
        ("l1", ["capsule"]),
        ("l2", ["box"]),
        ("l3", ["capsule", "convex", "sphere"]),
        ("obstacle", ["box", "cylinder"]),
        ("world", ["sphere"]),
    ]
    assert "l1|l3" not in {cm.pair_names(p) for p in range(len(cm.pairs))}
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    model = cfg.robot.model
    data = model.createData()
    q = np.array([0.4, -0.7, 1.1])
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    pin.forwardKinematics(model, data, q)
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
            continue
        body = m.body(m.geom_bodyid[g]).name
        kinds = {
            int(getattr(mujoco.mjtGeom, f"mjGEOM_{k.upper()}")): k for k in ("box", "sphere", "cylinder", "capsule")
        }
        kind = kinds.get(int(m.geom_type[g]), "convex")
        (s,) = [s for s in by_name[body] if s.kind == kind]
        W = (data.oMi[s.joint] if s.joint > 0 else pin.SE3.Identity()).homogeneous @ s.placement
        R, p = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
        size = m.geom_size[g]
        if kind == "convex":
            i = m.geom_dataid[g]
            mv = m.mesh_vert[m.mesh_vertadr[i] : m.mesh_vertadr[i] + m.mesh_vertnum[i]]
            ref = mv @ R.T + p
            got = s.vertices @ W[:3, :3].T + W[:3, 3]
            np.testing.assert_allclose(got.min(axis=0), ref.min(axis=0), atol=1e-6)
            np.testing.assert_allclose(got.max(axis=0), ref.max(axis=0), atol=1e-6)
            continue
        np.testing.assert_allclose(W[:3, 3], p, atol=1e-9)
        if kind == "box":
            np.testing.assert_allclose(s.params, 2 * size, rtol=1e-12)
            np.testing.assert_allclose(W[:3, :3], R, atol=1e-9)
        elif kind == "sphere":
            np.testing.assert_allclose(s.params, size[:1], rtol=1e-12)
        else:  # a capsule or cylinder: its axis (the turn about it does not matter)
            np.testing.assert_allclose(s.params, (size[0], 2 * size[1]), rtol=1e-12)
            np.testing.assert_allclose(W[:3, 2], R[:, 2], atol=1e-9)


def test_unconverted_geoms_are_named_in_notes(tmp_path):
    text = MODEL.replace("<worldbody>", '<worldbody><geom name="floor" type="plane" size="0 0 1"/>').replace(
        'file="L.stl"', 'file="gone.stl"'
    )
    arm = read_mjcf(write_colarm(tmp_path, text), "arm", {"j1": 3.0, "j2": 3.0, "j3": 3.0})
    assert any("a plane geom is not converted" in n and "floor" in n for n in arm.notes)
    assert any("gone.stl" in n and "missing" in n for n in arm.notes)
    assert "<mesh" not in arm.urdf and arm.urdf.count("<collision ") == 8

"""The collision columns against a brute force that shares none of the code: Pinocchio's own
``GeometryModel`` of the URDF (scene objects added on the universe, at B⁻¹ · P in the robot frame),
every pair that can move relative to each other except adjacent ones, and ``pin.computeDistances``
(coal's distance on every pair, no broad phase). The flags agree everywhere and ``min_distance`` to
1e-6 m, on the UR5's built-in grid with a table under its base, a box in front and the floor.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
import pytest

from pipeline.dce.collision import check_collisions
from pipeline.model.collision_geometry import package_dirs
from pipeline.model.config import load_config

BASE_XYZ, BASE_RPY = (0.05, -0.02, 0.03), (0.0, 0.0, 0.3)
TABLE = {"size": (1.2, 1.0, 0.05), "xyz": (0.0, 0.0, -0.025)}
BOX = {"size": (0.25, 0.3, 0.4), "xyz": (0.55, 0.1, 0.2)}
MARGIN = 0.005


def scene_toml(meshes: str) -> str:
    return f"""
[scene]
margin = {MARGIN}
floor = true
meshes = "{meshes}"
[[scene.objects]]
name = "table"
shape = "box"
size = {list(TABLE["size"])}
position = {list(TABLE["xyz"])}
[[scene.objects]]
name = "box"
shape = "box"
size = {list(BOX["size"])}
position = {list(BOX["xyz"])}
rpy = [0.0, 0.0, 0.2]
"""


def ur5_scene_config(tmp: Path, meshes: str = "convex") -> Path:
    text = (Path(__file__).parents[2] / "configs" / "ur5.toml").read_text()
    text = text.replace(
        'frame = "tool0"', f'frame = "tool0"\nbase_position = {list(BASE_XYZ)}\nbase_rpy = {list(BASE_RPY)}'
    )
    (tmp / "ur5s.toml").write_text(text + scene_toml(meshes))
    return tmp / "ur5s.toml"


def _se3(xyz, rpy) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz, dtype=float))


def brute_force(urdf: str, q: np.ndarray, meshes: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(min signed distance over every checked pair [m], any pair <= margin, any exact pair <= margin)."""
    xml = Path(urdf).read_text()
    model = pin.buildModelFromXML(xml)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geom = pin.buildGeomFromUrdfString(model, xml, pin.COLLISION, [str(p) for p in package_dirs()])
    hull = set()
    for k, go in enumerate(geom.geometryObjects):
        if meshes == "convex" and isinstance(go.geometry, coal.BVHModelBase):
            # qhull's hull, triangulated (BVHModel.buildConvexRepresentation is not a hull: GJK's
            # hill-climbing support on the raw mesh's vertex graph gives distances above the mesh's)
            pts = coal.StdVec_Vec3s()
            for v in np.asarray(go.geometry.vertices()):
                pts.append(v)
            go.geometry = coal.Convex.convexHull(pts, True, None)
            hull.add(k)
    binv = _se3(BASE_XYZ, BASE_RPY).inverse()
    robot = len(geom.geometryObjects)
    boxes = [("table", TABLE, (0, 0, 0)), ("box", BOX, (0, 0, 0.2))]
    for name, b, rpy in boxes:
        geom.addGeometryObject(pin.GeometryObject(name, 0, 0, binv * _se3(b["xyz"], rpy), coal.Box(*b["size"])))
    geom.addGeometryObject(pin.GeometryObject("floor", 0, 0, binv, coal.Halfspace(np.array([0, 0, 1.0]), 0.0)))
    objs = geom.geometryObjects
    for a in range(len(objs)):
        for b in range(a + 1, len(objs)):
            ja, jb = objs[a].parentJoint, objs[b].parentJoint
            if b >= robot:  # a scene object: against the moving robot shapes only
                if a < robot and ja != 0:
                    geom.addCollisionPair(pin.CollisionPair(a, b))
            elif ja != jb and model.parents[jb] != ja and model.parents[ja] != jb:
                geom.addCollisionPair(pin.CollisionPair(a, b))
    data, gdata = model.createData(), geom.createData()
    dmin, touch, exact_touch = [], [], []
    for qn in q:
        pin.computeDistances(model, data, geom, gdata, qn)
        d = []
        for k, cp in enumerate(geom.collisionPairs):
            v = gdata.distanceResults[k].min_distance
            mesh = meshes == "exact" and any(isinstance(objs[i].geometry, coal.BVHModelBase) for i in (cp.first, cp.second))
            d.append((max(v, 0.0) if mesh else v, not ({cp.first, cp.second} & hull)))
        dmin.append(min(v for v, _ in d))
        touch.append(any(v <= MARGIN for v, _ in d))
        exact_touch.append(any(v <= MARGIN and ex for v, ex in d))
    return np.array(dmin), np.array(touch), np.array(exact_touch)


@pytest.mark.parametrize(("meshes", "rows"), [("convex", slice(None)), ("exact", slice(0, 720, 60))])
def test_flags_and_distance_agree_with_brute_force(tmp_path, meshes, rows):
    cfg = load_config("ur5", ur5_scene_config(tmp_path, meshes))
    cm = cfg.collision()
    assert cm is not None and cm.meshes == meshes
    q = cfg.grid.chunk(0, cfg.grid.size, 0)[rows]
    c = check_collisions(cm, cfg.robot.model, q)
    dmin, touch, exact_touch = brute_force(cfg.robot.urdf, q, meshes)
    assert len(geom_pairs := cm.pairs) > 20, geom_pairs
    assert np.array_equal(c.collision_free, ~touch)
    assert np.array_equal(c.colliding, exact_touch)
    np.testing.assert_allclose(c.min_distance, dmin, atol=1e-6, rtol=0)
    if meshes == "convex":
        assert 0 < touch.sum() < len(q) and exact_touch.any()  # the test sees both kinds of rows
        assert (touch & ~exact_touch).any()  # hulls alone touching: neither flag


def test_clear_hulls_prove_the_exact_meshes_clear(tmp_path):
    """The soundness rule: a hull contains its mesh, so a clear hull row is clear in "exact" mode,
    and every exact mesh distance is at least the hull distance."""
    q = None
    out = {}
    for meshes in ("convex", "exact"):
        d = tmp_path / meshes
        d.mkdir()
        cfg = load_config("ur5", ur5_scene_config(d, meshes))
        q = cfg.grid.chunk(0, cfg.grid.size, 0)[::45] if q is None else q
        cm = cfg.collision()
        assert cm is not None
        out[meshes] = check_collisions(cm, cfg.robot.model, q)
    hull, exact = out["convex"], out["exact"]
    assert hull.collision_free.any() and exact.colliding.any()
    assert np.all(exact.collision_free[hull.collision_free])
    assert not np.any(exact.colliding & hull.collision_free)
    assert np.all(exact.min_distance >= hull.min_distance - 1e-9)
    assert np.array_equal(exact.colliding, ~exact.collision_free)  # exact shapes decide every row

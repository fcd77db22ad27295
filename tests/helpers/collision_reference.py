"""Independent reference for the collision tests: Pinocchio's own ``GeometryModel`` of the URDF
(scene objects added on the universe, at B⁻¹ · P in the robot frame), every pair that can move
relative to each other except adjacent ones, and ``pin.computeDistances`` (coal's distance on every
pair, no broad phase), sharing no code with pipeline.dce.collision; and the UR5 scene the tests use
(a table under the base, a box in front, the floor; a turned and shifted base)."""

from __future__ import annotations

import warnings
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from pipeline.model.collision_geometry import package_dirs
from tests.helpers.paths import ROOT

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


def ur5_scene_config(tmp: Path, meshes: str = "convex", robot: str = "ur5") -> Path:
    """configs/ROBOT.toml (default the UR5) in the test scene, with its base turned and shifted."""
    root = ROOT
    text = (root / "configs" / f"{robot}.toml").read_text().replace('"../catalogs/', f'"{root}/catalogs/')
    text = text.replace("[robot]\n", f"[robot]\nbase_position = {list(BASE_XYZ)}\nbase_rpy = {list(BASE_RPY)}\n", 1)
    (tmp / f"{robot}s.toml").write_text(text + scene_toml(meshes))
    return tmp / f"{robot}s.toml"


def _se3(xyz, rpy) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.array(xyz, dtype=float))


def brute_force(
    urdf: str | Path,
    q: np.ndarray,
    meshes: str,
    locked: dict[str, float] | None = None,
    *,
    scene: bool = True,
    margin: float = MARGIN,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(min signed distance over every checked pair [m], any pair <= margin, any exact pair <= margin).
    ``locked``: joints locked at these values (Pinocchio's own ``buildReducedModel`` of the model
    and its geometry), so that the links they carry are one body with their parent. ``scene``:
    the test scene (table, box, floor) around the arm, else its own body alone (then the base
    pose does not matter)."""
    xml = Path(urdf).read_text()
    model = pin.buildModelFromXML(xml)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        geom = pin.buildGeomFromUrdfString(model, xml, pin.COLLISION, [str(p) for p in package_dirs()])
    if locked:
        q0 = pin.neutral(model)
        for name, v in locked.items():
            q0[model.joints[model.getJointId(name)].idx_q] = v
        model, geom = pin.buildReducedModel(model, geom, [model.getJointId(n) for n in locked], q0)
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
    for name, b, rpy in boxes if scene else []:
        geom.addGeometryObject(pin.GeometryObject(name, 0, 0, binv * _se3(b["xyz"], rpy), coal.Box(*b["size"])))
    if scene:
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
            mesh = meshes == "exact" and any(
                isinstance(objs[i].geometry, coal.BVHModelBase) for i in (cp.first, cp.second)
            )
            d.append((max(v, 0.0) if mesh else v, not ({cp.first, cp.second} & hull)))
        dmin.append(min(v for v, _ in d))
        touch.append(any(v <= margin for v, _ in d))
        exact_touch.append(any(v <= margin and ex for v, ex in d))
    return np.array(dmin), np.array(touch), np.array(exact_touch)


def three_joint_config(tmp: Path, name: str, urdf_xml: str, *, task: str, base_z: float, count: int, rest: str) -> Path:
    """``tmp/NAME.toml`` of a three-joint test arm (its URDF written beside it, frame ``tip``, 5 N*m
    and 5 rad/s drives, the root at ``base_z`` m above the world origin, a random grid of ``count``)
    followed by ``rest`` (a [scene] table)."""
    (tmp / f"{name}.urdf").write_text(urdf_xml)
    acts = ", ".join('{ name = "m", peak_torque = 5.0, max_speed = 5.0, rotor_inertia = 0.0 }' for _ in range(3))
    (tmp / f"{name}.toml").write_text(f"""
[robot]
name = "{name}"
urdf = "{name}.urdf"
frame = "tip"
task = {task}
gear_ratios = [1.0, 1.0, 1.0]
actuators = [{acts}]
base_position = [0.0, 0.0, {base_z}]

[grid]
kind = "random"
count = {count}
seed = 1

{rest}
""")
    return tmp / f"{name}.toml"

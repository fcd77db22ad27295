"""The robot arm in a Rerun 0.41 recording: URDF visual geometry, posed per configuration.

- The geometry is loaded by Rerun's own URDF support (:class:`rerun.urdf.UrdfTree`): visual
  meshes as ``Asset3D`` (the mesh file's bytes: COLLADA ``.dae``, STL, OBJ), primitives as
  ``Boxes3D`` / ``Cylinders3D`` / ``Ellipsoids3D``, each at ``robot/<urdf name>/visual_geometries/<link>/visual_<k>``
  with the link's ``CoordinateFrame``. Collision geometry is dropped.
- Joint transforms (named frames: ``parent_frame`` = parent link, ``child_frame`` = child link) are
  logged at ``robot/joints/<joint>``: fixed joints once (static), actuated joints as one column
  over the ``config`` timeline (``send_columns``), computed by Rerun from the joint values [rad].
"""

from __future__ import annotations

import contextlib
import os
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from pipeline.errors import RobotSpecError
from pipeline.model.collision_geometry import package_dirs
from pipeline.model.description import Description, urdf_description
from pipeline.model.urdf_tree import read_urdf_bytes

if TYPE_CHECKING:
    import rerun as rr
    from rerun.urdf import UrdfTree

JOINTS = "robot/joints"
#: the kinematic frames drawn when visual meshes are missing (:func:`log_frames`)
FRAMES = "robot/frames"


def _candidates(base: Path, uri: str, packages: list[Path]) -> list[Path]:
    """Where the mesh ``uri`` of a URDF in folder ``base`` may be: ``package://PKG/rest`` as
    ``DIR/PKG/rest`` for DIR in ``packages``, ``file://`` and absolute paths as they are, a relative
    path in ``base``."""
    if uri.startswith("package://"):
        return [d / uri[len("package://") :] for d in packages]
    if uri.startswith("file://"):
        return [Path(uri[len("file://") :])]
    return [base / uri]


@dataclass(frozen=True)
class Meshes:
    """The ``<visual>`` meshes of a URDF: ``found`` (URI -> file) and ``missing`` (URI -> the places
    tried, in document order)."""

    found: dict[str, Path]
    missing: dict[str, list[Path]]


def described(robot: Description | str | Path) -> Description:
    """A robot's :class:`~pipeline.model.description.Description`, or that of the URDF file
    ``robot`` names."""
    if isinstance(robot, Description):
        return robot
    path = Path(robot)
    return urdf_description(path, read_urdf_bytes(path, str(path)))


def visual_meshes(desc: Description, packages: list[Path]) -> Meshes:
    """Every ``<visual>`` mesh URI of the URDF text, resolved where its file exists (:func:`_candidates`)."""
    found: dict[str, Path] = {}
    missing: dict[str, list[Path]] = {}
    for mesh in ET.fromstring(desc.xml).iterfind("link/visual/geometry/mesh"):
        uri = mesh.get("filename", "")
        cands = _candidates(desc.base, uri, packages)
        hit = next((c for c in cands if c.is_file()), None)
        if hit is None:
            missing[uri] = cands
        else:
            found[uri] = hit
    return Meshes(found, missing)


#: What the recording draws instead of missing meshes (:func:`log_frames`).
FRAMES_INSTEAD = "the recording draws the kinematic frames (link axes and lines joint to joint) instead"


def missing_note(desc: Description, meshes: Meshes) -> str | None:
    """The one line saying that the recording draws frames instead of the missing meshes, or for a
    robot read from an MJCF file, whose visual geometry is not converted (None otherwise)."""
    if desc.kind == "mjcf":
        return f"{desc.file}: the MJCF's visual geometry is not converted: {FRAMES_INSTEAD}"
    if not meshes.missing:
        return None
    uri, cands = next(iter(meshes.missing.items()))
    tried = ", ".join(str(c) for c in cands) or "no package folder"
    n = len(meshes.missing)
    return (
        f"{desc.file}: {n} visual mesh file{'s' * (n != 1)} not found (first: {uri!r}, tried {tried}): "
        f"{FRAMES_INSTEAD}; set ROS_PACKAGE_PATH to the folder that holds the package to see the meshes"
    )


def mesh_note(robot: Description | str | Path) -> str | None:
    """:func:`missing_note` of the robot's visual meshes (``robot``: its description, or a URDF
    file): the line a command that writes a recording of the arm prints (None when none)."""
    desc = described(robot)
    return missing_note(desc, visual_meshes(desc, package_dirs()))


@contextlib.contextmanager
def _ros_package_path(dirs: list[Path]) -> Iterator[None]:
    old = os.environ.get("ROS_PACKAGE_PATH")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(str(d) for d in dirs)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ROS_PACKAGE_PATH", None)
        else:
            os.environ["ROS_PACKAGE_PATH"] = old


@dataclass
class Arm:
    """A URDF tree ready to be logged: its root frame, geometry entities and actuated joints."""

    tree: UrdfTree
    root: str  # root link = frame of the world
    geometry: list[str]  # visual geometry entity paths
    meshes: dict[str, Path]  # mesh URI -> file
    #: the one line saying that meshes were missing and frames are drawn (None: every mesh found)
    note: str | None = None


@contextlib.contextmanager
def _loadable(desc: Description, meshes: Meshes) -> Iterator[Path]:
    """The URDF file itself, or (when meshes are missing, or the text exists in memory only) a
    temporary copy without the visuals whose mesh is missing and with every found mesh as its
    absolute path (Rerun would log a line per missing file)."""
    if not meshes.missing and not desc.in_memory:
        yield desc.file
        return
    root = ET.fromstring(desc.xml)
    for link in root.iterfind("link"):
        for vis in link.findall("visual"):
            mesh = vis.find("geometry/mesh")
            uri = "" if mesh is None else mesh.get("filename", "")
            if mesh is not None and uri in meshes.missing:
                link.remove(vis)
            elif mesh is not None:
                mesh.set("filename", str(meshes.found[uri].resolve()))
    with tempfile.TemporaryDirectory(prefix="dcmap-arm-") as d:
        path = Path(d) / f"{desc.file.stem}.urdf"
        ET.ElementTree(root).write(path)  # a scratch copy for Rerun's parser, removed when parsed
        yield path


def load_arm(robot: Description | str | Path) -> Arm:
    """Parse the robot's URDF text (``robot``: its description, or a URDF file) with Rerun's URDF
    support. A visual whose mesh file cannot be found is left out; the arm's :attr:`Arm.note` then
    says so (as for an MJCF robot, which has no visuals) and :func:`log_geometry` draws the
    kinematic frames."""
    import rerun.urdf as rru

    desc = described(robot)
    dirs = package_dirs()
    meshes = visual_meshes(desc, dirs)
    with _ros_package_path(dirs), _loadable(desc, meshes) as path:
        tree = rru.UrdfTree.from_file_path(str(path), "robot")
    geometry = [p for link in _links(desc) for p in tree.get_visual_geometry_paths(link)]
    return Arm(tree, tree.root_link().name, geometry, meshes.found, missing_note(desc, meshes))


def _links(desc: Description) -> list[str]:
    # URDF requires a link's name (and load_arm's UrdfTree has parsed the text already)
    return [cast(str, e.get("name")) for e in ET.fromstring(desc.xml).iterfind("link")]


def log_geometry(rec: rr.RecordingStream, arm: Arm) -> list[str]:
    """Static: the visual geometry (collision geometry dropped), the fixed joints' transforms and,
    when meshes were missing (:attr:`Arm.note`), the kinematic frames (:func:`log_frames`); returns
    the entity paths written."""
    with _ros_package_path(package_dirs()):
        stream = arm.tree.stream(include_joint_transforms=False).drop(
            content=f"/robot/{arm.tree.name}/collision_geometries/**"
        )
        rec.send_chunks(stream)
    fixed = [j for j in arm.tree.joints() if j.joint_type == "fixed"]
    for j in fixed:
        rec.log(f"{JOINTS}/{j.name}", j.compute_transform(0.0), static=True)
    frames = log_frames(rec, arm) if arm.note is not None else []
    return [p.lstrip("/") for p in arm.geometry] + [f"{JOINTS}/{j.name}" for j in fixed] + frames


def log_frames(rec: rr.RecordingStream, arm: Arm) -> list[str]:
    """Static: the kinematic frames in place of the visual meshes. Per link, ``robot/frames/LINK``:
    the link frame's axes (``TransformAxes3D``, a tenth of the longest joint offset [m] long,
    0.05 m without one). Per joint, ``robot/frames/PARENT/JOINT``: the line [m] from the parent
    link's origin to the joint's origin, in the parent link's frame (posed by the joint transforms
    of :func:`log_poses`). Returns the entity paths."""
    import rerun as rr

    joints = arm.tree.joints()
    offsets = [float(np.linalg.norm(j.origin_xyz)) for j in joints]
    axis = 0.1 * max(offsets) if offsets and max(offsets) > 0 else 0.05
    links = [arm.root, *(j.child_link for j in joints)]
    out = []
    for link in links:
        path = f"{FRAMES}/{link}"
        rec.log(path, rr.CoordinateFrame(link), rr.TransformAxes3D(axis_length=axis), static=True)
        out.append(path)
    for j in joints:
        path = f"{FRAMES}/{j.parent_link}/{j.name}"
        line = rr.LineStrips3D([[[0.0, 0.0, 0.0], list(j.origin_xyz)]], colors=[[90, 90, 90]])
        rec.log(path, rr.CoordinateFrame(j.parent_link), line, static=True)
        out.append(path)
    return out


def log_poses(
    rec: rr.RecordingStream,
    arm: Arm,
    joint_names: list[str],
    config_ids: np.ndarray | None,
    q: np.ndarray,
    *,
    index: list[rr.TimeColumn] | None = None,
) -> None:
    """Per configuration: one ``Transform3D`` row per actuated joint at ``config`` = config_ids[k].

    Args:
        joint_names: URDF names of the posed joints (the actuated ones and any ``<mimic>`` follower:
            :attr:`pipeline.model.robot.Robot.posed_joint_names`), in the order of the columns of ``q``.
        config_ids: (N,) int, the ``config`` timeline values.
        q: (N, n) joint angles [rad] (prismatic joints: [m]).
        index: another timeline instead (a list of ``rr.TimeColumn`` of N values, e.g. a
            trajectory's own time ``rr.TimeColumn("t", duration=t)``); config_ids is then unused."""
    import rerun as rr

    idx = index or [rr.TimeColumn("config", sequence=np.asarray(config_ids, dtype=np.int64))]
    for i, name in enumerate(joint_names):
        joint = arm.tree.get_joint_by_name(name)
        if joint is None:
            raise RobotSpecError(f"joint {name!r} of the model is not in the URDF", str(arm.tree.name), "joint")
        cols = joint.compute_transform_columns(np.asarray(q[:, i], dtype=float).tolist(), clamp=False)
        rec.send_columns(f"{JOINTS}/{name}", indexes=idx, columns=cols)

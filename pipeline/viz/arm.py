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
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from pipeline.errors import RobotSpecError
from pipeline.model.collision_geometry import package_dirs

if TYPE_CHECKING:
    import rerun as rr
    from rerun.urdf import UrdfTree

JOINTS = "robot/joints"


def visual_meshes(urdf: Path, packages: list[Path]) -> dict[str, Path]:
    """Every ``<visual>`` mesh URI of ``urdf`` -> its file (every one must resolve).

    ``package://PKG/rest`` is looked up as ``DIR/PKG/rest`` for DIR in ``packages``; a relative path
    is relative to the URDF; ``file://`` and absolute paths are taken as they are. Raises
    :class:`~pipeline.errors.RobotSpecError` naming the URDF, the mesh and the places tried."""
    out: dict[str, Path] = {}
    for mesh in ET.parse(urdf).getroot().iterfind("link/visual/geometry/mesh"):
        uri = mesh.get("filename", "")
        if uri.startswith("package://"):
            cands = [d / uri[len("package://") :] for d in packages]
        elif uri.startswith("file://"):
            cands = [Path(uri[len("file://") :])]
        else:
            cands = [(urdf.parent / uri)]
        hit = next((c for c in cands if c.is_file()), None)
        if hit is None:
            tried = ", ".join(str(c) for c in cands) or "no package folder"
            raise RobotSpecError(
                f"visual mesh {uri!r} not found (tried {tried}); set ROS_PACKAGE_PATH to the "
                "folder that holds its package",
                str(urdf),
                "link/visual/geometry/mesh",
            )
        out[uri] = hit
    return out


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


def load_arm(urdf: str | Path) -> Arm:
    """Parse ``urdf`` with Rerun's URDF support, after checking that every visual mesh resolves."""
    import rerun.urdf as rru

    urdf = Path(urdf)
    dirs = package_dirs()
    meshes = visual_meshes(urdf, dirs)
    with _ros_package_path(dirs):
        tree = rru.UrdfTree.from_file_path(str(urdf), "robot")
    geometry = [p for link in _links(urdf) for p in tree.get_visual_geometry_paths(link)]
    return Arm(tree, tree.root_link().name, geometry, meshes)


def _links(urdf: Path) -> list[str]:
    # URDF requires a link's name (and load_arm's UrdfTree has parsed the file already)
    return [cast(str, e.get("name")) for e in ET.parse(urdf).getroot().iterfind("link")]


def log_geometry(rec: rr.RecordingStream, arm: Arm) -> list[str]:
    """Static: the visual geometry (collision geometry dropped) and the fixed joints' transforms;
    returns the entity paths written."""
    with _ros_package_path(package_dirs()):
        stream = arm.tree.stream(include_joint_transforms=False).drop(
            content=f"/robot/{arm.tree.name}/collision_geometries/**"
        )
        rec.send_chunks(stream)
    fixed = [j for j in arm.tree.joints() if j.joint_type == "fixed"]
    for j in fixed:
        rec.log(f"{JOINTS}/{j.name}", j.compute_transform(0.0), static=True)
    return [p.lstrip("/") for p in arm.geometry] + [f"{JOINTS}/{j.name}" for j in fixed]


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
        joint_names: (n,) URDF names of the actuated joints, in the order of the columns of ``q``.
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

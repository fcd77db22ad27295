"""Robot specs: a Pinocchio model from URDF plus what the DCE need on top of it.

A robot is (issue "Foundation"): a URDF model, an operational frame, the task-space rows it
controls, a transmission matrix G (rotor rates = G · joint rates, so Γ = Gᵀ Υ, seed 001 eq. A.6),
one actuator per motor and an optional payload at the operational point. The ``[robot]`` table of
``configs/<name>.toml``::

    [robot]
    name = "puma560"
    urdf = "urdf/puma560.urdf"          # relative to the TOML, or "erd:<path>" in example-robot-data
    frame = "wrist_center"              # operational frame (URDF link or frame name)
    task = ["x", "y", "z", "wx", "wy", "wz"]   # world-frame rows; linear first
    gear_ratios = [-62.6111, ...]       # G = diag(gear_ratios), or
    transmission = [[...], ...]         # a full n x n G (coupled drives)
    catalog = "../catalogs/seed001_table2.csv"
    actuators = ["puma-1.46", ...]      # catalogue names, or inline tables
    [robot.payload]                     # optional, at the operational frame
    mass = 0.0                          # kg
    com = [0.0, 0.0, 0.0]               # m, in the operational frame
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]   # kg m^2 about the com

Units: m, kg, kg·m², rad, N·m, rad/s (SI). Only non-redundant arms: as many task rows as joints.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import tomllib

from pipeline.model.actuators import ActuatorSet, Catalog, actuator_from_spec, load_catalog
from pipeline.errors import RobotSpecError

#: Task-row names -> index into Pinocchio's 6-row spatial Jacobian [v; ω] (LOCAL_WORLD_ALIGNED).
TASK_ROWS = {"x": 0, "y": 1, "z": 2, "wx": 3, "wy": 4, "wz": 5}



def data_dir(name: str) -> Path:
    """The built-in ``configs/`` or ``catalogs/`` folder.

    In an installed package they ship as package data (``pipeline/_data/<name>``, mapped from the
    repository's top-level folders in ``pyproject.toml``); in a source checkout or an editable
    install they are the repository's own folders.
    """
    pkg = Path(__file__).resolve().parents[1]
    installed = pkg / "_data" / name
    return installed if installed.is_dir() else pkg.parent / name


#: Built-in robot specs: configs/<name>.toml.
CONFIGS = data_dir("configs")


@dataclass(frozen=True)
class Payload:
    """A rigid payload at the operational frame: mass [kg], com [m] (operational frame),
    inertia about the com [kg·m²] (3 x 3)."""

    mass: float = 0.0
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


@dataclass(frozen=True, eq=False)
class Robot:
    """A non-redundant robot arm ready for the DCE.

    Attributes:
        name: robot name.
        model: Pinocchio model of the links, payload included (rotor inertia is *not* in it:
            :mod:`pipeline.dce.dynamics` adds Gᵀ diag(I_rotor) G).
        frame_id: Pinocchio frame id of the operational point.
        task_rows: (n,) indices into the spatial Jacobian rows [vx vy vz ωx ωy ωz].
        n_linear: r, the number of linear task rows (they come first).
        transmission: G, (n, n), rotor rates = G · joint rates (dimensionless or rad/rad).
        actuators: the default actuator set (one per motor).
        catalog: the catalogue the actuators came from, if any.
        source: the TOML file.
    """

    name: str
    model: pin.Model
    frame_id: int
    task_rows: tuple[int, ...]
    transmission: np.ndarray
    actuators: ActuatorSet
    catalog: Catalog | None
    source: str
    frame_name: str
    urdf: str

    @property
    def n(self) -> int:
        return self.model.nv

    @property
    def n_linear(self) -> int:
        return sum(1 for r in self.task_rows if r < 3)

    @property
    def n_angular(self) -> int:
        return self.n - self.n_linear

    @property
    def joint_names(self) -> list[str]:
        return list(self.model.names)[1:]

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.model.upperPositionLimit, dtype=float)

    def model_for(self, actuators: ActuatorSet) -> pin.Model:
        """The link model with each motor's mass added (seed 001 eq. 7–9).

        Motor i (driving joint i) is taken as a point mass on the parent body of joint i, at the
        joint origin; a motor on the fixed base changes nothing. With all masses zero (the
        seed's PUMA model) this is :attr:`model` itself.
        """
        masses = actuators.mass
        if not np.any(masses > 0):
            return self.model
        model = self.model.copy()
        for i, m in enumerate(masses, start=1):
            parent = model.parents[i]
            if m > 0 and parent > 0:
                point = pin.Inertia(float(m), np.zeros(3), np.zeros((3, 3)))
                model.inertias[parent] = model.inertias[parent] + model.jointPlacements[i].act(point)
        return model


def robot_names() -> list[str]:
    """Names of the built-in robot specs (``configs/*.toml``)."""
    return sorted(p.stem for p in CONFIGS.glob("*.toml"))


def spec_path(robot: str) -> Path:
    """The spec file of a built-in robot name, or the path itself if it is a file."""
    p = Path(robot)
    if p.suffix == ".toml":
        if not p.is_file():
            raise RobotSpecError("robot spec file not found", str(p))
        return p
    p = CONFIGS / f"{robot}.toml"
    if not p.is_file():
        raise RobotSpecError(f"unknown robot {robot!r}; built-in robots: {', '.join(robot_names())} (or give a path to a .toml spec)", "ROBOT")
    return p


def read_toml(path: Path) -> dict:
    """Parse a TOML file, turning syntax errors into one-line :class:`RobotSpecError`."""
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise RobotSpecError(f"malformed TOML ({exc})", str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RobotSpecError(f"cannot read ({exc})", str(path)) from None


def load_robot(robot: str | Path) -> Robot:
    """Load ``configs/<robot>.toml`` (or a path to a spec) into a :class:`Robot`."""
    path = spec_path(str(robot))
    return robot_from_table(read_toml(path).get("robot"), path)


def _resolve_urdf(value, path: Path) -> Path:
    src = str(path)
    if not isinstance(value, str) or not value:
        raise RobotSpecError("expected a URDF path (string)", src, "robot.urdf")
    if value.startswith("erd:"):
        root = Path(str(importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots")))
        p = root / value[4:]
    else:
        p = (path.parent / value).resolve()
    if not p.is_file():
        raise RobotSpecError(f"URDF file not found: {p}", src, "robot.urdf")
    return p


def _matrix(value, n: int, src: str, key: str) -> np.ndarray:
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotSpecError(f"expected an {n} x {n} matrix of numbers", src, key) from None
    if m.shape != (n, n):
        raise RobotSpecError(f"expected an {n} x {n} matrix, got shape {m.shape}", src, key)
    if not np.all(np.isfinite(m)):
        raise RobotSpecError("matrix entries must be finite", src, key)
    return m


def robot_from_table(t, path: Path) -> Robot:
    """Build a :class:`Robot` from the parsed ``[robot]`` table of ``path``."""
    src = str(path)
    if not isinstance(t, dict):
        raise RobotSpecError("missing [robot] table", src, "robot")
    known = {"name", "urdf", "frame", "task", "gear_ratios", "transmission", "catalog", "actuators", "payload", "description"}
    for k in t:
        if k not in known:
            raise RobotSpecError(f"unknown key; expected one of {', '.join(sorted(known))}", src, f"robot.{k}")
    name = t.get("name", path.stem)
    urdf = _resolve_urdf(t.get("urdf"), path)
    try:
        model = pin.buildModelFromUrdf(str(urdf))
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError on bad URDF
        raise RobotSpecError(f"Pinocchio cannot parse the URDF ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__})", src, "robot.urdf") from None
    n = model.nv
    if model.nq != n or any(model.joints[i].nq != 1 for i in range(1, model.njoints)):
        raise RobotSpecError("only 1-DOF joints (revolute/prismatic) are supported", src, "robot.urdf")

    frame = t.get("frame")
    if not isinstance(frame, str) or not model.existFrame(frame):
        names = sorted({f.name for f in model.frames})
        raise RobotSpecError(f"unknown operational frame {frame!r}; the URDF has: {', '.join(names)}", src, "robot.frame")
    frame_id = model.getFrameId(frame)

    task = t.get("task")
    if not isinstance(task, list) or not all(isinstance(r, str) and r in TASK_ROWS for r in task) or len(set(task)) != len(task):
        raise RobotSpecError(f"expected a list of distinct task rows from {list(TASK_ROWS)}", src, "robot.task")
    rows = tuple(TASK_ROWS[r] for r in task)
    if list(rows) != sorted(rows):
        raise RobotSpecError("task rows must be linear first, then angular, in x y z order", src, "robot.task")
    if len(rows) != n:
        raise RobotSpecError(
            f"the arm has {n} joints but {len(rows)} task rows: only non-redundant arms (task rows = joints) are supported, as in the seeds",
            src, "robot.task")

    if ("gear_ratios" in t) == ("transmission" in t):
        raise RobotSpecError("give exactly one of 'gear_ratios' (diagonal G) or 'transmission' (full G)", src, "robot")
    if "gear_ratios" in t:
        g = t["gear_ratios"]
        if not isinstance(g, list) or len(g) != n:
            raise RobotSpecError(f"expected {n} gear ratios", src, "robot.gear_ratios")
        G = _matrix(np.diag(np.array(g, dtype=float)) if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in g) else g, n, src, "robot.gear_ratios")
    else:
        G = _matrix(t["transmission"], n, src, "robot.transmission")
    if np.linalg.cond(G) > 1e12:
        raise RobotSpecError("transmission matrix G is singular (it must be invertible, seed 001 eq. A.6)", src, "robot.gear_ratios" if "gear_ratios" in t else "robot.transmission")

    catalog = None
    if "catalog" in t:
        if not isinstance(t["catalog"], str):
            raise RobotSpecError("expected a catalogue path", src, "robot.catalog")
        catalog = load_catalog((path.parent / t["catalog"]).resolve())
    acts = t.get("actuators")
    if not isinstance(acts, list):
        raise RobotSpecError(f"expected a list of {n} actuators", src, "robot.actuators")
    if len(acts) != n:
        raise RobotSpecError(f"expected one actuator per motor: {n}, got {len(acts)}", src, "robot.actuators")
    actuators = ActuatorSet("default", tuple(actuator_from_spec(a, catalog, src, f"robot.actuators[{i}]") for i, a in enumerate(acts)))

    if "payload" in t:
        model = _with_payload(model, frame_id, t["payload"], src)
    return Robot(str(name), model, frame_id, rows, G, actuators, catalog, src, frame, str(urdf))


def _with_payload(model: pin.Model, frame_id: int, p, src: str) -> pin.Model:
    if not isinstance(p, dict) or set(p) - {"mass", "com", "inertia"}:
        raise RobotSpecError("expected a table with mass, com, inertia", src, "robot.payload")
    try:
        mass = float(p.get("mass", 0.0))
        com = np.array(p.get("com", [0, 0, 0]), dtype=float)
        inertia = np.array(p.get("inertia", [0, 0, 0, 0, 0, 0]), dtype=float)
    except (TypeError, ValueError):
        raise RobotSpecError("payload values must be numbers", src, "robot.payload") from None
    if not (np.isfinite(mass) and mass >= 0):
        raise RobotSpecError("payload mass must be finite and >= 0 kg", src, "robot.payload.mass")
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise RobotSpecError("payload com must be 3 finite numbers (m)", src, "robot.payload.com")
    if inertia.shape == (6,):
        ixx, iyy, izz, ixy, ixz, iyz = inertia
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if inertia.shape != (3, 3) or not np.all(np.isfinite(inertia)) or np.linalg.eigvalsh(0.5 * (inertia + inertia.T)).min() < -1e-12:
        raise RobotSpecError("payload inertia must be [ixx, iyy, izz, ixy, ixz, iyz] or 3x3, symmetric positive semi-definite (kg m^2)", src, "robot.payload.inertia")
    if mass == 0:
        return model
    model = model.copy()
    f = model.frames[frame_id]
    inert = f.placement.act(pin.Inertia(mass, com, inertia))
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + inert
    return model

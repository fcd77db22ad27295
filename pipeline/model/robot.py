"""Robot specs: a Pinocchio model from URDF plus what the DCE need on top of it.

A robot is (issue "Foundation"): a URDF model, an operational frame, the task-space rows it
controls, a transmission matrix G (rotor rates = G · joint rates, so Γ = Gᵀ Υ, seed 001 eq. A.6),
one actuator per motor and an optional payload at the operational point. The ``[robot]`` table of
``configs/<name>.toml``::

    [robot]
    name = "puma560"
    urdf = "urdf/puma560.urdf"          # relative to the TOML, or "erd:<path>" in example-robot-data
    frame = "wrist_center"              # operational frame (URDF link or frame name)
    frame_type = "body"                 # optional: which frame a name shared by a link and a joint
                                        # means (body, joint, fixed_joint, op, sensor; default body)
    task = ["x", "y", "z", "wx", "wy", "wz"]   # world-frame rows; linear first
    gear_ratios = [-62.6111, ...]       # G = diag(gear_ratios), or
    transmission = [[...], ...]         # a full n x n G (coupled drives)
    catalog = "../catalogs/seed001_table2.csv"
    actuators = ["puma-1.46", ...]      # catalogue names, or inline tables
    redundancy = "exact"                # "exact" (default) or "dce": only used when task rows < joints
    locked_joints = { finger = 0.0 }    # optional: joints fixed at a value (rad or m), removed from the model
                                        # (a floating or planar joint: 0 only, its neutral placement);
                                        # within the joint's limits; a <mimic> follower at a·q_leader + b
    repair_inertia = false              # optional: repair invalid inertia tensors (pipeline.model.urdf_inertia)
    mjcf = "arm.xml"                    # instead of urdf: an MJCF file, relative to the TOML, read in memory
                                        # (pipeline.model.mjcf; no file written; the joints' armature is not
                                        # added: the actuators' rotor_inertia is used). With urdf: informative,
                                        # the MJCF file `init --mjcf` wrote the URDF from
    [robot.payload]                     # optional, at the operational frame
    mass = 0.0                          # kg
    com = [0.0, 0.0, 0.0]               # m, in the operational frame
    inertia = [ixx, iyy, izz, ixy, ixz, iyz]   # kg m^2 about the com

The URDF is read strictly and its physics checked (:mod:`pipeline.model.urdf_load`). Continuous
joints are revolute joints on [−π, π): angles given for them are wrapped into that interval
(:meth:`Robot.wrap`) and never outside their limits.

Units: m, kg, kg·m², rad, N·m, rad/s (SI). The task has m <= n rows (n joints): m = n is the
seeds' non-redundant case; m < n (a redundant arm such as the Panda, or a position-only task) is
handled by :mod:`pipeline.dce.facets`, whose work grows as C(n, m − 1): beyond
``MAX_FACET_SUBSETS`` subsets the spec is refused.

``<mimic>`` followers on the chain (q_f = a · q_L + b) are modelled by reduced coordinates
(:mod:`pipeline.model.mimic`): n counts the independent joints only, one actuator each.
"""

from __future__ import annotations

import importlib.metadata
import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import tomllib

from pipeline.errors import RobotSpecError
from pipeline.model.actuators import ActuatorSet, Catalog, actuator_from_spec, load_catalog
from pipeline.model.description import Description, derived_description, urdf_description
from pipeline.model.fields import unknown_key
from pipeline.model.mimic import Mimic, couple, dof_joint_ids, dof_joint_names
from pipeline.model.urdf_inertia import judge_defects
from pipeline.model.urdf_load import MAX_MASS, UrdfInfo, build_model, parse_urdf, reduce_model, resolve_frame
from pipeline.model.urdf_tree import read_urdf_bytes

#: Task-row names -> index into Pinocchio's 6-row spatial Jacobian [v; ω] (LOCAL_WORLD_ALIGNED).
TASK_ROWS = {"x": 0, "y": 1, "z": 2, "wx": 3, "wy": 4, "wz": 5}
#: Redundancy formulations for m < n (pipeline.dce.facets): every torque of the box ("exact") or
#: the seeds' dynamically consistent torque without null-space component ("dce").
REDUNDANCY = ("exact", "dce")
#: Largest number C(n, m − 1) of generator subsets the facet enumeration accepts: 7 → 6 joints
#: gives 21, 8 → 6 56, 9 → 6 126, 10 → 6 252; 11 → 6 (462) is refused. Work and memory per
#: configuration grow linearly with it (2 C(n, m − 1) DCE rows).
MAX_FACET_SUBSETS = 256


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
    inertia: tuple[tuple[float, float, float], ...] = ((0.0,) * 3,) * 3


@dataclass(frozen=True, eq=False, kw_only=True)
class Robot:
    """A non-redundant robot arm ready for the DCE.

    Attributes:
        name: robot name.
        model: Pinocchio model of the links, payload included (rotor inertia is *not* in it:
            :mod:`pipeline.dce.dynamics` adds Gᵀ diag(I_rotor) G).
        frame_id: Pinocchio frame id of the operational point.
        task_rows: (m,) indices into the spatial Jacobian rows [vx vy vz ωx ωy ωz], m <= n.
        n_linear: r, the number of linear task rows (they come first).
        transmission: G, (n, n), rotor rates = G · joint rates (dimensionless or rad/rad).
        actuators: the default actuator set (one per motor).
        catalog: the catalogue the actuators came from, if any.
        source: the TOML file.
        description: the URDF text the model is built from and its file (the URDF, or the MJCF
            it was derived from in memory): :class:`pipeline.model.description.Description`.
        redundancy: "exact" or "dce" (used only when m < n, see pipeline.dce.facets).
        locked_joints: (name, value) pairs removed from the URDF model (rad or m).
        frame_type: the ``robot.frame_type`` of the spec (None: the default resolution).
        continuous_joints: names of the joints that are continuous in the URDF (angles wrapped
            into [−π, π)).
        urdf_effort, urdf_velocity: (n,) the URDF ``<limit>`` effort [N·m or N] and velocity
            [rad/s or m/s] of each joint, NaN where the file gives none (an MJCF: its torque
            limits, NaN where none; no velocities).
        warnings: lines to show the user (a normalised joint axis, drives beyond the URDF limits,
            a repaired inertia).
        notes: facts for the manifest (an invalid inertia the chain cannot feel, ignored).
        repair_inertia: ``robot.repair_inertia``: invalid inertia tensors repaired.
        mimic: the reduction of the free ``<mimic>`` followers (:mod:`pipeline.model.mimic`), or
            None: ``model`` is then Pinocchio's mimic model, whose n = nv coordinates are the
            independent joints (:attr:`joint_names`); the followers are joints of the model
            without degrees of freedom.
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
    description: Description
    redundancy: str = "exact"
    locked_joints: tuple[tuple[str, float], ...] = ()
    frame_type: str | None = None
    continuous_joints: tuple[str, ...] = ()
    urdf_effort: tuple[float, ...] = ()
    urdf_velocity: tuple[float, ...] = ()
    warnings: tuple[str, ...] = ()
    payload: Payload | None = None  # the [robot.payload] table, already in ``model``
    notes: tuple[str, ...] = ()
    repair_inertia: bool = False
    mimic: Mimic | None = None

    @property
    def dof_joints(self) -> list[int]:
        """(n,) Pinocchio joint ids of the independent joints, in the order of the coordinates
        (every joint of the model but the ``<mimic>`` followers)."""
        return dof_joint_ids(self.model)

    @property
    def prismatic(self) -> tuple[bool, ...]:
        """(n,) True where the joint is prismatic (its effort in N, its speed in m/s)."""
        return tuple(
            self.model.joints[j].shortname().startswith(("JointModelP", "JointModelPrismatic"))
            and not self.model.joints[j].shortname().startswith("JointModelPlanar")
            for j in self.dof_joints
        )

    @property
    def joint_units(self) -> tuple[tuple[str, str], ...]:
        """(n,) (effort unit, speed unit) of each joint, joint side: ``N``, ``m/s`` for a prismatic
        joint, ``N*m``, ``rad/s`` otherwise (the units of ``urdf_effort``, ``urdf_velocity``)."""
        return tuple(("N", "m/s") if p else ("N*m", "rad/s") for p in self.prismatic)

    @property
    def motor_units(self) -> tuple[tuple[str, str], ...]:
        """(n,) (torque unit, speed unit) of each motor: ``N``, ``m/s`` for the motor of a
        prismatic joint (a diagonal G maps motor i to joint i), ``N*m``, ``rad/s`` otherwise.

        With a coupled (non-diagonal) G every motor stays rotary, a prismatic joint's too: a motor
        of a coupled drive moves several joints, so it is not the linear actuator of one slide; its
        rotor turns (rad/s) and G's entries carry the units (rad/m in a prismatic joint's column),
        so that θ̇ = G q̇ is in rad/s and τ_m = G⁻ᵀ τ in N·m for every motor."""
        G = np.asarray(self.transmission)
        diagonal = np.array_equal(G, np.diag(np.diag(G)))
        joint = self.joint_units
        return tuple(joint[i] if diagonal and i < len(joint) else ("N*m", "rad/s") for i in range(self.n))

    @property
    def linear_motors(self) -> tuple[bool, ...]:
        """(n,) True where the motor is linear (:attr:`motor_units` N, m/s): the flags of the
        motor-side columns (:class:`pipeline.datasets.schema.Conditions`)."""
        return tuple(u == ("N", "m/s") for u in self.motor_units)

    @property
    def n(self) -> int:
        return self.model.nv

    @property
    def n_task(self) -> int:
        """m, the number of task rows (= n for a non-redundant arm)."""
        return len(self.task_rows)

    @property
    def redundant(self) -> bool:
        """Fewer task rows than joints: the DCE rows are facets (pipeline.dce.facets)."""
        return self.n_task < self.n

    @property
    def n_linear(self) -> int:
        return sum(1 for r in self.task_rows if r < 3)

    @property
    def n_angular(self) -> int:
        return self.n_task - self.n_linear

    @property
    def joint_names(self) -> list[str]:
        """(n,) names of the independent joints, the columns q1..qn (followers excluded)."""
        return dof_joint_names(self.model)

    @property
    def posed_joint_names(self) -> list[str]:
        """The names of every joint of the model, the ``<mimic>`` followers included, in model
        order: the joints a recording poses (:meth:`posed`); :attr:`joint_names` without followers."""
        return list(self.model.names)[1:]

    def posed(self, q: np.ndarray) -> np.ndarray:
        """(N, len(posed_joint_names)) the value [rad or m] of every joint of the model at q (N, n):
        q itself, or S q + c with followers (:mod:`pipeline.model.mimic`)."""
        return q if self.mimic is None else self.mimic.expand(q)

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.model.lowerPositionLimit, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.model.upperPositionLimit, dtype=float)

    @property
    def continuous(self) -> np.ndarray:
        """(n,) bool: the continuous joints (no position limits; angles wrapped into [−π, π))."""
        return np.array([name in self.continuous_joints for name in self.joint_names], dtype=bool)

    def wrap(self, q: np.ndarray) -> np.ndarray:
        """q (N, n) [rad] with the continuous joints' angles wrapped into [−π, π) (q itself when
        the arm has none): q and q + 2πk give the same configuration."""
        if not self.continuous_joints:
            return q
        cont = self.continuous
        q = np.array(q, dtype=float)
        q[..., cont] = wrap_angle(q[..., cont])
        return q

    def within_limits(self, q: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        """(N,) bool: every joint angle of q (N, n) [rad] within the URDF limits (± ``tol`` rad);
        continuous joints are always within."""
        ok = (q >= self.lower - tol) & (q <= self.upper + tol)
        if self.continuous_joints:
            ok |= self.continuous
        return np.all(ok, axis=1)

    def model_for(self, actuators: ActuatorSet) -> pin.Model:
        """The link model with each motor's mass added (seed 001 eq. 7–9).

        Motor i (driving independent joint i, :attr:`dof_joints`) is taken as a point mass on the
        parent body of joint i, at the joint origin; a motor on the fixed base changes nothing.
        With all masses zero (the seed's PUMA model) this is :attr:`model` itself.
        """
        masses = actuators.mass
        if not np.any(masses > 0):
            return self.model
        model = self.model.copy()
        for i, m in zip(self.dof_joints, masses, strict=True):
            parent = model.parents[i]
            if m > 0 and parent > 0:
                point = pin.Inertia(float(m), np.zeros(3), np.zeros((3, 3)))
                model.inertias[parent] = model.inertias[parent] + model.jointPlacements[i].act(point)
        return model


def wrap_angle(q: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped into the half-open interval [−π, π)."""
    w = np.mod(np.asarray(q, dtype=float) + math.pi, 2 * math.pi) - math.pi
    return np.where(w >= math.pi, -math.pi, w)  # mod may round up to 2π


def robot_names() -> list[str]:
    """Names of the built-in robot specs (``configs/*.toml``)."""
    return sorted(p.stem for p in CONFIGS.glob("*.toml") if not p.name.startswith("."))  # not editor/hidden files


def spec_path(robot: str) -> Path:
    """The spec file of a built-in robot name, or the path itself if it is a file."""
    p = Path(robot)
    if p.suffix == ".toml":
        if not p.is_file():
            raise RobotSpecError("robot spec file not found", str(p))
        return p
    p = CONFIGS / f"{robot}.toml"
    if not p.is_file():
        raise RobotSpecError(
            f"unknown robot {robot!r}; built-in robots: {', '.join(robot_names())} (or give a path to a .toml spec)",
            "ROBOT",
        )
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


def _resolve_file(value: object, path: Path, kind: str = "urdf") -> Path:
    """The file ``robot.<kind>`` of spec ``path`` names (relative to its folder, or ``erd:<path>``
    in example-robot-data), resolved; one-line RobotSpecError when it is not a readable file."""
    src, key, what = str(path), f"robot.{kind}", kind.upper()
    if not isinstance(value, str) or not value:
        raise RobotSpecError(f"expected the path of the {what} file (a string)", src, key)
    p = erd_root() / value[4:] if value.startswith("erd:") else path.parent / value
    try:
        p = p.resolve(strict=True)
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop on Python < 3.13
        loop = isinstance(exc, RuntimeError) or "loop" in str(exc).lower()
        raise RobotSpecError(f"{what} file {'in a symlink loop' if loop else 'not found'}: {p}", src, key) from None
    if not p.is_file():
        raise RobotSpecError(f"{what} file not found: {p}", src, key)
    return p


@dataclass(frozen=True)
class _Described:
    """What a ``[robot]`` table's description file gives: the :class:`Description`, and for an
    MJCF file its joints' armature [kg·m² or kg], torque limits [N·m or N; inf: none] and notes."""

    description: Description
    armature: dict[str, float]
    limits: dict[str, float]
    notes: tuple[str, ...] = ()


def _describe(t: dict, path: Path) -> _Described:
    """``robot.urdf`` (read as it is; a ``robot.mjcf`` beside it is informative), or ``robot.mjcf``
    alone: the URDF text of :func:`pipeline.model.mjcf.read_mjcf`, in memory."""
    if "urdf" in t or "mjcf" not in t:
        urdf = _resolve_file(t.get("urdf"), path)
        return _Described(urdf_description(urdf, read_urdf_bytes(urdf, str(urdf))), {}, {})
    from pipeline.model.mjcf import read_mjcf

    mjcf = _resolve_file(t["mjcf"], path, "mjcf")
    try:
        arm = read_mjcf(mjcf, str(mjcf), key="robot.mjcf")
        data = mjcf.read_bytes()
    except OSError as exc:
        raise RobotSpecError(f"cannot read the MJCF {mjcf} ({exc.strerror or exc})", str(path), "robot.mjcf") from None
    except RobotSpecError as exc:
        if exc.key != "robot.mjcf":  # a defect inside the file: named by the file and its element
            raise
        raise RobotSpecError(f"{mjcf}: {exc.message}", str(path), "robot.mjcf") from None
    return _Described(
        derived_description("mjcf", mjcf, data, arm.urdf),
        {n: j.armature for n, j in arm.joints.items()},
        arm.limits,
        arm.notes,
    )


def _armature_note(d: _Described, joints: list[str]) -> tuple[str, ...]:
    """The one line saying which of ``joints`` have a non-zero MJCF armature (not added)."""
    have = [(n, d.armature[n]) for n in joints if d.armature.get(n, 0.0) > 0]
    if not have:
        return ()
    values = ", ".join(f"{n} {a:g}" for n, a in have)
    return (
        f"{d.description.file}: joint armature (joint-side rotor inertia, kg*m^2; kg for a slide) {values} is not "
        "added: the actuators' rotor_inertia ([robot] actuators) is used instead; `dcmap init --mjcf` carries the "
        "armature as rotor_inertia with gear 1",
    )


def erd_root() -> Path:
    """example-robot-data's ``robots/`` folder (``erd:<path>`` URDF paths are relative to it)."""
    dist = importlib.metadata.distribution("example-robot-data")
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def _matrix(value: object, n: int, src: str, key: str) -> np.ndarray:
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise RobotSpecError(f"expected an {n} x {n} matrix of numbers", src, key) from None
    if m.shape != (n, n):
        raise RobotSpecError(f"expected an {n} x {n} matrix, got shape {m.shape}", src, key)
    if not np.all(np.isfinite(m)):
        raise RobotSpecError("matrix entries must be finite", src, key)
    return m


#: A robot name: letters, digits, ``-`` and ``_`` (it names files and folders: ``outputs/<name>``,
#: ``<name>.rrd``; no ``/``, ``..`` or absolute path can put an output elsewhere).
SIMPLE_NAME = re.compile(r"[A-Za-z0-9_-]{1,64}")


def robot_name(t: dict, path: Path) -> str:
    """``[robot] name`` of the spec ``path`` (default: the file's stem), refused unless it is a
    :data:`SIMPLE_NAME` (RobotSpecError, one line, exit 2)."""
    name = t.get("name", path.stem)
    if not isinstance(name, str) or not SIMPLE_NAME.fullmatch(name):
        key = "robot.name" if "name" in t else "robot.name (default: the file name)"
        raise RobotSpecError(
            f"expected a simple name (letters, digits, - and _, at most 64), got {name!r}", str(path), key
        )
    return name


#: The keys of a spec's ``[robot]`` table.
ROBOT_KEYS = frozenset(
    {
        "name",
        "urdf",
        "frame",
        "task",
        "gear_ratios",
        "transmission",
        "catalog",
        "actuators",
        "payload",
        "description",
        "redundancy",
        "locked_joints",
        "frame_type",
        "base_position",  # m, the root in the world frame (pipeline.model.scene)
        "base_rpy",  # rad
        "repair_inertia",
        "mjcf",
        "xacro",
    }
)


def _known_keys(t: dict, name: str, accepted: list[str] | tuple[str, ...], src: str) -> None:
    """RobotSpecError naming the first key of the table ``[name]`` that is not ``accepted``."""
    bad = unknown_key(t, accepted)
    if bad is not None:
        raise RobotSpecError(bad[1], src, f"{name}.{bad[0]}")


def robot_from_table(t: Any, path: Path) -> Robot:
    """Build a :class:`Robot` from the parsed ``[robot]`` table of ``path``."""
    src = str(path)
    if not isinstance(t, dict):
        raise RobotSpecError("missing [robot] table", src, "robot")
    _known_keys(t, "robot", sorted(ROBOT_KEYS), src)
    name = robot_name(t, path)
    described = _describe(t, path)
    desc = described.description
    repair = t.get("repair_inertia", False)
    if not isinstance(repair, bool):
        raise RobotSpecError("expected true or false", src, "robot.repair_inertia")
    model, locked, info, mimic = urdf_model(desc.xml, str(desc.file), t.get("locked_joints", {}), src, repair=repair)
    frame = t.get("frame")
    frame_id = resolve_frame(model, frame, t.get("frame_type"), src)
    rows = _task_rows(t.get("task"), model.nv, src)
    redundancy = _redundancy(t.get("redundancy", "exact"), n=model.nv, m=len(rows), src=src)
    G = _transmission(t, model, src)
    catalog = None
    if "catalog" in t:
        if not isinstance(t["catalog"], str):
            raise RobotSpecError("expected a catalogue path", src, "robot.catalog")
        catalog = load_catalog((path.parent / t["catalog"]).resolve())
    actuators = _default_actuators(t.get("actuators"), model, catalog=catalog, src=src)
    payload = parse_payload(t["payload"], src) if "payload" in t else None
    if payload is not None:
        model = with_payload(model, frame_id, payload)
    names = dof_joint_names(model)
    effort, velocity = _joint_limits(info, described, names)
    return Robot(
        name=str(name),
        model=model,
        frame_id=frame_id,
        task_rows=rows,
        transmission=G,
        actuators=actuators,
        catalog=catalog,
        source=src,
        frame_name=str(frame),
        description=desc,
        redundancy=redundancy,
        locked_joints=locked,
        frame_type=t.get("frame_type"),
        continuous_joints=tuple(j for j in names if j in info.continuous),
        urdf_effort=effort,
        urdf_velocity=velocity,
        warnings=info.warnings,
        payload=payload,
        notes=info.notes + described.notes + _armature_note(described, names) + (mimic.notes if mimic else ()),
        repair_inertia=repair,
        mimic=mimic,
    )


def _task_rows(task: object, n: int, src: str) -> tuple[int, ...]:
    """``robot.task``: the distinct task rows, linear first, then angular (x y z order), 1 to n of
    them, as indices into the spatial Jacobian rows (:data:`TASK_ROWS`)."""
    if (
        not isinstance(task, list)
        or not all(isinstance(r, str) and r in TASK_ROWS for r in task)
        or len(set(task)) != len(task)
    ):
        raise RobotSpecError(f"expected a list of distinct task rows from {list(TASK_ROWS)}", src, "robot.task")
    rows = tuple(TASK_ROWS[r] for r in task)
    if list(rows) != sorted(rows):
        raise RobotSpecError("task rows must be linear first, then angular, in x y z order", src, "robot.task")
    if not rows or len(rows) > n:
        raise RobotSpecError(
            f"the arm has {n} joints but {len(rows)} task rows: expected 1 to {n} task rows (no more rows than joints)",
            src,
            "robot.task",
        )
    return rows


def _redundancy(redundancy: Any, *, n: int, m: int, src: str) -> str:
    """``robot.redundancy`` (one of :data:`REDUNDANCY`), refused for ``exact`` where the facet
    enumeration of n joints and m task rows has more than :data:`MAX_FACET_SUBSETS` subsets."""
    if redundancy not in REDUNDANCY:
        raise RobotSpecError(f"expected one of {', '.join(REDUNDANCY)}, got {redundancy!r}", src, "robot.redundancy")
    if redundancy == "exact" and m < n and math.comb(n, m - 1) > MAX_FACET_SUBSETS:
        raise RobotSpecError(
            f"{n} joints and {m} task rows give C({n},{m - 1}) = {math.comb(n, m - 1)} "
            "facet subsets "
            f"(more than {MAX_FACET_SUBSETS}): the facet enumeration is not practical; lock joints, add task rows "
            'or set redundancy = "dce"',
            src,
            "robot.task",
        )
    return redundancy


def _transmission(t: dict, model: pin.Model, src: str) -> np.ndarray:
    """G, (n, n), from exactly one of ``robot.gear_ratios`` (diagonal) or ``robot.transmission``
    (full), refused unless invertible (seed 001 eq. A.6)."""
    n = model.nv
    if ("gear_ratios" in t) == ("transmission" in t):
        raise RobotSpecError("give exactly one of 'gear_ratios' (diagonal G) or 'transmission' (full G)", src, "robot")
    if "gear_ratios" in t:
        g = t["gear_ratios"]
        if not isinstance(g, list) or len(g) != n:
            raise RobotSpecError(f"expected {n} gear ratios{_joints_hint(model)}", src, "robot.gear_ratios")
        G = _matrix(
            np.diag(np.array(g, dtype=float))
            if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in g)
            else g,
            n,
            src,
            "robot.gear_ratios",
        )
    else:
        G = _matrix(t["transmission"], n, src, "robot.transmission")
    if np.linalg.cond(G) > 1e12:
        raise RobotSpecError(
            "transmission matrix G is singular (it must be invertible, seed 001 eq. A.6)",
            src,
            "robot.gear_ratios" if "gear_ratios" in t else "robot.transmission",
        )
    return G


def _default_actuators(acts: object, model: pin.Model, *, catalog: Catalog | None, src: str) -> ActuatorSet:
    """``robot.actuators``: the default set, one actuator per motor (names resolved in ``catalog``)."""
    n = model.nv
    if not isinstance(acts, list):
        raise RobotSpecError(f"expected a list of {n} actuators", src, "robot.actuators")
    if len(acts) != n:
        raise RobotSpecError(
            f"expected one actuator per motor: {n}, got {len(acts)}{_joints_hint(model)}", src, "robot.actuators"
        )
    return ActuatorSet(
        "default", tuple(actuator_from_spec(a, catalog, src, f"robot.actuators[{i}]") for i, a in enumerate(acts))
    )


def _joints_hint(model: pin.Model) -> str:
    """Which joints the count is about, and how to leave one out (a gripper, another arm)."""
    names = dof_joint_names(model)
    return f" (one per joint: {', '.join(names)}; lock the others in robot.locked_joints, or use `dcmap init --urdf`)"


def _or_nan(v: float | None) -> float:
    return math.nan if v is None or not math.isfinite(v) else float(v)


def _joint_limits(
    info: UrdfInfo, described: _Described, names: list[str]
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(effort [N·m or N], velocity [rad/s or m/s]) per joint of ``names``, NaN where none is
    known: the URDF's ``<limit>``, or for an MJCF the torque limits of
    :func:`pipeline.model.mjcf.torque_limits` and no speed (MJCF has none: the 0 its URDF text
    carries means none, not a limit)."""
    if described.description.kind == "mjcf":
        return tuple(_or_nan(described.limits.get(j)) for j in names), (math.nan,) * len(names)
    joints = [info.joints.get(j) for j in names]
    return (
        tuple(_or_nan(j.effort if j else None) for j in joints),
        tuple(_or_nan(j.velocity if j else None) for j in joints),
    )


def urdf_model(
    xml: str | bytes, urdf_src: str, locked_spec: object, src: str, repair: bool = False
) -> tuple[pin.Model, tuple[tuple[str, float], ...], UrdfInfo, Mimic | None]:
    """The checked Pinocchio model of URDF text ``xml`` (named ``urdf_src`` in errors) with the
    joints of ``locked_spec`` ({name: value}, from spec file ``src``) locked; every joint left must
    have one degree of freedom, and the inertia defects the free joints can feel are refused (the
    others are the returned info's ``notes``). Free ``<mimic>`` followers of free leaders are
    coupled (:func:`pipeline.model.mimic.couple`: the model returned is then the mimic model, with
    its :class:`~pipeline.model.mimic.Mimic`, else None). ``repair``: invalid inertias repaired
    (:func:`pipeline.model.urdf_inertia.repaired_inertia`)."""
    info = parse_urdf(xml, urdf_src, repair=repair)
    spec = set(locked_spec) if isinstance(locked_spec, dict) else set()
    notes = judge_defects(info, {j.name for j in info.joints.values() if j.moving and j.name not in spec})
    if info.defects:  # the ones left can't change the dynamics: Pinocchio gets valid stand-ins
        info = parse_urdf(xml, urdf_src, repair=repair, ignored=frozenset(info.defects))
    model, locked = lock_joints(build_model(info), locked_spec, src, info)
    check_mimic(info, set(list(model.names)[1:]), dict(locked), src)
    info = replace(info, notes=notes)
    for j in range(1, model.njoints):
        if model.joints[j].nq != 1 or model.joints[j].nv != 1:
            kind = info.joints[model.names[j]].kind if model.names[j] in info.joints else "multi-DoF"
            raise RobotSpecError(
                f"a {kind} joint: only one-DoF joints (revolute, continuous, prismatic) can be mapped; lock it "
                "(robot.locked_joints) or start the chain below it",
                urdf_src,
                f"joint {model.names[j]}",
            )
    model, mimic = couple(model, info)
    return model, locked, info, mimic


def check_mimic(info: UrdfInfo, free: set[str], locked: dict[str, float], src: str) -> None:
    """Refuse a ``<mimic>`` follower (q_f = a · q_leader + b) that is free while its leader is
    locked, or locked while its leader is free, or locked at another value than a · q_leader + b
    (a free follower of a free leader is coupled: :func:`pipeline.model.mimic.couple`)."""
    for j in info.joints.values():
        if j.mimic is None:
            continue
        leader, a, b = j.mimic
        key = f"robot.locked_joints.{j.name}" if j.name in locked else f"joint {j.name}"
        if j.name in free and leader in locked:
            raise RobotSpecError(
                f"free, but it mimics {leader}, locked at {locked[leader]!r}: lock it too, at "
                f"{a:g} * {locked[leader]!r} + {b:g} = {a * locked[leader] + b!r}",
                src,
                key,
            )
        if j.name in locked and leader in free:
            raise RobotSpecError(
                f"locked, but it mimics the free joint {leader}: it would move with it; lock {leader} too", src, key
            )
        if (
            j.name in locked
            and leader in locked
            and not math.isclose(locked[j.name], a * locked[leader] + b, rel_tol=1e-9, abs_tol=1e-12)
        ):
            raise RobotSpecError(
                f"locked at {locked[j.name]!r}, but it mimics {leader} locked at {locked[leader]!r}: expected "
                f"{a:g} * {locked[leader]!r} + {b:g} = {a * locked[leader] + b!r}",
                src,
                key,
            )


def _check_lock_value(model: pin.Model, jid: int, value: float, info: UrdfInfo | None, src: str, key: str) -> None:
    """A locked value within the joint's limits (continuous joints and mimic followers exempt: any
    angle is a valid lock, a follower is checked against its leader)."""
    name = model.names[jid]
    uj = info.joints.get(name) if info is not None else None
    if model.joints[jid].nq != 1 or (uj is not None and (uj.kind == "continuous" or uj.mimic is not None)):
        return
    lo = float(model.lowerPositionLimit[model.joints[jid].idx_q])
    hi = float(model.upperPositionLimit[model.joints[jid].idx_q])
    if not lo - 1e-12 <= value <= hi + 1e-12:
        raise RobotSpecError(f"expected a value within the joint limits [{lo:.6g}, {hi:.6g}], got {value!r}", src, key)


def lock_joints(
    model: pin.Model, spec: object, src: str, info: UrdfInfo | None = None
) -> tuple[pin.Model, tuple[tuple[str, float], ...]]:
    """The model with the joints of ``spec`` ({name: value}, rad or m) fixed at their values
    (pin.buildReducedModel: the bodies they carry become rigid parts of their parents), each within
    its limits (:func:`_check_lock_value`). A floating or planar joint is locked at 0 only: its
    neutral placement (identity)."""
    if not isinstance(spec, dict):
        raise RobotSpecError("expected a table { joint_name = value, ... }", src, "robot.locked_joints")
    if not spec:
        return model, ()
    names = [model.names[i] for i in range(1, model.njoints)]
    q0 = pin.neutral(model)
    ids, locked = [], []
    for name, value in spec.items():
        if name not in names:
            raise RobotSpecError(
                f"no joint named {name!r}; the URDF has: {', '.join(names)}", src, f"robot.locked_joints.{name}"
            )
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
            raise RobotSpecError("expected a finite number (rad or m)", src, f"robot.locked_joints.{name}")
        jid = model.getJointId(name)
        if model.joints[jid].nq != 1 and value != 0:
            raise RobotSpecError(
                "a multi-DoF (floating or planar) joint is locked only at 0, its neutral placement",
                src,
                f"robot.locked_joints.{name}",
            )
        _check_lock_value(model, jid, float(value), info, src, f"robot.locked_joints.{name}")
        if model.joints[jid].nq == 1:
            q0[model.joints[jid].idx_q] = float(value)
        ids.append(jid)
        locked.append((name, float(value)))
    if len(ids) == len(names):
        raise RobotSpecError("every joint is locked: nothing is left to actuate", src, "robot.locked_joints")
    return reduce_model(model, ids, q0), tuple(locked)


def parse_payload(p: object, src: str) -> Payload:
    """The ``[robot.payload]`` table ``p``: mass [kg] in [0, MAX_MASS], com [m] (operational
    frame), inertia about the com [kg·m²] as [ixx, iyy, izz, ixy, ixz, iyz] or 3 × 3, symmetric
    positive semi-definite."""
    if not isinstance(p, dict):
        raise RobotSpecError("expected a table with mass, com, inertia", src, "robot.payload")
    _known_keys(p, "robot.payload", ("mass", "com", "inertia"), src)
    try:
        mass = float(p.get("mass", 0.0))
        com = np.array(p.get("com", [0, 0, 0]), dtype=float)
        inertia = np.array(p.get("inertia", [0, 0, 0, 0, 0, 0]), dtype=float)
    except (TypeError, ValueError):
        raise RobotSpecError("payload values must be numbers", src, "robot.payload") from None
    if not (np.isfinite(mass) and 0 <= mass <= MAX_MASS):
        raise RobotSpecError(f"payload mass must be finite, in [0, {MAX_MASS:g}] kg", src, "robot.payload.mass")
    if com.shape != (3,) or not np.all(np.isfinite(com)):
        raise RobotSpecError("payload com must be 3 finite numbers (m)", src, "robot.payload.com")
    if inertia.shape == (6,):
        ixx, iyy, izz, ixy, ixz, iyz = inertia
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if (
        inertia.shape != (3, 3)
        or not np.all(np.isfinite(inertia))
        or np.linalg.eigvalsh(0.5 * (inertia + inertia.T)).min() < -1e-12
    ):
        raise RobotSpecError(
            "payload inertia must be [ixx, iyy, izz, ixy, ixz, iyz] or 3x3, symmetric positive semi-definite (kg m^2)",
            src,
            "robot.payload.inertia",
        )
    x, y, z = com.tolist()
    return Payload(mass, (x, y, z), tuple(tuple(r) for r in inertia.tolist()))


def with_payload(model: pin.Model, frame_id: int, pl: Payload) -> pin.Model:
    """The model with the payload ``pl`` (:func:`parse_payload` of ``[robot.payload]``) added to the
    body of frame ``frame_id``."""
    if pl.mass == 0:
        return model
    model = model.copy()
    f = model.frames[frame_id]
    inert = f.placement.act(pin.Inertia(pl.mass, np.array(pl.com), np.array(pl.inertia)))
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + inert
    return model

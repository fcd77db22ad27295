"""Strict URDF reading: parse, check the physics, build the Pinocchio model.

urdfdom (Pinocchio's URDF parser) skips what it cannot read with a C++ warning: a link whose
``<inertial>`` holds ``mass="nan"`` becomes massless and the map succeeds with a wrong answer. So
the file is parsed here first with :mod:`xml.etree.ElementTree` and every value the dynamics use is
checked; each failure is one :class:`~pipeline.errors.RobotSpecError` line
``error: <urdf>: link NAME|joint NAME: <what was expected>``:

- ``<inertial>``: mass in [0, 1e5] kg (0 is allowed: a massless link, e.g. a tool frame); centre of
  mass and rpy finite; the inertia tensor (six values, so symmetric by construction) positive
  semi-definite and its principal moments satisfying the triangle inequalities I_a + I_b >= I_c
  (equality allowed: slender rods, thin plates), both to a relative tolerance
  :data:`~pipeline.model.urdf_inertia.INERTIA_RTOL` of the trace (URDFs print inertias to a few
  digits). An invalid tensor is refused only where a revolute chain joint rotates it
  (:func:`pipeline.model.urdf_inertia.judge_defects`), or repaired on request;
- before all of that (:mod:`pipeline.model.urdf_tree`): size, encoding, xacro elements, control
  characters in names, and a tree of links (no cycle, no self-parent, one root);
- ``<mimic>`` joints: parsed (leader, multiplier, offset); a free follower of a free leader is
  coupled by reduced coordinates (:mod:`pipeline.model.mimic`), the other cases are checked by
  :func:`pipeline.model.robot.check_mimic`;
- joints: a known type; the axis finite and nonzero (a non-unit axis is normalised, with a
  warning); ``<limit>`` effort and velocity finite and >= 0, position limits finite with
  lower <= upper on revolute and prismatic joints (continuous joints have none, which is fine);
- after Pinocchio has built the model, every link's inertia is compared with the one parsed here
  (per body, as Pinocchio merges links joined by fixed joints): an inertial that urdfdom could not
  parse is an error, not a warning.

**Continuous joints** are given to Pinocchio as revolute joints on [−π, π] (their effort and
velocity kept): the same kinematics and dynamics as Pinocchio's unbounded (cos θ, sin θ) joint,
with one configuration coordinate per joint like every other joint, so every engine, grid and
input takes them as angles. :attr:`pipeline.model.robot.Robot.continuous` marks them; inputs are
wrapped into the half-open interval [−π, π) (:meth:`pipeline.model.robot.Robot.wrap`) and exempt
from the limit check.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import Counter
from dataclasses import dataclass, field
from typing import cast

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotSpecError
from pipeline.model.urdf_inertia import inertia_defect, repair_line, repaired_inertia
from pipeline.model.urdf_tree import check_counts, check_name, refuse_xacro, tree_index

#: A joint axis further than this from unit norm is normalised with a warning (closer: silently;
#: URDFs print axes to 6-9 digits, e.g. Romeo's).
AXIS_RTOL = 1e-6
#: Largest link mass accepted [kg].
MAX_MASS = 1e5
#: Joint types of the URDF format.
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
#: ``robot.frame_type`` values -> Pinocchio frame types.
FRAME_TYPES = {
    "body": pin.FrameType.BODY,
    "joint": pin.FrameType.JOINT,
    "fixed_joint": pin.FrameType.FIXED_JOINT,
    "op": pin.FrameType.OP_FRAME,
    "sensor": pin.FrameType.SENSOR,
}


@dataclass(frozen=True)
class UrdfJoint:
    """A joint as the file states it: angles rad, lengths m, effort N·m (or N), velocity rad/s (or
    m/s); None where the file gives no ``<limit>`` value."""

    name: str
    kind: str
    parent: str
    child: str
    axis: tuple[float, float, float]
    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None
    #: ``<mimic joint multiplier offset>``: (leader, a, b), q = a · q_leader + b; None if independent.
    mimic: tuple[str, float, float] | None = None

    @property
    def moving(self) -> bool:
        return self.kind in ("revolute", "continuous", "prismatic")

    @property
    def units(self) -> tuple[str, str]:
        """(effort unit, velocity unit): N and m/s for a prismatic joint, N*m and rad/s otherwise."""
        return ("N", "m/s") if self.kind == "prismatic" else ("N*m", "rad/s")


@dataclass(frozen=True)
class UrdfInertial:
    """A link's inertial: mass [kg], centre of mass xyz [m] and rpy [rad] in the link frame,
    inertia [ixx, iyy, izz, ixy, ixz, iyz] [kg·m²] about the centre of mass in the rpy frame."""

    mass: float
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]

    @property
    def tensor(self) -> np.ndarray:
        """The inertia tensor in the inertial's own (rpy) frame, as the file gives it, (3, 3) kg·m²."""
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])

    def matrix(self) -> np.ndarray:
        """The inertia tensor in the link frame (rotated by rpy), (3, 3) kg·m²."""
        R = pin.rpy.rpyToMatrix(*self.rpy)
        return R @ self.tensor @ R.T


@dataclass(frozen=True)
class UrdfInfo:
    """A checked URDF: its links' inertials, its joints (file order), the root link, the XML given
    to Pinocchio (continuous joints as revolute, axes normalised, inertias repaired on request),
    the warnings raised, and the inertia defects left for :func:`pipeline.model.urdf_inertia.relevant_defects`
    to judge ({link: what is wrong}: an invalid tensor matters only where a chain joint rotates it)."""

    name: str
    source: str
    inertials: dict[str, UrdfInertial | None]
    joints: dict[str, UrdfJoint]
    root: str
    xml: str
    warnings: tuple[str, ...] = ()
    defects: dict[str, str] = field(default_factory=dict, compare=False)
    notes: tuple[str, ...] = ()
    parent_joint: dict[str, str] = field(default_factory=dict, compare=False, repr=False)

    @property
    def links(self) -> list[str]:
        return list(self.inertials)

    @property
    def continuous(self) -> frozenset[str]:
        return frozenset(j.name for j in self.joints.values() if j.kind == "continuous")

    def joint_to(self, link: str) -> UrdfJoint | None:
        """The joint whose child is ``link`` (None for the root)."""
        name = self.parent_joint.get(link)
        return None if name is None else self.joints[name]

    def path(self, root: str, tip: str) -> list[UrdfJoint] | None:
        """The joints from link ``root`` down to link ``tip`` (root first), None if ``tip`` is not
        below ``root``."""
        out: list[UrdfJoint] = []
        link = tip
        while link != root:
            j = self.joint_to(link)
            if j is None:
                return None
            out.append(j)
            link = j.parent
        return out[::-1]


def _floats(
    text: str | None, count: int, default: tuple[float, ...] | None, what: str, src: str, key: str
) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise RobotSpecError(f"{what}: missing; expected {count} number(s)", src, key)
        return default
    try:
        vals = tuple(float(x) for x in text.split())
    except ValueError:
        vals = ()
    if len(vals) != count or not all(math.isfinite(v) for v in vals):
        raise RobotSpecError(f"{what}: expected {count} finite number(s), got {text.strip()!r}", src, key)
    return vals


def _inertial(el: ET.Element, src: str, key: str) -> UrdfInertial:
    """A link's ``<inertial>``, its numbers checked (the tensor's validity is judged later)."""
    origin = el.find("origin")
    xyz = _floats(
        None if origin is None else origin.get("xyz"), 3, (0.0, 0.0, 0.0), "inertial origin xyz (m)", src, key
    )
    rpy = _floats(
        None if origin is None else origin.get("rpy"), 3, (0.0, 0.0, 0.0), "inertial origin rpy (rad)", src, key
    )
    m_el = el.find("mass")
    (mass,) = _floats(None if m_el is None else m_el.get("value"), 1, None, "inertial mass (kg)", src, key)
    if not 0 <= mass <= MAX_MASS:
        raise RobotSpecError(
            f"inertial mass: expected a mass in [0, {MAX_MASS:g}] kg (0 for a massless link), got {mass!r}", src, key
        )
    i_el = el.find("inertia")
    names = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
    if i_el is None:
        raise RobotSpecError("inertial: missing <inertia ixx iyy izz ixy ixz iyz> (kg*m^2)", src, key)
    vals = tuple(_floats(i_el.get(a), 1, None, f"inertia {a} (kg*m^2)", src, key)[0] for a in names)
    # _floats checked the counts (3, 3 and 6 numbers)
    xyz3, rpy3 = cast("tuple[float, float, float]", xyz), cast("tuple[float, float, float]", rpy)
    return UrdfInertial(mass, xyz3, rpy3, cast("tuple[float, float, float, float, float, float]", vals))


def _joint(el: ET.Element, src: str, warnings: list[str]) -> UrdfJoint:
    name = el.get("name") or ""
    key = f"joint {name}"
    kind = el.get("type") or ""
    if kind not in JOINT_TYPES:
        raise RobotSpecError(f"expected a joint type among {', '.join(JOINT_TYPES)}, got {kind!r}", src, key)
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None or not parent.get("link") or not child.get("link"):
        raise RobotSpecError("expected <parent link=...> and <child link=...>", src, key)
    ax_el = el.find("axis")
    axis = np.array(_floats(None if ax_el is None else ax_el.get("xyz"), 3, (1.0, 0.0, 0.0), "axis xyz", src, key))
    lower = upper = effort = velocity = None
    if kind in ("revolute", "continuous", "prismatic"):
        axis = _unit_axis(axis, ax_el, src, key, warnings)
        effort, velocity, lower, upper = _joint_limits(el, kind, src, key)
    return UrdfJoint(
        name,
        kind,
        parent.get("link") or "",
        child.get("link") or "",
        tuple(axis),
        lower,
        upper,
        effort,
        velocity,
        _mimic(el.find("mimic"), src, key),
    )


def _mimic(el: ET.Element | None, src: str, key: str) -> tuple[str, float, float] | None:
    """``<mimic joint="L" multiplier="a" offset="b"/>`` -> (L, a, b) (defaults a = 1, b = 0)."""
    if el is None:
        return None
    leader = el.get("joint") or ""
    if not leader:
        raise RobotSpecError("mimic: expected <mimic joint=NAME ...>", src, key)
    (a,) = _floats(el.get("multiplier"), 1, (1.0,), "mimic multiplier", src, key)
    (b,) = _floats(el.get("offset"), 1, (0.0,), "mimic offset (rad or m)", src, key)
    return leader, a, b


def _unit_axis(axis: np.ndarray, ax_el: ET.Element | None, src: str, key: str, warnings: list[str]) -> np.ndarray:
    """The joint axis as a unit vector: a zero axis is refused, another norm is normalised (with a
    warning, and written back into the URDF element that Pinocchio reads)."""
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        raise RobotSpecError(f"axis: expected a nonzero direction, got {ax_el.get('xyz')!r}", src, key)  # type: ignore[union-attr]
    if abs(norm - 1.0) > AXIS_RTOL:
        axis = axis / norm
        unit = " ".join(f"{a:.9g}" for a in axis)
        warnings.append(
            f"{src}: {key}: axis of norm {norm:.6g} normalised to {unit}: the direction is kept, so the model is "
            "the same: no action needed unless you want this line gone (then normalise the axis in the URDF)"
        )
        ax_el.set("xyz", " ".join(repr(float(a)) for a in axis))  # type: ignore[union-attr]
    return axis


def _joint_limits(
    el: ET.Element, kind: str, src: str, key: str
) -> tuple[float | None, float | None, float | None, float | None]:
    """(effort, velocity, lower, upper) of a moving joint's ``<limit>`` (SI; None where not given;
    a continuous joint has no lower/upper and gets the revolute limits [-pi, pi] in the element)."""
    effort = velocity = lower = upper = None
    lim = el.find("limit")
    if lim is not None:
        effort, velocity = (_limit(lim, a, src, key) for a in ("effort", "velocity"))
        if kind != "continuous":
            lower, upper = (_limit(lim, a, src, key, signed=True) for a in ("lower", "upper"))
            lower, upper = lower or 0.0, upper or 0.0
            if lower > upper:
                raise RobotSpecError(f"limit: expected lower <= upper, got {lower!r} > {upper!r}", src, key)
    elif kind != "continuous":
        raise RobotSpecError("expected a <limit lower upper effort velocity> element", src, key)
    if kind == "continuous":  # Pinocchio gets a revolute joint on [-pi, pi] (module docstring)
        el.set("type", "revolute")
        if lim is None:
            lim = ET.SubElement(el, "limit", {"effort": "0", "velocity": "0"})
        lim.set("lower", repr(-math.pi))
        lim.set("upper", repr(math.pi))
    return effort, velocity, lower, upper


def _limit(lim: ET.Element, attr: str, src: str, key: str, signed: bool = False) -> float | None:
    text = lim.get(attr)
    if text is None:
        return None
    (v,) = _floats(text, 1, None, f"limit {attr}", src, key)
    if not signed and v < 0:
        raise RobotSpecError(f"limit {attr}: expected a finite number >= 0, got {text!r}", src, key)
    return v


def _xml_root(text: str | bytes, src: str) -> ET.Element:
    """The ``<robot>`` element of URDF text or bytes (bytes decoded by their declared encoding)."""
    try:
        root = ET.fromstring(text)
    except (ET.ParseError, UnicodeError, LookupError) as exc:
        raw = text if isinstance(text, bytes) else text.encode()
        if "unbound prefix" in str(exc) and b"<xacro:" in raw:
            refuse_xacro(ET.Element("{http://www.ros.org/wiki/xacro}element"), src)
        raise RobotSpecError(f"malformed XML ({' '.join(str(exc).split())[:200]})", src) from None
    if root.tag != "robot":
        raise RobotSpecError(f"expected a <robot> root element, got <{root.tag}>", src)
    refuse_xacro(root, src)
    check_name(root.get("name") or "", src, "robot name")
    return root


def _links(
    root: ET.Element, src: str, repair: bool, notes: list[str], ignored: frozenset[str]
) -> tuple[dict, dict[str, str]]:
    """({link: inertial or None}, {link: inertia defect}) of the ``<link>`` elements; with
    ``repair``, an invalid tensor is repaired in place (the XML too) and reported in ``notes``;
    those of the ``ignored`` links are repaired silently (the chain cannot feel them: noted by
    the caller), so that Pinocchio never holds an unphysical tensor."""
    inertials: dict[str, UrdfInertial | None] = {}
    defects: dict[str, str] = {}
    for link_el in root.findall("link"):
        name = link_el.get("name") or ""
        check_name(name, src, f"link {name}")
        if name in inertials:
            raise RobotSpecError("duplicate link name", src, f"link {name}")
        inert_el = link_el.find("inertial")
        inertial = None if inert_el is None else _inertial(inert_el, src, f"link {name}")
        defect = None if inertial is None else inertia_defect(inertial.tensor)
        if inertial is not None and defect and (repair or name in ignored):
            fixed = repaired_inertia(inertial.tensor)
            if name not in ignored:
                notes.append(repair_line(name, inertial.tensor, fixed, src))
            six = (fixed[0, 0], fixed[1, 1], fixed[2, 2], fixed[0, 1], fixed[0, 2], fixed[1, 2])
            i_el = inert_el.find("inertia")  # type: ignore[union-attr]
            for attr, v in zip(("ixx", "iyy", "izz", "ixy", "ixz", "iyz"), six, strict=True):
                i_el.set(attr, repr(float(v)))  # type: ignore[union-attr]
            inertial = UrdfInertial(inertial.mass, inertial.xyz, inertial.rpy, tuple(float(v) for v in six))  # type: ignore[arg-type]
            defect = None
        if defect:
            defects[name] = defect
        inertials[name] = inertial
    return inertials, defects


def parse_urdf(text: str | bytes, src: str, repair: bool = False, ignored: frozenset[str] = frozenset()) -> UrdfInfo:
    """Parse and check a URDF (module docstring); ``src`` names it in errors. ``repair``: replace
    every invalid inertia tensor (:func:`pipeline.model.urdf_inertia.repaired_inertia`), one
    warning line each; ``ignored``: links whose invalid tensor the chain cannot feel (replaced
    the same way, without a warning: the caller notes them)."""
    root = _xml_root(text, src)
    check_counts(len(root.findall("link")), len(root.findall("joint")), src)
    warnings: list[str] = []
    inertials, defects = _links(root, src, repair, warnings, ignored)
    joints: dict[str, UrdfJoint] = {}
    for el in root.findall("joint"):
        j = _joint(el, src, warnings)
        check_name(j.name, src, f"joint {j.name}")
        if j.name in joints:
            raise RobotSpecError("duplicate joint name", src, f"joint {j.name}")
        for link in (j.parent, j.child):
            if link not in inertials:
                raise RobotSpecError(f"no link named {link!r}", src, f"joint {j.name}")
        joints[j.name] = j
    for j in joints.values():
        if j.mimic and (j.mimic[0] not in joints or not joints[j.mimic[0]].moving or joints[j.mimic[0]].mimic):
            raise RobotSpecError(
                f"mimic: expected the name of a moving joint that mimics no other, got {j.mimic[0]!r}",
                src,
                f"joint {j.name}",
            )
    top, parent_joint = tree_index(inertials, ((j.name, j.parent, j.child) for j in joints.values()), src)
    xml = ET.tostring(root, encoding="unicode")
    return UrdfInfo(
        root.get("name") or "",
        src,
        inertials,
        joints,
        top,
        xml,
        tuple(warnings),
        defects=defects,
        parent_joint=parent_joint,
    )


def build_model(info: UrdfInfo) -> pin.Model:
    """The Pinocchio model of a checked URDF, its link inertias compared with the file's."""
    try:
        model = pin.buildModelFromXML(info.xml)
    except Exception as exc:  # Pinocchio raises plain RuntimeError/ValueError on bad URDF
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotSpecError(f"Pinocchio cannot parse the URDF ({first})", info.source) from None
    _compare_inertias(model, info)
    return model


def _pin_inertia(inertial: UrdfInertial) -> pin.Inertia:
    """``pin.Inertia`` of a checked inertial. Pinocchio refuses a tensor with a negative eigenvalue
    however small; one within the tolerance of :func:`~pipeline.model.urdf_inertia.inertia_defect`
    (iCub's head: ±2.4e-35 kg·m²) is given with its eigenvalues clipped at 0 (a change below 1e-15)."""
    tensor = inertial.matrix()
    try:
        return pin.Inertia(inertial.mass, np.array(inertial.xyz), tensor)
    except RuntimeError:
        e, V = np.linalg.eigh(0.5 * (tensor + tensor.T))
        clipped = (V * np.maximum(e, 0.0)) @ V.T
        if np.abs(clipped).max() < 1e-15:
            clipped = np.zeros((3, 3))
        return pin.Inertia(inertial.mass, np.array(inertial.xyz), 0.5 * (clipped + clipped.T))


def _compare_inertias(model: pin.Model, info: UrdfInfo) -> None:
    """Each body's inertia in ``model`` must be the sum of the parsed inertials of its links."""
    expected = [pin.Inertia.Zero() for _ in range(model.njoints)]
    owner: list[list[str]] = [[] for _ in range(model.njoints)]
    for f in model.frames:
        if f.type != pin.FrameType.BODY or f.name not in info.inertials:
            continue
        inertial = info.inertials[f.name]
        owner[f.parentJoint].append(f.name)
        if inertial is not None:
            body = _pin_inertia(inertial)
            expected[f.parentJoint] += f.placement.act(body)
    for j in range(model.njoints):
        got, want = model.inertias[j], expected[j]
        scale = max(1.0, want.mass)
        ok = (
            abs(got.mass - want.mass) <= 1e-9 * scale
            and np.allclose(got.mass * got.lever, want.mass * want.lever, rtol=1e-9, atol=1e-12 * scale)
            and np.allclose(got.matrix(), want.matrix(), rtol=1e-9, atol=1e-12 * scale)
        )
        if not ok:
            links = ", ".join(owner[j]) or model.names[j]
            raise RobotSpecError(
                f"the URDF parser read a mass of {got.mass:.6g} kg where the file gives {want.mass:.6g} kg (links "
                f"{links}): an <inertial> element it could not parse",
                info.source,
                f"link {owner[j][0] if owner[j] else model.names[j]}",
            )


def resolve_frame(model: pin.Model, name: object, frame_type: str | None, src: str, key: str = "robot.frame") -> int:
    """The frame id of ``name``: the only frame of that name, else its body (link) frame, else the
    frame of type ``frame_type`` (a key of :data:`FRAME_TYPES`); an unknown or ambiguous name is
    one error line."""
    if frame_type is not None and frame_type not in FRAME_TYPES:
        raise RobotSpecError(f"expected one of {', '.join(FRAME_TYPES)}, got {frame_type!r}", src, "robot.frame_type")
    ids = [i for i, f in enumerate(model.frames) if isinstance(name, str) and f.name == name]
    if not ids:
        names = sorted({f.name for f in model.frames})
        raise RobotSpecError(f"unknown operational frame {name!r}; the URDF has: {', '.join(names)}", src, key)
    types = {i: _type_name(model.frames[i].type) for i in ids}
    if frame_type is not None:
        ids = [i for i in ids if types[i] == frame_type]
        if not ids:
            raise RobotSpecError(
                f"no {frame_type} frame named {name!r}; it names frames of type "
                f"{', '.join(sorted(set(types.values())))}",
                src,
                "robot.frame_type",
            )
    elif len(ids) > 1:
        ids = [i for i in ids if types[i] == "body"] or ids
    if len(ids) > 1:
        raise RobotSpecError(
            f"{name!r} names {len(ids)} frames ({', '.join(sorted(types[i] for i in ids))}); set robot.frame_type "
            f"to one of {', '.join(FRAME_TYPES)}",
            src,
            key,
        )
    return ids[0]


def _type_name(t: pin.FrameType) -> str:
    return next(k for k, v in FRAME_TYPES.items() if v == t)


def reduce_model(model: pin.Model, joint_ids: list[int], q0: np.ndarray) -> pin.Model:
    """``pin.buildReducedModel`` that also works when a locked joint's name is shared with a frame of
    another type (a link named like its joint: Pinocchio's lookup would refuse it): the joint is
    renamed for the reduction and its frame renamed back."""
    model = model.copy()
    renamed = {}
    counts = Counter(f.name for f in model.frames)  # once: a count per joint would be O(joints x frames)
    for jid in joint_ids:
        name = model.names[jid]
        if counts[name] > 1:
            tmp = f"{name}#dcmap-locked-{jid}"
            model.names[jid] = tmp
            for i, f in enumerate(model.frames):
                if f.name == name and f.type == pin.FrameType.JOINT:
                    f.name = tmp
                    model.frames[i] = f
            renamed[tmp] = name
    reduced = pin.buildReducedModel(model, joint_ids, q0)
    for i, f in enumerate(reduced.frames):
        if f.name in renamed:
            f.name = renamed[f.name]
            reduced.frames[i] = f
    return reduced

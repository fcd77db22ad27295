"""MJCF (MuJoCo) arms for dcmap (issue 34): an MJCF file becomes an equivalent URDF that the
rest of dcmap reads as any other (:func:`read_mjcf`).

- **Kinematics and inertias** come from Pinocchio's MJCF parser (``pin.buildModelFromMJCF``):
  body placements, joint axes, inertials (bodies welded to their parents merged), sites and bodies
  as frames. The URDF written from that model has one link per joint (``<joint>__link``, the
  joint's inertia about its own frame at full precision, ``repr``) and every MJCF body and site as
  a massless link on a fixed joint, so ``--frame`` takes a site or a body name.
- **Defaults and ranges are resolved here** (:func:`read_joints`), not by Pinocchio: its parser
  gives a joint with its own ``class`` inside a ``childclass`` body the childclass's values, and
  converts a slide ``range`` under ``<compiler angle="degree">`` as if it were an angle. The
  resolution is MuJoCo's: an element's own attributes, then its class (its ``class``, else the
  nearest ``childclass`` of its bodies, else ``main``) and that class's ancestors; hinge ranges in
  degrees unless ``angle="radian"``; ``limited="auto"`` means limited when a range is given
  (``autolimits``, MuJoCo's default). An unlimited hinge becomes a continuous joint; an
  unlimited slide is refused (a prismatic joint needs its stroke).
- **Armature** (the joint-side reflected rotor inertia [kg·m² or kg]) is returned per joint, to be
  carried as ``rotor_inertia`` with gear 1; the URDF has none, so Pinocchio's ``model.armature``
  is zero and both dynamics engines agree.
- **Torque limit** [N·m or N] (:func:`torque_limits`): the smallest of the joint's
  ``actuatorfrcrange`` and Σ |gear| · F over the actuators on the joint, F the actuator's
  ``forcerange`` where force-limited, else for a motor-type actuator (``<motor>``, or
  ``<general>`` with fixed gain and no bias) that is ctrl-limited |gain| · ctrlrange; a servo
  (``position``, ``velocity``, …) not force-limited gives no limit. An asymmetric range gives
  min(|lo|, |hi|). A joint left with no limit is refused naming it and the options.
- **Speeds**: MJCF has none; the caller gives ``max_speed`` (``init --max-speed``).

Actuator defaults are looked up under the actuator's own tag (``<default><position .../>``);
transmissions other than ``joint`` (tendons, sites) are ignored with a note. The generated URDF
has no visual geometry (a recording draws frames); it has a ``<collision>`` element for every
colliding geom on its body's link, and the ``<contact><exclude>`` pairs
(:mod:`pipeline.model.mjcf_geoms`, :func:`collisions_of`). A missing mesh file does not stop
``init``: that geom is left out with a note.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr as _q

import numpy as np
import pinocchio as pin

from pipeline.errors import RobotSpecError
from pipeline.model.mjcf_geoms import GeomContext, body_collisions, excludes_xml, local_pose, mesh_assets, nums
from pipeline.model.urdf_tree import MAX_URDF_BYTES, check_name

#: Actuator tags that are servos (a bias term): no force limit unless ``forcerange`` says one.
SERVOS = ("position", "velocity", "intvelocity", "damper", "cylinder", "muscle", "adhesion")


def in_degrees(root: ET.Element) -> bool:
    """Whether the file's angles are in degrees (``<compiler angle="degree">``, MuJoCo's default)."""
    comp = root.find("compiler")
    return (comp.get("angle", "degree") if comp is not None else "degree") == "degree"


@dataclass(frozen=True)
class MjcfJoint:
    """A joint as MuJoCo compiles it: ``kind`` hinge or slide, ``range`` (rad or m; None if
    unlimited), ``armature`` [kg·m² or kg], ``frc`` min(|lo|, |hi|) of ``actuatorfrcrange``
    [N·m or N] (inf if none)."""

    name: str
    kind: str
    range: tuple[float, float] | None
    armature: float
    frc: float


@dataclass(frozen=True)
class MjcfArm:
    """An MJCF file read for dcmap: its joints (document order), each joint's torque limit, the
    equivalent URDF text, and note lines (what was ignored)."""

    name: str
    joints: dict[str, MjcfJoint]
    limits: dict[str, float]
    urdf: str
    notes: tuple[str, ...] = ()


def _bool(text: str | None, given: bool, src: str, key: str) -> bool:
    """A MuJoCo ``limited``-style flag: true, false or auto (limited when a range is given)."""
    if text in (None, "auto"):
        return given
    if text in ("true", "false"):
        return text == "true"
    raise RobotSpecError(f"expected true, false or auto, got {text!r}", src, key)


class Defaults:
    """The ``<default>`` classes of an MJCF document: {class: (parent, {tag: attributes})}."""

    def __init__(self, root: ET.Element) -> None:
        self.classes: dict[str, tuple[str | None, dict[str, dict[str, str]]]] = {}
        for d in root.findall("default"):
            self._walk(d, d.get("class", "main"), None)

    def _walk(self, el: ET.Element, name: str, parent: str | None) -> None:
        own: dict[str, dict[str, str]] = {}
        for ch in el:
            if ch.tag == "default":
                self._walk(ch, ch.get("class", ""), name)
            else:
                own.setdefault(ch.tag, {}).update(ch.attrib)
        self.classes[name] = (parent, own)

    def attrs(self, el: ET.Element, cls: str | None) -> dict[str, str]:
        """``el``'s attributes over those of class ``cls`` (and its ancestors) for its tag."""
        chain: list[dict[str, str]] = []
        name: str | None = el.get("class") or cls or "main"
        while name is not None and name in self.classes:
            parent, own = self.classes[name]
            chain.append(own.get(el.tag, {}))
            name = parent
        out: dict[str, str] = {}
        for d in reversed(chain):
            out.update(d)
        out.update(el.attrib)
        return out


def _joint(el: ET.Element, attrs: dict[str, str], degrees: bool, src: str) -> MjcfJoint:
    name = el.get("name") or ""
    key = f"joint {name}"
    kind = attrs.get("type", "hinge")
    if kind not in ("hinge", "slide"):
        raise RobotSpecError(f"a {kind} joint: only hinge and slide joints can be mapped (lock or remove it)", src, key)
    rng = nums(attrs.get("range"), 2, src, f"{key}: range")
    limited = _bool(attrs.get("limited"), rng is not None, src, f"{key}: limited")
    if limited and rng is None:
        raise RobotSpecError("limited but no range", src, key)
    scale = math.pi / 180 if (degrees and kind == "hinge") else 1.0
    r = (rng[0] * scale, rng[1] * scale) if (limited and rng) else None
    if r is not None and r[0] > r[1]:
        raise RobotSpecError(f"range: expected lo <= hi, got {attrs.get('range')!r}", src, key)
    if r is None and kind == "slide":
        raise RobotSpecError("an unlimited slide joint: give its range (m)", src, key)
    frc_r = nums(attrs.get("actuatorfrcrange"), 2, src, f"{key}: actuatorfrcrange")
    frc_lim = _bool(attrs.get("actuatorfrclimited"), frc_r is not None, src, f"{key}: actuatorfrclimited")
    frc = min(abs(frc_r[0]), abs(frc_r[1])) if (frc_lim and frc_r) else math.inf
    (arm,) = nums(attrs.get("armature", "0"), 1, src, f"{key}: armature") or (0.0,)
    if arm < 0:
        raise RobotSpecError(f"armature: expected >= 0, got {arm!r}", src, key)
    return MjcfJoint(name, kind, r, arm, frc)


def read_joints(root: ET.Element, src: str) -> dict[str, MjcfJoint]:
    """The joints of the ``<worldbody>`` in document order, defaults and ranges resolved as MuJoCo
    does (module docstring)."""
    comp, degrees = root.find("compiler"), in_degrees(root)
    if comp is not None and comp.get("autolimits", "true") == "false":
        raise RobotSpecError("autolimits=false is not supported: give limited= on each joint", src, "compiler")
    defaults = Defaults(root)
    out: dict[str, MjcfJoint] = {}

    def walk(body: ET.Element, cls: str | None) -> None:
        cls = body.get("childclass") or cls
        for ch in body:
            if ch.tag in ("joint", "freejoint"):
                if ch.tag == "freejoint":
                    raise RobotSpecError("a free joint: only fixed-base arms can be mapped", src, "worldbody")
                j = _joint(ch, defaults.attrs(ch, cls), degrees, src)
                if not j.name or j.name in out:
                    raise RobotSpecError("expected a unique name on every joint", src, f"joint {j.name!r}")
                check_name(j.name, src, f"joint {j.name}")
                out[j.name] = j
            elif ch.tag == "body":
                walk(ch, cls)

    wb = root.find("worldbody")
    if wb is None:
        raise RobotSpecError("expected a <worldbody>", src)
    walk(wb, None)
    return out


def _actuator_force(el: ET.Element, attrs: dict[str, str], src: str) -> float:
    """F of one actuator [N·m or N, before its gear] (module docstring); inf if it gives no limit."""
    key = f"actuator {el.get('name') or el.get('joint')}"
    fr = nums(attrs.get("forcerange"), 2, src, f"{key}: forcerange")
    if _bool(attrs.get("forcelimited"), fr is not None, src, f"{key}: forcelimited") and fr:
        return min(abs(fr[0]), abs(fr[1]))
    motor = el.tag == "motor" or (
        el.tag == "general" and attrs.get("biastype", "none") == "none" and attrs.get("gaintype", "fixed") == "fixed"
    )
    cr = nums(attrs.get("ctrlrange"), 2, src, f"{key}: ctrlrange")
    if motor and _bool(attrs.get("ctrllimited"), cr is not None, src, f"{key}: ctrllimited") and cr:
        gain = 1.0 if el.tag == "motor" else (nums(attrs.get("gainprm", "1"), 1, src, f"{key}: gainprm") or (1.0,))[0]
        return abs(gain) * min(abs(cr[0]), abs(cr[1]))
    return math.inf


def torque_limits(root: ET.Element, joints: dict[str, MjcfJoint], src: str) -> tuple[dict[str, float], list[str]]:
    """{joint: torque limit [N·m or N]} (module docstring; inf where nothing limits it), and notes."""
    defaults = Defaults(root)
    sums: dict[str, float] = {}
    notes = []
    act = root.find("actuator")
    for el in [] if act is None else list(act):
        attrs = defaults.attrs(el, None)
        target = attrs.get("joint")
        if target is None:
            notes.append(f"{src}: actuator {el.get('name')!r}: not on a joint (tendon or site): ignored")
            continue
        if target not in joints:
            raise RobotSpecError(f"no joint named {target!r}", src, f"actuator {el.get('name')}")
        (gear,) = (nums(attrs.get("gear", "1"), 1, src, f"actuator {el.get('name')}: gear") or (1.0,))[:1]
        sums[target] = sums.get(target, 0.0) + abs(gear) * _actuator_force(el, attrs, src)
    return {n: min(j.frc, sums.get(n, math.inf)) for n, j in joints.items()}, notes


def _vec(v: np.ndarray) -> str:
    return " ".join(repr(float(x)) for x in v)


def _origin(M: pin.SE3) -> str:
    return f'<origin xyz="{_vec(M.translation)}" rpy="{_vec(pin.rpy.matrixToRpy(M.rotation))}"/>'


def _link(name: str, inertia: pin.Inertia | None, inner: str = "") -> str:
    """A URDF link: its inertial (none when massless) and ``inner`` (collision elements)."""
    if inertia is None or inertia.mass == 0:
        return f"  <link name={_q(name)}>{inner}</link>" if inner else f"  <link name={_q(name)}/>"
    In = [[float(x) for x in row] for row in inertia.inertia]
    return (
        f"  <link name={_q(name)}>{inner}<inertial>"
        f'<origin xyz="{_vec(inertia.lever)}" rpy="0 0 0"/>'
        f'<mass value="{float(inertia.mass)!r}"/><inertia ixx="{In[0][0]!r}" iyy="{In[1][1]!r}" izz="{In[2][2]!r}" '
        f'ixy="{In[0][1]!r}" ixz="{In[0][2]!r}" iyz="{In[1][2]!r}"/></inertial></link>'
    )


def _axis(model: pin.Model, data: pin.Data, i: int, kind: str) -> np.ndarray:
    """The joint's axis in its own frame: the angular (hinge) or linear (slide) part of its motion
    subspace, from the local joint Jacobian at the neutral configuration."""
    J = pin.getJointJacobian(model, data, i, pin.LOCAL)[:, model.joints[i].idx_v]
    return J[3:] if kind == "hinge" else J[:3]


def _joint_xml(model: pin.Model, data: pin.Data, i: int, j: MjcfJoint, effort: float, speed: float) -> str:
    kind = "prismatic" if j.kind == "slide" else ("revolute" if j.range else "continuous")
    lim = f'lower="{j.range[0]!r}" upper="{j.range[1]!r}" ' if j.range else ""
    parent = "world" if model.parents[i] == 0 else f"{model.names[model.parents[i]]}__link"
    return (
        f'  <joint name={_q(j.name)} type="{kind}"><parent link={_q(parent)}/><child link={_q(j.name + "__link")}/>'
        f'{_origin(model.jointPlacements[i])}<axis xyz="{_vec(_axis(model, data, i, j.kind))}"/>'
        f'<limit {lim}effort="{effort!r}" velocity="{speed!r}"/></joint>'
    )


def site_placements(root: ET.Element, model: pin.Model, src: str) -> dict[str, tuple[int, pin.SE3]]:
    """{site: (parent joint, placement in that joint's frame)}: the site's body frame (Pinocchio
    places bodies right) composed with the site's own pos/quat. Pinocchio's parser places a site
    of a body welded to its parent as if it were on the parent (measured: Panda's hand site off
    by 0.107 m), so sites are placed here."""
    degrees = in_degrees(root)
    out = {}
    for body in root.iter("body"):
        for site in body.findall("site"):
            name = site.get("name")
            if not name or not model.existFrame(body.get("name") or "", pin.FrameType.BODY):
                continue
            bf = model.frames[model.getFrameId(body.get("name"), pin.FrameType.BODY)]
            out[name] = (bf.parentJoint, bf.placement * local_pose(site.attrib, degrees, src, f"site {name}"))
    return out


def urdf_text(
    model: pin.Model,
    joints: dict[str, MjcfJoint],
    effort: dict[str, float],
    speed: dict[str, float],
    name: str,
    sites: dict[str, tuple[int, pin.SE3]] | None = None,
    collisions: MjcfCollisions | None = None,
    world_bodies: dict[str, pin.SE3] | None = None,
) -> str:
    """The URDF of Pinocchio's MJCF ``model`` (module docstring): limits from ``joints``, efforts
    [N·m or N] and speeds [rad/s or m/s] per joint, every body and site a massless fixed link;
    ``collisions`` (:class:`MjcfCollisions`) on their links, ``world_bodies`` {body: world pose}
    as links fixed to the world."""
    coll = collisions.links if collisions else {}
    data = model.createData()
    pin.computeJointJacobians(model, data, pin.neutral(model))
    out = [
        f'<?xml version="1.0"?>\n<!-- written by dcmap from an MJCF file -->\n<robot name={_q(name)}>',
        _link("world", None, coll.get("world", "")),
    ]
    used = {"world"}
    for i in range(1, model.njoints):
        jn = model.names[i]
        out.append(_link(f"{jn}__link", model.inertias[i]))
        out.append(_joint_xml(model, data, i, joints[jn], effort[jn], speed.get(jn, 0.0)))
        used.add(f"{jn}__link")
    for f in model.frames:
        if f.type not in (pin.FrameType.BODY, pin.FrameType.OP_FRAME) or f.name in used or f.name == "universe":
            continue
        used.add(f.name)
        joint, placement = (sites or {}).get(f.name, (f.parentJoint, f.placement))
        parent = "world" if joint == 0 else f"{model.names[joint]}__link"
        out.append(_link(f.name, None, coll.get(f.name, "")))
        out.append(
            f'  <joint name={_q(f.name + "__fixed")} type="fixed"><parent link={_q(parent)}/><child link={_q(f.name)}/>'
            f"{_origin(placement)}</joint>"
        )
    for b, M in (world_bodies or {}).items():
        out.append(_link(b, None, coll.get(b, "")))
        out.append(
            f'  <joint name={_q(b + "__fixed")} type="fixed"><parent link="world"/><child link={_q(b)}/>'
            f"{_origin(M)}</joint>"
        )
    tail = [collisions.excludes] if collisions and collisions.excludes else []
    return "\n".join(out + tail) + "\n</robot>\n"


@dataclass(frozen=True)
class MjcfCollisions:
    """The collision part of the URDF: ``links`` {URDF link: its ``<collision>`` elements},
    ``welded`` {body: its pose in the world} for bodies with no joint between them and the world
    (Pinocchio's parser reads only the first body tree, so obstacle bodies are placed here),
    ``excludes`` the ``<disable_collisions>`` elements, and notes."""

    links: dict[str, str]
    welded: dict[str, pin.SE3]
    excludes: str
    notes: tuple[str, ...]


def collisions_of(root: ET.Element, path: Path, src: str) -> MjcfCollisions:
    """:class:`MjcfCollisions` of every body with colliding geoms (the worldbody's on ``world``),
    defaults resolved as for joints (:mod:`pipeline.model.mjcf_geoms`)."""
    degrees = in_degrees(root)
    defaults = Defaults(root)
    ctx = GeomContext(degrees, mesh_assets(root, path, defaults.attrs, src), src)
    out: dict[str, str] = {}
    welded: dict[str, pin.SE3] = {}
    notes: list[str] = []

    def walk(body: ET.Element, link: str | None, cls: str | None, pose: pin.SE3 | None) -> None:
        cls = body.get("childclass") or cls
        xml, n = body_collisions(body, link or "", cls, defaults.attrs, ctx)
        if xml and link is None:
            n = [f"{src}: an unnamed body's geoms are left out of the collision geometry"]
        elif xml and link is not None:
            out[link] = xml
        notes.extend(n)
        if pose is not None and link is not None:
            welded[link] = pose
        for ch in body.findall("body"):
            moves = ch.find("joint") is not None or ch.find("freejoint") is not None
            sub = (
                None
                if (pose is None or moves)
                else pose * local_pose(ch.attrib, degrees, src, f"body {ch.get('name')}")
            )
            walk(ch, ch.get("name"), cls, sub)

    wb = root.find("worldbody")
    if wb is not None:
        walk(wb, "world", None, pin.SE3.Identity())
    return MjcfCollisions(out, welded, excludes_xml(root), tuple(notes))


def _world_bodies(model: pin.Model, coll: MjcfCollisions, src: str) -> tuple[dict[str, pin.SE3], list[str]]:
    """The bodies with collision geometry that Pinocchio's model lacks: {body: world pose} for
    those welded to the world, and a note for each other one (left out)."""
    extra, notes = {}, []
    for name in coll.links:
        if name == "world" or model.existFrame(name, pin.FrameType.BODY):
            continue
        if name in coll.welded:
            extra[name] = coll.welded[name]
        else:
            notes.append(
                f"{src}: body {name}: not in Pinocchio's model: its geoms are left out of the collision geometry"
            )
    return extra, notes


def _root(path: Path, src: str, key: str) -> ET.Element:
    try:
        if path.stat().st_size > MAX_URDF_BYTES:
            raise RobotSpecError(f"larger than the {MAX_URDF_BYTES / 1e6:.1f} MB accepted", src, key)
        root = ET.fromstring(path.read_bytes())
    except OSError as exc:
        raise RobotSpecError(f"cannot read the MJCF ({exc.strerror or exc})", src, key) from None
    except ET.ParseError as exc:
        raise RobotSpecError(f"malformed XML ({exc})", src, key) from None
    if root.tag != "mujoco":
        raise RobotSpecError(f"expected a <mujoco> root element, got <{root.tag}>", src, key)
    if root.find(".//include") is not None:
        raise RobotSpecError("<include> is not supported: merge the included files into one", src, key)
    return root


def read_joints_of(path: Path, src: str, key: str = "--mjcf") -> list[str]:
    """The joint names of MJCF file ``path``, in document order (Pinocchio's order)."""
    return list(read_joints(_root(path, src, key), src))


def read_mjcf(path: Path, src: str, max_speed: dict[str, float] | None = None, key: str = "--mjcf") -> MjcfArm:
    """Read the MJCF file ``path`` (module docstring): joints, torque limits (a chain joint with no
    limit is refused by the caller, which knows the chain), and the equivalent URDF text with
    ``max_speed`` [rad/s or m/s] per joint as its velocity limits (0 where not given)."""
    root = _root(path, src, key)
    joints = read_joints(root, src)
    limits, notes = torque_limits(root, joints, src)
    try:
        model = pin.buildModelFromMJCF(str(path))
    except Exception as exc:  # Pinocchio raises RuntimeError/ValueError on what it cannot read
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RobotSpecError(f"Pinocchio cannot parse the MJCF ({first})", src, key) from None
    if list(model.names)[1:] != list(joints):
        raise RobotSpecError(
            f"Pinocchio's joints {list(model.names)[1:]} differ from the file's {list(joints)}", src, key
        )
    name = root.get("model") or path.stem
    effort = {n: (v if math.isfinite(v) else 0.0) for n, v in limits.items()}
    sites = site_placements(root, model, src)
    coll = collisions_of(root, path, src)
    world, dropped = _world_bodies(model, coll, src)
    urdf = urdf_text(model, joints, effort, max_speed or {}, name, sites, coll, world)
    return MjcfArm(name, joints, limits, urdf, tuple(notes) + coll.notes + tuple(dropped))

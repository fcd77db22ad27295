"""``dcmap init --urdf FILE --frame NAME``: a complete, commented config for any arm from its URDF.

What it writes (every choice stated in a comment of the file):

- **the chain**: the kinematic path from the root link (``--root``, default the URDF's root) to
  the operational frame. Every moving joint off that path (grippers, the other arm, the head,
  wheels, joints above ``--root``) is locked in ``[robot.locked_joints]`` at its neutral value (0)
  clamped into its limits: locked subtrees carry mass, so the value is written and said.
  ``--lock NAME=VALUE`` locks a joint at a value (rad or m), ``--free NAME`` keeps a joint between
  the URDF root and the frame free. A floating or planar joint on the chain is refused with a
  hint to start the chain below it (``--root``);
- **actuators from the URDF** ``<limit>``: joint-side drives (gear ratio 1), peak torque =
  ``effort``, ``max_speed`` = ``velocity`` with ``speed_torque = "flat"``: a URDF gives a speed
  *limit*, not a motor's no-load speed, so the torque is full up to it (that a rotor faster than
  θ̇_max is infeasible is the map's own check, issue "redundant arms", branch i21). Rotor
  inertia from an SRDF with ``<rotor_params>`` (``--srdf``, or one next to the URDF), reflected
  to the joint (Pinocchio's armature, I_rotor · gear²); else 0, with a note in the map's
  manifest. A chain joint without a positive ``effort`` or ``velocity`` is refused, naming the
  joint and the attribute to set;
- **task rows**: six for six joints or more; fewer joints get the three linear rows, or for a
  planar chain (parallel revolute axes along a world axis) two linear rows and the angular one.
  Beyond :data:`~pipeline.model.robot.MAX_FACET_SUBSETS` facet subsets, ``redundancy = "dce"``;
- **a random grid** within the joint limits (continuous joints: [−π, π)), of
  :func:`default_samples` configurations, sized to map in well under a minute on 2 cores
  (``--samples N`` to choose);
- **levels and points scaled to the arm**: from :data:`PROBE` configurations of the grid, the
  median static capability ‖v̇‖_b (and ‖ω̇‖_b) and the reach (largest distance of the operational
  point from the first joint's axis origin): a level at a quarter of reach × median joint speed
  limit, points at half the median capability, and one at a quarter of it at that speed.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import OutputError, RobotSpecError
from pipeline.jobs.starter import staged_config
from pipeline.model.actuators import Actuator
from pipeline.model.robot import MAX_FACET_SUBSETS, TASK_ROWS, erd_root
from pipeline.model.urdf_load import UrdfInfo, UrdfJoint, build_model, parse_urdf

if TYPE_CHECKING:
    import pinocchio as pin

    from pipeline.model.config import RunConfig

#: Configurations evaluated to scale the levels and points and to check cond_j.
PROBE = 200


def default_samples(n: int, redundant: bool) -> int:
    """Grid size of a generated config: a few seconds of map on 2 cores, well under a minute on
    busy ones (measured here, `map` with its local cluster, 2 workers: UR3 10 000 configurations
    4.9 s, Kinova 10 000 2.4 s, Baxter's left arm 5 000 2.6 s wall; the facet rows of a redundant
    arm cost about twice as much per configuration)."""
    return 10000 if redundant else 20000


@dataclass(frozen=True)
class InitOptions:
    """The options of ``init --urdf`` (module docstring)."""

    urdf: str
    frame: str | None
    to: Path | None = None
    root: str | None = None
    lock: tuple[tuple[str, float], ...] = ()
    free: tuple[str, ...] = ()
    samples: int | None = None
    srdf: str | None = None
    force: bool = False


def resolve_urdf(value: str) -> tuple[Path, str]:
    """(file, the value to write into the config): ``erd:PACKAGE/...`` stays so (valid from
    anywhere), a file path becomes absolute."""
    if value.startswith("erd:"):
        p = erd_root() / value[4:]
        written = value
    else:
        p = Path(value).resolve()
        written = str(p)
    if not p.is_file():
        raise RobotSpecError(f"URDF file not found: {p}", value, "--urdf")
    return p, written


def _candidates(info: UrdfInfo) -> list[str]:
    """Links, leaves of the tree first (deepest first), then the others."""
    parents = {j.parent for j in info.joints.values()}

    def depth(link: str) -> int:
        path = info.path(info.root, link)
        return len(path) if path is not None else 0

    leaves = sorted((n for n in info.links if n not in parents), key=lambda n: (-depth(n), n))
    return leaves + sorted((n for n in info.links if n in parents), key=lambda n: (-depth(n), n))


def _tip_link(info: UrdfInfo, frame: str | None, src: str) -> str:
    if frame and frame in info.inertials:
        return frame
    if frame and frame in info.joints:
        return info.joints[frame].child
    cands = _candidates(info)
    shown = ", ".join(cands[:40]) + (f", … ({len(cands) - 40} more)" if len(cands) > 40 else "")
    what = "give the operational frame" if not frame else f"no link or joint named {frame!r}"
    raise RobotSpecError(f"{what}; candidate frames (leaves first): {shown}", src, "--frame")


def _chain(info: UrdfInfo, root: str, tip: str, src: str) -> list[UrdfJoint]:
    if root not in info.inertials:
        raise RobotSpecError(f"no link named {root!r}", src, "--root")
    path = info.path(root, tip)
    if path is None:
        raise RobotSpecError(f"the frame's link {tip!r} is not below the root link {root!r}", src, "--root")
    for j in path:
        if j.kind in ("floating", "planar"):
            raise RobotSpecError(
                f"a {j.kind} joint on the chain: only one-DoF joints can be mapped; start the chain below it with "
                f"--root {j.child}",
                src,
                f"joint {j.name}",
            )
    return [j for j in path if j.moving]


def _locked(info: UrdfInfo, chain: list[UrdfJoint], opts: InitOptions, src: str) -> dict[str, tuple[float, str]]:
    """{joint: (value, reason)} of the moving joints off the chain, plus ``--lock``."""
    names = {j.name for j in chain}
    above = {j.name for j in (info.path(info.root, opts.root or info.root) or [])}
    for name in opts.free:
        if name not in info.joints:
            raise RobotSpecError(f"no joint named {name!r}", src, "--free")
        if name not in names and name not in above:
            raise RobotSpecError(
                f"joint {name!r} does not move the frame: a free joint must lie between the URDF root and the frame",
                src,
                "--free",
            )
    out: dict[str, tuple[float, str]] = {}
    for j in info.joints.values():
        if j.kind == "fixed" or j.name in names or j.name in opts.free:
            continue
        where = "above the root" if j.name in above else "off the chain"
        if j.kind in ("floating", "planar"):
            out[j.name] = (0.0, f"{where}; a {j.kind} joint, locked at its neutral placement (identity)")
            continue
        lo = -math.inf if j.lower is None else j.lower
        hi = math.inf if j.upper is None else j.upper
        value = min(max(0.0, lo), hi)
        note = "neutral 0" if value == 0.0 else f"neutral 0 clamped into [{lo:.6g}, {hi:.6g}]"
        out[j.name] = (value, f"{where}; {note}")
    for name, value in opts.lock:
        if name not in info.joints or not info.joints[name].moving:
            raise RobotSpecError(f"no revolute, continuous or prismatic joint named {name!r}", src, "--lock")
        out[name] = (value, "--lock")
    return out


def _actuators(chain: list[UrdfJoint], armature: dict[str, float], src: str) -> list[dict]:
    acts = []
    for j in chain:
        for attr, value, unit in (("effort", j.effort, "N*m or N"), ("velocity", j.velocity, "rad/s or m/s")):
            if value is None or value <= 0:
                raise RobotSpecError(
                    f"limit {attr}: {'missing' if value is None else 'zero'}; set <limit {attr}=...> ({unit}) in the "
                    "URDF (it becomes the joint's actuator)",
                    src,
                    f"joint {j.name}",
                )
        Actuator(j.name, float(j.effort), float(j.velocity), armature.get(j.name, 0.0)).check(  # type: ignore[arg-type]
            src, f"joint {j.name}"
        )
        acts.append(
            {
                "name": j.name,
                "peak_torque": float(j.effort),  # type: ignore[arg-type]
                "max_speed": float(j.velocity),  # type: ignore[arg-type]
                "rotor_inertia": armature.get(j.name, 0.0),
                "speed_torque": "flat",
            }
        )
    return acts


def _srdf_armature(urdf: Path, srdf: str | None, info: UrdfInfo) -> tuple[dict[str, float], str | None]:
    """{joint: reflected rotor inertia [kg·m²]} from an SRDF with rotor parameters, and its path."""
    import pinocchio as pin

    cands = [Path(srdf)] if srdf else sorted((urdf.parent.parent / "srdf").glob("*.srdf"))
    for p in cands:
        if not p.is_file():
            raise RobotSpecError("SRDF file not found", str(p), "--srdf")
        if "rotor_params" not in p.read_text(errors="replace"):
            continue
        model = build_model(info)
        if not pin.loadRotorParameters(model, str(p), False):
            continue
        arm = {model.names[j]: float(model.armature[model.joints[j].idx_v]) for j in range(1, model.njoints)}
        return arm, str(p)
    return {}, None


def _task(robot_model: pin.Model, frame_id: int, n: int) -> tuple[list[str], str]:
    """Task rows fitting an n-joint chain, and the comment saying why."""
    import pinocchio as pin

    if n >= 6:
        return ["x", "y", "z", "wx", "wy", "wz"], "six task rows (the chain has 6 joints or more)"
    data = robot_model.createData()
    J = pin.computeFrameJacobian(robot_model, data, pin.neutral(robot_model), frame_id, pin.LOCAL_WORLD_ALIGNED)
    ang = J[3:]
    for k, axis in enumerate("xyz"):
        others = [i for i in range(3) if i != k]
        if np.allclose(ang[others], 0, atol=1e-9) and np.allclose(J[k], 0, atol=1e-9):
            lin = ["xyz"[i] for i in others]
            rows = (lin + [f"w{axis}"])[:n]
            return rows, f"a planar chain (joint axes along world {axis}): {len(rows)} task rows in its plane"
    rows = ["x", "y", "z"][:n]
    return rows, f"{n} joints (fewer than 6): the {len(rows)} linear task rows only"


def _q(text: object) -> str:
    """A TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(str(text))


def _fmt(x: float) -> str:
    return repr(float(x))


def _round(x: float) -> float:
    """Two significant digits (levels and points are round numbers)."""
    return float(f"{x:.2g}") if x > 0 else 0.0


def _robot_table(
    opts: InitOptions,
    name: str,
    info: UrdfInfo,
    urdf_value: str,
    chain: list[UrdfJoint],
    locked: dict[str, tuple[float, str]],
    acts: list[dict],
    task: tuple[list[str], str],
    redundancy: tuple[str, str] | None,
    notes: str,
) -> str:
    n = len(chain)
    lines = [
        "[robot]",
        f"name = {_q(name)}",
        f"description = {_q(f'{name}, frame {opts.frame}, URDF effort/velocity limits as joint-side drives')}",
        f"urdf = {_q(urdf_value)}",
        f"frame = {_q(opts.frame)}",
        *(
            [f"# {opts.frame!r} names a link and a joint: the link's (body) frame.", 'frame_type = "body"']
            if opts.frame in info.joints and opts.frame in info.inertials
            else []
        ),
        f"# The chain {opts.root or info.root} -> {opts.frame}: {n} joints, {', '.join(j.name for j in chain)}.",
        f"# Task rows: {task[1]}.",
        f"task = {json.dumps(task[0])}",
    ]
    if redundancy:
        lines += [f"# {redundancy[1]}", f'redundancy = "{redundancy[0]}"']
    lines += [
        "# Joint-side drives: G = identity (rotor rates = joint rates).",
        f"gear_ratios = [{', '.join(['1.0'] * n)}]",
        "# Actuators from the URDF <limit>: peak_torque = effort (N*m), max_speed = velocity (rad/s), a speed",
        '# LIMIT, so speed_torque = "flat" (full torque up to it). ' + notes,
        "actuators = [",
    ]
    for a in acts:
        lines.append(
            f"  {{ name = {_q(a['name'])}, peak_torque = {_fmt(a['peak_torque'])}, max_speed = {_fmt(a['max_speed'])}, "
            f'rotor_inertia = {_fmt(a["rotor_inertia"])}, speed_torque = "flat" }},'
        )
    lines.append("]")
    if locked:
        lines += [
            "",
            "# Joints off the chain, locked (rad or m): the bodies they carry move rigidly with their parents.",
        ]
        lines.append("[robot.locked_joints]")
        for jn, (value, why) in locked.items():
            lines.append(f"{_q(jn)} = {_fmt(value)}  # {why}")
    return "\n".join(lines) + "\n"


HEADER = """# dcmap run configuration, written by `dcmap init --urdf {urdf} --frame {frame}`{extra}.
# Units are SI throughout: m, kg, s, rad, N, N*m. It maps with no edit:   dcmap map {to}
# Tables: [robot] the arm (URDF, operational frame, task rows, drives, locked joints);
#         [grid] the configurations; [[actuator_sets]] the actuators to compare;
#         [[levels]] speeds at which extra DCCs are drawn; [[points]] performance points; [run] chunk size.
# The map's fingerprint covers robot, grid, actuator sets, levels, points and run.
"""


def _grid_table(samples: int, chunk: int, info: UrdfInfo, chain: list[UrdfJoint]) -> str:
    cont = [j.name for j in chain if j.kind == "continuous"]
    note = f"; continuous joints ({', '.join(cont)}) over [-pi, pi)" if cont else ""
    return (
        f"# {samples} configurations uniform within the URDF joint limits{note}: a map of well under a minute on\n"
        "# 2 cores. Other kinds: sets, ranges, file (see `dcmap init puma560 --to FILE`).\n"
        f'[grid]\nkind = "random"\ncount = {samples}\nseed = 1\n\n'
        "# Actuator sets to compare; no other key: the robot's own (the URDF limits above).\n"
        '[[actuator_sets]]\nname = "urdf"\n\n'
        f"# Configurations per task: each task writes one Parquet part per actuator set.\n[run]\nchunk = {chunk}\n"
    )


def _scaled_tables(cfg: RunConfig, chain: list[UrdfJoint]) -> str:
    """[[levels]] and [[points]] scaled to the arm from :data:`PROBE` configurations of its grid."""
    import pinocchio as pin

    from pipeline.dce.capability import evaluate

    rob = cfg.robot
    q = cfg.grid.chunk(0, min(PROBE, cfg.grid.size), 0)
    cap = evaluate(rob, q, cfg.actuator_sets[0])
    ok = ~cap.dce.singular & cap.dce.gravity_feasible
    data = rob.model.createData()
    pin.forwardKinematics(rob.model, data, pin.neutral(rob.model))
    reach = float(np.max(np.linalg.norm(cap.dynamics.op_point - data.oMi[1].translation, axis=1)))
    speed = float(np.median([j.velocity for j in chain]))
    vel = _round(0.25 * reach * speed)
    cond = np.median(cap.dce.cond_j)
    if cap.dce.singular.mean() > 0.5:
        raise RobotSpecError(
            f"the task rows {','.join(k for r in rob.task_rows for k, v in TASK_ROWS.items() if v == r)} are "
            "singular in "
            f"{int(cap.dce.singular.sum())} of {len(q)} sampled configurations (cond_j median {cond:.3g}): the chain "
            "cannot move the frame along them; choose another --frame or --root",
            str(cfg.path),
            "robot.task",
        )
    out = [
        f"# Scaled to the arm from {len(q)} configurations of the grid: reach {reach:.3g} m (operational point from",
        f"# joint 1's origin), median joint speed limit {speed:.3g} rad/s; cond_j median {cond:.3g}, "
        f"{int(cap.dce.singular.sum())} singular, {int((~cap.dce.gravity_feasible).sum())} gravity-infeasible.",
        "# A DCC at a quarter of reach x speed limit (vel_lin m/s):",
        f"[[levels]]\nvel_lin = {vel!r}\n",
    ]
    if not ok.any():
        out.append("# No performance point: the URDF efforts cannot hold the arm in these configurations.")
        return "\n".join(out) + "\n"
    lin = float(np.median(cap.acc.x_intercept[ok]))
    out += [
        f"# Performance points (seed 001 eq. 5): median |v'|_b at rest over them {lin:.3g} m/s^2.",
        f'[[points]]\nname = "half_median"\nacc_lin = {_round(0.5 * lin)!r}    # m/s^2\n',
        f'[[points]]\nname = "moving"\nacc_lin = {_round(0.25 * lin)!r}    # m/s^2\nvel_lin = {vel!r}    # m/s\n',
    ]
    if rob.n_angular:
        ang = float(np.median(cap.acc.y_intercept[ok]))
        if ang > 0:
            out.append(f"# median |w'|_b at rest {ang:.3g} rad/s^2.")
            out.append(f'[[points]]\nname = "turn"\nacc_ang = {_round(0.5 * ang)!r}    # rad/s^2\n')
    return "\n".join(out) + "\n"


def _redundancy(n: int, m: int) -> tuple[str, str] | None:
    if m >= n:
        return None
    f = math.comb(n, m - 1)
    if f > MAX_FACET_SUBSETS:
        return "dce", (
            f"{n} joints, {m} task rows: C({n},{m - 1}) = {f} facet subsets, beyond the exact enumeration "
            f"({MAX_FACET_SUBSETS}): the seeds' dynamically consistent rows (an inner bound)."
        )
    return "exact", f"{n} joints, {m} task rows: the exact facets of the acceleration zonotope ({f} subsets)."


def write_urdf_starter(opts: InitOptions) -> tuple[Path, str]:
    """Write the config of ``opts`` (module docstring), check that it loads; (path, summary line)."""
    from pipeline.model.config import load_config
    from pipeline.model.robot import urdf_model
    from pipeline.model.urdf_load import resolve_frame

    urdf, urdf_value = resolve_urdf(opts.urdf)
    src = str(urdf)
    xml = urdf.read_text()
    info = parse_urdf(xml, src)
    tip = _tip_link(info, opts.frame, src)
    root = opts.root or info.root
    _chain(info, root, tip, src)  # refuses floating/planar joints on the chain
    locked = _locked(info, [j for j in (info.path(root, tip) or []) if j.moving], opts, src)
    joints = [j for j in (info.path(info.root, tip) or []) if j.moving and j.name not in locked]
    if not joints:
        raise RobotSpecError(f"no free joint between {root!r} and {tip!r}", src, "--frame")
    armature, srdf = _srdf_armature(urdf, opts.srdf, info)
    acts = _actuators(joints, armature, src)
    model, _, _ = urdf_model(xml, src, {k: v for k, (v, _) in locked.items()}, src)
    task = _task(model, resolve_frame(model, opts.frame, None, src), len(joints))
    notes = f"Rotor inertia from {srdf} (reflected to the joint)." if srdf else "No rotor inertia in the URDF: 0."
    samples = opts.samples or default_samples(len(joints), len(task[0]) < len(joints))
    if samples < 1:
        raise RobotSpecError("expected a number of configurations >= 1", str(samples), "--samples")
    to = Path(opts.to) if opts.to else Path(f"{_name(info.name or urdf.stem)}.toml")
    if to.suffix != ".toml":
        raise OutputError("expected a file name ending in .toml", str(to), "--to")
    if to.exists() and not opts.force:
        raise OutputError("exists; use --force to replace it", str(to), "--to")
    extra = "".join(f" --{k} {v}" for k, v in (("root", opts.root), ("samples", opts.samples)) if v)
    extra += "".join(f" --lock {k}={v:g}" for k, v in opts.lock) + "".join(f" --free {k}" for k in opts.free)
    text = (
        HEADER.format(urdf=opts.urdf, frame=opts.frame, extra=extra, to=to)
        + "\n"
        + _robot_table(
            opts,
            _name(to.stem),
            info,
            urdf_value,
            joints,
            locked,
            acts,
            task,
            _redundancy(len(joints), len(task[0])),
            notes,
        )
        + "\n"
        + _grid_table(samples, max(100, -(-samples // 4)), info, joints)
    )
    with staged_config(to) as tmp:  # replaces ``to`` only once the config loads: a failure leaves the old file
        _write(tmp, text)
        text += "\n" + _scaled_tables(load_config(str(tmp)), joints)
        _write(tmp, text)
        load_config(str(tmp))  # the config must load (a failure here is ours, not the user's)
    summary = (
        f"{len(joints)} joints ({', '.join(j.name for j in joints)}), {len(locked)} locked, task "
        f"{','.join(task[0])}, {samples} configurations"
    )
    return to, summary


def _name(text: str) -> str:
    """A robot name (letters, digits, '-', '_'): the config file's stem, as outputs/<name>/."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", text) or "arm"


def _write(to: Path, text: str) -> None:
    to.write_text(text)  # the staged file (:func:`pipeline.jobs.starter.staged_config`)

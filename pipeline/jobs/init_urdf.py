"""``dcmap init --urdf FILE --frame NAME``: a complete, commented config for any arm from its URDF.

What it writes (every choice stated in a comment of the file, and the chain printed):

- **the chain**: the kinematic path from the root link (``--root``, default the URDF's root) to
  the operational frame. Every moving joint off that path (grippers, the other arm, the head,
  wheels, joints above ``--root``) is locked in ``[robot.locked_joints]`` at its neutral value (0)
  clamped into its limits; a ``<mimic>`` follower at a · q_leader + b of its leader's value. A
  follower of a free leader stays free, coupled to it by reduced coordinates
  (:mod:`pipeline.model.mimic`): no actuator of its own, one note line
  ``joint F follows L: q = a*q_L + b, reduced``.
  ``--lock NAME=VALUE`` locks a joint at a value (rad or m, within its limits), ``--free NAME``
  keeps a joint between the URDF root and the frame free. A floating or planar joint on the chain
  is refused with a hint to start the chain below it (``--root``). ``init`` prints the chain (joint,
  type, effort and velocity with units: N·m and rad/s, or N and m/s for a prismatic joint) and
  one line suggesting a ``--root`` when the chain starts with a prismatic joint or a joint's
  effort is more than :data:`EFFORT_OUTLIER` × the median of the other chain joints of its type;
- **what the dynamics cannot feel is named, not refused**: an invalid inertia tensor on a link that
  no revolute chain joint rotates is one note line (:func:`pipeline.model.urdf_inertia.judge_defects`);
  ``--repair-inertia`` repairs the others (``robot.repair_inertia = true``, warnings on stderr and
  in the manifest);
- **actuators from the URDF** ``<limit>``: joint-side drives (gear ratio 1), peak torque =
  ``effort``, ``max_speed`` = ``velocity`` with ``speed_torque = "flat"``: a URDF gives a speed
  *limit*, not a motor's no-load speed. Rotor inertia from an SRDF with ``<rotor_params>``
  (``--srdf``, or one next to the URDF; ``--rotor none`` to leave it out), reflected to the joint
  (Pinocchio's armature, I_rotor · gear²); the same values on every joint are flagged as likely
  placeholders. A chain joint without a positive ``effort`` or ``velocity`` is refused;
- **task rows**: six for six joints or more; fewer joints get the three linear rows, or for a
  planar chain (parallel revolute axes along a world axis) two linear rows and the angular one.
  Beyond :data:`~pipeline.model.robot.MAX_FACET_SUBSETS` facet subsets, ``redundancy = "dce"``;
- **a random grid** within the joint limits (continuous joints: [−π, π)), of
  :func:`default_samples` configurations (``--samples N``, 1 to :data:`MAX_SAMPLES`);
- **levels and points scaled to the arm**: from :data:`PROBE` configurations of the grid, the
  median static capability ‖v̇‖_b (and ‖ω̇‖_b) and the reach (largest distance of the operational
  point from the first joint's axis origin): a level at a quarter of reach × median joint speed
  limit, points at half the median capability, and one at a quarter of it at that speed.

The file is written through :mod:`pipeline.jobs.init_doc` (tomlkit; read back with tomllib and
loaded as a config before anything is written), then atomically: ``--force`` that fails keeps
the old file.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import tomlkit
from tomlkit import TOMLDocument

from pipeline.datasets.storage.atomic import atomic_file
from pipeline.errors import InputError, OutputError, RobotSpecError
from pipeline.jobs.init_doc import RobotDoc, add_aot, checked_text, grid_tables, header, robot_table
from pipeline.jobs.init_levels import moving_point, round2, speed_level
from pipeline.jobs.starter import clean_dead_init_temps
from pipeline.model.actuators import Actuator
from pipeline.model.robot import MAX_FACET_SUBSETS, TASK_ROWS, erd_root
from pipeline.model.urdf_load import UrdfInfo, UrdfJoint, build_model, parse_urdf
from pipeline.model.urdf_tree import read_urdf_bytes, resolve_file

if TYPE_CHECKING:
    import pinocchio as pin

    from pipeline.model.config import RunConfig
    from pipeline.model.mimic import Mimic

#: Configurations evaluated to scale the levels and points and to check cond_j.
PROBE = 200
#: Largest ``--samples`` (a 10⁶-configuration map is about a minute per 10⁴ on 2 cores: ~2 h).
MAX_SAMPLES = 1_000_000
#: A chain joint whose effort exceeds this multiple of the median of the others of its type
#: (revolute in N·m, prismatic in N) gets a ``--root`` suggestion (a torso, a lift).
EFFORT_OUTLIER = 20.0
#: Most free joints on a chain (Talos' whole upper body has 16; each joint adds a row and column
#: to every per-configuration matrix).
MAX_CHAIN_JOINTS = 64
#: ``--rotor`` choices: the SRDF's rotor parameters (default) or none.
ROTOR_CHOICES = ("srdf", "none")


def checked_samples(samples: float | None) -> int | None:
    """``--samples N`` as an integer in [1, :data:`MAX_SAMPLES`] (None: the default); any other
    number (1e12, 2.5, nan) is one line naming the range."""
    if samples is None:
        return None
    if not (math.isfinite(samples) and samples == int(samples) and 1 <= samples <= MAX_SAMPLES):
        raise InputError(f"expected a number of configurations in [1, {MAX_SAMPLES}], got {samples:g}", "--samples")
    return int(samples)


def default_samples(n: int, m: int) -> int:
    """Grid size of a generated config for n joints and m task rows: a few seconds of map on 2
    cores, well under a minute on busy ones (measured here, `map` with its local cluster, 2
    workers: UR3 10 000 configurations 4.9 s, Kinova 10 000 2.4 s, Baxter's left arm 5 000 2.6 s
    wall). A redundant arm's facet rows cost about twice as much per configuration up to C(n,
    m − 1) = 21 subsets (7 joints, 6 rows), and in proportion beyond (Talos' 9-joint chain: 126;
    iCub's 10: 252, 78 s for 10 000), so its grid shrinks with the subsets, to 2 000 at least."""
    if m >= n:
        return 20000
    subsets = math.comb(n, m - 1)
    return max(2000, min(10000, 10000 * 21 // subsets))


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
    repair_inertia: bool = False
    rotor: str = "srdf"
    effort: tuple[float, ...] = ()
    max_speed: tuple[float, ...] = ()
    #: no speed limits (``init --mjcf`` without ``--max-speed``): ``[run] velocity = false``, no speed
    #: level and no moving point (:func:`rest_only`)
    no_velocity: bool = False


@dataclass(frozen=True)
class InitResult:
    """What ``init --urdf`` wrote and says: the file, a summary line, the chain (stdout lines), and
    the notes and warnings (stderr lines)."""

    path: Path
    summary: str
    chain: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def resolve_urdf(value: str) -> tuple[Path, str]:
    """(file, the value to write into the config): ``erd:PACKAGE/...`` stays so (valid from
    anywhere), a file path becomes absolute (a symlink loop or a missing file: one line)."""
    if value.startswith("erd:"):
        p = erd_root() / value[4:]
        if not p.is_file():
            raise RobotSpecError(f"URDF file not found: {p}", value, "--urdf")
        return p, value
    p = resolve_file(value, "--urdf")
    return p, str(p)


def _candidates(info: UrdfInfo) -> list[str]:
    """Links, leaves of the tree first (deepest first), then the others."""
    parents = {j.parent for j in info.joints.values()}
    depth: dict[str, int] = {info.root: 0}

    def depth_of(link: str) -> int:
        chain = []
        while link not in depth:  # the tree was checked: this walk ends at the root
            chain.append(link)
            link = info.joints[info.parent_joint[link]].parent
        for k, name in enumerate(reversed(chain), 1):
            depth[name] = depth[link] + k
        return depth[chain[0]] if chain else depth[link]

    leaves = sorted((n for n in info.links if n not in parents), key=lambda n: (-depth_of(n), n))
    return leaves + sorted((n for n in info.links if n in parents), key=lambda n: (-depth_of(n), n))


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


def _check_free(info: UrdfInfo, names: set[str], above: set[str], opts: InitOptions, src: str) -> None:
    for name in opts.free:
        if name not in info.joints:
            raise RobotSpecError(f"no joint named {name!r}", src, "--free")
        if name not in names and name not in above:
            raise RobotSpecError(
                f"joint {name!r} does not move the frame: a free joint must lie between the URDF root and the frame",
                src,
                "--free",
            )


def _user_lock(info: UrdfInfo, name: str, value: float, src: str) -> None:
    """``--lock NAME=VALUE``: a moving joint, a finite value within its limits (any angle for a
    continuous joint)."""
    j = info.joints.get(name)
    if j is None or not j.moving:
        raise RobotSpecError(f"no revolute, continuous or prismatic joint named {name!r}", src, "--lock")
    lo = -math.inf if j.lower is None or j.kind == "continuous" else j.lower
    hi = math.inf if j.upper is None or j.kind == "continuous" else j.upper
    if not (math.isfinite(value) and lo <= value <= hi):
        unit = "m" if j.kind == "prismatic" else "rad"
        raise InputError(
            f"{name}={value!r}: expected a value within the joint limits [{lo:.6g}, {hi:.6g}] {unit}", "--lock"
        )


def _locked(info: UrdfInfo, chain: list[UrdfJoint], opts: InitOptions, src: str) -> dict[str, tuple[float, str]]:
    """{joint: (value, reason)} of the moving joints off the chain, plus ``--lock``; a mimic
    follower of a locked leader at a · value + b (on the chain too); a follower of a free leader is
    left free, coupled to it (:mod:`pipeline.model.mimic`)."""
    names = {j.name for j in chain}
    above = {j.name for j in (info.path(info.root, opts.root or info.root) or [])}
    _check_free(info, names, above, opts, src)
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
        _user_lock(info, name, value, src)
        out[name] = (value, "--lock")
    for j in info.joints.values():
        if j.mimic and j.moving and j.mimic[0] in out:
            leader, a, b = j.mimic
            where = out[j.name][1].split(";")[0] if j.name in out else "on the chain"
            out[j.name] = (a * out[leader][0] + b, f"{where}; mimics {leader}: {a:g} * q + {b:g}")
        elif j.mimic and j.name in out and out[j.name][1] != "--lock":
            del out[j.name]  # its leader is free: the follower moves with it (pipeline.model.mimic)
    return out


def _actuators(chain: list[UrdfJoint], armature: dict[str, float], src: str) -> list[dict]:
    acts = []
    for j in chain:
        eu, vu = j.units
        for attr, value, unit in (("effort", j.effort, eu), ("velocity", j.velocity, vu)):
            if value is None or value <= 0:
                option = "--effort" if attr == "effort" else "--max-speed"
                raise RobotSpecError(
                    f"limit {attr}: {'missing' if value is None else 'zero'}; set <limit {attr}=...> ({unit}) in the "
                    f"URDF (it becomes the joint's actuator), or give {option}",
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


@dataclass(frozen=True)
class Rotor:
    """Rotor terms from an SRDF: {joint: reflected inertia I·g² [kg·m²]}, the file, and the
    placeholder warning (None if the values differ between joints)."""

    armature: dict[str, float]
    srdf: str | None = None
    warning: str | None = None


def _srdf_rotor(urdf: Path, opts: InitOptions, info: UrdfInfo, chain: list[str]) -> Rotor:
    """The rotor terms of ``--rotor srdf`` (module docstring); an SRDF that cannot be read is one line."""
    import pinocchio as pin

    if opts.rotor not in ROTOR_CHOICES:
        raise InputError(f"expected one of {', '.join(ROTOR_CHOICES)}, got {opts.rotor!r}", "--rotor")
    if opts.rotor == "none":
        return Rotor({})
    cands = [Path(opts.srdf)] if opts.srdf else sorted((urdf.parent.parent / "srdf").glob("*.srdf"))
    for p in cands:
        if not p.is_file():
            raise RobotSpecError("SRDF file not found", str(p), "--srdf")
        if b"rotor_params" not in p.read_bytes():
            continue
        model = build_model(info)
        try:
            ok = pin.loadRotorParameters(model, str(p), False)
        except Exception as exc:  # Pinocchio raises RuntimeError/ValueError on a bad SRDF
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise RobotSpecError(
                f"cannot read its rotor parameters ({first}); or use --rotor none", str(p), "--srdf"
            ) from None
        if not ok:
            continue
        vi = {model.names[j]: model.joints[j].idx_v for j in range(1, model.njoints)}
        arm = {n: float(model.armature[i]) for n, i in vi.items()}
        pairs = {(float(model.rotorInertia[vi[n]]), float(model.rotorGearRatio[vi[n]])) for n in chain if n in vi}
        warning = None
        if len(chain) > 1 and len(pairs) == 1:
            ((i_r, g),) = pairs
            warning = (
                f"{p}: the same rotor inertia {i_r:g} kg*m^2 and gear ratio {g:g} on every chain joint, likely "
                f"placeholders: {i_r * g * g:g} kg*m^2 reflected to each joint is applied; `--rotor none` leaves "
                "rotor inertia out"
            )
        return Rotor(arm, str(p), warning)
    return Rotor({})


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
            rows = _planar_rows(robot_model, frame_id, lin + [f"w{axis}"], others + [3 + k], n)
            return rows, f"a planar chain (joint axes along world {axis}): {len(rows)} task rows in its plane"
    rows = ["x", "y", "z"][:n]
    return rows, f"{n} joints (fewer than 6): the {len(rows)} linear task rows only"


def _planar_rows(model: pin.Model, frame_id: int, names: list[str], idx: list[int], n: int) -> list[str]:
    """The first n of a planar chain's rows (linear first) whose Jacobian is regular at a few
    random configurations; a 2-joint chain whose frame sits on its last axis (the double
    pendulum's link2) gets one linear row and the angular one."""
    import itertools

    import pinocchio as pin

    data = model.createData()
    rng = np.random.default_rng(0)
    qs = [
        pin.randomConfiguration(model)
        if np.all(np.isfinite(model.upperPositionLimit))
        else rng.uniform(-np.pi, np.pi, model.nq)
        for _ in range(5)
    ]
    Js = [pin.computeFrameJacobian(model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED) for q in qs]
    for combo in itertools.combinations(range(len(names)), min(n, len(names))):
        rows = [idx[c] for c in combo]
        if all(np.linalg.matrix_rank(J[rows], tol=1e-9) == len(rows) for J in Js):
            return [names[c] for c in combo]
    return names[:n]


HEADER = [
    "dcmap run configuration, written by `dcmap init {source} --frame {frame}{extra}`.",
    "Units are SI throughout: m, kg, s, rad, N, N*m. It maps with no edit:   dcmap map {to}",
    "Tables: [robot] the arm (URDF, operational frame, task rows, drives, locked joints);",
    "        [grid] the configurations; [[actuator_sets]] the actuators to compare;",
    "        [[levels]] speeds at which extra DCCs are drawn; [[points]] performance points; [run] chunk size.",
    "The map's fingerprint covers robot, grid, actuator sets, levels, points and run.",
]


def _require_inertia(cfg: RunConfig, lin: float, n: int) -> None:
    """Refuse (one line naming the URDF) an arm whose sampled accelerations at rest are unbounded
    (the median ‖v̇‖_b ``lin`` [m/s²] over ``n`` configurations not finite): its mass matrix
    (the moving links' inertials plus the rotor inertias) is singular, e.g. every link massless.
    Without this, the points scaled from it would be zero, and the config that names them is
    refused as if the user had written it."""
    if np.isfinite(lin) and lin > 0:
        return
    raise RobotSpecError(
        f"the accelerations at rest are unbounded (median |v'|_b {lin:.3g} m/s^2 over {n} sampled configurations): "
        "the mass matrix of the chain (its links' inertials plus the rotor inertias) is singular there, e.g. every "
        "moving link massless; give the links their <inertial> (or the motors their rotor inertia: --srdf)",
        str(cfg.robot.description.file),
        "inertial",
    )


def _scaled_tables(cfg: RunConfig, chain: list[UrdfJoint], velocity: bool = True) -> tuple[list, list]:
    """[[levels]] and [[points]] entries (comment lines, values) scaled to the arm from
    :data:`PROBE` configurations of its grid; without ``velocity`` (no speed limits) no level and
    no moving point, the points at rest only."""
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
    lvl = speed_level(rob, cfg.actuator_sets[0], cap.dce.J_inv, cap.dce.singular) if velocity else None
    vel = lvl.value if lvl else round2(0.25 * reach * speed)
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
    levels = [
        (
            [
                f"Scaled to the arm from {len(q)} configurations of the grid: reach {reach:.3g} m (operational point",
                f"from joint 1's origin), median joint speed limit {speed:.3g} rad/s or m/s; cond_j median {cond:.3g}, "
                f"{int(cap.dce.singular.sum())} singular, {int((~cap.dce.gravity_feasible).sum())} gravity-infeasible.",
                (
                    f"A DCC at a speed (vel_lin m/s) within every joint's speed limit in {lvl.fraction:.0%} of them"
                    " (the 10th percentile of the largest such speed, rounded down):"
                    if lvl
                    else "A DCC at a quarter of reach x speed limit (vel_lin m/s):"
                ),
            ],
            {"vel_lin": vel},
        )
    ]
    if not ok.any():
        levels[0][0].append("No performance point: the URDF efforts cannot hold the arm in these configurations.")
        return levels, []
    lin = float(np.median(cap.acc.x_intercept[ok]))
    _require_inertia(cfg, lin, int(ok.sum()))
    points = [
        (
            [f"Performance points (seed 001 eq. 5): median |v'|_b at rest {lin:.3g} m/s^2; half of it (m/s^2)."],
            {"name": "half_median", "acc_lin": round2(0.5 * lin)},
        ),
    ]
    if velocity:
        points.append(_moving_entry(cfg, q, vel, lin))
    else:
        levels = []
        points[0][0].insert(0, f"Scaled to the arm from {len(q)} configurations of the grid (reach {reach:.3g} m).")
        points[0][0].insert(1, "No [[levels]] and no moving point: no speed limits ([run] velocity = false).")
    if rob.n_angular:
        ang = float(np.median(cap.acc.y_intercept[ok]))
        if ang > 0:
            points.append(
                (
                    [f"median |w'|_b at rest {ang:.3g} rad/s^2; half of it (rad/s^2)."],
                    {"name": "turn", "acc_ang": round2(0.5 * ang)},
                )
            )
    return levels, points


def rest_only(doc: TOMLDocument) -> None:
    """``[run] velocity = false`` in ``doc``, with the comment saying why (no speed limits given)."""
    run = doc["run"]
    assert isinstance(run, tomlkit.items.Table)  # grid_tables wrote it
    run.add(tomlkit.comment("The arm has no speed limits (an MJCF file, init --no-velocity without --max-speed):"))
    run.add(tomlkit.comment("the map runs without velocity terms (as map --no-velocity) and with no speed level;"))
    run.add(tomlkit.comment("the actuators' max_speed is a stand-in that no column depends on. Give real speeds"))
    run.add(tomlkit.comment("(init --max-speed) to map the velocity terms."))
    run.add("velocity", False)


def _moving_entry(cfg: RunConfig, q: np.ndarray, vel: float, lin: float) -> tuple[list[str], dict]:
    """The ``moving`` point (:func:`pipeline.jobs.init_levels.moving_point`), or a quarter of the
    median ‖v̇‖_b at rest when no quantile of the level's is met in 25–75 % of the probe."""
    from pipeline.dce.capability import evaluate
    from pipeline.model.levels import Level

    rob, acts = cfg.robot, cfg.actuator_sets[0]
    level_acc = evaluate(rob, q, acts, levels=(Level(vel_lin=vel),)).level_curves[0].x_intercept
    mp = moving_point(rob, q, acts, np.nan_to_num(level_acc), vel)
    if mp is None:
        why = "A quarter of it (m/s^2) at the level's speed (m/s): no quantile of the level's |v'|_b is met in 25-75 %."
        return [why], {"name": "moving", "acc_lin": round2(0.25 * lin), "vel_lin": vel}
    return (
        [f"At the level's speed (m/s), a |v'|_b (m/s^2) met in {mp.fraction:.0%} of the sampled configurations."],
        {"name": "moving", "acc_lin": mp.value, "vel_lin": vel},
    )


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


def chain_lines(root: str, frame: str, joints: list[UrdfJoint]) -> tuple[str, ...]:
    """The chain as ``init`` prints it: one header line, one line per joint (type, effort and
    velocity with their units), and the ``--root`` suggestion (module docstring) if any."""
    lines = [f"chain {root} -> {frame}: {len(joints)} joints"]
    for j in joints:
        eu, vu = j.units
        lines.append(f"  {j.name}  {j.kind}  effort {j.effort:g} {eu}  velocity {j.velocity:g} {vu}")
    hint = _root_hint(joints)
    return tuple(lines + ([hint] if hint else []))


def _root_hint(joints: list[UrdfJoint]) -> str | None:
    if joints[0].kind == "prismatic" and len(joints) > 1:
        j = joints[0]
        return (
            f"hint: the chain starts with the prismatic joint {j.name} (effort {j.effort:g} N); to map the arm alone, "
            f"add --root {j.child}"
        )
    for j in joints:
        others = [float(o.effort) for o in joints if o is not j and (o.kind == "prismatic") == (j.kind == "prismatic")]  # type: ignore[arg-type]
        if others and float(j.effort) > EFFORT_OUTLIER * float(np.median(others)):  # type: ignore[arg-type]
            eu = j.units[0]
            return (
                f"hint: joint {j.name}'s effort {j.effort:g} {eu} is more than {EFFORT_OUTLIER:g}x the median "
                f"{float(np.median(others)):g} {eu} of the other {j.kind} chain joints; to map the arm below it, add "
                f"--root {j.child}"
            )
    return None


def _fill_limits(joints: list[UrdfJoint], opts: InitOptions) -> tuple[list[UrdfJoint], tuple[str, ...]]:
    """The chain with ``--effort`` / ``--max-speed`` (one value, or one per chain joint) where the
    URDF gives no positive effort or velocity, and one note per value so supplied."""
    from dataclasses import replace as _replace

    notes: list[str] = []
    out = list(joints)
    for attr, option, given in (("effort", "--effort", opts.effort), ("velocity", "--max-speed", opts.max_speed)):
        if not given:
            continue
        if len(given) not in (1, len(joints)) or not all(math.isfinite(v) and v > 0 for v in given):
            raise InputError(f"expected 1 or {len(joints)} values > 0 (one per chain joint), got {list(given)}", option)
        vals = given * len(joints) if len(given) == 1 else given
        for k, (j, v) in enumerate(zip(out, vals, strict=True)):
            if not getattr(j, attr):
                out[k] = _replace(j, effort=float(v)) if attr == "effort" else _replace(j, velocity=float(v))
                unit = j.units[0 if attr == "effort" else 1]
                notes.append(f"joint {j.name}: {attr} {v:g} {unit} from {option} (the URDF gives none)")
    return out, tuple(notes)


@dataclass(frozen=True)
class _Plan:
    urdf: Path
    urdf_value: str
    data: bytes
    info: UrdfInfo
    root: str
    joints: list[UrdfJoint]
    locked: dict[str, tuple[float, str]]
    notes: tuple[str, ...] = ()


def _plan(opts: InitOptions) -> _Plan:
    """Read and check the URDF, find the chain and what is locked."""
    if opts.samples is not None and not 1 <= opts.samples <= MAX_SAMPLES:
        raise InputError(f"expected a number of configurations in [1, {MAX_SAMPLES}], got {opts.samples}", "--samples")
    urdf, urdf_value = resolve_urdf(opts.urdf)
    src = str(urdf)
    data = read_urdf_bytes(urdf, src, "--urdf")
    info = parse_urdf(data, src, repair=opts.repair_inertia)
    tip = _tip_link(info, opts.frame, src)
    root = opts.root or info.root
    _chain(info, root, tip, src)  # refuses floating/planar joints on the chain
    locked = _locked(info, [j for j in (info.path(root, tip) or []) if j.moving], opts, src)
    joints = [j for j in (info.path(info.root, tip) or []) if j.moving and j.name not in locked and not j.mimic]
    if not joints:
        raise RobotSpecError(f"no free joint between {root!r} and {tip!r}", src, "--frame")
    if len(joints) > MAX_CHAIN_JOINTS:
        raise RobotSpecError(
            f"{len(joints)} free joints between {root!r} and {tip!r}: expected at most {MAX_CHAIN_JOINTS}; choose a "
            "--root nearer the frame or --lock joints",
            src,
            "--frame",
        )
    joints, notes = _fill_limits(joints, opts)
    return _Plan(urdf, urdf_value, data, info, root, joints, locked, notes)


def _target(opts: InitOptions, info: UrdfInfo, urdf: Path) -> Path:
    to = Path(opts.to) if opts.to else Path(f"{_name(info.name or urdf.stem)}.toml")
    if to.suffix != ".toml":
        raise OutputError("expected a file name ending in .toml", str(to), "--to")
    if to.exists() and not opts.force:
        raise OutputError("exists; use --force to replace it", str(to), "--to")
    if to.is_dir():
        raise OutputError("is a folder; expected a file name ending in .toml", str(to), "--to")
    return to


@dataclass(frozen=True)
class Derived:
    """A URDF that ``init`` wrote from another format (:mod:`pipeline.jobs.init_mjcf`): the
    ``[robot]`` key naming the original file and its value, the rotor terms it carries (None: the
    SRDF rule), its torque limits [N·m or N] (inf where none: refused on the chain, with ``hint``),
    and its notes."""

    key: str
    original: str
    rotor: Rotor | None = None
    limits: dict[str, float] | None = None
    hint: str = ""
    notes: tuple[str, ...] = ()
    #: (the temporary file the config was checked with, the name it takes once the config is
    #: written): a failing ``init --force`` leaves the old URDF and config as they were.
    staged: tuple[Path, Path] | None = None


def _check_limits(p: _Plan, derived: Derived | None) -> None:
    for j in p.joints:
        if derived is not None and derived.limits is not None and not math.isfinite(derived.limits.get(j.name, 0.0)):
            raise RobotSpecError(
                f"no torque limit on this chain joint: {derived.hint}", derived.original, f"joint {j.name}"
            )


def write_urdf_starter(opts: InitOptions, derived: Derived | None = None) -> InitResult:
    """Write the config of ``opts`` (module docstring), checked before it replaces anything;
    ``derived``: the URDF was written from another format."""
    from pipeline.model.config import config_from_raw
    from pipeline.model.robot import urdf_model
    from pipeline.model.urdf_load import resolve_frame

    p = _plan(opts)
    src = str(p.urdf)
    _check_limits(p, derived)
    if derived is not None and derived.rotor is not None:
        rotor = derived.rotor
    else:
        rotor = _srdf_rotor(p.urdf, opts, p.info, [j.name for j in p.joints])
    acts = _actuators(p.joints, rotor.armature, src)
    model, _, minfo, mimic = urdf_model(
        p.data, src, {k: v for k, (v, _) in p.locked.items()}, src, repair=opts.repair_inertia
    )
    task = _task(model, resolve_frame(model, opts.frame, None, src), len(p.joints))
    samples = opts.samples or default_samples(len(p.joints), len(task[0]))
    to = _target(opts, p.info, p.urdf)
    doc = _document(opts, p, to, acts, task, rotor, samples, derived)
    _, raw = checked_text(doc, str(to))
    levels, points = _scaled_tables(config_from_raw(raw, to.resolve()), p.joints, not opts.no_velocity)
    if opts.no_velocity:
        rest_only(doc)
    add_aot(doc, "levels", levels)
    add_aot(doc, "points", points)
    text, raw = checked_text(doc, str(to))
    config_from_raw(raw, to.resolve())  # the config must load (a failure here is ours, not the user's)
    if derived is not None and derived.staged is not None:
        doc["robot"]["urdf"] = str(derived.staged[1].resolve())
        text, _ = checked_text(doc, str(to))
        os.replace(derived.staged[0], derived.staged[1])
    _write(to, text)
    summary = (
        f"{len(p.joints)} joints ({', '.join(j.name for j in p.joints)}), {len(p.locked)} locked, task "
        f"{','.join(task[0])}, {samples} configurations"
    )
    warnings = minfo.warnings + ((rotor.warning,) if rotor.warning else ())
    notes = (derived.notes if derived else ()) + p.notes + minfo.notes + _mimic_notes(mimic, rotor)
    return InitResult(to, summary, chain_lines(p.root, str(opts.frame), p.joints), notes, warnings)


def _mimic_notes(mimic: Mimic | None, rotor: Rotor) -> tuple[str, ...]:
    """One line per coupled follower, and one per follower whose SRDF rotor is left out (its
    motion is its leader's: one actuator per independent joint)."""
    if mimic is None:
        return ()
    left = [
        f"joint {f.name}: its SRDF rotor (armature {rotor.armature[f.name]:g}) is not modelled: one actuator per "
        "independent joint"
        for f in mimic.followers
        if rotor.armature.get(f.name, 0.0) > 0
    ]
    return mimic.notes + tuple(left)


def _document(
    opts: InitOptions,
    p: _Plan,
    to: Path,
    acts: list[dict],
    task: tuple[list[str], str],
    rotor: Rotor,
    samples: int,
    derived: Derived | None = None,
) -> TOMLDocument:
    """The TOML document (without levels and points) of the plan."""
    extra = "".join(f" --{k} {v}" for k, v in (("root", opts.root), ("samples", opts.samples)) if v)
    extra += "".join(f" --lock {k}={v:g}" for k, v in opts.lock) + "".join(f" --free {k}" for k in opts.free)
    extra += (" --repair-inertia" if opts.repair_inertia else "") + (" --rotor none" if opts.rotor == "none" else "")
    source = f"--{derived.key} {derived.original}" if derived else f"--urdf {opts.urdf}"
    doc = header([h.format(source=source, frame=opts.frame, extra=extra, to=to) for h in HEADER])
    n = len(p.joints)
    if rotor.srdf:
        rotor_note = f"Rotor inertia from {rotor.srdf} (reflected to the joint)."
    elif derived is not None and derived.rotor is not None:
        rotor_note = f"Rotor inertia: the {derived.key.upper()} joint armature (joint side, gear 1)."
    else:
        rotor_note = "Rotor inertia 0 (--rotor none)." if opts.rotor == "none" else "No rotor inertia in the URDF: 0."
    r = RobotDoc(
        name=_name(to.stem),
        description=f"{_name(to.stem)}, frame {opts.frame}, URDF effort/velocity limits as joint-side drives",
        urdf=p.urdf_value,
        frame=str(opts.frame),
        frame_type="body" if opts.frame in p.info.joints and opts.frame in p.info.inertials else None,
        chain_line=f"The chain {p.root} -> {opts.frame}: {n} joints, {', '.join(j.name for j in p.joints)}.",
        task=task[0],
        task_why=task[1],
        redundancy=_redundancy(n, len(task[0])),
        acts=acts,
        units=[j.units for j in p.joints],
        rotor_note=rotor_note,
        locked=p.locked,
        repair_inertia=opts.repair_inertia,
        provenance=(derived.key, derived.original) if derived else None,
    )
    doc.add("robot", robot_table(r))
    grid_tables(doc, samples, max(100, -(-samples // 4)), [j.name for j in p.joints if j.kind == "continuous"])
    return doc


def _name(text: str) -> str:
    """A robot name (letters, digits, '-', '_'): the config file's stem, as outputs/<name>/."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", text)[:64] or "arm"


#: The first line of every URDF ``init`` writes from another format: ``--force`` replaces only a
#: file that carries it (a URDF of the user's is never overwritten).
DERIVED_MARK = "<!-- written by dcmap init"


def stage_derived_urdf(to: Path, kind: str, text: str, force: bool) -> tuple[Path, Path]:
    """Stage ``text`` (a URDF expanded or converted from a ``kind`` file) for
    ``<config stem>.from-<kind>.urdf`` beside the config ``to``: written (fsynced, with
    :data:`DERIVED_MARK` first) under a temporary name that :func:`write_urdf_starter` renames once
    the config is checked; (temporary path, final path). The caller removes the temporary file."""
    urdf = to.with_name(f"{to.stem}.from-{kind}.urdf")
    if urdf.exists() and not force:
        raise OutputError(f"exists (the URDF init writes from the {kind} file); use --force to replace it", str(urdf))
    if urdf.exists() and DERIVED_MARK.encode() not in urdf.read_bytes()[:512]:
        raise OutputError("exists and was not written by dcmap init: not replaced; move it or choose --to", str(urdf))
    body = re.sub(r"^\s*<\?xml[^>]*\?>\s*", "", text)
    clean_dead_init_temps(urdf)  # those of a killed init: its process dead
    tmp = urdf.with_name(f".{urdf.stem}.tmp-{os.getpid()}.urdf")
    with atomic_file(tmp) as t:
        t.write_text(f'<?xml version="1.0"?>\n{DERIVED_MARK} from a {kind} file; it is the config\'s urdf -->\n{body}')
    return tmp, urdf


def _write(to: Path, text: str) -> None:
    """Replace ``to`` atomically (write, fsync, rename): a failure leaves the old file. The
    temporary files a killed ``init`` left for ``to`` are removed first (:func:`clean_dead_init_temps`)."""
    clean_dead_init_temps(to)
    with atomic_file(to) as tmp:
        tmp.write_text(text)

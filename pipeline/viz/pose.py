"""One configuration of a map run, without a viewer: its pose, capabilities and worst-case
directions as text (``pipeline show ROBOT --config-id K``) and as a matplotlib 3-D render of the
arm with the worst-case arrows (``pipeline plot ROBOT --config-id K``)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.datasets import derived
from pipeline.datasets.runs import read_run
from pipeline.datasets.storage import Location, out_location, reads_output, scan_parts, storage_errors
from pipeline.errors import InputError, OutputError
from pipeline.model.config import load_config

if TYPE_CHECKING:
    from pipeline.model.robot import Robot

#: (name, direction column prefix, limiting actuator column, bound column or None, magnitude column, unit, angular?)
DIRECTIONS = (
    ("acc_lin", "worst_acc_lin", "limiting_lin", "limiting_lin_bound", "acc_lin_max", "m/s^2", False),
    ("acc_ang", "worst_acc_ang", "limiting_ang", "limiting_ang_bound", "acc_ang_max", "rad/s^2", True),
    ("force", "worst_force", "limiting_force", None, "force_max", "N", False),
    ("moment", "worst_moment", "limiting_moment", None, "moment_max", "N*m", True),
)
ARROW_LENGTH = 0.25  # m, as in the recording


@dataclass
class ConfigView:
    """One configuration: the robot, its joint angles, the chain of joint origins and the rows of
    every actuator set (dicts of the capability columns)."""

    robot: Robot
    config_id: int
    q: np.ndarray  # (n,) rad
    chain: np.ndarray  # (n + 2, 3) m: base, joint origins 1..n, operational point (Pinocchio FK)
    rows: dict[str, dict]  # actuator set -> capability row

    @property
    def op(self) -> np.ndarray:
        return self.chain[-1]


def chain_points(robot: Robot, q: np.ndarray) -> np.ndarray:
    """(n + 2, 3) [m]: the base origin, the n joint origins and the operational point in world axes."""
    import pinocchio as pin

    model = robot.model
    data = model.createData()
    pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
    pin.updateFramePlacements(model, data)
    pts = [data.oMi[0].translation] + [data.oMi[j].translation for j in range(1, model.njoints)]
    return np.array([*pts, data.oMf[robot.frame_id].translation])


def load_config_view(out: str | Location, config_id: int) -> ConfigView:
    """The configuration ``config_id`` of the map run in ``out`` (a directory or an object-store
    URL; the parts' footer statistics skip those that cannot hold it); InputError if it is not
    there."""
    import polars as pl

    out = out_location(out)
    man = read_run(out)
    robot = load_config(*man.robot_config()).robot
    found: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    cap = scan_parts(found).filter(pl.col("config_id") == config_id).collect().sort("actuator_set")
    if cap.height == 0:
        n = scan_parts(found).select(pl.col("config_id").max()).collect().item()
        raise InputError(f"no configuration {config_id} in this map (config ids run from 0 to {n})", "--config-id")
    rows = {r["actuator_set"]: r for r in cap.iter_rows(named=True)}
    first = next(iter(rows.values()))
    q = np.array([first[f"q{i}"] for i in range(1, robot.n + 1)])
    return ConfigView(robot, config_id, q, chain_points(robot, q), rows)


def alpha_text(value: float | None, digits: int) -> str:
    """α [%] for a caption: "n/a" where it is null (not defined for arms with fewer task rows than
    joints), as the DCC figures print it."""
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{digits}f} %"


def _direction(row: dict, prefix: str) -> np.ndarray:
    return np.nan_to_num(np.array([row.get(f"{prefix}_{ax}") or 0.0 for ax in "xyz"], dtype=float))


def collision_text(r: dict) -> str:
    """One line on the configuration's collisions (capability columns ``collision_free``,
    ``colliding``, ``min_distance`` [m], ``closest_pair``)."""
    if r.get("collision_free") is None:
        return "collisions: not checked (no collision geometry)"
    d, pair = r.get("min_distance"), r.get("closest_pair") or "-"
    dist = f"{d * 1e3:.1f} mm" if d is not None else "n/a"
    if r.get("colliding"):
        return f"collisions: proven in contact (closest pair {pair}, {dist})"
    if not r.get("collision_free"):
        return f"collisions: convex hulls within the margin, not proven (closest pair {pair}, {dist})"
    return f"collisions: clear (closest pair {pair}, {dist})"


def contact_segments(view: ConfigView) -> set[int]:
    """The drawn links (segment j: from joint j's origin to the next, 0 the base) of the closest
    pair when the configuration is not proven clear; empty otherwise. Scene objects are not drawn."""
    import pinocchio as pin

    r = next(iter(view.rows.values()))
    if r.get("collision_free") is not False or not r.get("closest_pair"):
        return set()
    model = view.robot.model
    out = set()
    for name in str(r["closest_pair"]).split("|"):
        fid = model.getFrameId(name, pin.FrameType.BODY)
        if fid < len(model.frames):
            out.add(int(model.frames[fid].parentJoint))
    return out


def describe(view: ConfigView) -> str:
    """The text of ``show --config-id``: pose, capabilities, worst-case directions (world axes)."""
    robot = view.robot
    lines = [
        f"{robot.name}, configuration {view.config_id}",
        "pose: q = [" + ", ".join(f"{np.rad2deg(x):.2f}" for x in view.q) + "] deg",
        "  operational point (" + robot.frame_name + "): [" + ", ".join(f"{x:.4f}" for x in view.op) + "] m (world)",
        collision_text(next(iter(view.rows.values()))),
    ]
    for s, r in view.rows.items():
        flags = [
            f
            for f, on in (("singular", r.get("singular")), ("gravity-infeasible", r.get("gravity_feasible") is False))
            if on
        ]
        lines.append(f"{s}:" + (f" ({', '.join(flags)})" if flags else ""))
        lines.append(f"  alpha = {alpha_text(r.get('alpha_pct'), 3)}")
        for name, pre, lim, bnd, mag, unit, ang in DIRECTIONS:
            if ang and robot.n_angular == 0:
                continue
            v = r.get(mag)
            a = r.get(lim)
            who = f"actuator {a}" + (f" ({r.get(bnd)} bound)" if bnd else "") if a else "no limiting actuator"
            d = _direction(r, pre)
            lines.append(
                f"  {name:8s} max {v if v is not None else float('nan'):.4g} {unit}; worst-case direction "
                f"[{d[0]:+.4f}, {d[1]:+.4f}, {d[2]:+.4f}] (world), limited by {who}"
            )
    return "\n".join(lines)


def _cylinder(ax: Any, p0: np.ndarray, p1: np.ndarray, radius: float, color: str) -> None:  # ax: a 3-D Axes
    """A cylinder surface of ``radius`` [m] between the points p0 and p1 [m]."""
    d = np.asarray(p1) - np.asarray(p0)
    length = np.linalg.norm(d)
    if length < 1e-9:
        return
    u = d / length
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(u, a)
    th = np.linspace(0, 2 * np.pi, 16)
    t = np.array([0.0, 1.0])
    ring = radius * (np.cos(th)[:, None] * a + np.sin(th)[:, None] * b)  # (16, 3)
    pts = np.asarray(p0)[None, None, :] + ring[:, None, :] + (t[None, :, None] * d)
    ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color=color, shade=True, linewidth=0, alpha=0.9)


def render_arm(view: ConfigView, path: Location, set_name: str | None = None) -> list[Location]:
    """PNG (200 dpi) + SVG of the arm of ``view`` (links as cylinders between successive joint
    origins, joints as dots) with the worst-case arrows of one actuator set at the operational
    point, coloured by limiting actuator (tab10, actuator i = colour i - 1); the links of the
    closest pair in red when the configuration is not proven clear (:func:`contact_segments`).
    Axes in m."""
    from pipeline.viz.canvas import save, style

    plt = style()
    s = set_name or next(iter(view.rows))
    r = view.rows[s]
    fig = plt.figure(figsize=(6.0, 5.2))
    ax = fig.add_subplot(projection="3d")
    chain = view.chain
    span = float(np.ptp(chain, axis=0).max()) or 1.0
    red = contact_segments(view)  # the closest pair of a configuration not proven clear
    for k, (p0, p1) in enumerate(itertools.pairwise(chain)):
        _cylinder(ax, p0, p1, 0.02 * span + 0.01, "tab:red" if k in red else "0.65")
    if red:
        ax.plot([], [], color="tab:red", linewidth=4, label=collision_text(r).removeprefix("collisions: "))
    ax.scatter(*chain[1:-1].T, color="0.2", s=18, depthshade=False, label="joint origins")
    ax.scatter(
        *chain[-1],
        color="gold",
        edgecolor="k",
        s=40,
        depthshade=False,
        label=f"operational point ({view.robot.frame_name})",
    )
    styles = {"acc_lin": "-", "acc_ang": "--", "force": "-.", "moment": ":"}
    symbols = {"acc_lin": r"$\dot v$", "acc_ang": r"$\dot\omega$", "force": r"$F$", "moment": r"$M$"}
    for name, pre, lim, bnd, _, _, ang in DIRECTIONS:
        if ang and view.robot.n_angular == 0:
            continue
        a = r.get(lim)
        d = _direction(r, pre) * ARROW_LENGTH
        color = f"C{(a - 1) % 10}" if a else "0.5"
        who = f"actuator {a}" + (f" {r.get(bnd)}" if bnd else "") if a else "none"
        ax.quiver(
            *view.op,
            *d,
            color=color,
            linestyle=styles[name],
            linewidth=2,
            arrow_length_ratio=0.2,
            label=f"worst {symbols[name]}: {who}",
        )
    lo, hi = chain.min(axis=0) - 0.3, chain.max(axis=0) + 0.3
    c, h = (lo + hi) / 2, float((hi - lo).max()) / 2
    ax.set_xlim(c[0] - h, c[0] + h)
    ax.set_ylim(c[1] - h, c[1] + h)
    ax.set_zlim(c[2] - h, c[2] + h)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel(r"$x$ [m]")
    ax.set_ylabel(r"$y$ [m]")
    ax.set_zlabel(r"$z$ [m]")
    ax.set_title(
        f"{view.robot.name}, configuration {view.config_id}, {s}: "
        + rf"$\alpha$ = {alpha_text(r.get('alpha_pct'), 2)}",
        fontsize=10,
    )
    fig.legend(loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.subplots_adjust(bottom=0.2)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the figures directory ({exc})", str(path.parent)) from None
    written = save(fig, path)
    plt.close(fig)
    return written


@storage_errors
@reads_output
@derived.writes_output("plot")
def plot_configuration(out: str | Location, config_id: int, actuators: str | None = None) -> list[Location]:
    """``dcmap plot --config-id K``: the arm of configuration K and its worst-case arrows
    (``actuators``: the set of the arrows, default the first; :func:`render_arm`) as
    ``OUT/figures/arm_<K>.png|svg``, added to the figures' own manifest under the ``plot`` lock
    (:func:`pipeline.datasets.derived.extend_output`): ``figures/`` stays whole (a run cut short
    leaves it absent, never the old manifest over the new files), and a same-named file of the
    user's there is refused, untouched. Returns the written files."""
    out = out_location(out)
    view = load_config_view(out, config_id)
    if actuators is not None and actuators not in view.rows:
        raise InputError(f"unknown actuator set {actuators!r}; known: {', '.join(view.rows)}", "--actuators")
    man = read_run(out)
    figdir, name = out / "figures", f"arm_{config_id}"
    prov = derived.provenance(man.fingerprint, {"config_id": config_id}, "plot", derived.input_records(out, man))
    planned = [figdir / f"{name}.{ext}" for ext in ("png", "svg")]
    with derived.extend_output(out, figdir, prov, planned=planned, command="plot") as written:
        written += render_arm(view, figdir / name, actuators)
    return written

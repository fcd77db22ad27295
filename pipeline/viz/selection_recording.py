"""The Rerun recording of an actuator selection (``select``): ``outputs/ROBOT/selection/<method>_<tag>.rrd``.

The capability surfaces of the robot's own actuators, of the heuristic's and of the optimised
ones, and the performance points, in the reference-scaled coordinates of the map recording's
hypersurfaces (:data:`SELECTION_DOC` lists the entity paths).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.storage import Location, atomic_file, clean_dead_temps, out_location
from pipeline.dce.capability import evaluate
from pipeline.model.levels import POINT_FIELDS
from pipeline.surfaces.moments import finalize, merge, partial_from
from pipeline.surfaces.rays import ray_directions, ray_distances, ray_points
from pipeline.surfaces.settings import ACC_VEL, AXIS_SYMBOLS, AXIS_UNITS, StatsConfig, parse_stats_table
from pipeline.viz.blueprints import selection_blueprint
from pipeline.viz.hypersurfaces import section_axes, surface_archetype
from pipeline.viz.stream import RecordSummary, Stream, open_recording

if TYPE_CHECKING:
    from pipeline.model.actuators import ActuatorSet
    from pipeline.model.levels import PerformancePoint
    from pipeline.selection import Problem, SelectionResult

SELECTION_SETS = ("original", "heuristic", "optimized")
SELECTION_COLORS = {
    "original": (150, 150, 150, 120),
    "heuristic": (255, 140, 30, 200),
    "optimized": (60, 120, 255, 200),
}
SELECTION_MIN_COLORS = {"original": (90, 90, 90, 90), "heuristic": (200, 60, 20, 140), "optimized": (30, 50, 180, 140)}

SELECTION_DOC = """# Actuator selection: capability surfaces before and after (seed 001 Fig. 8-10)

Entity paths (all static; coordinates are reference-scaled, axis i = p_i / ref_i, exactly as
``hypersurface/...`` of the map recording):

- `selection/surface/original`   Mesh3D: the Dynamic Capability Hypersurface section with the robot's own actuators
- `selection/surface/heuristic`  Mesh3D: the same with the heuristic's actuators (seed 001 §3.1)
- `selection/surface/optimized`  Mesh3D: the same with the optimised actuators (method optimize only, §3.2)
- `selection/surface/SET/min`    Mesh3D: the minimum surface over the configurations (workspace mode `all` only)
- `selection/points`             Points3D: the performance points p_i / ref_i, labelled with their SI values and α
- `selection/axes`               Arrows3D: unit axes labelled with symbol, reference magnitude and unit
- `about`                        TextDocument: this text

A surface vertex along ray u (unit vector in the scaled coordinates) is s(u)·u, s(u) the
performance-point scale of the SI direction (u_i ref_i) (:func:`pipeline.jobs.stats.ray_distances`).
Single mode: the surface of the selection's configuration. Workspace modes: the mean surface over
the configurations (weights of the selection, eq. 18) and, for mode `all`, also the minimum surface;
as in ``stats/``, singular configurations are left out and a ray that never binds (+inf) is drawn at
the largest finite distance. A point whose direction lies in the section is on the single-mode
surface exactly when its α is 1 (inside when α > 1). Points with components outside the section are
drawn by their in-section components (their label says so).
"""


def selection_distances(
    problem: Problem, actuators: ActuatorSet, scfg: StatsConfig, block: int = 256
) -> dict[str, np.ndarray]:
    """Surface distances (R,) per ray of ``scfg`` for one actuator set over a selection problem.

    Single mode: ``{"surface": s}`` (zeros at a singular configuration when the section has an
    acceleration or velocity axis). Workspace modes: ``{"mean", "min"}`` over the configurations with
    the problem's weights, via :func:`pipeline.jobs.stats.partial_from` / :func:`~pipeline.jobs.stats.finalize`
    (singular configurations excluded, as in ``stats``), evaluated ``block`` configurations at a time."""

    _, P, _ = ray_points(scfg)
    needs_vel = bool(np.any(P[:, 4:] > 0))
    exclude = bool(set(scfg.section) & ACC_VEL)
    q, w = problem.q, problem.weights
    assert w is not None  # Problem.__post_init__ sets the weights (1 each by default)
    if problem.mode == "single":
        cap = evaluate(problem.robot, q, actuators, velocity=needs_vel)
        d = ray_distances(cap, P)[0]
        if exclude and bool(cap.dce.singular[0]):
            d = np.zeros_like(d)
        return {"surface": d}
    total = None
    for a in range(0, len(q), block):
        qb, wb = q[a : a + block], w[a : a + block]
        cap = evaluate(problem.robot, qb, actuators, velocity=needs_vel)
        keep = ~cap.dce.singular if exclude else np.ones(len(qb), dtype=bool)
        dist = ray_distances(cap, P)[keep] if keep.any() else np.zeros((0, len(P)))
        part = partial_from(dist, wb[keep], np.arange(a, a + len(qb))[keep], int((~keep).sum()))
        total = part if total is None else merge(total, part)
    assert total is not None  # a Problem has at least one configuration (its weights sum to > 0)
    st = finalize(total, ())
    return {"mean": st["mean"], "min": st["min"]}


def log_selection_surfaces(stream: Stream, mode: str, surfaces: dict, dirs: np.ndarray, tris: np.ndarray) -> None:
    """Static ``selection/surface/NAME`` of each actuator set of ``surfaces`` (name ->
    :func:`selection_distances`, in the order of :data:`SELECTION_SETS`): the surface of the
    configuration (mode ``single``) or the mean surface, and for mode ``all`` also
    ``selection/surface/NAME/min``."""
    for name, d in surfaces.items():
        main = d["surface"] if mode == "single" else d["mean"]
        stream.log(
            f"selection/surface/{name}",
            surface_archetype(main, dirs, tris, SELECTION_COLORS[name], name),
            static=True,
        )
        if mode == "all":
            stream.log(
                f"selection/surface/{name}/min",
                surface_archetype(d["min"], dirs, tris, SELECTION_MIN_COLORS[name], f"{name} min"),
                static=True,
            )


def selection_points(
    points: Sequence[PerformancePoint], scfg: StatsConfig, alphas: list[tuple[str, np.ndarray]]
) -> tuple[np.ndarray, list[str]]:
    """``(positions (P, 3), labels)`` of the performance points ``points``: p_i / ref_i of the
    section's axes (zeros past them), labelled with their SI values, the components off the
    section (not drawn) and the α of each actuator set of ``alphas`` ((name, α per point))."""
    idx = [POINT_FIELDS.index(a) for a in scfg.section]
    pos, labels = [], []
    for i, p in enumerate(points):
        v = p.values
        x = np.zeros(3)
        x[: len(idx)] = [v[k] / scfg.reference[a] for k, a in zip(idx, scfg.section)]
        pos.append(x)
        inside = [f"{AXIS_SYMBOLS[a]} {v[k]:g} {AXIS_UNITS[a]}" for k, a in zip(idx, scfg.section) if v[k]]
        off = [
            f"{AXIS_SYMBOLS[a]} {v[k]:g} {AXIS_UNITS[a]}" for k, a in enumerate(POINT_FIELDS) if k not in idx and v[k]
        ]
        lab = f"{p.name}: " + (", ".join(inside) or "0")
        if off:
            lab += " (off-section, not drawn: " + ", ".join(off) + ")"
        lab += "; alpha " + ", ".join(f"{n} {float(a[i]):.3g}" for n, a in alphas)
        labels.append(lab)
    return np.array(pos).reshape(-1, 3), labels


def selection_about(problem: Problem, scfg: StatsConfig, sets: list, n_rays: int, n_triangles: int, method: str) -> str:
    """The ``about`` text: :data:`SELECTION_DOC` and this recording's robot, configurations,
    method, section, rays and the peak torques [N·m; N for the linear motor of a prismatic joint]
    of each actuator set of ``sets``."""
    rob = problem.robot
    where = (
        "q = " + _with_units(problem.q[0], ["m" if p else "rad" for p in rob.prismatic])
        if problem.mode == "single"
        else f"workspace: {len(problem.q)} configurations, mode {problem.mode}"
    )
    info = [
        "\n## This recording\n",
        f"- robot: {problem.robot.name}; {where}; method: {method}",
        "- section: " + ", ".join(f"{AXIS_SYMBOLS[a]} / {scfg.reference[a]:g} {AXIS_UNITS[a]}" for a in scfg.section),
        f"- rays: {n_rays} (requested {scfg.rays}), triangles: {n_triangles}",
    ]
    for name, acts in sets:
        info.append(f"- {name} peak torques: " + _with_units(acts.peak_torque, [u for u, _ in rob.motor_units]))
    return SELECTION_DOC + "\n".join(info) + "\n"


def _with_units(values: np.ndarray, units: list[str]) -> str:
    """``[a, b] unit`` when every value has the same unit, else ``[a unit_a, b unit_b]``."""
    if len(set(units)) == 1:
        return "[" + ", ".join(f"{x:.4g}" for x in values) + f"] {units[0]}"
    return "[" + ", ".join(f"{x:.4g} {u}" for x, u in zip(values, units)) + "]"


def record_selection(
    path: str | Location,
    problem: Problem,
    heuristic: SelectionResult,
    optimized: SelectionResult | None = None,
    *,
    stats: StatsConfig | dict | None = None,
    source: str = "config",
    original: ActuatorSet | None = None,
) -> RecordSummary:
    """Write the Rerun recording (0.41, offline) of an actuator selection to ``path``.

    Args:
        path: the ``.rrd`` file, a path or an object-store URL (conventionally next to the JSON:
            ``<method>_<tag>.rrd``).
        problem: the :class:`pipeline.selection.Problem` that was solved (robot, q, points, mode, weights).
        heuristic: the heuristic's :class:`~pipeline.selection.SelectionResult` (its ``.actuators``).
        optimized: the optimiser's result, or None (method heuristic).
        stats: the section, reference magnitudes and rays: a :class:`pipeline.jobs.stats.StatsConfig`, or
            the raw ``[stats]`` table of the run config (None = defaults), validated by
            :func:`pipeline.jobs.stats.parse_stats_table`.
        source: where ``stats`` came from (for error messages).
        original: the "before" actuators (default: the robot's own).

    Entity paths: see :data:`SELECTION_DOC` (also logged as ``about``). Raises OutputError when the
    file cannot be written."""
    import rerun as rr

    t0 = time.perf_counter()
    robot = problem.robot
    scfg = stats if isinstance(stats, StatsConfig) else parse_stats_table(stats, source, robot.n_angular > 0)
    path = out_location(path)
    dirs, tris = ray_directions(len(scfg.section), scfg.rays)
    sets = [("original", original or robot.actuators), ("heuristic", heuristic.actuators)]
    alphas = [("original", heuristic.alpha_before), ("heuristic", heuristic.alpha_after)]
    if optimized is not None:
        sets.append(("optimized", optimized.actuators))
        alphas.append(("optimized", optimized.alpha_after))
    surfaces = {name: selection_distances(problem, acts, scfg) for name, acts in sets}

    clean_dead_temps(path.parent, f".{path.name}.tmp-*")
    with atomic_file(path) as tmp:
        rec = open_recording(
            tmp,
            f"dcmap-select-{robot.name}-{path.stem}",
            path=path,
            blueprint=selection_blueprint(),
            what="the selection recording",
        )
        stream = Stream(rec)
        stream.log("selection/axes", section_axes(scfg), static=True)
        log_selection_surfaces(stream, problem.mode, surfaces, dirs, tris)
        pos, labels = selection_points(problem.points, scfg, alphas)
        stream.log(
            "selection/points",
            rr.Points3D(pos, labels=labels, colors=[(255, 230, 0)], radii=0.02, show_labels=True),
            static=True,
        )
        method = "optimize" if optimized is not None else "heuristic"
        about = selection_about(problem, scfg, sets, len(dirs), len(tris), method)
        stream.log("about", rr.TextDocument(about, media_type="text/markdown"), static=True)
        rec.flush()
        rec.disconnect()
    return RecordSummary(path, len(problem.q), [n for n, _ in sets], sorted(stream.entities), time.perf_counter() - t0)

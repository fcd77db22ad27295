"""``make bench``: throughput and memory figures, one ``name: value unit`` line each.

Not a test: it prints what it measures, so runs can be compared. Figures (PUMA 560, random
configurations within the joint limits, this machine):

- ``floor_pinocchio_calls``: the Pinocchio calls alone (crba, gravity, frame Jacobian), one process;
- ``static_dce``: the static DCE (𝔸, 𝔽, 𝔾, 𝕋, DCC, limiting actuators, α), one process;
- ``dce_with_C``: the same plus ℂ (Christoffel symbols, ∂J/∂q, H_j, eigenvalues), one process;
- ``static_dce_panda``: the static DCE of the Franka Panda (7 joints, 6 task rows: 2·C(7, 5) = 42
  facet rows, pipeline.dce.facets), in the same run, and its ratio to the PUMA figure;
- ``dce_levels_points``: the same plus the puma560 config's levels and performance points;
- ``*_ratio``: each of these over ``floor_pinocchio_calls`` (measured in the same run; absolute
  figures drift up to 2x between runs on a shared machine, their ratios much less);
- ``payload_capacity``: ``dce_with_C`` for the config's points plus the payload capacity of hold and
  every point (:mod:`pipeline.dce.payload`, the ``[payload_capacity]`` of configs/puma560.toml);
- ``check_100000``: ``dcmap check``'s work for a 10⁵-sample PUMA 560 trajectory (t, q: the cubic
  spline, both actuator sets, check/ Parquet written; no figure or recording), samples/s, and its
  ratio to ``dce_with_C`` (target ≥ 0.5);
- ``pycapacity``: pycapacity's acceleration polytope for the same ‖v̇‖_b (checked equal);
- ``retime_ur5_2000``: ``dcmap retime``'s work on a 2 000-stage UR5 path (a curved rest-to-rest
  move, flat speed–torque actuators): the torque coefficients (batched dynamics) and the TOPP-RA
  passes, best CPU time of 3; ``toppra_ur5_2000``: the same problem through toppra (its
  ``JointTorqueConstraint`` calling Pinocchio's RNEA per stage, seidel solver, the same stages
  and path), and ``retime_vs_toppra_ur5_2000`` their ratio (target ≤ 1); the path itself (arc
  length, shared by both) is not timed;
- ``select_workspace``: end-to-end ``python -m pipeline select puma560 --workspace`` (the seed 001
  Table 1 grid of 480 configurations, mode average of configs/puma560.toml, the default processes
  scheduler): wall time of the heuristic and of ``--method optimize`` (SLSQP from the heuristic's
  result, analytic constraint gradients), one command each in the same run, and their ratio;
- ``map_static_summary``: end-to-end ``python -m pipeline map --no-velocity --columns summary``
  (Dask, 2 local workers, Parquet writing) of the robot table alone and its peak memory (RSS summed
  over the process tree), at 10⁵ and 10⁶ configurations (all map figures: skipped with ``--no-map``);
- ``map_cluster_loopback``: the same map on a ``dask scheduler`` and 2 ``dask worker`` processes
  started by the bench on 127.0.0.1 (``--scheduler tcp://…``);
- ``map_full``: the job users run: velocity terms, the puma560 config's levels and performance
  points, full columns, one actuator set, at 10⁵ and 10⁶ (peak RSS: flat); ``map_full_2sets``
  with both actuator sets of the config (they share the dynamics);
- ``stats_1000000``: ``python -m pipeline stats`` (default section, 528 rays) of map_full_1000000;
- ``part_checksums_1000000``: seconds to check the CRC-32 of every part of map_full_1000000
  (resume and ``verify``), and ``part_checksums_vs_map_full_1000000``: twice that (the same CRC
  is computed while writing) over that map's wall time (target < 0.1);
- ``record_100000``: ``python -m pipeline record … --all`` (every configuration on the timeline)
  of map_full_100000, its peak memory and its ratio to that map's own rate (target ≥ 0.5);
- ``taskspace_map_10000``: end-to-end ``map`` of the PUMA 560 (closed-form IK) on a box of
  25·25·16 = 10⁴ voxels over the reach (±0.8 m, z ±0.5 m) × K = 24 orientations, 2 local workers:
  target poses/s, peak RSS (also ``taskspace_map_1000``: flat) and the ratio of the workers' IK
  time to their DCE time of the same solutions (target ≤ 4);
- ``taskspace_rss_k4_*``: peak RSS of the PUMA 560 map at 10⁴ (the 25·25·16 box) and 10⁵ voxels
  (50·50·40 over ±0.8 m, z ±0.64 m) with **K = 4** orientations, not 24 (10⁵ × 24 poses would take
  most of an hour here; the chunks hold whole voxels, so K changes the voxels per task, not what a
  task holds), and their ratio (target: flat, ≈ 1);
- ``taskspace_ur5_2p5cm_hours``: the UR5's whole reach (box ±0.95 m × [−0.85, 1.05] m) at 2.5 cm
  voxels (77³) × 24 orientations, **extrapolated** linearly from two measured maps of the same box
  at 0.15 m and 0.075 m (13³ and 26³ voxels spread over the whole reach like the fine grid's; the
  line through both separates the fixed start-up cost from the cost per voxel) (target < 1 h), with
  the UR arms' closed-form IK (:mod:`pipeline.dce.ik_ur`); ``taskspace_ur5_ik_vs_dce``: the ratio of
  the workers' IK time to their DCE time in the larger map (target ≤ 4);
  ``taskspace_ur5_collisions_vs_dce``: the check of every IK branch against the arm's own body
  (the UR5 URDF has collision meshes: only collision-free branches are kept), to the DCE time.
- ``map_ur5_collisions_convex_100000``: a UR5 map of 10⁵ random configurations collision-checked
  in a scene (table, box, floor; hulls: :func:`collision_map_rates`), and
  ``map_ur5_collisions_vs_unchecked``: its ratio to the same map without collision geometry, in
  the same run (target ≥ 0.3).
- ``place_ur5_50``: ``dcmap place``'s work (:func:`pipeline.api.place`, in process, no figure)
  for a UR5 and 50 task poses (made by forward kinematics from random configurations, each with
  ‖v̇‖ = 1 m/s² and a 1 kg payload), over 1 m × 1 m of base positions at 5 cm (21 × 21) × 24 yaws
  (15°), no scene, with the verified top 10: wall seconds (target < 120 s on 2 cores), and the
  split: ``place_ur5_50_ik`` (batched closed-form IK of the 529 200 candidate × pose pairs) and
  ``place_ur5_50_dce`` (the DCE of the probe, estimate and verification);

In-process rates are CPU time of this process (best of a few repeats), so that other load on
the machine inflates them less; glibc's allocator is set up as in the map's workers
(:func:`tune_malloc`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from pipeline.datasets.manifest import Manifest
from pipeline.dce.capability import evaluate
from pipeline.dce.payload import payload_capacity
from pipeline.jobs.job import EVAL_BLOCK
from pipeline.jobs.runner import WORKER_MALLOC_MMAP, WORKER_MALLOC_TRIM
from pipeline.model import load_robot
from pipeline.model.config import load_config

if TYPE_CHECKING:
    from pipeline.model.levels import Level, PerformancePoint
    from pipeline.model.robot import Robot

REPO = Path(__file__).resolve().parents[1]


def line(name: str, value: float, unit: str) -> None:
    print(f"{name}: {value:,.6g} {unit}", flush=True)


def tune_malloc() -> None:
    """Give this process the map workers' glibc thresholds (:data:`~pipeline.jobs.runner.WORKER_MALLOC_MMAP`):
    freed blocks are kept for reuse instead of being unmapped and faulted in again. No-op
    without glibc."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        mallopt = libc.mallopt if libc is not None else None
    except (OSError, AttributeError):
        return
    if mallopt is not None:
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        mallopt(M_TRIM_THRESHOLD, WORKER_MALLOC_TRIM)
        mallopt(M_MMAP_THRESHOLD, WORKER_MALLOC_MMAP)


def _best_rate(count: int, run: Callable[[], object], repeats: int = 3) -> float:
    """count / the smallest CPU time of ``repeats`` calls of ``run()`` (after one warm-up call)."""
    run()
    best = np.inf
    for _ in range(repeats):
        t = time.process_time()
        run()
        best = min(best, time.process_time() - t)
    return count / best


def _q(robot: Robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return robot.lower + (robot.upper - robot.lower) * rng.random((n, robot.n))


def floor(robot: Robot, q: np.ndarray) -> float:
    """Configurations/s of the three Pinocchio calls the static DCE need, one configuration at a time."""
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id

    def run() -> None:
        for qk in q:
            pin.crba(model, data, qk)
            pin.computeGeneralizedGravity(model, data, qk)
            pin.computeFrameJacobian(model, data, qk, fid, pin.LOCAL_WORLD_ALIGNED)

    return _best_rate(len(q), run)


def dce_rate(
    robot: Robot,
    q: np.ndarray,
    velocity: bool,
    chunk: int = EVAL_BLOCK,
    levels: tuple[Level, ...] = (),
    points: tuple[PerformancePoint, ...] = (),
) -> float:
    """Configurations/s of :func:`evaluate` in the blocks a map task uses."""

    def run() -> None:
        for s in range(0, len(q), chunk):
            evaluate(robot, q[s : s + chunk], velocity=velocity, levels=levels, points=points)

    return _best_rate(len(q), run)


def payload_rate(q: np.ndarray, chunk: int = EVAL_BLOCK) -> float:
    """Configurations/s of :func:`evaluate` with the puma560 points and :func:`payload_capacity`."""
    cfg = load_config("puma560")
    pc = cfg.payload_capacity
    assert pc is not None  # configs/puma560.toml has a [payload_capacity] table
    t = time.perf_counter()
    for s in range(0, len(q), chunk):
        cap = evaluate(cfg.robot, q[s : s + chunk], velocity=True, points=cfg.points, payload_geometry=pc.geometry)
        payload_capacity(cap, pc)
    return len(q) / (time.perf_counter() - t)


def long_trajectory(robot: Robot, count: int, rate: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """t (count,) [s] at ``rate`` Hz and q (count, n) [rad]: a sum of slow sinusoids about the middle
    of the joint ranges, within the limits (the ``check_*`` figures)."""
    t = np.arange(count) / rate
    mid, half = 0.5 * (robot.lower + robot.upper), 0.5 * (robot.upper - robot.lower)
    w = np.linspace(0.3, 0.9, robot.n)
    q = mid + 0.3 * half * (np.sin(w * t[:, None]) + 0.5 * np.sin(2.3 * w * t[:, None] + 1.0)) / 1.5
    return t, q


def check_rate(count: int) -> float:
    """Samples/s of ``dcmap check``'s work, end to end in one process: read a Parquet trajectory of
    ``count`` samples (t, q only: the spline), check it with both actuator sets of the puma560
    config, write check/ (figure and recording off)."""
    import polars as pl

    from pipeline.api import check_file

    robot = load_robot("puma560")
    t, q = long_trajectory(robot, count)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "traj.parquet"
        pl.DataFrame({"t": t, **{f"q{i + 1}": q[:, i] for i in range(robot.n)}}).write_parquet(path)
        return _best_rate(
            count, lambda: check_file("puma560", path, out=Path(tmp) / "out", figure=False, recording=False), 2
        )


def pycapacity_rate(robot: Robot, q: np.ndarray) -> tuple[float, float]:
    """pycapacity's acceleration polytope (joint-space box, diagonal G) -> ‖v̇‖_b in the ω̇ = 0
    slice; returns (configurations/s, max relative difference to dcmap)."""
    from pycapacity.robot import acceleration_polytope

    cap = evaluate(robot, q, velocity=False)
    G = np.diag(robot.transmission)
    tb = robot.actuators.peak_torque * np.abs(G)
    model, data = robot.model, robot.model.createData()
    rotor = np.diag(robot.actuators.rotor_inertia * G**2)
    t = time.process_time()
    radius = []
    for qk in q:
        M = pin.crba(model, data, qk)
        M = np.triu(M) + np.triu(M, 1).T + rotor
        g = pin.computeGeneralizedGravity(model, data, qk)
        J = pin.computeFrameJacobian(model, data, qk, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        P = acceleration_polytope(J, M, tb, -tb, t_bias=g)
        H, d = np.asarray(P.H), np.asarray(P.d).ravel()
        radius.append(np.min(d / np.linalg.norm(H[:, :3], axis=1)))
    rate = len(q) / (time.process_time() - t)
    rel = np.max(np.abs(np.array(radius) - cap.acc.x_intercept) / cap.acc.x_intercept)
    return rate, rel


def _best_seconds(run: Callable[[], object], repeats: int = 3) -> float:
    """The smallest CPU time [s] of ``repeats`` calls of ``run()`` (after one warm-up call)."""
    return 1.0 / _best_rate(1, run, repeats)


def retime_vs_toppra(stages: int = 2000) -> tuple[float, float, float]:
    """(dcmap s, toppra s, |T_dcmap/T_toppra − 1|) retiming a curved UR5 path (module docstring)."""
    import dataclasses

    import pinocchio as pin
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as tc

    from pipeline.dce import retime as rt
    from pipeline.dce.dynamics import reflected_rotor_inertia
    from pipeline.dce.trajectory import joint_speed_limit, prepare
    from pipeline.model.actuators import ActuatorSet

    ta.setup_logging("WARNING")
    cfg = load_config("ur5")
    rob, base = cfg.robot, cfg.actuator_sets[0]
    acts = ActuatorSet(base.name, tuple(dataclasses.replace(a, speed_torque="flat") for a in base.actuators))
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 2.0, 41)
    u = t / 2.0
    a, b = rng.uniform(-1, 1, rob.n), rng.uniform(-0.3, 0.3, rob.n)
    q = a * (10 * u**3 - 15 * u**4 + 6 * u**5)[:, None] + b * (np.sin(np.pi * u) ** 2 * np.sin(2 * np.pi * u))[:, None]
    sm = prepare(rob, t, q)
    path = rt.path_stages(sm.t, sm.q, stages)
    result: dict[str, float] = {}

    def ours() -> None:
        coef = rt.coefficients(rob, path, acts)
        result["ours"] = rt.retime_profile(coef, path, acts, x_start=0.0, x_end=0.0)[0].cycle_time

    model = rob.model_for(acts)
    data = model.createData()
    G = rob.transmission
    G_inv_T, R = np.linalg.inv(G).T, reflected_rotor_inertia(G, acts.rotor_inertia)
    vlim = np.minimum(acts.max_speed / np.abs(np.diag(G)), joint_speed_limit(rob))

    class StagePath(ta.interpolator.AbstractGeometricPath):
        def __call__(self, ss: np.ndarray, order: int = 0) -> np.ndarray:
            return (path.q, path.dq, path.ddq)[order][np.searchsorted(path.s, ss)]

        dof = rob.n
        path_interval = np.array([path.s[0], path.s[-1]])

    def theirs() -> None:
        def inv_dyn(qq: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
            return G_inv_T @ (pin.rnea(model, data, qq, qd, qdd) + R @ qdd)

        tau = np.column_stack([-acts.peak_torque, acts.peak_torque])
        cons = [
            tc.JointTorqueConstraint(
                inv_dyn, tau, np.zeros(rob.n), discretization_scheme=tc.DiscretizationType.Collocation
            ),
            tc.JointVelocityConstraint(np.column_stack([-vlim, vlim])),
        ]
        inst = algo.TOPPRA(cons, StagePath(), gridpoints=path.s, solver_wrapper="seidel")
        _, sd, _ = inst.compute_parameterization(0.0, 0.0)
        result["theirs"] = float(np.sum(2 * np.diff(path.s) / (sd[:-1] + sd[1:])))

    mine, other = _best_seconds(ours), _best_seconds(theirs)
    return mine, other, abs(result["ours"] / result["theirs"] - 1)


def select_workspace_times() -> tuple[float, float]:
    """Wall time [s] of ``python -m pipeline select puma560 --workspace -q`` with the heuristic
    (the default method) and with ``--method optimize``, one subprocess each, one after the other."""
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for method, out in (("heuristic", "h"), ("optimize", "o")):
            cmd = [sys.executable, "-m", "pipeline", "select", "puma560", "--workspace", "-q", "--out", f"{tmp}/{out}"]
            if method == "optimize":
                cmd += ["--method", "optimize"]
            t = time.perf_counter()
            proc = subprocess.run(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            times.append(time.perf_counter() - t)
            if proc.returncode != 0:
                raise SystemExit(f"select --method {method} failed: {proc.stderr.decode()[-500:]}")
    return times[0], times[1]


def bench_config(tmp: str, count: int, full: bool, sets: bool = False) -> Path:
    """configs/puma560.toml on a random grid of ``count`` configurations (chunk 25 000), paths made
    absolute. ``full``: with the config's levels and performance points and only the robot's own
    actuator set ("original"; ``[selection]`` and ``[payload_capacity]`` left out); else the
    robot table alone (its default actuators, no levels, no points). ``sets``: with the config's
    two actuator sets too (``make map``'s job on a random grid)."""
    text = (REPO / "configs/puma560.toml").read_text()
    head = text[: text.index("[grid]")]
    body = ""
    if full:
        body = text[text.index("[[actuator_sets]]" if sets else "[[levels]]") : text.index("[run]")]
    head = head.replace('urdf = "urdf/', f'urdf = "{REPO}/configs/urdf/').replace('"../catalogs/', f'"{REPO}/catalogs/')
    cfg = Path(tmp) / "bench.toml"
    cfg.write_text(head + f"[grid]\nkind = 'random'\ncount = {count}\nseed = 0\n\n" + body + "[run]\nchunk = 25000\n")
    return cfg


def timed(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd``; (wall seconds, peak RSS MiB summed over its process tree, sampled at 10 Hz)."""
    import psutil

    t = time.perf_counter()
    proc = psutil.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    peak = 0
    while proc.poll() is None:
        try:
            rss = proc.memory_info().rss + sum(c.memory_info().rss for c in proc.children(recursive=True))
            peak = max(peak, rss)
        except psutil.Error:
            pass
        time.sleep(0.1)
    dt = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[2:4])} failed: {proc.stderr.read().decode()[-500:]}")
    return dt, peak / 2**20


def map_run(
    count: int, extra: list[str], full: bool = False, out: str | None = None, sets: bool = False
) -> tuple[float, float]:
    """End-to-end ``map`` of ``count`` random PUMA configurations (:func:`bench_config`), 2 local
    workers (one per core here); (cfg/s, peak RSS MiB of the tree). ``out``: keep the output there."""
    with tempfile.TemporaryDirectory() as tmp:
        where = out or f"{tmp}/out"
        Path(where).mkdir(parents=True)
        cfg = bench_config(where, count, full, sets)  # beside the output: `stats` reads the run's config
        cmd = [sys.executable, "-m", "pipeline", "map", str(cfg), "--config", str(cfg)]
        dt, peak = timed([*cmd, "--out", where, "--quiet", "--workers", "2", *extra])
    return count / dt, peak


#: the scene of the collision bench line: a table under the UR5's base, a box in front, the floor
BENCH_SCENE = """
[scene]
floor = true
meshes = "convex"
[[scene.objects]]
name = "table"
shape = "box"
size = [1.2, 1.0, 0.05]
position = [0.0, 0.0, -0.03]
[[scene.objects]]
name = "box"
shape = "box"
size = [0.25, 0.3, 0.4]
position = [0.55, 0.1, 0.2]
"""


def collision_map_rates(count: int) -> tuple[float, float]:
    """End-to-end ``map`` of ``count`` random UR5 configurations (2 local workers, full columns),
    collision-checked in :data:`BENCH_SCENE` (``meshes = "convex"``) and the same map of the URDF
    with its ``<collision>`` elements removed (nothing checked), back to back; (cfg/s, cfg/s)."""
    import re

    urdf = load_config("ur5").robot.description.file
    text = (REPO / "configs/ur5.toml").read_text()
    head, body = text[: text.index("[grid]")], text[text.index("[[actuator_sets]]") :]
    grid = f"[grid]\nkind = 'random'\ncount = {count}\nseed = 0\n\n"
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        bare = Path(tmp) / "ur5_bare.urdf"
        bare.write_text(re.sub(r"<collision>.*?</collision>", "", urdf.read_text(), flags=re.S))
        for checked in (True, False):
            cfg = Path(tmp) / f"ur5_{checked}.toml"
            u = urdf if checked else bare
            rob = re.sub(r'urdf = "[^"]*"', f'urdf = "{u}"', head)
            cfg.write_text(rob + grid + body + "\n[run]\nchunk = 25000\n" + (BENCH_SCENE if checked else ""))
            cmd = [sys.executable, "-m", "pipeline", "map", str(cfg), "--config", str(cfg), "--quiet"]
            dt, _ = timed([*cmd, "--out", f"{tmp}/out_{checked}", "--workers", "2"])
            rates.append(count / dt)
    return rates[0], rates[1]


def record_run(out: str, count: int) -> tuple[float, float]:
    """``record --all`` (every configuration on the timeline) of the map in ``out``; (cfg/s, peak RSS MiB)."""
    dt, peak = timed([sys.executable, "-m", "pipeline", "record", "bench", "--out", out, "--all", "--quiet"])
    return count / dt, peak


def stats_run(out: str, count: int) -> tuple[float, float]:
    """``stats`` (the default section and 528 rays) of the map in ``out``; (cfg/s, peak RSS MiB)."""
    dt, peak = timed([sys.executable, "-m", "pipeline", "stats", "bench", "--out", out, "--quiet"])
    return count / dt, peak


def checksum_seconds(out: str) -> float:
    """Wall seconds to check the bytes of every part of the map in ``out`` against the CRC-32
    its manifest records (:func:`pipeline.datasets.storage.checksum_problem`, what resume and
    ``verify`` do). Writing computes the same CRC on the same bytes, so the checksums cost about
    twice this per map (write, then one resume or verify)."""
    from pipeline.datasets.storage import checksum_problem

    sums = _manifest(Path(out)).checksums or {}
    t = time.perf_counter()
    bad = [n for n, rec in sums.items() if checksum_problem(Path(out) / n, rec) is not None]
    dt = time.perf_counter() - t
    if bad:
        raise SystemExit(f"checksum mismatch in {bad[:3]}")
    return dt


def loopback_cluster_rate(count: int, extra: list[str]) -> float:
    """``map`` of ``count`` configurations on a ``dask scheduler`` + 2 single-threaded ``dask
    worker`` processes on 127.0.0.1, started here (cfg/s, wall time of the map command)."""
    import json

    dask = str(Path(sys.executable).parent / "dask")
    with tempfile.TemporaryDirectory() as tmp:
        sched = Path(tmp) / "scheduler.json"
        procs = [
            subprocess.Popen(
                [
                    dask,
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(sched),
                ],
                cwd=tmp,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        ]
        try:
            while not sched.exists():
                time.sleep(0.1)
            address = json.loads(sched.read_text())["address"]
            procs.append(
                subprocess.Popen(
                    [dask, "worker", address, "--nworkers", "2", "--nthreads", "1", "--no-dashboard"],
                    cwd=tmp,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
            from dask.distributed import Client

            with Client(address, timeout=30) as c:
                c.wait_for_workers(2, timeout=120)
            return map_run(count, [*extra, "--scheduler", address])[0]
        finally:
            for proc in procs:
                proc.terminate()
                proc.wait()


def task_bench_config(tmp: str, robot: str, box: str, orientations: int = 24, seeds: int = 32) -> Path:
    """configs/<robot>.toml with absolute paths and a task grid ``box`` (TOML inline table), K
    orientations ("any"), ``seeds`` IK seeds; the config's first actuator set, levels and points."""
    text = (REPO / "configs" / f"{robot}.toml").read_text()
    head = text[: text.index("[grid]")]
    rest = text[text.index("[[actuator_sets]]") :]
    rest = rest[: rest.index("[run]")] if "[run]" in rest else rest
    rest = rest.split("[selection]")[0].split('[[actuator_sets]]\nname = "redesign')[0]
    head = head.replace('urdf = "urdf/', f'urdf = "{REPO}/configs/urdf/').replace('"../catalogs/', f'"{REPO}/catalogs/')
    grid = f'[grid]\nkind = "task"\nbox = {box}\norientations = "any"\norientation_count = {orientations}\n'
    cfg = Path(tmp) / f"{robot}_task_bench.toml"
    cfg.write_text(head + grid + f"seeds = {seeds}\n\n" + rest + "\n[run]\nchunk = 2400\n")
    return cfg


def _manifest(out: Path) -> Manifest:
    """The manifest of the map the bench just wrote in ``out``."""
    man = Manifest.load(out)
    if man is None:
        raise SystemExit(f"{out}: no manifest.json")
    return man


@dataclass(frozen=True)
class TaskRun:
    """What a bench task-space map measured: wall s, peak RSS [MiB], its voxels and target poses
    (manifest ``grid``) and its ``taskspace_this_run`` timings and counts."""

    seconds: float
    peak: float
    voxels: int
    poses: int
    this_run: dict[str, float]


def taskspace_run(robot: str, box: str, seeds: int = 32, orientations: int = 24) -> TaskRun:
    """End-to-end task-space ``map`` (2 local workers, K ``orientations``), measured."""
    with tempfile.TemporaryDirectory() as tmp:
        cfg = task_bench_config(tmp, robot, box, orientations=orientations, seeds=seeds)
        cmd = [sys.executable, "-m", "pipeline", "map", robot, "--config", str(cfg), "--out", f"{tmp}/out"]
        dt, peak = timed([*cmd, "--quiet", "--workers", "2"])
        man = _manifest(Path(f"{tmp}/out"))
    grid = man.grid
    if grid is None or grid.voxels is None or grid.size is None or man.taskspace_this_run is None:
        raise SystemExit(f"{robot}: the task-space map's manifest has no grid voxels, size or taskspace_this_run")
    return TaskRun(dt, peak, grid.voxels, grid.size, man.taskspace_this_run)


def taskspace_bench(
    main_step: float = 1.6 / 24, small_step: float = 1.6 / 9, ur5_step: float = 0.075, rss_step: float = 1.6 / 49
) -> None:
    """The ``taskspace_*`` lines of the module docstring. Defaults: the PUMA boxes of 25·25·16 = 10⁴
    and 10³ voxels (and 50·50·40 = 10⁵ for the RSS pair), the UR5's at 0.15 and 0.075 m; larger
    steps for a quick check."""
    for step, z, tag in ((small_step, 0.8, "small"), (main_step, 0.5, "main")):
        box = f"{{ x = [-0.8, 0.8], y = [-0.8, 0.8], z = [-{z}, {z}], step = {step:.15g} }}"
        r = taskspace_run("puma560", box)
        nv, t = r.voxels, r.this_run
        name = f"taskspace_map_{nv}"
        line(name, r.poses / r.seconds, f"target poses/s end to end (PUMA 560, {nv} voxels x 24, 2 workers)")
        line(f"{name}_peak_rss", r.peak, "MiB")
        if tag == "main":
            line(f"{name}_ik_vs_dce", t["ik_seconds"] / max(t["dce_seconds"], 1e-9), "ratio (target <= 4)")
            line(f"{name}_reached", 100 * t["reached_targets"] / t["targets"], "% of target poses")
    taskspace_rss_pair(main_step, rss_step)
    runs = []
    for st in (ur5_step * 2, ur5_step):  # two sizes: the fixed start-up cost is fitted, not scaled
        box = f"{{ x = [-0.95, 0.95], y = [-0.95, 0.95], z = [-0.85, 1.05], step = {st:.6g} }}"
        runs.append(taskspace_run("ur5", box))
    (v1, t1), (v2, t2) = ((r.voxels, r.seconds) for r in runs)
    t = runs[-1].this_run
    line("taskspace_ur5_ik_vs_dce", t["ik_seconds"] / max(t["dce_seconds"], 1e-9), f"ratio ({v2} voxels; target <= 4)")
    line(
        "taskspace_ur5_collisions_vs_dce",
        t["collision_seconds"] / max(t["dce_seconds"], 1e-9),
        "ratio (the check of every IK branch against the arm's own body, issue 35)",
    )
    line("taskspace_ur5_poses_per_s", runs[-1].poses / t2, f"target poses/s end to end ({v2} voxels x 24)")
    slope = (t2 - t1) / (v2 - v1) if v2 != v1 else t2 / v2
    fine = (round(1.9 / 0.025) + 1) ** 3
    hours = (t1 + slope * (fine - v1)) / 3600
    line(
        "taskspace_ur5_2p5cm_hours",
        hours,
        f"h EXTRAPOLATED linearly to {fine} voxels from measured maps of {v1} and {v2} voxels ({t1:.1f} s, {t2:.1f} s)",
    )


def taskspace_rss_pair(step_10k: float, step_100k: float, orientations: int = 4) -> None:
    """The ``taskspace_rss_k4_*`` lines: peak RSS of PUMA 560 maps of 10⁴ and 10⁵ voxels with K =
    ``orientations`` (module docstring), and their ratio."""
    peaks = []
    for step, z in ((step_10k, 0.5), (step_100k, 39 * step_100k / 2)):
        box = f"{{ x = [-0.8, 0.8], y = [-0.8, 0.8], z = [-{z:.15g}, {z:.15g}], step = {step:.15g} }}"
        r = taskspace_run("puma560", box, orientations=orientations)
        peaks.append(r.peak)
        line(
            f"taskspace_rss_k{orientations}_{r.voxels}_peak_rss",
            r.peak,
            f"MiB (PUMA 560, {r.voxels} voxels x K = {orientations}, {r.seconds:.0f} s)",
        )
    line(
        f"taskspace_rss_k{orientations}_flatness", peaks[1] / peaks[0], "ratio of peak RSS, 10x the voxels (target ~1)"
    )


def select_lines() -> None:
    heur, opt = select_workspace_times()
    line("select_workspace_heuristic", heur, "s")
    line("select_workspace_optimize", opt, "s")
    line("select_workspace_optimize_vs_heuristic", opt / heur, "ratio")


def place_ur5_bench(poses: int = 50, seed: int = 2) -> dict:
    """The ``place_ur5_50`` lines (module docstring): the stats of the search, and its wall seconds."""
    import polars as pl

    from pipeline.api import place

    cfg = load_config("ur5")
    rob = cfg.robot
    rng = np.random.default_rng(seed)
    q = rng.uniform(-np.pi, np.pi, size=(4 * poses, rob.n))
    q[:, 0] = rng.uniform(-0.6, 0.6, size=len(q))  # a work cell in front of the arm
    q[:, 1] = rng.uniform(-2.4, -0.6, size=len(q))  # shoulder above the horizontal, elbow bent
    q[:, 2] = rng.uniform(0.5, 2.2, size=len(q))
    q = q[np.abs(np.sin(q[:, 4])) > 0.3][:poses]
    data = rob.model.createData()
    rows = []
    for qk in q:
        pin.framesForwardKinematics(rob.model, data, qk)
        f = data.oMf[rob.frame_id]
        rows.append([*f.translation, *pin.Quaternion(f.rotation).coeffs()])
    a = np.array(rows)
    with tempfile.TemporaryDirectory() as tmp:
        task = Path(tmp) / "task.csv"
        cols = {k: a[:, i] for i, k in enumerate(("x", "y", "z", "qx", "qy", "qz", "qw"))}
        pl.DataFrame({**cols, "acc_lin": np.ones(len(a)), "payload": np.ones(len(a))}).write_csv(task)
        toml = Path(tmp) / "ur5_place.toml"
        toml.write_text((REPO / "configs" / "ur5.toml").read_text() + "\n[place]\nx = [-0.5, 0.5]\ny = [-0.5, 0.5]\n"
                        'step = 0.05\nz = 0.0\nyaw = [0, 345]\nyaw_step = 15\nunit = "deg"\n')  # fmt: skip
        t0 = time.perf_counter()
        res = place(toml, task, out=Path(tmp) / "out", figure=False)
        wall = time.perf_counter() - t0
    return {**res.placement.stats, "wall": wall}


def place_lines() -> None:
    st = place_ur5_bench()
    line("place_ur5_50", st["wall"], f"s end to end (50 poses x {st['candidates']} candidate bases, verified top 10)")
    line("place_ur5_50_ik", st["ik_seconds"], f"s (IK of {st['pairs']} pairs, {st['branches']} branches)")
    dce = f"s (DCE of {st['dce_configs']} configurations, {st['verified']} verified)"
    line("place_ur5_50_dce", st["dce_seconds"], dce)


def collision_lines() -> None:
    """The collision-checked UR5 map's rate and its ratio to the same map unchecked (:func:`collision_map_rates`)."""
    checked, unchecked = collision_map_rates(100_000)
    line("map_ur5_collisions_convex_100000", checked, "cfg/s end to end (table, box, floor; meshes as convex hulls)")
    line(
        "map_ur5_collisions_vs_unchecked",
        checked / unchecked,
        "ratio to the same map without collision geometry (target >= 0.3)",
    )


def main() -> None:
    os.environ.setdefault("PYTHONHASHSEED", "0")
    robot = load_robot("puma560")
    N = 100_000
    q = _q(robot, N)
    print(f"# dcmap bench: PUMA 560, {os.cpu_count()} cores; per-core figures are one process", flush=True)
    tune_malloc()
    cfg = load_config("puma560")
    fl = floor(robot, q[:40000])
    line("floor_pinocchio_calls", fl, "cfg/s/core")
    st = dce_rate(robot, q[:40000], velocity=False)
    line("static_dce", st, "cfg/s/core")
    panda = load_robot("panda")
    sp = dce_rate(panda, _q(panda, N // 2), velocity=False)
    line("static_dce_panda", sp, "cfg/s/core")
    line("static_dce_panda_vs_puma", sp / st, "ratio")
    wc = dce_rate(robot, q[:20000], velocity=True)
    line("dce_with_C", wc, "cfg/s/core")
    lp = dce_rate(robot, q[:20000], velocity=True, levels=cfg.levels, points=cfg.points)
    line("dce_levels_points", lp, "cfg/s/core")
    line("static_dce_ratio", st / fl, "x")
    line("dce_with_C_ratio", wc / fl, "x")
    line("dce_levels_points_ratio", lp / fl, "x")
    pc = payload_rate(q[:20000])
    line("payload_capacity", pc, "cfg/s/core")
    line("payload_capacity_vs_dce_with_C", pc / wc, "ratio")
    ck = check_rate(100_000)
    line("check_100000", ck, "samples/s/core end to end (2 actuator sets, spline, check/ written)")
    line("check_100000_vs_dce_with_C", ck / wc, "ratio")
    try:
        pr, rel = pycapacity_rate(robot, q[:300])
        line("pycapacity_acc_polytope", pr, "cfg/s/core")
        line("pycapacity_max_rel_diff_acc_lin_max", rel, "-")
        line("static_dce_vs_pycapacity", st / pr, "ratio")
    except ImportError:
        print("pycapacity: not installed (pip install -e '.[bench]')")
    try:
        mine, other, rel = retime_vs_toppra()
        line("retime_ur5_2000", mine, "s (2 000 stages: torque coefficients + TOPP-RA passes)")
        line("toppra_ur5_2000", other, "s (the same problem through toppra: RNEA per stage, seidel)")
        line("retime_vs_toppra_ur5_2000", mine / other, "ratio (target <= 1)")
        line("retime_vs_toppra_cycle_time_rel_diff", rel, "-")
    except ImportError:
        print("toppra: not installed (pip install -e '.[bench]')")
    select_lines()
    place_lines()
    if "--no-map" in sys.argv:
        return
    collision_lines()
    for count in (100_000, 1_000_000):
        rate, peak = map_run(count, ["--no-velocity", "--columns", "summary"])
        line(f"map_static_summary_{count}", rate, "cfg/s end to end")
        line(f"map_static_summary_{count}_peak_rss", peak, "MiB")
    rate = loopback_cluster_rate(1_000_000, ["--no-velocity", "--columns", "summary"])
    line("map_cluster_loopback_1000000", rate, "cfg/s end to end (dask scheduler + 2 worker processes, tcp://)")
    full = "cfg/s end to end (velocity terms, the config's levels and points, full columns, 1 actuator set)"
    with tempfile.TemporaryDirectory() as keep:
        rates = {}
        for count in (100_000, 1_000_000):
            rate, peak = map_run(count, [], full=True, out=f"{keep}/full_{count}")
            rates[count] = rate
            line(f"map_full_{count}", rate, full)
            line(f"map_full_{count}_peak_rss", peak, "MiB")
            line(f"map_full_{count}_ratio", rate / fl, "x")
        crc = checksum_seconds(f"{keep}/full_1000000")
        line("part_checksums_1000000", crc, "s to check every part's CRC-32 of map_full_1000000 (resume, verify)")
        line("part_checksums_vs_map_full_1000000", 2 * crc / (1_000_000 / rates[1_000_000]), "ratio (write + check)")
        rate, peak = record_run(f"{keep}/full_100000", 100_000)
        line("record_100000", rate, "cfg/s end to end (--all: every configuration of map_full_100000)")
        line("record_100000_peak_rss", peak, "MiB")
        line("record_100000_vs_map_full_100000", rate / rates[100_000], "ratio")
        rate, peak = map_run(100_000, [], full=True, sets=True)
        line("map_full_2sets_100000", rate, "cfg/s end to end (as map_full, both actuator sets of the config)")
        line("map_full_2sets_100000_peak_rss", peak, "MiB")
        rate, peak = stats_run(f"{keep}/full_1000000", 1_000_000)
        line("stats_1000000", rate, "cfg/s (default section, 528 rays, of map_full_1000000)")
        line("stats_1000000_peak_rss", peak, "MiB")
        line("stats_1000000_ratio", rate / fl, "x")
    taskspace_bench()


if __name__ == "__main__":
    main()

"""``make bench``: throughput and memory figures, one ``name: value unit`` line each.

Not a test: it prints what it measures, so runs can be compared. Figures (PUMA 560, random
configurations within the joint limits, this machine):

- ``floor``: the Pinocchio calls alone (crba, gravity, frame Jacobian), one process;
- ``static``: the static DCE (𝔸, 𝔽, 𝔾, 𝕋, DCC, limiting actuators, α), one process;
- ``static_dce_panda``: the same for the Franka Panda (7 joints, 6 task rows: 2·C(7, 5) = 42
  facet rows, pipeline.dce.facets), in the same run, and its ratio to the PUMA figure;
- ``with_C``: the same plus ℂ (Christoffel symbols, J̇, H_j, eigenvalues), one process;
- ``pycapacity``: pycapacity's acceleration polytope for the same ‖v̇‖_b (checked equal);
- ``map``: end-to-end ``python -m pipeline map`` (Dask, Parquet writing) and its peak memory
  (RSS summed over the process tree), at 10⁵ and 10⁶ configurations.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from pipeline.dce.capability import evaluate
from pipeline.jobs.mapping import EVAL_BLOCK
from pipeline.model import load_robot

REPO = Path(__file__).resolve().parents[1]


def line(name: str, value: float, unit: str) -> None:
    print(f"{name}: {value:,.6g} {unit}", flush=True)


def _q(robot, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return robot.lower + (robot.upper - robot.lower) * rng.random((n, robot.n))


def floor(robot, q) -> float:
    model, data, fid = robot.model, robot.model.createData(), robot.frame_id
    t = time.perf_counter()
    for qk in q:
        pin.crba(model, data, qk)
        pin.computeGeneralizedGravity(model, data, qk)
        pin.computeFrameJacobian(model, data, qk, fid, pin.LOCAL_WORLD_ALIGNED)
    return len(q) / (time.perf_counter() - t)


def dce_rate(robot, q, velocity: bool, chunk: int = EVAL_BLOCK) -> float:
    """Configurations/s of :func:`evaluate` in the blocks a map task uses."""
    t = time.perf_counter()
    for s in range(0, len(q), chunk):
        evaluate(robot, q[s : s + chunk], velocity=velocity)
    return len(q) / (time.perf_counter() - t)


def pycapacity_rate(robot, q) -> tuple[float, float]:
    """pycapacity's acceleration polytope (joint-space box, diagonal G) -> ‖v̇‖_b in the ω̇ = 0
    slice; returns (configurations/s, max relative difference to dcmap)."""
    from pycapacity.robot import acceleration_polytope

    cap = evaluate(robot, q, velocity=False)
    G = np.diag(robot.transmission)
    tb = robot.actuators.peak_torque * np.abs(G)
    model, data = robot.model, robot.model.createData()
    rotor = np.diag(robot.actuators.rotor_inertia * G**2)
    t = time.perf_counter()
    radius = []
    for qk in q:
        M = pin.crba(model, data, qk)
        M = np.triu(M) + np.triu(M, 1).T + rotor
        g = pin.computeGeneralizedGravity(model, data, qk)
        J = pin.computeFrameJacobian(model, data, qk, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        P = acceleration_polytope(J, M, tb, -tb, t_bias=g)
        H, d = np.asarray(P.H), np.asarray(P.d).ravel()
        radius.append(np.min(d / np.linalg.norm(H[:, :3], axis=1)))
    rate = len(q) / (time.perf_counter() - t)
    rel = np.max(np.abs(np.array(radius) - cap.acc.x_intercept) / cap.acc.x_intercept)
    return rate, rel


def map_run(count: int, extra: list[str]) -> tuple[float, float]:
    """End-to-end map of ``count`` random PUMA configurations; (cfg/s, peak RSS MiB of the tree)."""
    import psutil

    robot_table = (REPO / "configs/puma560.toml").read_text().split("[grid]")[0]
    robot_table = robot_table.replace('urdf = "urdf/', f'urdf = "{REPO}/configs/urdf/').replace('"../catalogs/', f'"{REPO}/catalogs/')
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "bench.toml"
        cfg.write_text(robot_table + f"\n[grid]\nkind = 'random'\ncount = {count}\nseed = 0\n\n[run]\nchunk = 25000\n")
        cmd = [sys.executable, "-m", "pipeline", "map", str(cfg), "--config", str(cfg), "--out", f"{tmp}/out", "--quiet", *extra]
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
            raise SystemExit(f"map failed: {proc.stderr.read().decode()[-500:]}")
    return count / dt, peak / 2**20


def main() -> None:
    os.environ.setdefault("PYTHONHASHSEED", "0")
    robot = load_robot("puma560")
    N = 100_000
    q = _q(robot, N)
    print(f"# dcmap bench: PUMA 560, {os.cpu_count()} cores; per-core figures are one process", flush=True)
    fl = floor(robot, q)
    line("floor_pinocchio_calls", fl, "cfg/s/core")
    st = dce_rate(robot, q, velocity=False)
    line("static_dce", st, "cfg/s/core")
    line("static_dce_vs_floor", st / fl, "ratio")
    panda = load_robot("panda")
    sp = dce_rate(panda, _q(panda, N // 2), velocity=False)
    line("static_dce_panda", sp, "cfg/s/core")
    line("static_dce_panda_vs_puma", sp / st, "ratio")
    wc = dce_rate(robot, q[:20000], velocity=True)
    line("dce_with_C", wc, "cfg/s/core")
    try:
        pr, rel = pycapacity_rate(robot, q[:300])
        line("pycapacity_acc_polytope", pr, "cfg/s/core")
        line("pycapacity_max_rel_diff_acc_lin_max", rel, "-")
        line("static_dce_vs_pycapacity", st / pr, "ratio")
    except ImportError:
        print("pycapacity: not installed (pip install -e '.[bench]')")
    for count in (100_000, 1_000_000):
        rate, peak = map_run(count, ["--no-velocity", "--columns", "summary"])
        line(f"map_static_summary_{count}", rate, "cfg/s end to end")
        line(f"map_static_summary_{count}_peak_rss", peak, "MiB")
    rate, peak = map_run(100_000, [])
    line("map_full_100000", rate, "cfg/s end to end (velocity terms, list columns)")
    line("map_full_100000_peak_rss", peak, "MiB")


if __name__ == "__main__":
    main()

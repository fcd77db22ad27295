"""The reported side numbers of retime against independent computations: the maximum velocity
curve (scipy's linprog), the uniform-scaling time (the input run that much faster is on its limit),
the active constraint (the usage of its joint), the cycle RMS torque (check of the result)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import pipeline as dc
from pipeline.dce import retime as rt
from tests.dce.retime_paths import curved, flat
from tests.tolerance import assert_close


@pytest.fixture(scope="module")
def ur5():
    cfg = dc.load_config("ur5")
    t, q = curved(cfg.robot, seed=6)
    return cfg, t, q


def test_max_velocity_curve_is_the_stage_lp(ur5):
    """sd_max² = max x s.t. the stage's rows p u + r x ≤ w, 0 ≤ x ≤ x_max (u free): linprog."""
    cfg, t, q = ur5
    acts = flat(cfg.actuator_sets[0])
    path = rt.path_stages(t, q, 60)
    coef = rt.coefficients(cfg.robot, path, acts)
    rows = rt.constraint_rows(coef, path, acts)
    mvc = rt.max_velocity_curve(rows)
    for i in (0, 7, 30, 52, 59):
        res = linprog([0, -1], A_ub=np.column_stack([rows.p[i], rows.r[i]]), b_ub=rows.w[i],
                      bounds=[(None, None), (0, rows.x_max[i])], method="highs")  # fmt: skip
        assert res.status == 0
        assert_close(mvc[i], -res.fun, rtol=1e-9)


def test_uniform_time_is_the_input_run_faster_to_its_limit(ur5):
    """The input run uniform_time_scale times faster (t/s, q̇ s, q̈ s²) is just feasible; 0.1 %
    faster is not."""
    cfg, t, q = ur5
    acts = cfg.actuator_sets[0]
    r = dc.retime(cfg, t, q, stages=200)
    s = r.uniform_scale
    assert_close(r.uniform_cycle_time, (t[-1] - t[0]) / s, rtol=1e-12)
    base = dc.check_trajectory(cfg.robot, t, q, actuators=acts, start_velocity=np.zeros(6), end_velocity=np.zeros(6))
    qd, qdd = base.samples.qd, base.samples.qdd

    def feasible(k: float) -> bool:
        return dc.check_trajectory(cfg.robot, t / k, q, qd * k, qdd * k * k, actuators=acts).feasible

    assert feasible(s * (1 - 1e-9))
    assert not feasible(s * 1.001)


def test_active_constraint_is_on_its_limit(ur5):
    """Torque-active stages have usage 1 at their joint; speed-active ones run that rotor at θ̇_max."""
    cfg, t, q = ur5
    acts = flat(cfg.actuator_sets[0])
    r = dc.retime(cfg, t, q, actuators=acts, stages=200)
    torque, speed = np.flatnonzero(r.active_kind == 0), np.flatnonzero(r.active_kind == 1)
    assert len(torque) > 20 and len(speed) > 20
    assert np.all(r.usage[torque, r.active_joint[torque]] >= 1 - 1e-6)
    rotor = np.abs(r.qd @ cfg.robot.transmission.T)
    j = r.active_joint[speed]
    assert np.all(rotor[speed, j] >= acts.max_speed[j] * (1 - 1e-6))
    assert np.all(rotor <= acts.max_speed * (1 + 1e-12))
    assert np.all(r.active_joint[r.active_kind == -1] == -1)


def test_cycle_rms_torque_is_that_of_check_on_the_result(ur5):
    cfg, t, q = ur5
    r = dc.retime(cfg, t, q, stages=200)
    ck = dc.check_trajectory(cfg.robot, r.t, r.path.q, r.qd, r.qdd, actuators=cfg.actuator_sets[0])
    assert_close(np.asarray(r.summary()["rms_torque"]), ck.sets[0].rms, rtol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("model", ["linear", "flat"])
def test_planar3_paths_are_feasible_and_tight(seed, model):
    """Other paths, sample counts and stage counts: check of the result is feasible and on its limit."""
    cfg = dc.load_config("planar3")
    acts = cfg.actuator_sets[0] if model == "linear" else flat(cfg.actuator_sets[0])
    t, q = curved(cfg.robot, seed=seed, N=15 + 5 * seed)
    r = dc.retime(cfg, t, q, actuators=acts, stages=150 + 37 * seed)
    ck = dc.check_trajectory(cfg.robot, r.t, r.path.q, r.qd, r.qdd, actuators=acts)
    s = ck.summary()["sets"][0]
    assert ck.feasible and 0.99 <= s["worst"]["usage"] <= 1 + 1e-6 and 1 <= s["time_scale_max"] <= 1.01


def test_payload_is_carried_as_check_carries_it():
    """With a payload, check (given the same payload) finds the result feasible and on its limit;
    without the payload in check, the same motion has margin left."""
    cfg = dc.load_config("puma560")
    acts = cfg.actuator_sets[0]
    t, q = curved(cfg.robot, seed=1)
    r = dc.retime(cfg, t, q, stages=200, payload=5.0)
    loaded = dc.check_trajectory(cfg.robot, r.t, r.path.q, r.qd, r.qdd, actuators=acts, payload=5.0)
    s = loaded.summary()["sets"][0]
    assert loaded.feasible and 0.99 <= s["worst"]["usage"] <= 1 + 1e-6 and 1 <= s["time_scale_max"] <= 1.01
    empty = dc.check_trajectory(cfg.robot, r.t, r.path.q, r.qd, r.qdd, actuators=acts)
    assert empty.summary()["sets"][0]["time_scale_max"] > 1.01
    assert r.cycle_time > dc.retime(cfg, t, q, stages=200).cycle_time

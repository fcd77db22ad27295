"""Retime against toppra (an independent TOPP-RA implementation, ``dev`` dependency) on three arms.

The same problem: flat speed–torque actuators; the same gridpoints (dcmap's stages); the same
path (toppra evaluates dcmap's q, q′, q″ at those gridpoints: the same interpolation);
collocation; ``fs_coef = 0``; ``JointTorqueConstraint`` fed motor torques computed from
Pinocchio's RNEA here (G⁻ᵀ (RNEA + Gᵀ J_m G q̈)), ``JointVelocityConstraint`` the rotor and joint
speed limits (the transmissions of these arms are diagonal); T from toppra's ``sd_vec`` with the
constant-s̈ stage time 2Δ/(ṡ_i + ṡ_{i+1}).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import pipeline as dc
from pipeline.dce import dynamics as dyn
from pipeline.dce import retime as rt
from pipeline.dce.trajectory import joint_speed_limit
from pipeline.model.actuators import ActuatorSet
from tests.dce.retime_paths import curved, flat

ta = pytest.importorskip("toppra")
import toppra.algorithm as algo  # noqa: E402
import toppra.constraint as tc  # noqa: E402


class StagePath(ta.interpolator.AbstractGeometricPath):
    """dcmap's path at its stages, as toppra reads a path (only at the gridpoints)."""

    def __init__(self, path: rt.Path) -> None:
        self.p = path

    def __call__(self, ss, order: int = 0):
        i = np.searchsorted(self.p.s, ss)
        assert np.allclose(self.p.s[i], ss, rtol=0, atol=1e-12)
        return (self.p.q, self.p.dq, self.p.ddq)[order][i]

    @property
    def dof(self) -> int:
        return self.p.q.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.p.s[0], self.p.s[-1]])


def toppra_cycle_time(robot, acts: ActuatorSet, path: rt.Path) -> float:
    model = robot.model_for(acts)
    data = model.createData()
    G = robot.transmission
    assert np.allclose(G, np.diag(np.diag(G)))
    G_inv_T = np.linalg.inv(G).T
    R = dyn.reflected_rotor_inertia(G, acts.rotor_inertia)

    def inv_dyn(q, qd, qdd):
        return G_inv_T @ (pin.rnea(model, data, q, qd, qdd) + R @ qdd)

    vlim = np.minimum(acts.max_speed / np.abs(np.diag(G)), joint_speed_limit(robot))
    cons = [
        tc.JointTorqueConstraint(inv_dyn, np.column_stack([-acts.peak_torque, acts.peak_torque]), np.zeros(robot.n),
                                 discretization_scheme=tc.DiscretizationType.Collocation),
        tc.JointVelocityConstraint(np.column_stack([-vlim, vlim])),
    ]  # fmt: skip
    inst = algo.TOPPRA(cons, StagePath(path), gridpoints=path.s, solver_wrapper="seidel")
    _, sd, _ = inst.compute_parameterization(0.0, 0.0)
    return float(np.sum(2 * np.diff(path.s) / (sd[:-1] + sd[1:])))


@pytest.mark.parametrize("name", ["puma560", "ur5", "panda"])
def test_cycle_time_agrees_with_toppra(name):
    cfg = dc.load_config(name)
    rob = cfg.robot
    acts = flat(cfg.actuator_sets[0])
    t, q = curved(rob, seed=2)
    r = dc.retime(cfg, t, q, actuators=acts, stages=300)
    T = toppra_cycle_time(rob, acts, r.path)
    assert abs(r.cycle_time / T - 1) <= 1e-5, (r.cycle_time, T)
    assert r.iterations == 0

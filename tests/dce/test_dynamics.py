"""The dynamics layer against physics identities and finite differences (independent of the
formulas in pipeline.dce.dynamics)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import pipeline.dce.dynamics as dynamics
from pipeline.dce.matrices import dce_matrices
from pipeline.dce.velocity import coriolis_forms
from tests.helpers import random_q


def _full_model_energy(robot, q):
    data = robot.model.createData()
    return pin.computePotentialEnergy(robot.model, data, q)


def test_mass_matrix_symmetric_positive_definite(robot):
    d = dynamics.compute(robot, random_q(robot, 50))
    A = d.mass_matrix
    assert np.allclose(A, np.swapaxes(A, 1, 2), atol=1e-12)
    assert np.linalg.eigvalsh(A).min() > 0


def test_gravity_is_gradient_of_potential_energy(robot):
    q = random_q(robot, 5, seed=1)
    d = dynamics.compute(robot, q)
    h = 1e-6
    for k in range(len(q)):
        grad = np.array(
            [
                (_full_model_energy(robot, q[k] + h * e) - _full_model_energy(robot, q[k] - h * e)) / (2 * h)
                for e in np.eye(robot.n)
            ]
        )
        assert np.allclose(d.gravity[k], grad, atol=1e-6 * max(1.0, np.abs(grad).max()))


def test_jacobian_is_derivative_of_operational_pose(robot):
    q = random_q(robot, 5, seed=2)
    d = dynamics.compute(robot, q)
    model, data = robot.model, robot.model.createData()
    h = 1e-6

    def pose(qq):
        pin.framesForwardKinematics(model, data, qq)
        M = data.oMf[robot.frame_id]
        return M.translation.copy(), M.rotation.copy()

    for k in range(len(q)):
        cols = []
        for e in np.eye(robot.n):
            p1, R1 = pose(q[k] + h * e)
            p0, R0 = pose(q[k] - h * e)
            lin = (p1 - p0) / (2 * h)
            ang = pin.log3(R1 @ R0.T) / (2 * h)  # world-frame rotation vector rate
            cols.append(np.concatenate([lin, ang]))
        J_fd = np.array(cols).T[list(robot.task_rows)]
        assert np.allclose(d.jacobian[k], J_fd, atol=1e-6)
        assert np.allclose(d.op_point[k], pose(q[k])[0])


def test_mdot_minus_2c_is_skew_symmetric(robot):
    q = random_q(robot, 4, seed=3)
    rng = np.random.default_rng(3)
    d = dynamics.compute(robot, q, velocity=True)
    h = 1e-6
    for k in range(len(q)):
        qd = rng.normal(size=robot.n)
        Ap = dynamics.compute(robot, (q[k] + h * qd)[None]).mass_matrix[0]
        Am = dynamics.compute(robot, (q[k] - h * qd)[None]).mass_matrix[0]
        Mdot = (Ap - Am) / (2 * h)
        C = np.einsum("kij,i->kj", d.christoffel[k], qd)
        S = Mdot - 2 * C
        assert np.allclose(S, -S.T, atol=1e-6 * max(1.0, np.abs(Mdot).max()))


def test_christoffel_reproduces_rnea_coriolis(robot):
    q = random_q(robot, 4, seed=4)
    rng = np.random.default_rng(4)
    d = dynamics.compute(robot, q, velocity=True)
    data = robot.model.createData()
    for k in range(len(q)):
        qd = rng.normal(size=robot.n)
        b = pin.rnea(robot.model, data, q[k], qd, np.zeros(robot.n)) - d.gravity[k]
        assert np.allclose(np.einsum("kij,i,j->k", d.christoffel[k], qd, qd), b, atol=1e-9 * max(1, np.abs(b).max()))


def test_jacobian_derivative_matches_finite_differences(robot):
    q = random_q(robot, 3, seed=5)
    d = dynamics.compute(robot, q, velocity=True)
    h = 1e-6
    for k in range(len(q)):
        for i, e in enumerate(np.eye(robot.n)):
            Jp = dynamics.compute(robot, (q[k] + h * e)[None]).jacobian[0]
            Jm = dynamics.compute(robot, (q[k] - h * e)[None]).jacobian[0]
            assert np.allclose(d.jacobian_derivative[k, :, :, i], (Jp - Jm) / (2 * h), atol=1e-6)


def test_coriolis_forms_match_direct_pinocchio_evaluation(robot):
    """h_j(ϑ) = ϑᵀ H_j ϑ equals G⁻ᵀ(τ − g) with τ from RNEA at q̈ = −J⁻¹ J̇q̇ (ϑ̇ = 0), where J̇q̇ is
    Pinocchio's classical frame acceleration: no Christoffel symbols, no Jacobian derivative."""
    q = random_q(robot, 6, seed=6)
    rng = np.random.default_rng(6)
    d = dynamics.compute(robot, q, velocity=True)
    dce = dce_matrices(
        d.mass_matrix, d.gravity, d.jacobian, robot.transmission, robot.actuators.peak_torque, robot.n_linear
    )
    H = coriolis_forms(d.christoffel, d.jacobian_derivative, d.mass_matrix, dce.J_inv, robot.transmission)
    model, data = robot.model, robot.model.createData()
    rotor = dynamics.reflected_rotor_inertia(robot.transmission, robot.actuators.rotor_inertia)
    for k in range(len(q)):
        if dce.singular[k]:
            continue
        theta = rng.normal(size=robot.n)
        qd = np.linalg.solve(d.jacobian[k], theta)
        pin.forwardKinematics(model, data, q[k], qd, np.zeros(robot.n))
        pin.updateFramePlacements(model, data)
        acc = pin.getFrameClassicalAcceleration(model, data, robot.frame_id, pin.LOCAL_WORLD_ALIGNED).vector
        qdd = np.linalg.solve(d.jacobian[k], -acc[list(robot.task_rows)])
        tau = pin.rnea(model, data, q[k], qd, qdd) + rotor @ qdd - d.gravity[k]
        h_direct = np.linalg.solve(robot.transmission.T, tau)
        h_forms = np.einsum("i,jil,l->j", theta, H[k], theta)
        assert np.allclose(h_forms, h_direct, rtol=1e-9, atol=1e-9 * np.abs(h_direct).max())


def test_reflected_rotor_inertia_on_diagonal(puma):
    q = random_q(puma, 3, seed=7)
    with_rotors = dynamics.compute(puma, q).mass_matrix
    bare = puma.actuators.with_peak_torque(puma.actuators.peak_torque)
    from dataclasses import replace

    from pipeline.model.actuators import ActuatorSet

    no_rotor = ActuatorSet("bare", tuple(replace(a, rotor_inertia=0.0) for a in bare.actuators))
    without = dynamics.compute(puma, q, no_rotor).mass_matrix
    gear = np.diag(puma.transmission)
    expected = np.diag(puma.actuators.rotor_inertia * gear**2)  # Jm G² for a diagonal G
    for k in range(len(q)):
        assert np.allclose(with_rotors[k] - without[k], expected, atol=1e-12)
    # AKB's reflected inertias (reference): 1.141, 4.754, 0.862, 0.202, 0.181, 0.206 kg m^2; the
    # seed-001 motors' rotor inertias differ from AKB's Jm by up to 6% (joints 5-6: 3.3e-5 vs 3.5e-5).
    akb = np.array([1.141, 4.754, 0.862, 0.202, 0.181, 0.206])
    assert np.allclose(np.diag(expected), akb, rtol=0.07)


def test_motor_mass_moves_link_masses(puma):
    from dataclasses import replace

    from pipeline.model.actuators import ActuatorSet

    heavy = ActuatorSet("heavy", tuple(replace(a, mass=1.0) for a in puma.actuators.actuators))
    total = sum(i.mass for i in puma.model_for(heavy).inertias)
    # motor 1 sits on the base and adds nothing; motors 2..6 add 1 kg each.
    assert total == pytest.approx(23.45 + 5.0)
    g0 = dynamics.compute(puma, random_q(puma, 2)).gravity
    g1 = dynamics.compute(puma, random_q(puma, 2), heavy).gravity
    assert not np.allclose(g0, g1)

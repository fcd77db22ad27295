"""The dynamics layer: the only place that uses Pinocchio (with its numpy engine), batched over configurations.

For q of shape (N, n) it returns the quantities the DCE need (seed 000 eq. 1–2, seed 001
eq. A.1–A.7), all SI, world-frame (Pinocchio ``LOCAL_WORLD_ALIGNED``) for task quantities:

- ``mass_matrix`` A(q), (N, n, n) [kg·m² for revolute joints], links + payload + the reflected
  rotor inertia Gᵀ diag(I_rotor) G of the actuator set;
- ``gravity`` g(q), (N, n) [N·m], joint side, payload included;
- ``jacobian`` J(q), (N, n, n), the task rows of the operational frame's Jacobian [m/rad; rad/rad];
- ``op_point`` (N, 3) [m], the operational point in the world frame;
- with ``velocity=True``: ``christoffel`` Γ, (N, n, n, n), b_k(q̇) = Σ_ij Γ[k, i, j] q̇_i q̇_j
  [kg·m²] (symmetric in i, j), so that b = C(q, q̇) q̇ is the Coriolis/centrifugal joint torque;
  and ``jacobian_derivative`` D, (N, n, n, n) with D[:, a, j, i] = ∂J[a, j]/∂q_i, so that the
  task-space drift is J̇ q̇ = Σ_ij D[a, j, i] q̇_j q̇_i [m/s², rad/s²].

Two engines compute the same quantities, both exact (no finite differences):

- ``"numpy"`` (:mod:`pipeline.dce.rigid`): closed-form spatial algebra for all N configurations
  at once (composite inertias, Christoffel symbols from ∂A/∂q). Γ and D are then N-first *views*
  of component-major arrays (configuration axis last in memory), which is the layout
  :func:`pipeline.dce.velocity.coriolis_forms` works in;
- ``"pinocchio"``: one crba / gravity / frame-Jacobian call per configuration, and 2n calls more
  for the velocity terms: Γ[:, :, i, :] is Pinocchio's Christoffel-consistent Coriolis matrix
  C(q, e_i) and D[..., i] the frame-Jacobian time variation for q̇ = e_i (J̇ is linear in q̇,
  J̇(e_i) = ∂J/∂q_i). It is the reference of the tests and the fallback for joints the numpy
  engine does not model (anything but a rotation about or translation along a fixed axis).

``"auto"`` (the default) takes the numpy engine whenever it applies. Rotor inertia is constant,
so it adds no Coriolis terms.

An arm with ``<mimic>`` followers on its chain (:mod:`pipeline.model.mimic`): either engine
evaluates the full model (followers as independent joints) at q = S q_r + c and the terms are
contracted with the constant S: M_r = Sᵀ M S, g_r = Sᵀ g, J_r = J S, Γ_r = Γ contracted with S on
its three indices, D_r = D contracted on its two joint indices; n is then n_r, the number of
independent joints, and the rotor term Gᵀ diag(I_rotor) G is added to M_r.

Testing aid: with the environment variable ``DCMAP_JITTER=REL`` set (off by default; unset, it costs
one dictionary look-up per call), :func:`compute` multiplies every rigid-body term of the block it
returns (the links' mass matrix, symmetrically; gravity; the Jacobian; Γ, symmetrically in its last
two axes; D) elementwise by 1 + REL·u, u uniform in [−1, 1] from a generator seeded by the block's
length and first configuration. The same block gives the same numbers (a resumed map still equals
a clean run bit for bit), while blocks of other lengths differ in the last bits, as they do between
machines whose BLAS kernels round differently (OpenBLAS's AVX-512 kernels change the last bits with
the batch length). ``make test`` must pass with ``DCMAP_JITTER=1e-14``.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from pipeline.dce import rigid
from pipeline.dce.linalg import batch_first
from pipeline.errors import InputError
from pipeline.model.actuators import ActuatorSet
from pipeline.model.mimic import full_model, reduce_terms
from pipeline.model.robot import Robot

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
JITTER_ENV = "DCMAP_JITTER"  # the testing aid of the module docstring


@dataclass(frozen=True)
class Dynamics:
    """Batched dynamics of one robot and actuator set; see the module docstring for units."""

    q: np.ndarray
    mass_matrix: np.ndarray
    gravity: np.ndarray
    jacobian: np.ndarray
    op_point: np.ndarray
    christoffel: np.ndarray | None = None
    jacobian_derivative: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.q.shape[1]

    def block(self, s: slice) -> Dynamics:
        """The configurations ``s`` of this batch."""
        gam, dj = self.christoffel, self.jacobian_derivative
        return Dynamics(
            self.q[s],
            self.mass_matrix[s],
            self.gravity[s],
            self.jacobian[s],
            self.op_point[s],
            None if gam is None else gam[s],
            None if dj is None else dj[s],
        )


def reflected_rotor_inertia(transmission: np.ndarray, rotor_inertia: np.ndarray) -> np.ndarray:
    """Gᵀ diag(I_rotor) G, (n, n) [kg·m²]: the rotors' kinetic energy ½ (G q̇)ᵀ I (G q̇)."""
    return transmission.T @ (rotor_inertia[:, None] * transmission)


def compute(
    robot: Robot,
    q: np.ndarray,
    actuators: ActuatorSet | None = None,
    *,
    velocity: bool = False,
    engine: str = "auto",
    links: Dynamics | None = None,
    rotors: bool = True,
) -> Dynamics:
    """Evaluate the dynamics at every row of ``q`` (N, n) [rad] for one actuator set. The angles
    of continuous joints are wrapped into [−π, π) (:meth:`pipeline.model.robot.Robot.wrap`): the
    result's ``q`` holds them so.

    ``engine``: ``"auto"``, ``"numpy"`` or ``"pinocchio"`` (module docstring); ``"numpy"`` raises
    ValueError for a model it does not cover.

    ``links``: the result of this function for the same ``q`` and an actuator set with the same
    motor masses but zero rotor inertia (with the velocity terms when ``velocity``), when already
    known: only the rotor inertia is added to it, as nothing else depends on the rotors, the peak
    torques or the speeds (the same numbers as computing afresh). The caller vouches for q and the
    masses (the actuator optimiser, whose masses do not change with the peak torques;
    :func:`pipeline.dce.capability.evaluate_sets`). ``rotors=False`` computes such links: the
    reflected rotor inertia left out of ``mass_matrix`` (the motor masses still count).
    """
    if engine not in ("auto", "numpy", "pinocchio"):
        raise InputError(f"expected 'auto', 'numpy' or 'pinocchio', got {engine!r}", key="engine")
    actuators = actuators or robot.actuators
    if links is not None and (not velocity or links.christoffel is not None):
        if links.q.shape != np.shape(q):
            raise InputError(
                f"expected the links of q, got {links.q.shape[0]} configurations for {np.shape(q)[0]}", key="links"
            )
        M = links.mass_matrix + reflected_rotor_inertia(robot.transmission, actuators.rotor_inertia)
        return replace(links, mass_matrix=M)
    q = np.ascontiguousarray(robot.wrap(np.asarray(q, dtype=float)))  # continuous joints into [-pi, pi)
    M, g, J, p, gam, dj = _link_terms(robot, actuators, q, velocity, engine)
    jitter = os.environ.get(JITTER_ENV)
    if jitter:
        _jitter(q, float(jitter), (M, g, J, gam, dj))
    if rotors:
        M += reflected_rotor_inertia(robot.transmission, actuators.rotor_inertia)
    return Dynamics(q, M, g, J, p, gam, dj)


def _link_terms(
    robot: Robot, actuators: ActuatorSet, q: np.ndarray, velocity: bool, engine: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """M (links only), g, J, p and (with ``velocity``) Γ, D at q (N, n) by the engine chosen; for
    an arm with mimic followers, those of the full model at S q + c contracted with S (module
    docstring)."""
    rows = list(robot.task_rows)
    qf = q if robot.mimic is None else np.ascontiguousarray(robot.mimic.expand(q))
    tree = _numpy_tree(robot, actuators, engine)
    gam = dj = None
    if tree is not None:
        st = rigid.static_terms(tree, np.ascontiguousarray(qf.T))
        M, g, p = batch_first(st.M), batch_first(st.g), batch_first(st.p)
        J = batch_first(st.J if rows == list(range(6)) else st.J[rows])
        if velocity:
            gam_c, dj_c = rigid.velocity_terms(tree, st, rows)
            gam, dj = np.moveaxis(gam_c, -1, 0), np.moveaxis(dj_c, -1, 0)
    else:
        model = _engine_model(robot, actuators)
        M, g, J, p = _static_pinocchio(model, qf, robot.frame_id, rows)
        if velocity:
            gam, dj = _velocity_terms(model, model.createData(), qf, robot.frame_id, rows)
    if robot.mimic is not None:
        M, g, J, gam, dj = reduce_terms(robot.mimic.S, M, g, J, gam, dj)
    return M, g, J, p, gam, dj


def _engine_model(robot: Robot, actuators: ActuatorSet) -> pin.Model:
    """The link model with motor masses the engines evaluate: the full model of an arm with mimic
    followers (:func:`pipeline.model.mimic.full_model`)."""
    model = robot.model_for(actuators)
    return model if robot.mimic is None else full_model(robot.mimic, model)


def _numpy_tree(robot: Robot, actuators: ActuatorSet, engine: str) -> rigid.Tree | None:
    """The numpy engine's kinematic tree of the robot with these motor masses (cached per model and
    masses: they move link masses), or None for ``engine="pinocchio"`` or a model it does not cover
    (an InputError when ``engine="numpy"`` asked for it)."""
    if engine == "pinocchio":
        return None
    tree = rigid.tree_of(
        robot.model, robot.frame_id, lambda _: _engine_model(robot, actuators), actuators.mass.tobytes()
    )
    if tree is None and engine == "numpy":
        raise InputError(
            f"{robot.name}: the numpy engine covers one-DoF revolute/prismatic joints with fixed axes only; "
            "use engine='pinocchio'",
            key="engine",
        )
    return tree


def _jitter(q: np.ndarray, rel: float, terms: tuple[np.ndarray | None, ...]) -> None:
    """Multiply each of ``terms`` (M, g, J, Γ, D of one block) in place by 1 + rel·u (the testing aid
    of the module docstring). In place, so that Γ and D keep their component-major layout."""
    if q.shape[0] == 0:
        return
    key = hashlib.blake2b(np.int64(q.shape[0]).tobytes() + q[0].tobytes(), digest_size=8).digest()
    rng = np.random.default_rng(int.from_bytes(key, "little"))
    for k, x in enumerate(terms):
        if x is None:
            continue
        u = rng.uniform(-1.0, 1.0, size=x.shape)
        if k in (0, 3):  # M (N, n, n) symmetric; Γ (N, n, n, n) symmetric in its last two axes
            u = 0.5 * (u + np.swapaxes(u, -1, -2))
        x *= 1.0 + rel * u


def _static_pinocchio(
    model: pin.Model, q: np.ndarray, fid: int, rows: list[int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """M (links only), g, J (task rows) and p by one Pinocchio call each per configuration."""
    N, n = q.shape
    data = model.createData()
    M = np.empty((N, n, n))
    g = np.empty((N, n))
    J6 = np.empty((N, 6, n))
    p = np.empty((N, 3))
    crba, grav, jac = pin.crba, pin.computeGeneralizedGravity, pin.computeFrameJacobian
    frame = data.oMf[fid]  # a reference into data: computeFrameJacobian updates it
    for k, qk in enumerate(q):
        M[k] = crba(model, data, qk)
        g[k] = grav(model, data, qk)
        J6[k] = jac(model, data, qk, fid, LWA)
        p[k] = frame.translation
    J = J6 if rows == list(range(6)) else np.ascontiguousarray(J6[:, rows])
    # crba fills the upper triangle only: mirror it.
    lo = np.tril_indices(n, -1)
    M[:, lo[0], lo[1]] = M[:, lo[1], lo[0]]
    return M, g, J, p


def _velocity_terms(
    model: pin.Model, data: pin.Data, q: np.ndarray, fid: int, rows: list[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Γ (N, n, n, n) and D (N, len(rows), n, n) by 2n Pinocchio calls per configuration (the
    reference engine, see the module docstring)."""
    N, n = q.shape
    cor_i = np.empty((N, n, n, n))  # [k, i] = C(q_k, e_i)
    dj_i = np.empty((N, n, 6, n))  # [k, i] = J̇(q_k, e_i), all six spatial rows
    eye = np.eye(n)
    cor, jtv, fjtv = (
        pin.computeCoriolisMatrix,
        pin.computeJointJacobiansTimeVariation,
        pin.getFrameJacobianTimeVariation,
    )
    for k, qk in enumerate(q):
        ck, dk = cor_i[k], dj_i[k]
        for i in range(n):
            ck[i] = cor(model, data, qk, eye[i])
            jtv(model, data, qk, eye[i])
            dk[i] = fjtv(model, data, fid, LWA)
    # Γ[k, a, i, j] = C(e_i)[a, j];  D[k, a, j, i] = J̇(e_i)[a, j]
    gam = cor_i.transpose(0, 2, 1, 3)
    dj = dj_i[:, :, rows].transpose(0, 2, 3, 1)
    # C(q, e_i)[a, j] = Γ_aij is symmetric in (i, j) in exact arithmetic; remove round-off.
    gam = 0.5 * (gam + np.swapaxes(gam, 2, 3))
    return gam, dj

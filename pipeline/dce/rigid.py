"""Batched rigid-body dynamics in numpy: M, g, J, Christoffel symbols and ∂J/∂q for N configurations.

For a kinematic tree of n one-DoF joints, each a rotation about (or a translation along) a fixed
axis of its joint frame, every quantity the DCE need is a closed-form function of the world-frame
joint axes and the composite inertias, so it can be evaluated for all N configurations at once
instead of one Pinocchio call per configuration (each call costs ~1 µs of Python binding overhead,
several times the C++ work). Same model, same conventions as Pinocchio (``LOCAL_WORLD_ALIGNED``
task Jacobian); :mod:`pipeline.dce.dynamics` checks both paths against each other in the tests.

**Layout.** Arrays are component-major: the configuration axis N is *last*, so that every numpy
operation runs over contiguous N-vectors. A 3-vector per joint is (3, n, N), a 3 x 3 matrix per
joint (3, 3, n, N).

**Notation** (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2): spatial vectors
[linear; angular] about the world origin, i ≼ j "joint i is j or an ancestor of j", i ≺ j strict.

- Joint axis S_j = [o_j × z_j; z_j] (revolute, o_j its origin, z_j its unit axis, world frame) or
  [z_j; 0] (prismatic); the spatial velocity of body l is V_l = Σ_{j ≼ l} S_j q̇_j.
- Composite inertia Y_j of the subtree of j: mass m_j [kg], first moment h_j = Σ m c [kg·m] and
  rotational inertia I_j about the world origin [kg·m²], all additive over bodies; its momentum
  at velocity [v; w] is Y [v; w] = [m v − h × w; h × v + I w].
- **Mass matrix**: M_ij = S_iᵀ Y_j S_j for i ≼ j (symmetric; 0 for joints on different branches),
  the composite-rigid-body formula.
- **Gravity**: g_j = S_jᵀ Y_j [−a_g; 0] = −m_j v_j·a_g − w_j·(h_j × a_g) [N·m], a_g the model
  gravity [m/s²] (g = ∂V/∂q of the potential energy V).
- **Task Jacobian** (``LOCAL_WORLD_ALIGNED``): J_j = [v_j + w_j × p; w_j] for j ≼ f (f the
  operational frame's joint, p its origin [m]), 0 otherwise.
- **Axis derivatives**: ∂S_j/∂q_k = X_kj := S_k ×ₘ S_j = [w_k × v_j + v_k × w_j; w_k × w_j] for
  k ≺ j, 0 otherwise; ∂p/∂q_k = J_v,k.
- **∂J/∂q** (for j, k ≼ f; 0 otherwise): ∂J_j/∂q_k = [k ≺ j] [X_v + X_w × p; X_w] (X = X_kj)
  + [w_j × J_v,k; 0], which the Jacobi identity reduces to ∂J_v,j/∂q_k = w_k × J_v,j for k ≺ j
  and w_j × J_v,k otherwise; ∂w_j/∂q_k = [k ≺ j] w_k × w_j.
- **∂M/∂q** (i ≼ j), with P_db = Y_d S_b: 0 for k ≼ i (everything in M_ij moves rigidly);
  X_ik · P_jj for i ≺ k ≼ j (Y_j S_j turns with q_k, ∂f/∂q_k = S_k ×* f, while S_i stays);
  X_ik · P_kj + P_ki · X_jk for j ≺ k (only the subtree of k moves: ∂Y_j/∂q_k = S_k ×* Y_k −
  Y_k S_k ×ₘ). Here (S ×* f)·u = −f·(S ×ₘ u) and X_ik = −S_k ×ₘ S_i.
- **Christoffel symbols of the first kind**: Γ_kij = ½(∂M_ki/∂q_j + ∂M_kj/∂q_i − ∂M_ij/∂q_k),
  b_k(q̇) = Σ_ij Γ_kij q̇_i q̇_j the Coriolis/centrifugal torque [kg·m²].
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable, Hashable
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.dce.linalg import batch_first, component_major  # noqa: F401  (re-exported)


@dataclass(frozen=True, eq=False)
class Tree:
    """Constant data of a tree of n one-DoF joints, indexed by velocity index 0 … n−1.

    Each joint frame is re-expressed (a constant rotation Q_j) so that its axis is z: joint
    placements, centres of mass, inertias and the operational frame's origin are stored in those
    frames. Lengths in m, masses in kg, inertias in kg·m² about the centre of mass.
    """

    parent: tuple[int, ...]  # parent joint, -1 for a joint on the base
    prismatic: tuple[bool, ...]
    R0: np.ndarray  # (n, 3, 3) rotation of joint frame j in its parent's frame (at q_j = 0)
    t0: np.ndarray  # (n, 3) origin of joint frame j in its parent's frame
    mass: np.ndarray  # (n,) body masses
    com: np.ndarray  # (n, 3) body centres of mass, joint frame
    inertia: np.ndarray  # (n, 3, 3) body inertias about the centre of mass, joint frame
    frame_joint: int  # joint carrying the operational frame, -1 for the base
    frame_origin: np.ndarray  # (3,) operational frame origin in that joint's frame
    gravity: np.ndarray  # (3,) [m/s²]
    anc: np.ndarray  # (n, n) bool, anc[i, j] = i ≼ j

    @property
    def n(self) -> int:
        return len(self.parent)

    @property
    def on_path(self) -> np.ndarray:
        """(n,) bool: joints that move the operational frame (j ≼ f)."""
        f = self.frame_joint
        return self.anc[:, f] if f >= 0 else np.zeros(self.n, dtype=bool)


def _z_basis(a: np.ndarray) -> np.ndarray:
    """A rotation Q with Q e_z = a (a signed permutation, hence exact, when a is a coordinate axis)."""
    e = np.zeros(3)
    e[int(np.argmin(np.abs(a)))] = 1.0
    u = np.cross(e, a)
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(a, u), a])


def _joint_axis(model: pin.Model, j: int) -> tuple[np.ndarray, bool] | None:
    """(unit axis in the joint frame, prismatic) of joint j, or None unless the joint is a pure
    rotation about, or translation along, a fixed axis (checked on its motion at q = 0.7)."""
    jm = model.joints[j]
    if jm.nq != 1 or jm.nv != 1 or jm.idx_q != j - 1 or jm.idx_v != j - 1 or not 0 <= model.parents[j] < j:
        return None
    jd = jm.createData()
    q = np.zeros(model.nq)
    q[j - 1] = 0.7
    jm.calc(jd, q)  # reads the joint's own entry of the full configuration
    S = np.asarray(jd.S).reshape(6)
    lin, ang = S[:3], S[3:]
    if np.any(ang) and not np.any(lin):
        axis, prismatic, R, t = ang, False, pin.exp3(0.7 * ang), np.zeros(3)
    elif np.any(lin) and not np.any(ang):
        axis, prismatic, R, t = lin, True, np.eye(3), 0.7 * lin
    else:
        return None
    if abs(np.linalg.norm(axis) - 1.0) > 1e-12:
        return None
    if not (np.allclose(jd.M.rotation, R, rtol=0, atol=1e-14) and np.allclose(jd.M.translation, t, rtol=0, atol=1e-14)):
        return None
    return axis, prismatic


def tree_from_model(model: pin.Model, frame_id: int) -> Tree | None:
    """The :class:`Tree` of a Pinocchio model and operational frame, or None if some joint is
    not a one-DoF revolute or prismatic joint with a fixed axis (then use Pinocchio itself)."""
    n = model.nv
    if model.nq != n or model.njoints != n + 1:
        return None
    Q = np.empty((n, 3, 3))
    parent, prismatic = [], []
    for j in range(1, n + 1):
        ax = _joint_axis(model, j)
        if ax is None:
            return None
        Q[j - 1] = _z_basis(ax[0])
        parent.append(model.parents[j] - 1)
        prismatic.append(ax[1])
    R0, t0 = np.empty((n, 3, 3)), np.empty((n, 3))
    com, inertia, mass = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty(n)
    for j in range(n):
        X, Y = model.jointPlacements[j + 1], model.inertias[j + 1]
        Qp = Q[parent[j]] if parent[j] >= 0 else np.eye(3)
        R0[j] = Qp.T @ X.rotation @ Q[j]
        t0[j] = Qp.T @ X.translation
        mass[j] = Y.mass
        com[j] = Q[j].T @ Y.lever
        inertia[j] = Q[j].T @ Y.inertia @ Q[j]
    frame = model.frames[frame_id]
    f = frame.parentJoint - 1
    origin = Q[f].T @ frame.placement.translation if f >= 0 else np.array(frame.placement.translation)
    anc = np.zeros((n, n), dtype=bool)
    for j in range(n):
        k = j
        while k >= 0:
            anc[k, j] = True
            k = parent[k]
    return Tree(
        tuple(parent), tuple(prismatic), R0, t0, mass, com, inertia, f, origin, np.array(model.gravity.linear), anc
    )


_TREES: dict[tuple, tuple[weakref.ref, Tree | None]] = {}
_TREES_LOCK = threading.Lock()


def tree_of(
    model: pin.Model, frame_id: int, variant: Callable[[pin.Model], pin.Model] | None = None, key: Hashable = ()
) -> Tree | None:
    """:func:`tree_from_model` of ``model`` (or of ``variant(model)``, a derived model such as
    one with motor masses added, told apart by ``key``), cached while ``model`` lives: building
    a tree takes milliseconds.

    The model must not be modified in place after its first use (dcmap copies models to change them)."""
    k = (id(model), frame_id, key)
    hit = _TREES.get(k)
    if hit is not None and hit[0]() is model:
        return hit[1]
    tree = tree_from_model(variant(model) if variant is not None else model, frame_id)
    with _TREES_LOCK:
        if len(_TREES) > 64:
            for dead in [d for d, (ref, _) in _TREES.items() if ref() is None]:
                del _TREES[dead]
        _TREES[k] = (weakref.ref(model), tree)
    return tree


def cross(a: np.ndarray, b: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """a × b over the first axis (size 3), broadcasting over the others."""
    if out is None:
        out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a · b over the first axis."""
    out = a[0] * b[0]
    for x in range(1, len(a)):
        out += a[x] * b[x]
    return out


def momentum(m: np.ndarray, h: np.ndarray, inertia: np.ndarray, v: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Y [v; w] = [m v − h × w; h × v + I w], (6, …): m (…), h, v, w (3, …), I (3, 3, …)."""
    out = np.empty((6,) + np.broadcast_shapes(h.shape[1:], v.shape[1:]))
    L, K = out[:3], out[3:]
    cross(h, w, out=L)
    np.subtract(m * v, L, out=L)
    cross(h, v, out=K)
    for a in range(3):
        K[a] += inertia[a, 0] * w[0]
        K[a] += inertia[a, 1] * w[1]
        K[a] += inertia[a, 2] * w[2]
    return out


@dataclass(frozen=True, eq=False)
class Static:
    """Static terms of a batch, component-major (N last). Units SI."""

    M: np.ndarray  # (n, n, N) link mass matrix [kg·m²] (no rotor inertia)
    g: np.ndarray  # (n, N) gravity torques [N·m]
    J: np.ndarray  # (6, n, N) operational-frame Jacobian, LOCAL_WORLD_ALIGNED rows [v; ω]
    p: np.ndarray  # (3, N) operational point [m]
    v: np.ndarray  # (3, n, N) joint axes S_j = [v; w] about the world origin
    w: np.ndarray  # (3, n, N)
    m: np.ndarray  # (n,) subtree masses [kg]
    h: np.ndarray  # (3, n, N) subtree first moments [kg·m]
    I: np.ndarray  # noqa: E741  (3, 3, n, N) subtree rotational inertias about the world origin [kg·m²]
    F: np.ndarray  # (6, n, N) Y_j S_j


def forward_kinematics(tree: Tree, qT: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joint frames for configurations qT (n, N) [rad or m]: rotations R (3, 3, n, N), origins
    o (3, n, N) [m] (world frame) and the operational point p (3, N) [m]."""
    n, N = qT.shape
    R = np.empty((3, 3, n, N))
    o = np.empty((3, n, N))
    c, s = np.cos(qT), np.sin(qT)
    for j in range(n):
        pj = tree.parent[j]
        if pj < 0:
            B = np.broadcast_to(tree.R0[j][:, :, None], (3, 3, N))
            o[:, j] = tree.t0[j][:, None]
        else:
            Rp = R[:, :, pj]
            B = np.matmul(tree.R0[j].T, Rp)  # row i: R0ᵀ R_p[i], i.e. B = R_p R0
            np.add(o[:, pj], np.matmul(tree.t0[j], Rp), out=o[:, j])
        if tree.prismatic[j]:
            R[:, :, j] = B
            o[:, j] += B[:, 2] * qT[j]
        else:  # B Rz(q): columns (c b0 + s b1, c b1 − s b0, b2)
            b0, b1 = B[:, 0], B[:, 1]
            np.multiply(b0, c[j], out=R[:, 0, j])
            R[:, 0, j] += b1 * s[j]
            np.multiply(b1, c[j], out=R[:, 1, j])
            R[:, 1, j] -= b0 * s[j]
            R[:, 2, j] = B[:, 2]
    f = tree.frame_joint
    p = (
        o[:, f] + np.matmul(tree.frame_origin, R[:, :, f])
        if f >= 0
        else np.repeat(tree.frame_origin[:, None], N, axis=1)
    )
    return R, o, p


def static_terms(tree: Tree, qT: np.ndarray) -> Static:
    """M, g, J and p (module docstring) for configurations qT (n, N)."""
    n, N = qT.shape
    R, o, p = forward_kinematics(tree, qT)
    z = R[:, 2]
    if any(tree.prismatic):
        rev = np.array([not x for x in tree.prismatic])[:, None]
        w = z * rev
        v = np.where(rev, cross(o, z), z)
    else:
        w, v = z, cross(o, z)
    # Bodies about the world origin: c = o + R c_local, I = R I_c Rᵀ + m (|c|² 1 − c cᵀ), h = m c.
    m = tree.mass[:, None]
    c = o + np.einsum("jm,imjN->ijN", tree.com, R)
    RI = np.einsum("jkm,imjN->ikjN", tree.inertia, R)  # (R I_c)[i, k] (I_c symmetric)
    inertia = np.empty((3, 3, n, N))
    mcc = m * dot(c, c)
    for a in range(3):
        for b in range(a, 3):
            x = RI[a, 0] * R[b, 0]
            x += RI[a, 1] * R[b, 1]
            x += RI[a, 2] * R[b, 2]
            x -= m * c[a] * c[b]
            if a == b:
                x += mcc
            inertia[a, b] = x
            inertia[b, a] = x
    h = m * c
    mass = tree.mass.astype(float)
    for j in range(n - 1, -1, -1):  # subtree sums, children before parents
        pj = tree.parent[j]
        if pj >= 0:
            mass[pj] += mass[j]
            h[:, pj] += h[:, j]
            inertia[:, :, pj] += inertia[:, :, j]
    F = momentum(mass[:, None], h, inertia, v, w)
    SF = np.einsum("xiN,xjN->ijN", v, F[:3]) + np.einsum("xiN,xjN->ijN", w, F[3:])  # S_i · Y_j S_j
    upper = tree.anc[:, :, None]
    M = np.where(upper, SF, 0.0)
    M += np.where(np.swapaxes(upper, 0, 1) & ~np.eye(n, dtype=bool)[:, :, None], SF.transpose(1, 0, 2), 0.0)
    a_g = tree.gravity
    g = -(mass[:, None] * (a_g[0] * v[0] + a_g[1] * v[1] + a_g[2] * v[2])) - dot(w, cross(h, a_g[:, None, None]))
    on = tree.on_path[:, None]
    Jv = cross(w, p[:, None])
    Jv += v
    J = np.concatenate([Jv * on, w * on])
    return Static(M, g, J, p, v, w, mass, h, inertia, F)


def _index(idx: list[int]) -> slice | np.ndarray:
    """A list of indices as a slice when it is a contiguous range (a view instead of a copy)."""
    if idx and idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return np.array(idx, dtype=np.intp)


def velocity_terms(tree: Tree, st: Static, rows: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Christoffel symbols Γ (n, n, n, N) [k, i, j] [kg·m²] and the task-row Jacobian derivative
    D (len(rows), n, n, N), D[a, j, k] = ∂J[rows[a], j]/∂q_k [m/rad², rad/rad²].

    Formulas in the module docstring; ∂M/∂q is assembled per joint k from X_ak and P_ka (a ≺ k,
    the joints above k) and F_j (k ≼ j, the subtree of k).
    """
    v, w = st.v, st.w
    n, N = v.shape[1], v.shape[2]
    anc = tree.anc
    on = tree.on_path
    below = (anc.T & ~np.eye(n, dtype=bool) & on[:, None])[:, :, None]  # [j, k]: k ≺ j ≼ f
    other = (on[:, None] & on[None, :])[:, :, None] & ~below  # [j, k]: both move the frame, k ⊀ j
    Jv = st.J[:3]
    D6 = np.empty((6, n, n, N))
    wJ = cross(w[:, :, None], Jv[:, None, :])  # [j, k] = w_j × J_v,k
    np.copyto(D6[:3], np.where(below, np.swapaxes(wJ, 1, 2), np.where(other, wJ, 0.0)))
    ww = cross(w[:, None, :], w[:, :, None])  # [j, k] = w_k × w_j
    np.copyto(D6[3:], np.where(below, ww, 0.0))
    D = D6 if list(rows) == list(range(6)) else D6[rows]
    # dM[i, j, k] = ∂M_ij/∂q_k, nonzero only for i ≺ k or j ≺ k (module docstring).
    dM = np.zeros((n, n, n, N))
    for k in range(n):
        up = [a for a in range(n) if anc[a, k] and a != k]
        if not up:
            continue
        sub = [j for j in range(n) if anc[k, j]]
        ia, ib = _index(up), _index(sub)
        va, wa = v[:, ia], w[:, ia]
        X = np.empty((6, len(up), N))  # X_ak = S_a ×ₘ S_k
        cross(wa, v[:, k, None], out=X[:3])
        X[:3] += cross(va, w[:, k, None])
        cross(wa, w[:, k, None], out=X[3:])
        P = momentum(st.m[k], st.h[:, k, None], st.I[:, :, k, None], va, wa)  # P_ka = Y_k S_a
        Wk = np.einsum("xaN,xbN->abN", X, P)  # W[a, b] = X_ak · P_kb
        Wk += np.swapaxes(Wk, 0, 1)
        Z = np.einsum("xaN,xjN->ajN", X, st.F[:, ib])  # X_ak · F_j, k ≼ j
        if isinstance(ia, slice) and isinstance(ib, slice):  # a chain: views
            dM[ia, ia, k] = Wk
            dM[ia, ib, k] = Z
            dM[ib, ia, k] = np.swapaxes(Z, 0, 1)
        else:
            a, b = np.array(up)[:, None], np.array(sub)[:, None]
            dM[a, a.T, k] = Wk
            dM[a, b.T, k] = Z
            dM[b, a.T, k] = np.swapaxes(Z, 0, 1)
    # Γ_kij = ½(∂_j M_ki + ∂_i M_kj − ∂_k M_ij)
    gam = dM + dM.transpose(0, 2, 1, 3)
    gam -= dM.transpose(2, 0, 1, 3)
    gam *= 0.5
    return gam, D

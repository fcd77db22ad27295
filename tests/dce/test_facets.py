"""pipeline.dce.facets against independent computations: today's DCE (m = n), LPs (scipy HiGHS),
convex hulls (qhull), pycapacity's polytope, Pinocchio's RNEA/ABA."""

from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

from pipeline.dce import dynamics as dyn
from pipeline.dce import facets as fc
from pipeline.dce.capability import evaluate
from pipeline.dce.curve import capability_curve
from pipeline.dce.velocity import coriolis_per_unit
from pipeline.model.robot import TASK_ROWS, load_robot


def with_task(robot, rows):
    return replace(robot, task_rows=tuple(TASK_ROWS[r] for r in rows))


def random_q(robot, N, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    return lo + (hi - lo) * rng.random((N, robot.n))


def _rows(robot, q, velocity=False, mode="exact"):
    d = dyn.compute(robot, q, velocity=velocity)
    a = robot.actuators
    rows = fc.facet_dce(
        d.mass_matrix,
        d.gravity,
        d.jacobian,
        robot.transmission,
        a.peak_torque,
        a.max_speed,
        robot.n_linear,
        mode,
        d.christoffel,
        d.jacobian_derivative,
    )
    return d, rows


def _kg(d, robot):
    """K = J A⁻¹ Gᵀ (N, m, n) and J A⁻¹ g (N, m), directly from the dynamics."""
    JAinv = np.swapaxes(np.linalg.solve(d.mass_matrix, np.swapaxes(d.jacobian, 1, 2)), 1, 2)
    return JAinv @ robot.transmission.T, np.einsum("nmi,ni->nm", JAinv, d.gravity)


def _curve(rows):
    return capability_curve(rows.A[..., 0], rows.A[..., 1], rows.T)


# ---------------------------------------------------------------- n = m: the facets are the DCE rows


@pytest.mark.parametrize("name", ["puma560", "ur5", "planar3"])
def test_square_arm_facets_are_dce_rows(name):
    robot = load_robot(name)
    q = random_q(robot, 200, seed=7)
    cap = evaluate(robot, q, velocity=True)
    d = cap.dynamics
    a = robot.actuators
    rows = fc.facet_dce(
        d.mass_matrix,
        d.gravity,
        d.jacobian,
        robot.transmission,
        a.peak_torque,
        a.max_speed,
        robot.n_linear,
        "exact",
        d.christoffel,
        d.jacobian_derivative,
    )
    n = robot.n
    cond = cap.dce.cond_j
    ok = cond < 1e4
    assert ok.sum() > 100

    def close(x, y, tol=1e-12):
        x, y = x[ok].reshape(ok.sum(), -1), y[ok].reshape(ok.sum(), -1)
        err = np.abs(x - y).max(axis=1) / np.abs(y).max(axis=1)
        assert np.all(err <= tol * cond[ok]), err.max()

    assert rows.T.shape == cap.dce.T.shape == (len(q), 2 * n)
    close(rows.E, cap.dce.E)  # ν = rows of E, |ν·k_i| = 1
    close(rows.A, cap.dce.A)
    close(rows.F, cap.dce.F)
    close(rows.G, cap.dce.G)
    close(rows.T, cap.dce.T)
    close(rows.S_v, cap.S_v)
    close(rows.S_w, cap.S_w)
    close(rows.H, cap.H)
    # ℂ from H through the same closed-form eigenvalues: that cubic is accurate to ~1e-9
    # relative near double eigenvalues, so H (above) carries the tight check.
    C_v, C_w = coriolis_per_unit(rows.H, robot.n_linear)
    close(C_v, cap.C_v, 1e-7)
    close(C_w, cap.C_w, 1e-7)
    # discrete columns: row i (and n + i) is actuator i, upper first; saturated = ±e_i
    assert np.all(rows.row_actuator == np.arange(2 * n) % n)
    assert np.all(rows.actuator_of(cap.acc.seg_row) == cap.dce.actuator_of(cap.acc.seg_row))
    assert np.all(rows.valid) and np.all(rows.canonical == np.arange(2 * n))
    eye = np.eye(n, dtype=np.int8)
    assert np.array_equal(rows.saturated[ok], np.broadcast_to(np.concatenate([eye, -eye]), (ok.sum(), 2 * n, n)))
    cur = _curve(rows)
    for attr in ("x_intercept", "y_intercept"):
        np.testing.assert_allclose(getattr(cur, attr)[ok], getattr(cap.acc, attr)[ok], rtol=1e-12 * cond[ok].max())
    # limiting rows may differ only at ties: the frozen row's ratio t/a (t/b) is then the same
    # minimum within the tolerance (e.g. a wrist actuator without gravity load: its upper and
    # lower rows are identical)
    for row_name, col, b_name in (("x_row", 0, "x_intercept"), ("y_row", 1, "y_intercept")):
        mine, ref = getattr(cur, row_name), getattr(cap.acc, row_name)
        diff = np.flatnonzero(ok & (mine != ref) & (ref >= 0))
        assert np.all(mine[ok & (ref < 0)] < 0)
        for k in diff:
            b = getattr(cap.acc, b_name)[k]
            for rr in (mine[k], ref[k]):
                assert rows.T[k, rr] / rows.A[k, rr, col] == pytest.approx(b, rel=1e-12 * cond[k])


@pytest.mark.parametrize("name", ["puma560", "ur5", "planar3"])
def test_square_arm_dce_mode_is_todays_dce(name):
    robot = load_robot(name)
    q = random_q(robot, 100, seed=8)
    cap = evaluate(robot, q, velocity=False)
    _, rows = _rows(robot, q, mode="dce")
    ok = cap.dce.cond_j < 1e4
    for mine, ref in ((rows.A, cap.dce.A), (rows.F, cap.dce.F), (rows.T, cap.dce.T), (rows.S_v, cap.S_v)):
        err = np.abs(mine - ref).reshape(len(q), -1).max(axis=1) / np.abs(ref).reshape(len(q), -1).max(axis=1)
        assert np.all(err[ok] <= 1e-12 * cap.dce.cond_j[ok])


# ---------------------------------------------------------------- n > m: independent LPs


def _ray_lp(K, bias, peak, u) -> tuple[float, np.ndarray]:
    """max t s.t. t u = K Υ + bias, |Υ| <= Υ_b (HiGHS). Returns (t, Υ)."""
    _, n = K.shape
    c = np.zeros(n + 1)
    c[0] = -1.0
    res = linprog(
        c, A_eq=np.hstack([u[:, None], -K]), b_eq=bias, bounds=[(0, None)] + [(-p, p) for p in peak], method="highs"
    )
    assert res.status == 0, res.message
    return res.x[0], res.x[1:]


REDUNDANT = {
    "panda": lambda: load_robot("panda"),
    "xarm7": lambda: load_robot("xarm7"),
    "ur5-xyz": lambda: with_task(load_robot("ur5"), ["x", "y", "z"]),
    "planar3-xz": lambda: with_task(load_robot("planar3"), ["x", "z"]),
}


def _case(name: str):
    robot = REDUNDANT[name]()
    q = random_q(robot, 6, seed=11)
    d, rows = _rows(robot, q)
    return robot, q, d, rows


@pytest.fixture(scope="module", params=list(REDUNDANT))
def redundant(request):
    return _case(request.param)


@pytest.fixture(scope="module", params=["panda", "xarm7"])
def redundant_angular(request):
    """The redundant arms with angular task rows (a DCC with segments, not one intercept)."""
    return _case(request.param)


def test_h_representation_matches_ray_lp(redundant):
    """Along random full task-space directions u, the LP ray length equals min_f T_f / (ν_f·u):
    the facets are complete and their support values and gravity bias are right."""
    robot, q, d, rows = redundant
    Kall, grav = _kg(d, robot)
    rng = np.random.default_rng(0)
    peak = robot.actuators.peak_torque
    for k in range(len(q)):
        K, bias = Kall[k], -grav[k]
        for u in rng.standard_normal((25, K.shape[0])):
            u /= np.linalg.norm(u)
            t_lp, _ = _ray_lp(K, bias, peak, u)
            nu_u = rows.nu[k] @ u
            t_f = np.min(np.where(nu_u > 0, rows.T[k] / np.where(nu_u > 0, nu_u, 1.0), np.inf))
            assert t_f == pytest.approx(t_lp, rel=1e-7)


def _balanced_lp(robot, d, rows, k, x, y, rng, count):
    """LP ray lengths along `count` random balanced directions (x u_v, y u_ω), u unit."""
    Kall, grav = _kg(d, robot)
    r, m = robot.n_linear, rows.nu.shape[2]
    K, bias, peak = Kall[k], -grav[k], robot.actuators.peak_torque
    out = []
    for _ in range(count):
        w = np.zeros(m)
        if x:
            v = rng.standard_normal(r)
            w[:r] = x * v / np.linalg.norm(v)
        if y:
            v = rng.standard_normal(m - r)
            w[r:] = y * v / np.linalg.norm(v)
        out.append(_ray_lp(K, bias, peak, w)[0])
    return np.array(out)


def test_balanced_intercepts_equal_lp(redundant):
    """x_b (ω̇ = 0) and y_b (v̇ = 0): every LP direction reaches at least the intercept, the
    facet's worst direction reaches exactly it, and the sampled minimum converges to it."""
    robot, q, d, rows = redundant
    Kall, grav = _kg(d, robot)
    cur = _curve(rows)
    rng = np.random.default_rng(1)
    r, m = robot.n_linear, rows.nu.shape[2]
    K, peak = Kall, robot.actuators.peak_torque
    for k in range(len(q)):
        for axis, (b, row, sl) in enumerate(
            ((cur.x_intercept[k], cur.x_row[k], slice(0, r)), (cur.y_intercept[k], cur.y_row[k], slice(r, m)))
        ):
            if sl.start == sl.stop:  # no angular task rows: the y intercept is unbounded
                assert np.isnan(b)
                continue
            t = _balanced_lp(robot, d, rows, k, 1.0 if axis == 0 else 0.0, 1.0 if axis == 1 else 0.0, rng, 300)
            assert np.all(t >= b * (1 - 1e-8))
            assert t.min() <= b * 1.25  # converging (checked tighter below)
            w = np.zeros(m)
            w[sl] = rows.nu[k, row, sl] / np.linalg.norm(rows.nu[k, row, sl])
            t_worst, ups = _ray_lp(K[k], -grav[k], peak, w)
            assert t_worst == pytest.approx(b, rel=1e-7)
            # the saturated actuators of the limiting facet are at their bounds there
            sat = rows.saturated[k, row]
            np.testing.assert_allclose(ups[sat != 0], (sat * peak)[sat != 0], rtol=1e-6, atol=1e-7 * peak.max())
            # converging: directions near the worst one approach b
            near = []
            for eps in (1e-1, 1e-2, 1e-3):
                pert = w.copy()
                pert[sl] += eps * rng.standard_normal(sl.stop - sl.start)
                pert[sl] /= np.linalg.norm(pert[sl])
                near.append(_ray_lp(K[k], -grav[k], peak, pert)[0] - b)
            assert all(e >= -1e-7 * b for e in near) and near[-1] <= 1e-2 * b


def test_curve_vertices_reachable_in_every_direction(redundant_angular):
    """Every vertex (x, y) of the DCC is reachable along all sampled balanced directions, and
    exactly reachable (t = 1) along its limiting facet's direction. (The position-only tasks have
    one intercept, checked against the LP in the ray tests above.)"""
    robot, _, d, rows = redundant_angular
    Kall, grav = _kg(d, robot)
    cur = _curve(rows)
    rng = np.random.default_rng(2)
    r, m = robot.n_linear, rows.nu.shape[2]
    assert m > r and cur.n_segments[:3].sum() > 0
    for k in range(3):
        for j in range(cur.n_segments[k]):
            x, y, row = cur.seg_x1[k, j], cur.seg_y1[k, j], cur.seg_row[k, j]
            t = _balanced_lp(robot, d, rows, k, x, y, rng, 30)
            assert np.all(t >= 1 - 1e-8)
            nu = rows.nu[k, row]
            w = np.zeros(m)
            for sl, s in ((slice(0, r), x), (slice(r, m), y)):
                if np.linalg.norm(nu[sl]) > 0:
                    w[sl] = s * nu[sl] / np.linalg.norm(nu[sl])
            t1, _ = _ray_lp(Kall[k], -grav[k], robot.actuators.peak_torque, w)
            assert t1 == pytest.approx(1.0, rel=1e-7)


def test_pycapacity_linear_section():
    """pycapacity's acceleration polytope (its own hyperplane shifting), linear section ω̇ = 0:
    the balanced radius min_f d_f / ‖H_f,lin‖ equals x_b. The half-spaces are taken from
    pycapacity's ``hyper_plane_shift_method`` on B = J M⁺ with the gravity-shifted bounds, as its
    ``acceleration_polytope`` builds them: that function then also enumerates the vertices with
    qhull, which fails on the Panda's exactly degenerate polytope (k_1..k_6 in one hyperplane)."""
    from pycapacity.algorithms import hyper_plane_shift_method

    for robot in (load_robot("panda"), with_task(load_robot("ur5"), ["x", "y", "z"])):
        q = random_q(robot, 5, seed=12)
        d, rows = _rows(robot, q)
        cur = _curve(rows)
        peak = robot.actuators.peak_torque
        for k in range(len(q)):
            B = d.jacobian[k] @ np.linalg.pinv(d.mass_matrix[k])
            H, dd = hyper_plane_shift_method(B, -peak - d.gravity[k], peak - d.gravity[k])
            H, dd = np.asarray(H), np.asarray(dd).ravel()
            assert np.min(dd / np.linalg.norm(H[:, :3], axis=1)) == pytest.approx(cur.x_intercept[k], rel=1e-8)


def test_panda_structure():
    """Panda (flange): 16 facets (32 rows) in every sampled configuration: the 6 subsets that
    contain joints 1–6 minus one span the same plane (k_1..k_6 lie in a hyperplane: the body
    beyond joint 7 is balanced about its axis, so the moment along that axis moves joint 7
    only), handled as one facet whose only saturated actuator is joint 7."""
    robot = load_robot("panda")
    q = random_q(robot, 300, seed=13)
    _, rows = _rows(robot, q)
    assert np.all(rows.valid.sum(axis=1) == 32)
    F = rows.T.shape[1] // 2
    nsat = np.abs(rows.saturated[:, :F]).sum(axis=2)
    assert np.all((nsat == 2) | ((nsat == 1) & (rows.row_actuator[:, :F] == 6)))
    # duplicates equal their representative (up to round-off)
    for k in range(5):
        c = rows.canonical[k]
        np.testing.assert_allclose(rows.T[k], rows.T[k, c], rtol=1e-9)
        np.testing.assert_allclose(rows.A[k], rows.A[k, c], rtol=1e-9)


# ---------------------------------------------------------------- "dce" mode


@pytest.mark.parametrize("name", list(REDUNDANT))
def test_dce_mode_direct_and_inner(name):
    robot = REDUNDANT[name]()
    q = random_q(robot, 50, seed=14)
    d, ex = _rows(robot, q)
    _, dm = _rows(robot, q, mode="dce")
    G = robot.transmission
    rng = np.random.default_rng(3)
    model = robot.model.copy()  # rotor inertia as Pinocchio armature (G diagonal here)
    model.armature = np.diag(dyn.reflected_rotor_inertia(G, robot.actuators.rotor_inertia)).copy()
    for k in range(5):
        A, J = d.mass_matrix[k], d.jacobian[k]
        Lam = np.linalg.inv(J @ np.linalg.inv(A) @ J.T)
        E = np.linalg.inv(G).T @ J.T @ Lam
        np.testing.assert_allclose(dm.nu[k, : robot.n], E, rtol=1e-10, atol=1e-12 * np.abs(E).max())
        # physics: the torque E ϑ̇ + 𝔾 produces ϑ̇ at rest (forward dynamics by Pinocchio's ABA)
        acc = rng.standard_normal(J.shape[0])
        ups = E @ acc + dm.G[k, : robot.n]
        qdd = pin.aba(model, model.createData(), q[k], np.zeros(robot.n), G.T @ ups)
        np.testing.assert_allclose(J @ qdd, acc, rtol=1e-9, atol=1e-9)
    cx, cd = _curve(ex), _curve(dm)
    assert np.all(cd.x_intercept <= cx.x_intercept * (1 + 1e-12))
    if len(robot.task_rows) > robot.n_linear:
        assert np.all(cd.y_intercept <= cx.y_intercept * (1 + 1e-12))


# ---------------------------------------------------------------- velocity terms per facet


@pytest.mark.parametrize("name", ["panda", "ur5-xyz"])
def test_facet_coriolis_form_is_the_velocity_bias(name):
    """ϑᵀ H_ν ϑ = −ν·(J̇ q̇ − J A⁻¹ b(q̇)) with q̇ = J⁺ ϑ, b from Pinocchio's RNEA (no Christoffel
    symbols) and J̇ q̇ from the frame's classical acceleration at q̈ = 0."""
    robot = REDUNDANT[name]()
    q = random_q(robot, 4, seed=15)
    d, rows = _rows(robot, q, velocity=True)
    model, data = robot.model, robot.model.createData()
    F = rows.T.shape[1] // 2
    rng = np.random.default_rng(4)
    rws = list(robot.task_rows)
    for k in range(len(q)):
        A = d.mass_matrix[k]
        J = d.jacobian[k]
        for _ in range(3):
            th = rng.standard_normal(J.shape[0])
            qd = rows.J_inv[k] @ th
            np.testing.assert_allclose(J @ qd, th, rtol=1e-9, atol=1e-9)
            b = pin.rnea(model, data, q[k], qd, np.zeros(robot.n)) - pin.computeGeneralizedGravity(model, data, q[k])
            pin.forwardKinematics(model, data, q[k], qd, np.zeros(robot.n))
            pin.updateFramePlacements(model, data)
            a = pin.getFrameClassicalAcceleration(model, data, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
            jdqd = np.concatenate([a.linear, a.angular])[rws]
            bias = jdqd - J @ np.linalg.solve(A, b)
            ref = -rows.nu[k, :F] @ bias
            mine = np.einsum("i,fij,j->f", th, rows.H[k], th)
            np.testing.assert_allclose(mine, ref, rtol=1e-8, atol=1e-9 * np.abs(ref).max())


def test_speed_torque_bound_holds():
    """The torque capacity lost on each facet, Σ_j |ν·k_j| Υ_b,j |θ̇_j| / θ̇_max,j with θ̇ = G J⁺ ϑ,
    never exceeds 𝕊_ν (‖v‖, ‖ω‖) over sampled directions (equality for n = m is checked against
    the frozen S in test_square_arm_facets_are_dce_rows)."""
    robot = load_robot("panda")
    q = random_q(robot, 4, seed=16)
    d, rows = _rows(robot, q)
    Kall, _ = _kg(d, robot)
    a = robot.actuators
    c = a.peak_torque / a.max_speed
    rng = np.random.default_rng(5)
    for k in range(len(q)):
        dots = np.abs(rows.nu[k] @ Kall[k])  # (2F, n)
        for _ in range(200):
            v, w = rng.standard_normal(3), rng.standard_normal(3)
            sv, sw = rng.random(), rng.random()
            th = np.concatenate([sv * v / np.linalg.norm(v), sw * w / np.linalg.norm(w)])
            lost = dots @ (c * np.abs(robot.transmission @ rows.J_inv[k] @ th))
            assert np.all(lost <= rows.S_v[k] * sv + rows.S_w[k] * sw + 1e-9)


def test_facet_count_limit():
    with pytest.raises(fc.FacetCountError, match="not practical"):
        fc.check_size(14, 6)
    assert fc.check_size(7, 6) == 21
    assert fc.check_size(10, 6) == 252  # the largest 6-row arm accepted
    with pytest.raises(ValueError):
        fc.check_size(3, 4)


# ---------------------------------------------------------------- brute force: convex hull of the vertices


def _hull_facets(K, peak):
    """Distinct facets (unit normal, offset) of {K Υ : |Υ| <= Υ_b} from qhull on its 2ⁿ vertices."""
    from scipy.spatial import ConvexHull

    _, n = K.shape
    corners = np.array(np.meshgrid(*[[-1.0, 1.0]] * n, indexing="ij")).reshape(n, -1).T * peak
    hull = ConvexHull(corners @ K.T)
    eq = hull.equations  # a·x + b <= 0, ‖a‖ = 1
    planes = np.unique(np.round(np.hstack([eq[:, :-1], -eq[:, -1:]]), 8), axis=0)
    return planes


def _my_facets(K, peak):
    fac = fc.enumerate_facets(K[None], peak)
    nu = np.concatenate([fac.nu, -fac.nu], axis=1)[0]
    h = np.concatenate([fac.h, fac.h], axis=1)[0]
    keep = fac.valid[0]
    scale = np.linalg.norm(nu, axis=1)
    planes = np.hstack([nu / scale[:, None], (h / scale)[:, None]])[keep]
    return np.unique(np.round(planes, 8), axis=0), fac


@pytest.mark.parametrize("case", ["random-3x6", "random-6x7", "random-2x5", "parallel", "in-plane", "square"])
def test_facets_equal_convex_hull(case):
    rng = np.random.default_rng(zlib.crc32(case.encode()))
    peak = None
    if case.startswith("random"):
        m, n = map(int, case.split("-")[1].split("x"))
        K = rng.standard_normal((m, n))
    elif case == "parallel":  # k_1 ∥ k_0: subsets holding both are dependent
        K = rng.standard_normal((3, 5))
        K[:, 1] = -2.5 * K[:, 0]
    elif case == "in-plane":  # k_0..k_3 in the plane z = 0: one facet spanned by four generators
        K = rng.standard_normal((3, 6))
        K[2, :4] = 0.0
    else:
        K = rng.standard_normal((4, 4))
    _, n = K.shape
    peak = rng.uniform(0.5, 3.0, n)
    ref = _hull_facets(K, peak)
    mine, fac = _my_facets(K, peak)
    assert mine.shape == ref.shape
    np.testing.assert_allclose(mine, ref, atol=2e-8)
    # the saturated actuators are at a vertex of the facet: Υ_j = Υ_b,j sign(ν·k_j) attains h
    dots = fac.dots[0]
    np.testing.assert_allclose(np.abs(dots) @ peak, fac.h[0], rtol=1e-12)
    if case == "in-plane":
        z_up = np.flatnonzero((np.abs(fac.nu[0, :, :2]).max(axis=1) < 1e-12) & fac.valid[0, : fac.nu.shape[1]])
        assert z_up.size == 1  # one facet ±z, both signs
        assert set(np.flatnonzero(dots[z_up[0]])) == {4, 5}


def test_panda_q2_zero_parallel_generators():
    """Panda at q2 = 0 (joints 1 and 3 coaxial): k_1 ∥ k_2, so every subset holding both is
    dependent and the zonotope has 6 facet pairs (12 rows); its H-representation still equals
    the LP ray lengths."""
    robot = load_robot("panda")
    q = np.deg2rad([[0, 0, -150, -170, -150, 105, 45], [30, 0, 40, -90, 20, 60, -30]])
    d, rows = _rows(robot, q)
    assert np.all(rows.valid.sum(axis=1) == 12)
    Kall, grav = _kg(d, robot)
    rng = np.random.default_rng(6)
    for k in range(len(q)):
        for u in rng.standard_normal((20, 6)):
            u /= np.linalg.norm(u)
            t_lp, _ = _ray_lp(Kall[k], -grav[k], robot.actuators.peak_torque, u)
            nu_u = rows.nu[k] @ u
            t_f = np.min(np.where(nu_u > 0, rows.T[k] / np.where(nu_u > 0, nu_u, 1.0), np.inf))
            assert t_f == pytest.approx(t_lp, rel=1e-7)


def test_panda_performance_point_equals_lp():
    """Point p = (‖v̇‖, ‖ω̇‖) = (2 m/s², 20 rad/s²) scaled by α (seed 001 eq. 10–12): every LP
    direction (α·2 u_v, α·20 u_ω) is reachable, and along the limiting facet's direction the LP
    ray ends exactly at α; also with a force α·30 N in that facet's worst direction (the force
    is scaled with the point: its bias −J A⁻¹ Jᵀ 𝓕 joins the ray direction)."""
    from pipeline.model.levels import PerformancePoint

    robot = load_robot("panda")
    q = random_q(robot, 4, seed=17)
    rng = np.random.default_rng(7)
    for force in (0.0, 30.0):
        p = PerformancePoint(acc_lin=2.0, acc_ang=20.0, force=force, name="p")
        cap = evaluate(robot, q, velocity=False, points=(p,))
        d = cap.dynamics
        Kall, grav = _kg(d, robot)
        JAinv = np.swapaxes(np.linalg.solve(d.mass_matrix, np.swapaxes(d.jacobian, 1, 2)), 1, 2)
        res = cap.point_results[0]
        for k in range(len(q)):
            a, row = res.scale[k], res.row[k]
            nu = cap.dce.nu[k, row]
            Fdir = np.zeros(6)
            if force:  # the worst force for this facet: −(Λ⁻¹ν)_F direction, as 𝔽 assumes
                lf = (JAinv[k] @ d.jacobian[k].T @ nu)[:3]
                Fdir[:3] = force * lf / np.linalg.norm(lf)
            bias = -grav[k]
            w = np.concatenate([2.0 * nu[:3] / np.linalg.norm(nu[:3]), 20.0 * nu[3:] / np.linalg.norm(nu[3:])])
            t, _ = _ray_lp(Kall[k], bias, robot.actuators.peak_torque, w + JAinv[k] @ d.jacobian[k].T @ Fdir)
            assert t == pytest.approx(a, rel=1e-7)
            if not force:
                for _ in range(30):
                    v, om = rng.standard_normal(3), rng.standard_normal(3)
                    w = np.concatenate([2.0 * v / np.linalg.norm(v), 20.0 * om / np.linalg.norm(om)])
                    assert _ray_lp(Kall[k], bias, robot.actuators.peak_torque, w)[0] >= a * (1 - 1e-8)

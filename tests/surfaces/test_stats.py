"""Statistical hypersurfaces: against a direct numpy computation, the per-configuration minimum,
and the DCE on the boundary of a ray."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline.dce.capability import evaluate
from pipeline.dce.points import point_scale
from pipeline.errors import ConfigError
from pipeline.jobs.stats import run_stats, stats_markdown
from pipeline.model.config import load_config
from pipeline.model.levels import PerformancePoint
from pipeline.surfaces.moments import merge, partial_from, quantile_name
from pipeline.surfaces.rays import RayTerms, ray_directions, ray_distances, ray_points
from pipeline.surfaces.settings import HIST_BINS, StatsConfig, parse_stats_table
from tests.helpers import run_cli, small_config, small_run
from tests.tolerance import RTOL, assert_close, assert_frames_close, assert_label_within_tie


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stats")
    cfg, out = small_run(tmp)
    run_stats(out, scheduler="sync")
    return out, cfg


def direct(out: Path, cfg_path: Path, scfg: StatsConfig, set_name: str):
    """Distances (N, R) of the non-singular configurations of one set, computed in one batch."""
    cap = (
        pl.read_parquet(str(out / "capability" / "part-*.parquet"))
        .filter(pl.col("actuator_set") == set_name)
        .sort("config_id")
    )
    cfg = load_config("puma560", str(cfg_path))
    keep = cap.filter(~pl.col("singular"))
    q = keep.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    c = evaluate(cfg.robot, q, cfg.actuator_set(set_name), velocity=True)
    _, P, _ = ray_points(scfg)
    return keep, c, P, ray_distances(c, P)


def test_rays_cover_the_orthant_evenly_enough():
    d, tris = ray_directions(3, 500)
    assert len(d) >= 500 and np.all(d >= 0) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert tris.max() < len(d) and len(tris) == 31**2
    # angular nearest-neighbour spacing varies by less than 3x over the octant
    cos = d @ d.T
    np.fill_diagonal(cos, -1)
    nn = np.arccos(np.clip(cos.max(axis=1), -1, 1))
    assert nn.max() / nn.min() < 3
    d2, t2 = ray_directions(2, 50)
    assert len(d2) == 50 and len(t2) == 0 and np.allclose(d2[0], [1, 0]) and np.allclose(d2[-1], [0, 1])


def test_vectorised_rays_equal_evaluate_points(puma):
    q = np.radians([[0, 45, 0, 0, 45, 0], [0, -90, 90, 90, 90, 0]])
    scfg = StatsConfig()
    _, P, _ = ray_points(scfg)
    cap = evaluate(puma, q, velocity=True)
    dist = ray_distances(cap, P)
    for r in (0, 7, 100, len(P) // 2, len(P) - 1):
        pt = PerformancePoint(*P[r], name="r")
        ref = evaluate(puma, q, points=(pt,)).point_results[0].scale
        np.testing.assert_allclose(dist[:, r], ref, rtol=1e-12)


def test_statistics_equal_numpy(run):
    out, cfg = run
    st = pl.read_parquet(str(out / "stats" / "part-*.parquet"))
    scfg = StatsConfig()
    for s in ("original", "redesign_j3_half"):
        keep, _, _, D = direct(out, cfg, scfg, s)
        ss = st.filter(pl.col("actuator_set") == s).sort("ray")
        assert ss.height == D.shape[1] and (ss["n_configs"] == len(keep)).all() and (ss["n_excluded"] == 8).all()
        assert_close(ss["dist_min"], D.min(axis=0), what="dist_min")
        assert_close(ss["dist_max"], D.max(axis=0), what="dist_max")
        assert_close(ss["dist_mean"], D.mean(axis=0), what="dist_mean")
        np.testing.assert_allclose(ss["dist_std"], D.std(axis=0), rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(ss["dist_mean_plus_std"], D.mean(axis=0) + D.std(axis=0), rtol=1e-8)
        np.testing.assert_allclose(ss["dist_mean_minus_std"], D.mean(axis=0) - D.std(axis=0), rtol=1e-8, atol=1e-10)
        for q in (
            scfg.quantiles
        ):  # histogram quantiles: between the neighbouring order statistics, within one histogram bin (0.9 %)
            v = ss[f"dist_{quantile_name(q)}"].to_numpy()
            lo = np.quantile(D, q, axis=0, method="lower")
            hi = np.quantile(D, q, axis=0, method="higher")
            assert np.all(v >= lo * (1 - 9.1e-3)) and np.all(v <= hi * (1 + 9.1e-3))


def test_minimum_surface_is_the_per_configuration_minimum(run):
    out, cfg = run
    st = pl.read_parquet(str(out / "stats" / "part-original.parquet")).sort("ray")
    keep, _, _, D = direct(out, cfg, StatsConfig(), "original")
    ids = keep["config_id"].to_numpy()
    assert_argext_within_tie(st["argmin_config_id"].to_numpy(), ids, D, best="min")
    # the minimum surface lies on or inside every configuration's surface, and touches the argmin's
    assert np.all(st["dist_min"].to_numpy()[None, :] <= D * (1 + RTOL))
    rows = np.searchsorted(ids, st["argmin_config_id"].to_numpy())
    assert_close(D[rows, np.arange(D.shape[1])], st["dist_min"])


def assert_argext_within_tie(got: np.ndarray, ids: np.ndarray, D: np.ndarray, best: str) -> None:
    """Per ray, the reported arg-extremum configuration ``got`` (config ids) is the direct one or a
    near-tie of it: its distance D[·, ray] (D: configurations × rays) is the extremum within RTOL."""
    want = ids[D.argmin(axis=0) if best == "min" else D.argmax(axis=0)]
    for r in np.flatnonzero(got != want):
        values = dict(zip(ids.tolist(), D[:, r].tolist()))
        assert_label_within_tie(int(got[r]), int(want[r]), values, best=best, what=f"ray {r}")


def test_ray_distance_is_on_the_dce_boundary(run):
    out, cfg = run
    keep, c, P, D = direct(out, cfg, StatsConfig(), "original")
    rng = np.random.default_rng(3)
    for _ in range(12):
        i, r = rng.integers(len(keep)), rng.integers(P.shape[0])
        s = D[i, r]
        vd, wd, f, m, v, w = P[r]
        lin = c.dce.A[i, :, 0] * vd + c.dce.A[i, :, 1] * wd + c.S_v[i] * v + c.S_w[i] * w
        quad = c.C_v[i] * v * v
        on = lin * s + quad * s * s - c.dce.T[i]
        beyond = lin * s * 1.001 + quad * (s * 1.001) ** 2 - c.dce.T[i]
        assert np.all(on <= 1e-9 * np.abs(c.dce.T[i]).max())  # every row of the DCE holds on the boundary ...
        assert np.min(np.abs(on)) <= 1e-9 * np.abs(c.dce.T[i]).max()  # ... one is active ...
        assert np.any(beyond > 0)  # ... and is violated just beyond


def test_weights_and_other_section(tmp_path, run):
    out, _ = run
    extra = tmp_path / "stats.toml"
    extra.write_text(
        '[stats]\nsection = ["acc_lin", "force"]\nreference = { acc_lin = 5.0, force = 50.0 }\nrays = 40\n'
        'quantiles = [0.5]\nweights = "alpha_pct"\n'
    )
    run_stats(out, str(extra), scheduler="threads")
    st = pl.read_parquet(str(out / "stats" / "part-original.parquet")).sort("ray")
    assert st.height == 40 and {"dir_acc_lin", "dir_force", "ref_force", "dist_q50"} <= set(st.columns)
    assert pq.read_schema(out / "stats" / "part-original.parquet").field("ref_force").metadata[b"unit"] == b"N"
    cap = (
        pl.read_parquet(str(out / "capability" / "part-*.parquet"))
        .filter((pl.col("actuator_set") == "original") & ~pl.col("singular"))
        .sort("config_id")
    )
    scfg = parse_stats_table(
        {"section": ["acc_lin", "force"], "reference": {"acc_lin": 5.0, "force": 50.0}, "rays": 40}
    )
    cfg = load_config("puma560", str(small_config(tmp_path)))
    q = cap.select([f"q{i}" for i in range(1, 7)]).to_numpy()
    D = ray_distances(evaluate(cfg.robot, q, cfg.actuator_set("original"), velocity=False), ray_points(scfg)[1])
    w = cap["alpha_pct"].to_numpy()
    mean = np.average(D, axis=0, weights=w)
    np.testing.assert_allclose(st["dist_mean"], mean, rtol=1e-10)
    np.testing.assert_allclose(st["dist_std"], np.sqrt(np.average((D - mean) ** 2, axis=0, weights=w)), rtol=1e-8)
    run_stats(out, scheduler="sync")  # restore the default dataset for the other tests


def test_merge_is_exact_and_order_free():
    rng = np.random.default_rng(0)
    D, w = rng.uniform(0.1, 3, size=(50, 7)), rng.uniform(0, 2, size=50)
    ids = np.arange(50)
    whole = partial_from(D, w, ids, 0)
    parts = [partial_from(D[a:b], w[a:b], ids[a:b], 0) for a, b in ((0, 13), (13, 14), (14, 40), (40, 50))]
    m = merge(merge(parts[3], parts[0]), merge(parts[2], parts[1]))
    for k in ("W", "mean", "M2", "min", "max"):
        np.testing.assert_allclose(getattr(m, k), getattr(whole, k), rtol=1e-12)
    np.testing.assert_allclose(m.hist, whole.hist, rtol=1e-12)
    assert m.hist.shape == (7, HIST_BINS + 2)


@pytest.mark.parametrize(
    "table,key",
    [
        ({"section": ["acc_lin"]}, "stats.section"),
        ({"section": ["acc_lin", "nope"]}, "stats.section"),
        ({"section": ["vel_lin", "vel_ang"]}, "stats.section"),
        ({"reference": {"acc_lin": -1}}, "stats.reference.acc_lin"),
        ({"reference": {"moment": 1.0}}, "stats.reference"),
        ({"rays": 2}, "stats.rays"),
        ({"quantiles": [1.5]}, "stats.quantiles"),
        ({"weights": 3}, "stats.weights"),
        ({"colour": "red"}, "stats.colour"),  # the unknown key itself (issue 33)
    ],
)
def test_bad_stats_tables(table, key):
    with pytest.raises(ConfigError) as e:
        parse_stats_table(table, "x.toml")
    assert e.value.key == key and e.value.source == "x.toml"


def test_cli_errors_are_one_line_exit_2(tmp_path, run, capsys):
    from pipeline.cli import main

    out, _ = run
    bad = tmp_path / "bad.toml"
    bad.write_text('[stats]\nweights = "no_such_column"\n')
    with pytest.raises(SystemExit) as e:
        main(["stats", "puma560", "--out", str(out), "--config", str(bad)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "stats.weights" in err and "no_such_column" in err
    with pytest.raises(SystemExit) as e:
        main(["stats", "puma560", "--out", str(tmp_path / "missing")])
    assert e.value.code == 2


def test_schema_markdown_has_units():
    md = stats_markdown()
    assert "| `ref_acc_lin` | double | m/s^2 |" in md and "| `dist_mean_plus_std` |" in md


def test_pure_linear_robots_get_a_linear_default_section():
    assert parse_stats_table(None, "x.toml", angular=False).section == ("acc_lin", "force", "vel_lin")
    with pytest.raises(ConfigError) as e:
        parse_stats_table({"section": ["acc_lin", "acc_ang"]}, "x.toml", angular=False)
    assert e.value.key == "stats.section"


def test_rays_with_both_speeds_are_conservative(puma):
    """A ray with ‖v‖ and ‖ω‖ both nonzero uses the mixed Coriolis bound: at its distance s, every
    sampled velocity direction (exact quadratic forms H) still leaves every DCE row within 𝕋."""
    rng = np.random.default_rng(3)
    q = rng.uniform(-np.pi, np.pi, size=(40, 6))
    cap = evaluate(puma, q, velocity=True)
    P = np.array([[2.0, 0.0, 0.0, 0.0, 0.5, 1.0]])  # ‖v̇‖ m/s², ‖v‖ m/s, ‖ω‖ rad/s
    s = ray_distances(cap, P)[:, 0]
    keep = ~cap.dce.singular & np.isfinite(s) & (s > 0)
    assert keep.sum() > 20
    for k in np.nonzero(keep)[0]:
        sk = s[k] * (1 - 1e-9)
        lin = (cap.dce.A[k, :, 0] * P[0, 0] + cap.S_v[k] * P[0, 4] + cap.S_w[k] * P[0, 5]) * sk
        x = rng.normal(size=(2000, 3))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        y = rng.normal(size=(2000, 3))
        y /= np.linalg.norm(y, axis=1, keepdims=True)
        th = np.hstack([x * P[0, 4], y * P[0, 5]]) * sk  # ϑ = [v; ω]
        h = np.einsum("si,jil,sl->sj", th, cap.H[k], th)  # actuator torques h_j(ϑ)
        need = np.concatenate([h, -h], axis=1) + lin  # upper rows h_j, lower rows −h_j
        assert np.all(need <= cap.dce.T[k] + 1e-9 * np.abs(cap.dce.T[k]).max()), k
    # The per-unit terms alone (no cross term) would overstate some distances: the mixed bound is used.
    quad_naive = cap.C_v * P[0, 4] ** 2 + cap.C_w * P[0, 5] ** 2
    naive = point_scale(
        cap.dce.A[..., 0] * P[0, 0] + cap.S_v * P[0, 4] + cap.S_w * P[0, 5], quad_naive, cap.dce.T
    ).scale
    assert np.all(s[keep] <= naive[keep] * (1 + 1e-12))


def test_ray_inverse_scales_equal_point_scale_on_random_terms():
    """The rays' closed form (1/α of the smallest positive root) against point_scale, on random
    terms with negative ℂ rows (concave parabolas, some never binding), zero terms and a
    configuration whose gravity exceeds an actuator (some 𝕋 <= 0 -> distance 0)."""
    rng = np.random.default_rng(7)
    N, m = 300, 12
    A = rng.uniform(0, 2, (N, m, 2))
    F = rng.uniform(0, 2, (N, m, 2))
    T = rng.uniform(0.1, 3, (N, m))
    S_v, S_w = rng.uniform(0, 1, (N, m)), rng.uniform(0, 1, (N, m))
    C_v, C_w = rng.normal(0, 2, (N, m)), rng.normal(0, 2, (N, m))
    A[:5] = 0.0  # no acceleration term: the speed alone decides
    T[10, 3] = -0.5  # gravity beyond actuator 4
    terms = RayTerms(A, F, T, S_v, S_w, C_v, C_w, angular=True)
    scfg = parse_stats_table({"section": ["acc_lin", "acc_ang", "vel_lin"]}, "x", True)
    P = ray_points(scfg)[1]
    fast = ray_distances(terms, P)
    for r in range(0, len(P), 37):
        lin = A @ P[r, :2] + F @ P[r, 2:4] + S_v * P[r, 4] + S_w * P[r, 5]
        quad = C_v * P[r, 4] ** 2 + C_w * P[r, 5] ** 2
        ref = point_scale(lin, quad, T).scale
        assert np.array_equal(np.isinf(fast[:, r]), np.isinf(ref)) and fast[10, r] == ref[10] == 0.0
        fin = np.isfinite(ref)
        np.testing.assert_allclose(fast[fin, r], ref[fin], rtol=1e-12)
    assert np.isinf(fast).any() and (fast > 0).any()  # both kinds of rays occur


def test_stats_of_a_summary_map_equal_those_of_a_full_map(tmp_path, run):
    """A full map's stats read the stored ray terms; a summary map's evaluate the DCE again from
    q: the two paths give the same surfaces."""
    out, cfg = run
    summ = tmp_path / "summary"
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map

    run_map("puma560", str(cfg), summ, options=MapOptions(scheduler="sync", progress=False, summary_columns=True))
    run_stats(summ, scheduler="sync")
    a = pl.read_parquet(str(out / "stats" / "part-*.parquet")).sort("actuator_set", "ray")
    b = pl.read_parquet(str(summ / "stats" / "part-*.parquet")).sort("actuator_set", "ray")
    assert a.columns == b.columns and a.height == b.height
    labels = [c for c in a.columns if c.startswith("arg")]
    for s in ("original", "redesign_j3_half"):
        sa, sb = (x.filter(pl.col("actuator_set") == s) for x in (a, b))
        assert_frames_close(sa, sb, [c for c in a.columns if c not in labels])
        keep, _, _, D = direct(out, cfg, StatsConfig(), s)  # the distances that decide the labels
        ids = keep["config_id"].to_numpy()
        for c in labels:
            best = "min" if c.startswith("argmin") else "max"
            for got in (sa[c].to_numpy(), sb[c].to_numpy()):
                assert_argext_within_tie(got, ids, D, best)


def test_stored_ray_terms_of_a_redundant_arm_equal_its_evaluation(tmp_path, capsys):
    """The Panda's facet rows (2F of them, not 2n) read back from a full map give the stats of
    the same map evaluated again from q."""
    import re

    cfg = tmp_path / "panda.toml"
    assert run_cli(["init", "panda", "--to", str(cfg)], capsys)[0] == 0
    cfg.write_text(re.sub(r"^count = \d+", "count = 120", cfg.read_text(), flags=re.M))
    stats = {}
    for cols in ("full", "summary"):
        out = tmp_path / cols
        code, _, err = run_cli(["map", str(cfg), "--out", str(out), "--scheduler", "sync", "--columns", cols], capsys)
        assert code == 0, err
        run_stats(out, scheduler="sync")
        stats[cols] = pl.read_parquet(str(out / "stats" / "part-*.parquet")).sort("actuator_set", "ray")
    a, b = stats["full"], stats["summary"]
    assert a.height == b.height > 0
    for c in a.columns:
        if a[c].dtype == pl.Float64:
            np.testing.assert_allclose(a[c].to_numpy(), b[c].to_numpy(), rtol=1e-12, atol=0, err_msg=c)

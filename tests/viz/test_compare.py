"""``dcmap compare`` (pipeline/datasets/compare.py, pipeline/viz/compare.py), checked against a
direct Polars/numpy computation from the two sets' capability tables, and the seed 000 redesign
(issue 27, Done when: α 39.1 → 78.5 %, median α ratio 2.01)."""

from __future__ import annotations

import json
import shutil

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from tests.helpers import ok, run_cli

A, B = "original", "redesign_j3_half"
QS = ["acc_lin_max", "acc_ang_max", "force_max", "moment_max", "alpha_pct", "point_p1_scale", "payload_max_p1"]


def main(argv: list) -> str:
    """``python -m pipeline ARGV`` in-process (:func:`run_cli`); fails unless it exits 0; its stdout."""
    return ok(run_cli(argv)).stdout


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The PUMA 560 map (seed 001 Table 1, both sets of configs/puma560.toml) with its stats."""
    out = tmp_path_factory.mktemp("cmp") / "puma560"
    main(["map", "puma560", "--out", out, "--scheduler", "sync", "-q"])
    main(["stats", "puma560", "--out", out, "-q"])
    return out


@pytest.fixture(scope="module")
def compared(run):
    """The JSON of `compare OUT --sets original,redesign_j3_half --json` and the compare/ frame."""
    doc = json.loads(main(["compare", run, "--sets", f"{A},{B}", "--json", "--config-id", "67"]))
    return doc, pl.read_parquet(run / "compare" / f"part-{A}--{B}.parquet")


def direct(run) -> pl.DataFrame:
    """Set A joined with set B on config_id, read straight from capability/ (independent code)."""
    cap = pl.read_parquet(str(run / "capability" / "*.parquet"))
    a = cap.filter(pl.col("actuator_set") == A).select("config_id", *QS, "limiting_lin", "limiting_force")
    b = cap.filter(pl.col("actuator_set") == B).select("config_id", *QS, "limiting_lin", "limiting_force")
    return a.join(b, on="config_id", suffix="_B").sort("config_id")


def test_seed000_redesign_done_when(compared):
    """A configuration whose α goes 39.1 → 78.5 % and a median α ratio of 2.01 over both α > 0."""
    doc, frame = compared
    median = doc["quantities"]["alpha_pct"]["ratio"]["median"]  # key path: alpha, median, ratio
    assert median == pytest.approx(2.01, abs=0.005)
    hit = frame.filter(((pl.col("alpha_pct_a") - 39.1).abs() <= 0.05) & ((pl.col("alpha_pct_b") - 78.5).abs() <= 0.05))
    assert hit.height >= 1 and 67 in hit["config_id"].to_list()
    shown = doc["configurations_shown"][0]
    assert shown["config_id"] == 67
    assert shown["alpha_pct"]["a"] == pytest.approx(39.1, abs=0.05)
    assert shown["alpha_pct"]["b"] == pytest.approx(78.5, abs=0.05)


def test_per_configuration_columns_equal_a_direct_computation(run, compared):
    _, frame = compared
    d = direct(run)
    assert frame["config_id"].to_list() == d["config_id"].to_list() and frame.height == 480
    for q in QS:
        x, y = d[q].cast(pl.Float64).to_numpy(), d[f"{q}_B"].cast(pl.Float64).to_numpy()
        fin = np.isfinite(x) & np.isfinite(y)
        want_diff = np.where(fin, y - x, np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            want_ratio = np.where(fin & (x > 0), y / x, np.nan)
        np.testing.assert_array_equal(frame[f"{q}_a"].to_numpy(), x)
        np.testing.assert_allclose(frame[f"{q}_diff"].fill_null(np.nan).to_numpy(), want_diff, rtol=1e-15)
        np.testing.assert_allclose(frame[f"{q}_ratio"].fill_null(np.nan).to_numpy(), want_ratio, rtol=1e-15)
    for c in ("limiting_lin", "limiting_force"):
        want = d[c].to_numpy() != d[f"{c}_B"].to_numpy()
        np.testing.assert_array_equal(frame[f"{c}_changed"].to_numpy(), want)


def test_summary_equals_a_direct_computation(run, compared):
    doc, _ = compared
    d = direct(run)
    tol = doc["tolerance"]
    assert tol == 0.01 and doc["configurations"] == 480
    for q in QS:
        s = doc["quantities"][q]
        x, y = d[q].cast(pl.Float64).to_numpy(), d[f"{q}_B"].cast(pl.Float64).to_numpy()
        ok = ~np.isnan(x) & ~np.isnan(y)
        x_, y_ = x[ok], y[ok]
        assert s["n_compared"] == ok.sum()
        assert s["improved"]["count"] == np.sum(y_ > x_ * (1 + tol))
        assert s["worsened"]["count"] == np.sum(y_ < x_ * (1 - tol))
        assert s["improved"]["share"] == pytest.approx(np.mean(y_ > x_ * (1 + tol)))
        fin = np.isfinite(x) & np.isfinite(y) & (x > 0)
        r = y[fin] / x[fin]
        assert s["ratio"]["n"] == r.size
        if r.size:
            assert s["ratio"]["median"] == pytest.approx(np.median(r), rel=1e-12)
            for level in (0.05, 0.25, 0.75, 0.95):
                key = f"q{round(100 * level):02d}"
                assert s["ratio"][key] == pytest.approx(np.quantile(r, level), rel=1e-12), (q, key)
        # the worst case of each set: min over configurations and where (the smallest id among
        # the values within 1e-9 of the minimum: ties of symmetric configurations, up to round-off)
        ids = d["config_id"].to_numpy()
        for side, v, other in (("a", x, y), ("b", y, x)):
            fin = np.isfinite(v)
            lo = v[fin].min()
            k = np.flatnonzero(fin & (np.abs(v - lo) <= 1e-9 * abs(lo)))
            k = k[np.argmin(ids[k])]
            w = s["worst_case"][side]
            assert w["value"] == pytest.approx(v[k]) and w["config_id"] == ids[k]
            assert w["other"] == pytest.approx(other[k])
    # α ratio over the rows where both α > 0
    x, y = d["alpha_pct"].to_numpy(), d["alpha_pct_B"].to_numpy()
    both = (x > 0) & (y > 0)
    assert doc["quantities"]["alpha_pct"]["ratio"]["median"] == pytest.approx(np.median(y[both] / x[both]), rel=1e-12)
    lim = doc["limiting"]["limiting_lin"]
    changed = d["limiting_lin"].to_numpy() != d["limiting_lin_B"].to_numpy()
    assert lim["changed"] == changed.sum() == 192
    assert lim["transitions"] == [{"a": 2, "b": 3, "count": 192}]


def test_compare_dataset_units_provenance_and_figures(run, compared):
    doc, _ = compared
    part = run / "compare" / f"part-{A}--{B}.parquet"
    schema = pq.read_schema(part)
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in schema}
    assert units["alpha_pct_a"] == "%" and units["alpha_pct_ratio"] == "-" and units["force_max_diff"] == "N"
    assert units["acc_lin_max_b"] == "m/s^2" and units["payload_max_p1_diff"] == "kg"
    man = json.loads((run / "manifest.json").read_text())
    meta = schema.metadata
    assert meta[b"dcmap.fingerprint"].decode() == man["fingerprint"] and len(meta[b"dcmap.settings_hash"]) == 16
    assert meta[b"dcmap.dataset"] == b"compare"
    summary = json.loads((run / "compare" / f"summary-{A}--{B}.json").read_text())
    assert summary["provenance"]["map_fingerprint"] == man["fingerprint"]
    names = {p.name for p in (run / "compare").iterdir()}
    assert f"ratio_hist_{A}--{B}.png" in names and f"hypersurface_{A}--{B}_acc_lin_acc_ang.png" in names
    assert set(summary["figures"]) <= names and len(summary["figures"]) == 8  # 1 + 3 planes, png + svg


def test_two_runs_of_the_same_grid_equal_the_one_run_comparison(run, compared, tmp_path, capsys):
    _, frame = compared
    other = tmp_path / "redesign"
    code, _, err = run_cli(["map", "puma560", "--out", other, "--actuators", B, "--scheduler", "sync", "-q"], capsys)
    assert code == 0, err
    code, text, err = run_cli(["compare", run, other, "--sets", f"{A},{B}", "--json", "--no-figures"], capsys)
    assert code == 0, err
    doc = json.loads(text)
    assert doc["b"]["label"] == f"redesign.{B}"
    two = pl.read_parquet(run / "compare" / f"part-puma560.{A}--redesign.{B}.parquet")
    cols = [c for c in frame.columns if c not in ("set_a", "set_b")]
    assert two.select(cols).equals(frame.select(cols))
    # verify: the comparison is stale once the second run holds another map
    code, _, err = run_cli(["verify", "puma560", "--out", run], capsys)
    assert code == 0, err
    shutil.rmtree(other)
    code, _, err = run_cli(["verify", "puma560", "--out", run], capsys)
    assert code == 1 and f"the compared run {other} is gone" in err, err
    for p in (run / "compare").glob("*redesign.*"):
        p.unlink()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--sets", "original,nope"], "unknown actuator set 'nope'"),
        (["--sets", "original"], "expected two actuator set names"),
        (["--sets", "original,original"], "two different actuator sets"),
        (["--tolerance", "1.5"], "relative tolerance"),
        (["--config-id", "99999"], "configuration 99999 is not in the comparison"),
    ],
)
def test_bad_input_is_one_error_line_exit_2(run, capsys, args, words):
    code, _, err = run_cli(["compare", run, "--no-figures", *args], capsys)
    assert code == 2 and err.startswith("error: ") and words in err and "Traceback" not in err, err


def test_another_grid_or_robot_is_refused(run, tmp_path, capsys):
    other = tmp_path / "planar3"
    code, _, err = run_cli(["map", "planar3", "--out", other, "--scheduler", "sync", "-q"], capsys)
    assert code == 0, err
    code, _, err = run_cli(["compare", run, other], capsys)
    assert code == 2 and "another robot" in err and err.count("\n") <= 2, err
    # the same robot on another grid: a copy whose manifest records another grid fingerprint
    grid = tmp_path / "grid"
    shutil.copytree(run, grid, ignore=shutil.ignore_patterns("compare", "stats"))
    man = json.loads((grid / "manifest.json").read_text())
    man["fingerprint_parts"]["config.grid"] = "0" * 64
    (grid / "manifest.json").write_text(json.dumps(man))
    code, _, err = run_cli(["compare", run, grid], capsys)
    assert code == 2 and "another grid (config.grid differ)" in err, err


def test_compare_is_a_derived_output(run, tmp_path, capsys):
    """verify reports a compare/ of another map run as stale; --overwrite of the unchanged run
    refuses those parts (another fingerprint: not provably this run's), and once they are the
    run's again deletes nothing (issue 32)."""
    out = tmp_path / "p"
    shutil.copytree(run, out)
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 0, err
    man = json.loads((out / "manifest.json").read_text())
    fp = man["fingerprint"]
    stamped = sorted((out / "compare").glob("part-*.parquet"))
    for p in stamped:  # stamp it as built from another run
        t = pq.read_table(p)
        meta = dict(t.schema.metadata)
        meta[b"dcmap.fingerprint"] = b"f" * 64
        pq.write_table(t.replace_schema_metadata(meta), p)
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 1 and f"{out / 'compare'}: stale derived output" in err and "compare" in err, err
    assert fp != "f" * 64
    code, _, err = run_cli(["map", "puma560", "--out", out, "--overwrite", "--scheduler", "sync", "-q"], capsys)
    assert code == 2 and "not a file dcmap wrote for this run" in err and str(stamped[0]) in err, err
    assert all(p.exists() for p in stamped)
    for p in stamped:  # the run's fingerprint again
        t = pq.read_table(p)
        pq.write_table(t.replace_schema_metadata(dict(t.schema.metadata) | {b"dcmap.fingerprint": fp.encode()}), p)
    code, _, err = run_cli(["map", "puma560", "--out", out, "--overwrite", "--scheduler", "sync", "-q"], capsys)
    assert code == 0, err
    assert all(p.exists() for p in stamped)  # an unchanged run: --overwrite deletes nothing

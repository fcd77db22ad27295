"""The Rerun recording, read back with Rerun's own 0.41 reader (rerun.chunk.RrdReader) and the
``rerun rrd verify`` CLI, checked against the datasets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.viz.recording import read_recording, run_record
from pipeline.hypersurface.rays import ray_directions
from pipeline.jobs.stats import run_stats
from tests.helpers import make_small_run

SETS = ("original", "redesign_j3_half")


@pytest.fixture(scope="module")
def rec(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    out, _ = make_small_run(tmp)
    run_stats(out, scheduler="sync")
    s = run_record(out)
    return out, s, read_recording(s.path)


def rows(batches, column: str, timeline: str | None = "config") -> list:
    """Values of one component over every chunk of an entity, sorted by the timeline."""
    got = []
    for b in batches:
        if column not in b.schema.names:
            continue
        vals = b.column(column).to_pylist()
        keys = b.column(timeline).to_pylist() if timeline and timeline in b.schema.names else [None] * len(vals)
        got += [(k, v) for k, v in zip(keys, vals) if v is not None]
    if timeline:
        got = sorted((kv for kv in got if kv[0] is not None), key=lambda kv: kv[0])
    return got


def test_entity_paths(rec):
    _, s, r = rec
    want = {"/about", "/dcc/axes", "/hypersurface/axes", "/robot/links", "/robot/op_point"}
    for set_ in SETS:
        want |= {f"/dcc/{set_}", f"/workspace/{set_}/alpha_pct", f"/workspace/{set_}/acc_lin_b"}
        want |= {f"/robot/worst/{set_}/{k}" for k in ("acc_lin", "acc_ang", "force", "moment")}
        want |= {f"/timeseries/{k}/{set_}" for k in ("alpha_pct", "acc_lin_b", "acc_ang_b")}
        want |= {f"/hypersurface/{set_}/{k}" for k in ("min", "mean_minus_std", "mean", "mean_plus_std", "max")}
    assert want <= set(r)
    assert {"/" + e for e in s.entities} == want
    assert s.path.name == "puma560.rrd" and s.configs == 24


def test_counts_and_values_match_the_datasets(rec):
    out, _, r = rec
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).sort(["actuator_set", "config_id"])
    dcc = pl.read_parquet(str(out / "dcc" / "part-*.parquet")).filter(pl.col("level") == "rest")
    ids = cap.filter(pl.col("actuator_set") == "original")["config_id"].to_list()
    links = rows(r["/robot/links"], "LineStrips3D:strips")
    assert [k for k, _ in links] == ids
    assert all(len(v) == 1 and len(v[0]) == 6 + 2 for _, v in links)  # base, 6 joints, operational point
    for set_ in SETS:
        c = cap.filter(pl.col("actuator_set") == set_)
        alpha = rows(r[f"/timeseries/alpha_pct/{set_}"], "Scalars:scalars")
        assert [k for k, _ in alpha] == ids
        np.testing.assert_allclose([v[0] for _, v in alpha], c["alpha_pct"].to_numpy())
        acc = rows(r[f"/timeseries/acc_lin_b/{set_}"], "Scalars:scalars")
        np.testing.assert_allclose([v[0] for _, v in acc], c["acc_lin_max"].to_numpy())
        cloud = rows(r[f"/workspace/{set_}/alpha_pct"], "Points3D:positions", None)
        np.testing.assert_allclose(np.array(cloud[0][1]), c.select("op_x", "op_y", "op_z").to_numpy(), atol=1e-6)
        strips = rows(r[f"/dcc/{set_}"], "LineStrips2D:strips")
        labels = dict(rows(r[f"/dcc/{set_}"], "LineStrips2D:labels"))
        assert [k for k, _ in strips] == ids
        for (cid, segs), n_seg in zip(strips, c["n_segments"].to_list()):
            assert len(segs) == n_seg
            d = dcc.filter((pl.col("actuator_set") == set_) & (pl.col("config_id") == cid)).sort("segment")
            assert labels[cid] == [f"{set_}: A{a} {b}" for a, b in zip(d["actuator"], d["bound"])]
        arrows = dict(rows(r[f"/robot/worst/{set_}/acc_lin"], "Arrows3D:labels"))
        for cid, lim, bnd in c.select("config_id", "limiting_lin", "limiting_lin_bound").iter_rows():
            if lim is not None and lim > 0:
                assert arrows[cid] == [f"{set_} acc_lin: actuator {lim} ({bnd})"]


def test_hypersurface_meshes(rec):
    out, _, r = rec
    st = pl.read_parquet(str(out / "stats" / "part-original.parquet")).sort("ray")
    d, tris = ray_directions(3, 500)
    for stat in ("min", "mean", "max"):
        b = r[f"/hypersurface/original/{stat}"]
        pos = np.array(rows(b, "Mesh3D:vertex_positions", None)[0][1])
        tri = np.array(rows(b, "Mesh3D:triangle_indices", None)[0][1])
        assert pos.shape == (st.height, 3) and tri.shape == tris.shape
        np.testing.assert_allclose(pos, st[f"dist_{stat}"].to_numpy()[:, None] * d, rtol=1e-6, atol=1e-7)
    labels = rows(r["/hypersurface/axes"], "Arrows3D:labels", None)[0][1]
    assert labels == ["|v'| [x 10 m/s^2]", "|w'| [x 100 rad/s^2]", "|v| [x 1 m/s]"]


def test_rerun_verify_and_blueprint(rec):
    _, s, _ = rec
    exe = Path(sys.executable).with_name("rerun")
    res = subprocess.run([str(exe), "rrd", "verify", str(s.path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    from rerun.chunk import RrdReader

    reader = RrdReader(str(s.path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_show_without_display_prints_the_path(rec, monkeypatch, capsys):
    from pipeline.cli import main

    out, s, _ = rec
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    main(["show", "puma560", "--out", str(out)])
    text = capsys.readouterr().out
    assert "no display" in text and str(s.path.resolve()) in text


def test_record_without_map_is_a_one_line_error(tmp_path, capsys):
    from pipeline.cli import main

    with pytest.raises(SystemExit) as e:
        main(["record", "puma560", "--out", str(tmp_path)])
    assert e.value.code == 2 and capsys.readouterr().err.count("\n") == 1

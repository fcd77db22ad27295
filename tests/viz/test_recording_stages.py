"""Each stage of the map and selection recordings alone: logged into a real Rerun recording
(rerun-sdk 0.41, saved to a file), read back with Rerun's own reader and checked against the
capability rows it comes from (pipeline.evaluate on three configurations) or an independent
computation. Rerun stores positions, vectors and scalars as float32: compared at that precision."""

from __future__ import annotations

import matplotlib
import numpy as np
import polars as pl
import pytest
import rerun as rr

import pipeline
from pipeline.model.levels import PerformancePoint
from pipeline.surfaces.settings import parse_stats_table
from pipeline.viz.arrows import WORST, arrow_columns, send_arrows, worst_rows
from pipeline.viz.blueprints import blueprint, selection_blueprint
from pipeline.viz.clouds import log_clouds, log_payload_cloud
from pipeline.viz.curves import dcc_columns, log_dcc_axes
from pipeline.viz.hypersurfaces import STAT_SURFACES, log_hypersurfaces
from pipeline.viz.recording import read_recording
from pipeline.viz.selection_recording import selection_points
from pipeline.viz.series import log_series_styles, send_series, series_names
from pipeline.viz.stream import Stream
from tests.helpers.recordings import TAB10_HEX, rgba, rows

F32 = {"rtol": 2e-7, "atol": 1e-7}  # float32 storage: half an ulp relative, and an ulp near 0
Q3 = np.array([[0, 0.3, 0.5, 0, 0.7, 0], [0.1, -0.5, 0.2, 0.3, 0.4, 0.5], [0, 0, 0, 0, 0, 0]])  # the last singular


@pytest.fixture
def record(tmp_path):
    """``record(stage)``: run ``stage(stream)`` on a new recording saved to a file, return it read back."""

    def run(stage, layout=None) -> dict:
        path = tmp_path / "stage.rrd"
        rec = rr.RecordingStream("dcmap-test", recording_id="stage", send_properties=False)
        rec.save(str(path), default_blueprint=layout)
        stream = Stream(rec)
        stage(stream)
        rec.flush()
        rec.disconnect()
        got = read_recording(path)
        assert {e.lstrip("/") for e in got} == stream.entities  # the stream lists what it logged
        return got

    return run


@pytest.fixture(scope="module")
def caps():
    """Three capability rows of the PUMA 560 (config ids 3, 5, 7), the third at the wrist singularity."""
    from pipeline.model.robot import load_robot

    f = pipeline.evaluate(load_robot("puma560"), Q3).to_polars()
    f = f.with_columns(config_id=pl.Series([3, 5, 7]))
    assert f["singular"].to_list() == [False, False, True] and f["limiting_lin"][2] is None
    return f


def _color(lim) -> int:
    return rgba(TAB10_HEX[(lim - 1) % 10]) if lim is not None and lim > 0 else rgba("a0a0a0")


def test_arrows_stage_is_the_worst_case_rows(record, caps):
    r = record(lambda st: send_arrows(st, "original", caps, worst_rows(True)))
    assert set(r) == {f"/robot/worst/original/{w[0]}" for w in WORST}
    op = caps.select("op_x", "op_y", "op_z").to_numpy()
    for name, w, lim, bnd, _ in WORST:
        e = r[f"/robot/worst/original/{name}"]
        assert [k for k, _ in rows(e, "Arrows3D:vectors")] == [3, 5, 7]
        vec = np.array([v[0] for _, v in rows(e, "Arrows3D:vectors")])
        want = np.nan_to_num(caps.select(f"{w}_x", f"{w}_y", f"{w}_z").to_numpy()) * 0.25
        np.testing.assert_allclose(vec, want, **F32)
        np.testing.assert_allclose(np.array([v[0] for _, v in rows(e, "Arrows3D:origins")]), op, **F32)
        norms = np.linalg.norm(vec, axis=1)
        np.testing.assert_allclose(norms[:2], 0.25, rtol=1e-6)  # unit directions, drawn 0.25 m long
        lims = caps[lim].to_list()
        bnds = caps[bnd].to_list() if bnd else [None] * 3
        assert [v[0] for _, v in rows(e, "Arrows3D:colors")] == [_color(x) for x in lims]
        assert [v[0] for _, v in rows(e, "Arrows3D:labels")] == [
            f"original {name}: -"
            if x is None or x <= 0
            else f"original {name}: actuator {x}" + (f" ({b})" if bnd else "")
            for x, b in zip(lims, bnds)
        ]


def test_arrows_without_angular_rows_and_their_columns():
    assert [w[0] for w in worst_rows(False)] == ["acc_lin", "force"]
    cols = arrow_columns(worst_rows(False))
    assert cols == [
        *[f"worst_acc_lin_{a}" for a in "xyz"],
        *[f"worst_force_{a}" for a in "xyz"],
        "limiting_lin",
        "limiting_lin_bound",
        "limiting_force",
    ]


def test_series_stage_is_the_capability_columns(record, caps):
    def stage(st):
        log_series_styles(st, "original", (1, 2, 3), True)
        send_series(st, "original", caps, True)

    r = record(stage)
    assert (
        series_names(True) == ["alpha_pct", "acc_lin_b", "acc_ang_b"] and series_names(False) == series_names(True)[:2]
    )
    for name, col, unit in (
        ("alpha_pct", "alpha_pct", "%"),
        ("acc_lin_b", "acc_lin_max", "m/s^2"),
        ("acc_ang_b", "acc_ang_max", "rad/s^2"),
    ):
        e = r[f"/timeseries/{name}/original"]
        got = rows(e, "Scalars:scalars")
        assert [k for k, _ in got] == [3, 5, 7]
        np.testing.assert_allclose([v[0] for _, v in got], np.nan_to_num(caps[col].to_numpy()), **F32)
        assert rows(e, "SeriesLines:names", None)[0][1] == [f"original [{unit}]"]


def test_curves_stage_draws_the_segments_over_the_reference(record, caps):
    """Angular rows: each config's segments (acc_lin, -acc_ang) / ref, one strip each, coloured and
    labelled by actuator and bound; without them, the interval [0, ‖v̇‖_b / ref] on the x axis."""
    segs = pl.DataFrame(
        {
            "config_id": [3, 3, 5, 7, 7, 7],
            "segment": [0, 1, 0, 0, 1, 2],
            "acc_lin_0": [0.0, 4.0, 1.0, 0.0, 2.0, 3.0],
            "acc_ang_0": [50.0, 20.0, 10.0, 0.0, 5.0, 6.0],
            "acc_lin_1": [4.0, 8.0, 2.0, 2.0, 3.0, 0.0],
            "acc_ang_1": [20.0, 0.0, 0.0, 5.0, 6.0, 0.0],
            "actuator": [1, 3, 2, 12, 1, 4],
            "bound": ["upper", "lower", "upper", "lower", "upper", "lower"],
        }
    )

    def stage(st):
        log_dcc_axes(st, 10.0, 100.0)
        st.send("dcc/a", caps["config_id"].to_numpy(), dcc_columns(caps, segs, "a", True, 10.0, 100.0, 0))
        st.send("dcc/b", caps["config_id"].to_numpy(), dcc_columns(caps, None, "b", False, 5.0, 100.0, 1))

    r = record(stage)
    assert rows(r["/dcc/axes"], "LineStrips2D:labels", None)[0][1] == ["|v'| [x 10 m/s^2]", "|w'| [x 100 rad/s^2]"]
    strips = rows(r["/dcc/a"], "LineStrips2D:strips")
    assert [k for k, _ in strips] == [3, 5, 7]
    for cid, got in strips:
        d = segs.filter(pl.col("config_id") == cid)
        want = [
            [[a / 10, -b / 100], [c / 10, -e / 100]]
            for a, b, c, e in d.select(pl.all().exclude("config_id", "segment", "actuator", "bound")).iter_rows()
        ]
        np.testing.assert_allclose(np.array(got), np.array(want), **F32)
    labels = dict(rows(r["/dcc/a"], "LineStrips2D:labels"))
    colors = dict(rows(r["/dcc/a"], "LineStrips2D:colors"))
    assert labels[7] == ["a: A12 lower", "a: A1 upper", "a: A4 lower"]
    assert colors[7] == [_color(12), _color(1), _color(4)]  # tab10 wraps: actuator 12 is colour 2
    radii = dict(rows(r["/dcc/a"], "LineStrips2D:radii"))
    assert radii[3] == pytest.approx([0.006, 0.006])  # the first actuator set is drawn thicker
    one = rows(r["/dcc/b"], "LineStrips2D:strips")
    for (_, got), acc in zip(one, caps["acc_lin_max"]):
        np.testing.assert_allclose(np.array(got), [[[0, 0], [acc / 5, 0]]], **F32)
    assert [v for _, v in rows(r["/dcc/b"], "LineStrips2D:labels")][2] == ["b |v'|_b: -"]  # singular: nothing limits


def test_clouds_stage_colours_the_points(record, caps):
    pts = caps.select("op_x", "op_y", "op_z").to_numpy()
    alpha = np.array([10.0, 30.0, 20.0])
    payload = [2.5, None, 7.0]

    def stage(st):
        log_clouds(st, "original", pts, alpha, np.array([1.0, 2.0, 3.0]))
        log_payload_cloud(st, "original", pts, "payload_max_hold", payload)

    r = record(stage)
    assert set(r) == {f"/workspace/original/{k}" for k in ("alpha_pct", "acc_lin_b", "payload_max_hold")}
    for k in ("alpha_pct", "acc_lin_b", "payload_max_hold"):
        np.testing.assert_allclose(
            np.array(rows(r[f"/workspace/original/{k}"], "Points3D:positions", None)[0][1]), pts, **F32
        )

    def packed(name: str, t: float) -> int:
        c = (np.array(matplotlib.colormaps[name](t)) * 255).astype(np.uint8)
        return int.from_bytes(bytes(c), "big")

    # values scaled to their range [min, max] -> [0, 1] of the colour map
    assert rows(r["/workspace/original/alpha_pct"], "Points3D:colors", None)[0][1] == [
        packed("viridis", t) for t in (0.0, 1.0, 0.5)
    ]
    assert rows(r["/workspace/original/acc_lin_b"], "Points3D:colors", None)[0][1] == [
        packed("plasma", t) for t in (0.0, 0.5, 1.0)
    ]
    e = r["/workspace/original/payload_max_hold"]
    assert rows(e, "Points3D:colors", None)[0][1] == [packed("viridis", 0.0), rgba("a0a0a0"), packed("viridis", 1.0)]
    assert rows(e, "Points3D:labels", None)[0][1] == [
        "hold m_max 2.5 kg",
        "hold m_max: no feasible payload",
        "hold m_max 7 kg",
    ]


def test_hypersurfaces_stage_is_distance_times_direction(record):
    """Vertex r = dist_r · dir_r (an infinite distance drawn at the largest finite one); an actuator
    set without stats rows has no surface."""
    scfg = parse_stats_table({"section": ["acc_lin", "acc_ang"], "rays": 5}, "test")
    phi = np.linspace(0, np.pi / 2, 5)
    dirs = np.column_stack([np.cos(phi), np.sin(phi)])
    dist = np.array([1.0, 2.0, np.inf, 0.5, 3.0])
    st = pl.DataFrame(
        {
            "actuator_set": ["a"] * 5,
            "ray": [4, 3, 2, 1, 0],  # unsorted: the stage sorts by ray
            "dir_acc_lin": dirs[::-1, 0],
            "dir_acc_ang": dirs[::-1, 1],
            **{f"dist_{s}": dist[::-1] * (1 + i) for i, s in enumerate(STAT_SURFACES)},
        }
    )
    r = record(lambda s: log_hypersurfaces(s, st, scfg, ["a", "b"]))
    assert set(r) == {"/hypersurface/axes", *[f"/hypersurface/a/{s}" for s in STAT_SURFACES]}
    for i, s in enumerate(STAT_SURFACES):
        strip = np.array(rows(r[f"/hypersurface/a/{s}"], "LineStrips3D:strips", None)[0][1][0])
        d = np.where(np.isfinite(dist), dist, 3.0) * (1 + i)
        np.testing.assert_allclose(strip, np.column_stack([d[:, None] * dirs, np.zeros(5)]), **F32)
        assert rows(r[f"/hypersurface/a/{s}"], "LineStrips3D:labels", None)[0][1] == [s]
    assert rows(r["/hypersurface/axes"], "Arrows3D:labels", None)[0][1] == ["|v'| [x 10 m/s^2]", "|w'| [x 100 rad/s^2]"]


def test_blueprints_are_saved_with_the_recording(tmp_path):
    from rerun.chunk import RrdReader

    for layout in (blueprint(["a", "b"], "base_link", True, ("payload_max_hold",)), selection_blueprint()):
        path = tmp_path / "layout.rrd"
        rec = rr.RecordingStream("dcmap-test", recording_id="layout", send_properties=False)
        rec.save(str(path), default_blueprint=layout)
        rec.log("about", rr.TextDocument("x"), static=True)
        rec.flush()
        rec.disconnect()
        reader = RrdReader(str(path))
        assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_selection_points_are_si_over_reference():
    scfg = parse_stats_table(None, "test")  # acc_lin / 10, acc_ang / 100, vel_lin / 1
    pts = (PerformancePoint(5.0, 50.0, 0.0, 0.0, 0.2, 0.0, name="p1"), PerformancePoint(2.0, 0.0, 30.0, name="p2"))
    pos, labels = selection_points(pts, scfg, [("original", np.array([0.5, 2.0])), ("heuristic", np.array([1.0, 4.0]))])
    np.testing.assert_allclose(pos, [[0.5, 0.5, 0.2], [0.2, 0.0, 0.0]], rtol=1e-12)
    assert labels[0] == "p1: |v'| 5 m/s^2, |w'| 50 rad/s^2, |v| 0.2 m/s; alpha original 0.5, heuristic 1"
    assert labels[1].startswith("p2: |v'| 2 m/s^2 (off-section, not drawn: ") and "30 N" in labels[1]
    assert labels[1].endswith("; alpha original 2, heuristic 4")

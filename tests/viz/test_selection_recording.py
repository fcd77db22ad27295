"""The Rerun recording of ``select`` (outputs/ROBOT/selection/<method>_<tag>.rrd), read back with
Rerun's own 0.41 reader and checked against the JSON and an independent
``capability.evaluate(..., points=...)`` per ray direction."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.dce.capability import evaluate
from pipeline.model.actuators import Actuator, ActuatorSet
from pipeline.model.config import load_config
from pipeline.model.levels import POINT_FIELDS, PerformancePoint
from pipeline.surfaces.rays import ray_directions
from pipeline.surfaces.settings import DEFAULT_REFERENCE, DEFAULT_SECTION
from pipeline.viz.recording import read_recording

MONO = "catalogs/seed001_table2_new_monotone.csv"
REF = np.array([DEFAULT_REFERENCE[a] for a in DEFAULT_SECTION])  # 10 m/s^2, 100 rad/s^2, 1 m/s


def run_select(out: Path, *args: str) -> int:
    try:
        main(["select", "puma560", *args, "--out", str(out)])
    except SystemExit as e:
        return e.code or 0
    return 0


def component(batches, column: str):
    for b in batches:
        if column in b.schema.names:
            vals = [v for v in b.column(column).to_pylist() if v is not None]
            if vals:
                return vals[0]
    raise AssertionError(f"no {column}")


def acts_from(doc_acts) -> ActuatorSet:
    return ActuatorSet(
        "from_json",
        tuple(Actuator(a["name"], a["peak_torque"], a["max_speed"], a["rotor_inertia"], a["mass"]) for a in doc_acts),
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("sel")
    assert run_select(out) == 0
    assert run_select(out, "--method", "optimize", "--catalog", MONO) == 0
    res = {}
    for name in ("heuristic_single", "optimize_single"):
        assert (out / f"{name}.json").is_file() and (out / f"{name}.rrd").is_file()
        res[name] = (
            json.loads((out / f"{name}.json").read_text()),
            read_recording(out / f"{name}.rrd"),
            out / f"{name}.rrd",
        )
    return res


def test_entity_paths_and_about(runs):
    base = {
        "/about",
        "/selection/axes",
        "/selection/points",
        "/selection/surface/original",
        "/selection/surface/heuristic",
    }
    _, r, _ = runs["heuristic_single"]
    assert set(r) == base
    _, r, _ = runs["optimize_single"]
    assert set(r) == base | {"/selection/surface/optimized"}
    about = component(r["/about"], "TextDocument:text")[0]
    for p in (
        "selection/surface/original",
        "selection/surface/heuristic",
        "selection/surface/optimized",
        "selection/points",
        "selection/axes",
    ):
        assert f"`{p}`" in about
    labels = component(r["/selection/axes"], "Arrows3D:labels")
    assert labels == ["|v'| [x 10 m/s^2]", "|w'| [x 100 rad/s^2]", "|v| [x 1 m/s]"]


def test_rerun_verify_and_blueprint(runs):
    from rerun.chunk import RrdReader

    path = runs["optimize_single"][2]
    exe = Path(sys.executable).with_name("rerun")
    res = subprocess.run([str(exe), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    reader = RrdReader(str(path))
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def test_mesh_has_one_vertex_per_ray(runs):
    d, tris = ray_directions(3, 500)
    _, r, _ = runs["optimize_single"]
    for s in ("original", "heuristic", "optimized"):
        pos = np.array(component(r[f"/selection/surface/{s}"], "Mesh3D:vertex_positions"))
        tri = np.array(component(r[f"/selection/surface/{s}"], "Mesh3D:triangle_indices"))
        assert pos.shape == (len(d), 3) and tri.shape == tris.shape
        np.testing.assert_array_equal(tri, tris)
        # every vertex lies on its ray: pos = dist * dir with dist >= 0
        dist = np.linalg.norm(pos, axis=1)
        np.testing.assert_allclose(pos, dist[:, None] * d, rtol=1e-5, atol=1e-6)


def test_points_are_si_over_reference(runs):
    for doc, r, _ in runs.values():
        pos = np.array(component(r["/selection/points"], "Points3D:positions"))
        labels = component(r["/selection/points"], "Points3D:labels")
        want = np.array([[p[a] for a in DEFAULT_SECTION] for p in doc["points"]]) / REF
        np.testing.assert_allclose(pos, want, rtol=1e-6, atol=1e-7)
        assert [lab.split(":")[0] for lab in labels] == [p["name"] for p in doc["points"]]


def test_surface_distance_matches_an_independent_point_evaluation(runs):
    """Along several rays, the heuristic (and optimised, original) surface's distance is the scale
    of the performance point (u_i ref_i) from capability.evaluate(..., points=...)."""
    rob = load_config("puma560").robot
    d, _ = ray_directions(3, 500)
    rng = np.random.default_rng(1)
    rays = [0, len(d) - 1, int(np.argmax(d.min(axis=1))), *rng.choice(len(d), 5, replace=False).tolist()]
    pts = tuple(PerformancePoint(*(d[k] * REF)[[0, 1]], 0.0, 0.0, d[k, 2] * REF[2], 0.0, name=f"ray{k}") for k in rays)
    doc, r, _ = runs["optimize_single"]
    q = np.array(doc["configurations"])
    for s, acts in (
        ("heuristic", acts_from(doc["heuristic"]["actuators"])),
        ("optimized", acts_from(doc["actuators"])),
        ("original", rob.actuators),
    ):
        pos = np.array(component(r[f"/selection/surface/{s}"], "Mesh3D:vertex_positions"))
        got = np.linalg.norm(pos[rays], axis=1)
        cap = evaluate(rob, q, acts, points=pts)
        want = np.array([res.scale[0] for res in cap.point_results])
        assert np.all(np.isfinite(want)) and np.all(want > 0)
        np.testing.assert_allclose(got, want, rtol=1e-5)
    # a point on a coordinate axis: its alpha (JSON) is the surface distance over its scaled norm
    doc, r, _ = runs["heuristic_single"]
    pos = np.array(component(r["/selection/surface/heuristic"], "Mesh3D:vertex_positions"))
    for i, p in enumerate(doc["points"]):
        x = np.array([p[a] for a in DEFAULT_SECTION]) / REF
        k = int(np.argmax(d @ (x / np.linalg.norm(x))))
        assert np.allclose(d[k], x / np.linalg.norm(x))
        np.testing.assert_allclose(np.linalg.norm(pos[k]) / np.linalg.norm(x), doc["alpha_after"][i], rtol=1e-5)
    assert set(POINT_FIELDS) >= set(DEFAULT_SECTION)

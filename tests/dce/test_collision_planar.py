"""A planar three-link arm whose third link (a capsule: a cylinder and two end spheres) can hit the
base (a sphere) or the floor: the colliding set of (q1, q2, q3) is known in closed form.

Joints 1–3 turn about y; link k points along Ry(φ_k) e_z = (sin φ_k, 0, cos φ_k), φ_k = q1 + … + qk.
With the base at height h: P2 = (0, 0, h) + a1 d(φ1) + a2 d(φ2), P3 = P2 + a3 d(φ3). The capsule of
radius r on the segment P2P3 is within the margin μ of
- the base sphere (centre (0, 0, h), radius R) iff dist(C, [P2, P3]) − r − R <= μ;
- the floor (z <= 0) iff min(z2, z3) − r <= μ.
Links 1 and 2 carry no geometry, and link 3 is not adjacent to the base, so those are the only pairs.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.dce.collision import check_collisions
from pipeline.model.config import load_config
from tests.helpers.collision_reference import three_joint_config

A1, A2, A3, R, RB, H, MARGIN = 0.4, 0.3, 0.35, 0.04, 0.12, 0.45, 0.01

_INERTIAL = (
    '<inertial><mass value="1"/><origin xyz="0 0 0.1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)


def _joint(name: str, parent: str, child: str, z: float) -> str:
    return (
        f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="0 0 {z}"/><axis xyz="0 1 0"/><limit effort="10" velocity="5" lower="-3.2" upper="3.2"/></joint>'
    )


def planar_urdf() -> str:
    cap = (
        f'<collision><origin xyz="0 0 {A3 / 2}"/>'
        f'<geometry><cylinder radius="{R}" length="{A3}"/></geometry></collision>'
        f'<collision><origin xyz="0 0 0"/><geometry><sphere radius="{R}"/></geometry></collision>'
        f'<collision><origin xyz="0 0 {A3}"/><geometry><sphere radius="{R}"/></geometry></collision>'
    )
    return (
        '<robot name="cap3">'
        f'<link name="base"><collision><geometry><sphere radius="{RB}"/></geometry></collision></link>'
        f'<link name="l1">{_INERTIAL}</link><link name="l2">{_INERTIAL}</link>'
        f'<link name="l3">{_INERTIAL}{cap}</link>'
        f'<link name="tip"/>'
        + _joint("j1", "base", "l1", 0.0)
        + _joint("j2", "l1", "l2", A1)
        + _joint("j3", "l2", "l3", A2)
        + f'<joint name="jt" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0 0 {A3}"/></joint>'
        "</robot>"
    )


def write_config(tmp: Path, scene: str) -> Path:
    return three_joint_config(tmp, "cap3", planar_urdf(), task='["x", "z", "wy"]', base_z=H, count=10, rest=scene)


def closed_form(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance to the base sphere, distance to the floor) of the link-3 capsule [m], (N,) each."""
    phi = np.cumsum(q, axis=1)
    d = np.stack([np.sin(phi), np.zeros_like(phi), np.cos(phi)], axis=-1)  # (N, 3, 3)
    base = np.array([0.0, 0.0, H])
    p2 = base + A1 * d[:, 0] + A2 * d[:, 1]
    p3 = p2 + A3 * d[:, 2]
    u = p3 - p2
    t = np.clip(np.einsum("ni,ni->n", base - p2, u) / np.einsum("ni,ni->n", u, u), 0.0, 1.0)
    seg = np.linalg.norm(p2 + t[:, None] * u - base, axis=1)
    return seg - R - RB, np.minimum(p2[:, 2], p3[:, 2]) - R


def test_pairs_are_link3_against_base_and_floor(tmp_path):
    cfg = load_config("cap3", write_config(tmp_path, "[scene]\nfloor = true"))
    cm = cfg.collision()
    assert cm is not None
    names = sorted({cm.pair_names(p) for p in range(len(cm.pairs))})
    assert names == ["base|l3", "l3|floor"]


def test_colliding_set_matches_the_closed_form(tmp_path):
    cfg = load_config("cap3", write_config(tmp_path, f"[scene]\nfloor = true\nmargin = {MARGIN}"))
    cm = cfg.collision()
    assert cm is not None
    g = np.linspace(-np.pi, np.pi, 25)
    q = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    c = check_collisions(cm, cfg.robot.model, q)
    d_base, d_floor = closed_form(q)
    d = np.minimum(d_base, d_floor)
    hit = d <= MARGIN
    clear = np.abs(d - MARGIN) > 1e-6  # off the boundary
    assert hit.any() and (~hit).any()
    assert np.array_equal(c.colliding[clear], hit[clear])
    assert np.array_equal(c.collision_free[clear], ~hit[clear])  # primitives only: the flags are exact
    # the distance of the union of cylinder and spheres is the capsule's wherever it is apart
    apart = d > 1e-9
    np.testing.assert_allclose(c.min_distance[apart], d[apart], atol=1e-6, rtol=0)
    assert 0.05 < hit.mean() < 0.95


@pytest.mark.parametrize(
    ("scene", "key"),
    [
        ("[scene]\nmargin = -1", "scene.margin"),
        ('[scene]\nmeshes = "hull"', "scene.meshes"),
        ("[scene]\nfloor = 1", "scene.floor"),
        ('[[scene.objects]]\nname = "b"\nshape = "cube"', "scene.objects[0].shape"),
        ('[[scene.objects]]\nname = "b"\nshape = "box"\nsize = [1, 0, 1]', "scene.objects[0].size"),
        ('[[scene.objects]]\nname = "b"\nshape = "sphere"', "scene.objects[0].radius"),
        ('[[scene.objects]]\nname = "b"\nshape = "mesh"\nfile = "nope.stl"', "scene.objects[0].file"),
        ('[[scene.objects]]\nname = "b"\nshape = "sphere"\nradius = 1\nposition = [0, 0]', "scene.objects[0].position"),
        ('[scene]\ncolour = "red"', "scene.colour"),
    ],
)
def test_bad_scene_is_one_line_naming_the_key(tmp_path, scene, key):
    from pipeline.errors import ConfigError

    with pytest.raises(ConfigError) as e:
        load_config("cap3", write_config(tmp_path, scene))
    assert e.value.key == key
    assert "\n" not in str(e.value)


def test_a_pair_touching_everywhere_is_a_manifest_note(tmp_path):
    """A sphere around the whole reach touches link 3 in every configuration: the map's manifest
    says so (pipeline.jobs.collision_notes), and every row is flagged, none dropped."""
    import json

    from pipeline.api import run_map
    from pipeline.jobs.collision_notes import touching_notes

    blob = '[[scene.objects]]\nname = "blob"\nshape = "sphere"\nradius = 2.0\nposition = [0.0, 0.0, 0.45]'
    cfg_path = write_config(tmp_path, blob)
    notes = touching_notes(load_config("cap3", cfg_path))
    touching = [n for n in notes if "within the margin in all" in n]
    assert len(touching) == 1 and "pair l3|blob" in touching[0]
    assert "meshes as convex hulls" in notes[0]  # what was checked comes first
    out = tmp_path / "out"
    run_map(cfg_path, out, scheduler="sync")
    man = json.loads((out / "manifest.json").read_text())
    assert any("pair l3|blob" in n for n in man["notes"])
    import polars as pl

    cap = pl.read_parquet(sorted((out / "capability").glob("*.parquet")))
    assert cap.height == 10 and cap["colliding"].all() and not cap["collision_free"].any()


def _cube_obj(path: Path, half: float) -> Path:
    """An OBJ cube of half-side ``half`` [m] about its origin (8 vertices, 12 triangles, outward)."""
    v = [(x, y, z) for x in (-half, half) for y in (-half, half) for z in (-half, half)]
    faces = [(1, 3, 4), (1, 4, 2), (5, 6, 8), (5, 8, 7), (1, 2, 6), (1, 6, 5), (3, 7, 8), (3, 8, 4),
             (1, 5, 7), (1, 7, 3), (2, 4, 8), (2, 8, 6)]  # fmt: skip
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in v) + "".join(f"f {a} {b} {c}\n" for a, b, c in faces))
    return path


@pytest.mark.parametrize("meshes", ["exact", "convex"])
def test_a_scene_mesh_object_collides_as_the_box_it_is(tmp_path, meshes):
    """A ``[[scene.objects]]`` mesh (an OBJ cube read by coal) beside the arm: the same contacts and
    distances as the box primitive of the same size and pose (an independent shape: coal's box)."""
    obj = _cube_obj(tmp_path / "cube.obj", 0.1)
    where = "position = [0.5, 0.0, 0.6]\nrpy = [0.0, 0.3, 0.0]"
    as_mesh = f'[scene]\nmeshes = "{meshes}"\n[[scene.objects]]\nname = "b"\nshape = "mesh"\nfile = "{obj}"\n{where}'
    as_box = f'[scene]\n[[scene.objects]]\nname = "b"\nshape = "box"\nsize = [0.2, 0.2, 0.2]\n{where}'
    (tmp_path / "m").mkdir()
    (tmp_path / "b").mkdir()
    mesh_cfg = load_config("cap3", write_config(tmp_path / "m", as_mesh))
    box_cfg = load_config("cap3", write_config(tmp_path / "b", as_box))
    g = np.linspace(-np.pi, np.pi, 13)
    q = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    cm, cb = mesh_cfg.collision(), box_cfg.collision()
    assert cm is not None and cb is not None
    m, b = check_collisions(cm, mesh_cfg.robot.model, q), check_collisions(cb, box_cfg.robot.model, q)
    assert (~b.collision_free).any() and b.collision_free.any()  # the box is hit somewhere, not everywhere
    assert np.array_equal(m.collision_free, b.collision_free)
    if meshes == "exact":  # in convex mode a mesh contact is flagged, never proven
        assert np.array_equal(m.colliding, b.colliding)
    apart = b.min_distance > 1e-6  # GJK on a polytope converges to ~1e-6 m (1.1e-6 seen 0.44 m away)
    np.testing.assert_allclose(m.min_distance[apart], b.min_distance[apart], atol=1e-5, rtol=0)

"""The collision columns against a brute force that shares none of the code
(:func:`tests.helpers.collision_reference.brute_force`): the flags agree everywhere and ``min_distance`` to
1e-6 m, on the UR5's built-in grid with a table under its base, a box in front and the floor.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.dce.collision import check_collisions
from pipeline.model.config import load_config
from tests.helpers.collision_reference import brute_force, ur5_scene_config


@pytest.mark.parametrize(("meshes", "rows"), [("convex", slice(None)), ("exact", slice(0, 720, 60))])
def test_flags_and_distance_agree_with_brute_force(tmp_path, meshes, rows):
    cfg = load_config("ur5", ur5_scene_config(tmp_path, meshes))
    cm = cfg.collision()
    assert cm is not None and cm.meshes == meshes
    q = cfg.grid.chunk(0, cfg.grid.size, 0)[rows]
    c = check_collisions(cm, cfg.robot.model, q)
    dmin, touch, exact_touch = brute_force(cfg.robot.description.file, q, meshes)
    assert len(geom_pairs := cm.pairs) > 20, geom_pairs
    assert np.array_equal(c.collision_free, ~touch)
    assert np.array_equal(c.colliding, exact_touch)
    np.testing.assert_allclose(c.min_distance, dmin, atol=1e-6, rtol=0)
    if meshes == "convex":
        assert 0 < touch.sum() < len(q) and exact_touch.any()  # the test sees both kinds of rows
        assert (touch & ~exact_touch).any()  # hulls alone touching: neither flag


def test_clear_hulls_prove_the_exact_meshes_clear(tmp_path):
    """The soundness rule: a hull contains its mesh, so a clear hull row is clear in "exact" mode,
    and every exact mesh distance is at least the hull distance."""
    q = None
    out = {}
    for meshes in ("convex", "exact"):
        d = tmp_path / meshes
        d.mkdir()
        cfg = load_config("ur5", ur5_scene_config(d, meshes))
        q = cfg.grid.chunk(0, cfg.grid.size, 0)[::45] if q is None else q
        cm = cfg.collision()
        assert cm is not None
        out[meshes] = check_collisions(cm, cfg.robot.model, q)
    hull, exact = out["convex"], out["exact"]
    assert hull.collision_free.any() and exact.colliding.any()
    assert np.all(exact.collision_free[hull.collision_free])
    assert not np.any(exact.colliding & hull.collision_free)
    assert np.all(exact.min_distance >= hull.min_distance - 1e-9)
    assert np.array_equal(exact.colliding, ~exact.collision_free)  # exact shapes decide every row


def test_locked_fingers_are_one_body_with_the_hand(tmp_path):
    """The Panda with its fingers locked (configs/panda.toml): the brute force on Pinocchio's own
    reduced model and geometry (``buildReducedModel``) agrees on a sample of its grid."""
    cfg = load_config("panda", ur5_scene_config(tmp_path, robot="panda"))
    cm = cfg.collision()
    assert cm is not None and any("finger" in s.name for s in cm.shapes)
    q = cfg.grid.chunk(0, cfg.grid.size, 0)[::25]
    c = check_collisions(cm, cfg.robot.model, q)
    dmin, touch, exact_touch = brute_force(cfg.robot.description.file, q, "convex", dict(cfg.robot.locked_joints))
    assert np.array_equal(c.collision_free, ~touch) and np.array_equal(c.colliding, exact_touch)
    np.testing.assert_allclose(c.min_distance, dmin, atol=1e-6, rtol=0)
    assert touch.any() and (~touch).any()

"""``dcmap place`` is equivariant under a turn of the world about z: task poses rotated by 90°
about the world z axis give the same margin map rotated (on a grid centred on the axis), with
the yaw shifted by 90°. The PUMA 560 is not mirror-symmetric and its joint 1 spans ±160°, so the
yaw matters and a rotation, not a reflection, is what must hold."""

from __future__ import annotations

import numpy as np
import polars as pl

import pipeline as dc
from tests.helpers.placement import fk_world, place_config, rz, write_task
from tests.tolerance import assert_close

PLACE = 'x = [-0.3, 0.3]\ny = [-0.3, 0.3]\nstep = 0.1\nz = 0.0\nyaw = [0, 270]\nyaw_step = 90\nunit = "deg"'


def _key(df: pl.DataFrame) -> dict:
    out = {}
    for r in df.to_dicts():
        k = (round(r["base_x"], 6), round(r["base_y"], 6), round(float(np.degrees(r["base_yaw"])) % 360, 3))
        out[k] = r
    return out


def test_rotated_task_gives_the_rotated_margin_map_with_yaw_shifted(tmp_path):
    rob = dc.load_robot("puma560")
    rng = np.random.default_rng(5)
    q = np.array([0.3, -0.8, 0.9, 0.4, 0.9, 0.2]) + rng.uniform(-0.4, 0.4, size=(6, rob.n))
    pos, rot = fk_world(rob, q, np.array([0.15, 0.0, 0.0, 0.0]))
    cfg = place_config(tmp_path, "puma560", PLACE)
    acc = {"acc_lin": np.full(len(q), 0.5)}
    a = dc.place(cfg, write_task(tmp_path / "a.csv", pos, rot, acc), out=tmp_path / "a", figure=False, top=10**6)
    T = rz(np.pi / 2)
    b = dc.place(cfg, write_task(tmp_path / "b.csv", pos @ T.T, np.einsum("ij,kjl->kil", T, rot), acc),
                 out=tmp_path / "b", figure=False, top=10**6)  # fmt: skip
    ka, kb = _key(a.candidates), _key(b.candidates)
    assert len(ka) == len(kb) == 196
    full = 0
    for (x, y, yaw), ra in ka.items():
        rb = kb[(round(-y, 6) + 0.0, round(x, 6), round((yaw + 90) % 360, 3))]
        assert ra["reached"] == rb["reached"]
        if ra["margin"] is None:
            assert rb["margin"] is None
            continue
        full += 1
        assert ra["verified"] and rb["verified"]
        assert_close(rb["margin"], ra["margin"], rtol=1e-6)
        assert rb["limiting_pose"] == ra["limiting_pose"] and rb["limiting_actuator"] == ra["limiting_actuator"]
    assert 10 <= full < 196
    # and the yaw matters for the PUMA: the map is not the same at every yaw
    m = a.candidates.filter(pl.col("margin").is_not_null()).group_by("base_x", "base_y")
    assert (m.agg(pl.col("margin").n_unique().alias("k"))["k"] > 1).any() or a.candidates["reached"].n_unique() > 1

"""MuJoCo as the independent collision reference (``mujoco`` in ``dev``): the contacts of
``mj_forward`` per configuration, and a non-convex STL mesh (an L) written by the tests."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np


def _box_triangles(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return [c[[a, b, d]] for a, b, _, d in quads] + [c[[b, cc, d]] for _, b, cc, d in quads]


def write_l_mesh(path: Path) -> None:
    """A binary STL: an L (a 0.3 m bar along z and a 0.15 m foot along x at its top), 6 cm thick."""
    tris = _box_triangles(np.array([-0.03, -0.03, 0.0]), np.array([0.03, 0.03, 0.3]))
    tris += _box_triangles(np.array([0.03, -0.03, 0.24]), np.array([0.15, 0.03, 0.3]))
    data = b"\0" * 80 + struct.pack("<I", len(tris))
    for t in tris:
        data += struct.pack("<12fH", 0.0, 0.0, 0.0, *t.ravel().tolist(), 0)
    path.write_bytes(data)


def mujoco_contacts(m: Any, q: np.ndarray) -> list[set[frozenset[str]]]:
    """Per configuration of ``q`` (N, nq) [rad]: the body pairs in contact (distance < 0) after
    ``mj_forward`` of MuJoCo model ``m``, by body name (MuJoCo's own pair filter, its excludes)."""
    import mujoco

    d = mujoco.MjData(m)
    out = []
    for qk in q:
        d.qpos[:] = qk
        mujoco.mj_forward(m, d)
        pairs = set()
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist < 0:
                b = (m.body(m.geom_bodyid[c.geom1]).name, m.body(m.geom_bodyid[c.geom2]).name)
                pairs.add(frozenset(b))
        out.append(pairs)
    return out

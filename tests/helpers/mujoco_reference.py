"""MuJoCo as the independent reference (``mujoco`` in ``dev``): the contacts of ``mj_forward``
per configuration, a non-convex STL mesh (an L) written by the tests, and the mass matrix and
gravity torques of MuJoCo's compiler against dcmap's (:func:`check_mass_and_gravity`)."""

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


def check_mass_and_gravity(cfg: Any, xml: Path, count: int = 20, *, armature: bool = True) -> None:
    """dcmap's M (links + the actuators' rotor inertia) and g of the config ``cfg`` (a RunConfig)
    equal MuJoCo's ``mj_fullM`` and ``mj_rne`` (zero velocity) of the MJCF ``xml`` to 1e-9
    relative in norm at ``count`` configurations of the config's grid (locked joints at their
    values). ``armature`` False: MuJoCo's joint armature set to 0 (compare with rotor inertia 0)."""
    import mujoco

    from pipeline.dce.dynamics import compute

    m = mujoco.MjModel.from_xml_path(str(xml))
    if not armature:
        m.dof_armature[:] = 0.0
    d = mujoco.MjData(m)
    names = cfg.robot.joint_names
    q = cfg.grid.chunk(0, count, 0)
    dyn = compute(cfg.robot, q)
    idx = [m.joint(n).qposadr[0] for n in names]
    dof = [m.joint(n).dofadr[0] for n in names]
    for k in range(count):
        d.qpos[:] = 0
        for n, v in cfg.robot.locked_joints:
            d.qpos[m.joint(n).qposadr[0]] = v
        d.qpos[idx] = dyn.q[k]
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        g = np.zeros(m.nv)
        mujoco.mj_rne(m, d, 0, g)
        Mr, gr = M[np.ix_(dof, dof)], g[dof]
        assert np.linalg.norm(dyn.mass_matrix[k] - Mr) <= 1e-9 * np.linalg.norm(Mr)
        assert np.linalg.norm(dyn.gravity[k] - gr) <= 1e-9 * max(np.linalg.norm(gr), 1e-300)

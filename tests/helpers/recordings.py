"""Helpers for reading Rerun recordings back in tests: component rows, the URDF as parsed here
(ElementTree, independent of Rerun and Pinocchio), and forward kinematics composed from the
recorded Transform3D rows (scipy rotations)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

ROOT = Path(__file__).resolve().parents[2]
PUMA_URDF = ROOT / "configs" / "urdf" / "puma560.urdf"
TAB10_HEX = ("1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd", "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf")


def rgba(hex6: str) -> int:
    """The packed 0xRRGGBBAA of an opaque colour, as Rerun stores it."""
    return int(hex6 + "ff", 16)


def rows(batches, column: str, timeline: str | None = "config") -> list:
    """(timeline value, value) of one component over every chunk of an entity, sorted by the timeline
    (``timeline=None``: every row, static ones included, key None)."""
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


def contents(r: dict) -> dict[tuple[str, str], list]:
    """(entity, component) -> every (config or None for static, value) row of a recording read by
    :func:`pipeline.viz.recording.read_recording`, sorted: what the recording holds, whatever its
    chunking."""
    out: dict[tuple[str, str], list] = {}
    for e, bs in r.items():
        for b in bs:
            keys = b.column("config").to_pylist() if "config" in b.schema.names else [None] * b.num_rows
            for n in b.schema.names:
                if n in ("rerun.controls.RowId", "config"):
                    continue
                vals = b.column(n).to_pylist()
                out.setdefault((e, n), []).extend((k, v) for k, v in zip(keys, vals) if v is not None)
    return {k: sorted(v, key=lambda kv: (kv[0] is not None, kv[0] or 0, repr(kv[1]))) for k, v in out.items()}


def _numeric(v) -> bool:
    """A number, or a (nested) list of numbers only (a vector, a point list, a colour is not: ints
    compare exactly anyway)."""
    if isinstance(v, bool) or v is None:
        return False
    if isinstance(v, float):
        return True
    if isinstance(v, (list, tuple)):
        return bool(v) and all(_numeric(x) or isinstance(x, int) for x in v) and any(_numeric(x) for x in v)
    return False


def assert_contents_close(a: dict, b: dict) -> None:
    """Two :func:`contents` hold the same entities, components, rows and values: floats within the
    suite's tolerance (tests/tolerance.py: the same numbers computed in other blocks differ in the
    last bits), everything else (ids, strings, colours, flags) exactly."""
    from tests.tolerance import assert_close

    assert a.keys() == b.keys(), sorted(set(a) ^ set(b))
    for key in a:
        ra, rb = a[key], b[key]
        assert [k for k, _ in ra] == [k for k, _ in rb], (key, len(ra), len(rb), ra[:3], rb[:3])
        for (k, u), (_, v) in zip(ra, rb):
            if _numeric(u) and _numeric(v):
                assert_close(u, v, floor=1.0, what=f"{key} at {k}")
            else:
                assert u == v, (key, k, u, v)


def _floats(text: str | None, n: int) -> np.ndarray:
    return np.array([float(x) for x in text.split()]) if text else np.zeros(n)


def urdf_joints(urdf: Path) -> dict[str, tuple]:
    """joint name -> (parent link, child link, xyz [m], rpy [rad], axis)."""
    out = {}
    for j in ET.parse(urdf).getroot().iterfind("joint"):
        o, ax = j.find("origin"), j.find("axis")
        out[j.get("name")] = (
            j.find("parent").get("link"),
            j.find("child").get("link"),
            _floats(o.get("xyz"), 3),
            _floats(o.get("rpy"), 3),
            _floats(ax.get("xyz") if ax is not None else "1 0 0", 3),
        )
    return out


def visual_specs(urdf: Path) -> list[tuple]:
    """(link, k, kind, size, xyz) of every <visual> primitive or mesh (size = (radius, length) of a
    cylinder, the box extents, (radius,) of a sphere, or the mesh filename)."""
    out = []
    for link in ET.parse(urdf).getroot().iterfind("link"):
        for k, v in enumerate(link.iterfind("visual")):
            g = v.find("geometry")[0]
            size = {
                "cylinder": lambda g: (float(g.get("radius")), float(g.get("length"))),
                "box": lambda g: tuple(_floats(g.get("size"), 3)),
                "sphere": lambda g: (float(g.get("radius")),),
                "mesh": lambda g: g.get("filename"),
            }[g.tag](g)
            o = v.find("origin")
            out.append((link.get("name"), k, g.tag, size, _floats(o.get("xyz") if o is not None else None, 3)))
    return out


def visuals(urdf: Path) -> list[tuple[str, int]]:
    return [(link, k) for link, k, *_ in visual_specs(urdf)]


def compose(r: dict, frame: str) -> dict[int, np.ndarray]:
    """config -> position [m] of ``frame`` in the root link's frame, composed from the recorded
    ``robot/joints/*`` Transform3D rows (static rows apply at every config)."""
    edges: dict[str, tuple[str, dict]] = {}
    ids: set[int] = set()
    for e, bs in r.items():
        if not e.startswith("/robot/joints/"):
            continue
        parent = rows(bs, "Transform3D:parent_frame", None)[0][1][0]
        child = rows(bs, "Transform3D:child_frame", None)[0][1][0]
        t = rows(bs, "Transform3D:translation", None)
        q = rows(bs, "Transform3D:quaternion", None)
        cfg = [k for k, _ in rows(bs, "Transform3D:translation", "config")]
        poses = {k: (np.array(a[1][0]), np.array(b[1][0])) for k, a, b in zip(cfg or [None], t, q)}
        ids |= {k for k in poses if k is not None}
        edges[child] = (parent, poses)
    out = {}
    for k in sorted(ids):
        p, f = np.zeros(3), frame
        while f in edges:
            parent, poses = edges[f]
            t, q = poses[k] if k in poses else poses[None]
            p = Rotation.from_quat(q).apply(p) + t
            f = parent
        out[k] = p
    return out

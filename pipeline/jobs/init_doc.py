"""The TOML document ``init --urdf`` writes, built with :mod:`tomlkit` (issue 32, "one input gate").

Every key and string goes through the library, never through string formatting: a joint named
``j2&#10;payload.mass = 40.0 #`` stays a quoted string (names with control characters are refused
before, :func:`pipeline.model.urdf_tree.check_name`), and comments are comment items, so no URDF
text can become a line of TOML. :func:`checked_text` renders the document and parses the text
back with :mod:`tomllib`: it must give exactly the document's values, or nothing is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import tomlkit
import tomllib
from tomlkit.items import Table

from pipeline.errors import OutputError


@dataclass(frozen=True, kw_only=True)
class RobotDoc:
    """The values of the ``[robot]`` table (comments are built from them)."""

    name: str
    description: str
    urdf: str
    frame: str
    frame_type: str | None
    chain_line: str
    task: list[str]
    task_why: str
    redundancy: tuple[str, str] | None
    acts: list[dict]
    units: list[tuple[str, str]]
    rotor_note: str
    locked: dict[str, tuple[float, str]]
    repair_inertia: bool
    provenance: tuple[str, str] | None = None


def header(lines: list[str]) -> tomlkit.TOMLDocument:
    """A document that starts with the comment ``lines``."""
    doc = tomlkit.document()
    for ln in lines:
        doc.add(tomlkit.comment(ln))
    doc.add(tomlkit.nl())
    return doc


def _comments(t: Table, lines: list[str]) -> None:
    for ln in lines:
        t.add(tomlkit.comment(ln))


def robot_table(r: RobotDoc) -> Table:
    """``[robot]``: name, URDF, frame, task rows, drives (units per joint type), locked joints."""
    t = tomlkit.table()
    t.add("name", r.name)
    t.add("description", r.description)
    if r.provenance:
        _comments(
            t, [f"The URDF was written by init from this {r.provenance[0].upper()} file (the map reads the URDF)."]
        )
        t.add(r.provenance[0], r.provenance[1])
    t.add("urdf", r.urdf)
    t.add("frame", r.frame)
    if r.frame_type:
        _comments(t, ["The frame name names a link and a joint: the link's (body) frame."])
        t.add("frame_type", r.frame_type)
    if r.repair_inertia:
        _comments(t, ["Invalid inertia tensors repaired (init --repair-inertia): see the warnings."])
        t.add("repair_inertia", True)
    _comments(t, [r.chain_line, f"Task rows: {r.task_why}."])
    t.add("task", r.task)
    if r.redundancy:
        _comments(t, [r.redundancy[1]])
        t.add("redundancy", r.redundancy[0])
    _comments(t, ["Joint-side drives: G = identity (rotor rates = joint rates)."])
    t.add("gear_ratios", [1.0] * len(r.acts))
    _comments(
        t,
        [
            "Actuators from the URDF <limit>: peak_torque = effort, max_speed = velocity, in N*m and rad/s for a",
            "revolute joint, N and m/s for a prismatic one (each line says which). A speed LIMIT, so",
            'speed_torque = "flat" (full torque up to it). ' + r.rotor_note,
        ],
    )
    arr = tomlkit.array()
    for a, (eu, vu) in zip(r.acts, r.units, strict=True):
        it = tomlkit.inline_table()
        it.update(a)
        arr.add_line(it, comment=f"{a['peak_torque']:g} {eu}, {a['max_speed']:g} {vu}")
    arr.add_line(indent="")
    t.add("actuators", arr)
    if r.locked:
        lk = tomlkit.table()
        _comments(
            lk, ["Joints off the chain, locked (rad or m): the bodies they carry move rigidly with their parents."]
        )
        for jn, (value, why) in r.locked.items():
            lk.add(jn, float(value))
            lk[jn].comment(why)
        t.add("locked_joints", lk)
    return t


def grid_tables(doc: tomlkit.TOMLDocument, samples: int, chunk: int, continuous: list[str]) -> None:
    """``[grid]`` (random, ``samples`` configurations), ``[[actuator_sets]]`` and ``[run]``."""
    note = f"; continuous joints ({', '.join(continuous)}) over [-pi, pi)" if continuous else ""
    g = tomlkit.table()
    _comments(
        g,
        [
            f"{samples} configurations uniform within the URDF joint limits{note}: a map of well under a minute on",
            "2 cores. Other kinds: sets, ranges, file (see `dcmap init puma560 --to FILE`).",
        ],
    )
    g.update({"kind": "random", "count": samples, "seed": 1})
    doc.add("grid", g)
    sets = tomlkit.aot()
    s = tomlkit.table()
    _comments(s, ["Actuator sets to compare; no other key: the robot's own (the URDF limits above)."])
    s.add("name", "urdf")
    sets.append(s)
    doc.add("actuator_sets", sets)
    run = tomlkit.table()
    _comments(run, ["Configurations per task: each task writes one Parquet part per actuator set."])
    run.add("chunk", chunk)
    doc.add("run", run)


def add_aot(doc: tomlkit.TOMLDocument, key: str, entries: list[tuple[list[str], dict[str, Any]]]) -> None:
    """An array of tables (``[[levels]]``, ``[[points]]``), each entry (comment lines, values)."""
    if not entries:
        return
    aot = tomlkit.aot()
    for lines, values in entries:
        t = tomlkit.table()
        _comments(t, lines)
        t.update(values)
        aot.append(t)
    doc.add(key, aot)


def checked_text(doc: tomlkit.TOMLDocument, to: str) -> tuple[str, dict]:
    """(the TOML text of ``doc``, its values parsed back by :mod:`tomllib`), refused (our bug, not
    the user's) unless the text parses to exactly the document's values."""
    text = tomlkit.dumps(doc)
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise OutputError(f"internal error: the generated TOML does not parse ({exc}); nothing written", to) from None
    if parsed != doc.unwrap():
        raise OutputError("internal error: the generated TOML reads back differently; nothing written", to)
    return text, parsed

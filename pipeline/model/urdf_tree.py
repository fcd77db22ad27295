"""The checks a URDF passes before any parser builds a model from it (issue 32, "one input gate").

- **Reading** (:func:`read_urdf_bytes`): the file is resolved without following a symlink loop
  forever, refused above :data:`MAX_URDF_BYTES`, and read as bytes: the XML parser decodes it by
  its declared encoding (``<?xml version="1.0" encoding="ISO-8859-1"?>``) or its byte-order mark
  (UTF-16); undecodable bytes are one "malformed XML" line.
- **xacro** (:func:`refuse_xacro`): an element of the xacro namespace in a plain URDF
  (``xacro:include``, ``xacro:macro``, …) is refused: it would be ignored.
- **Size**: at most :data:`MAX_URDF_LINKS` links and joints (:func:`check_counts`).
- **Names** (:func:`check_name`): a link, joint or robot name with a control character (a newline
  included) is refused: names reach comments, keys and messages.
- **Tree** (:func:`tree_index`): every joint joins two different links, every link is the child of
  at most one joint, exactly one link is the root, and every link is reached from it. A joint
  whose parent is its own child, a link with two parents, or a cycle of links off the root is one
  error line, found in time linear in the file (a path walk on a cycle would never end).
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from pathlib import Path

from pipeline.errors import RobotSpecError

#: Largest URDF file read [bytes]: 20x the largest of example-robot-data's (TIAGo dual, 211 kB).
MAX_URDF_BYTES = 4 * 1024 * 1024
#: Most links (and joints) a URDF may have: 10x TIAGo dual's 110 (a model's locked joints each
#: cost a table line in the generated config and a step of the reduction).
MAX_URDF_LINKS = 1000
#: Namespaces of xacro (the ROS wiki's, with and without www, http or https).
XACRO_NS = tuple(f"{s}://{w}ros.org/wiki/xacro" for s in ("http", "https") for w in ("", "www."))
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def resolve_file(value: str, key: str) -> Path:
    """``value`` as an absolute path to an existing regular file; a symlink loop, a missing file or
    a folder is one error line."""
    try:
        p = Path(value).resolve(strict=True)
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop on Python < 3.13
        why = "a symlink loop" if "loop" in str(exc).lower() or isinstance(exc, RuntimeError) else "not found"
        raise RobotSpecError(f"cannot open the file ({why})", value, key) from None
    if not p.is_file():
        raise RobotSpecError("expected a file (it is not a regular file)", value, key)
    return p


def read_urdf_bytes(path: Path, src: str, key: str = "robot.urdf") -> bytes:
    """The bytes of URDF file ``path``, refused above :data:`MAX_URDF_BYTES` (before reading it)."""
    try:
        size = os.stat(path).st_size
        if size > MAX_URDF_BYTES:
            raise RobotSpecError(
                f"the URDF is {size / 1e6:.1f} MB, larger than the {MAX_URDF_BYTES / 1e6:.1f} MB accepted", src, key
            )
        return path.read_bytes()
    except OSError as exc:
        raise RobotSpecError(f"cannot read the URDF ({exc.strerror or exc})", src, key) from None


def refuse_xacro(root: ET.Element, src: str) -> None:
    """Refuse a document holding an element or attribute of the xacro namespace."""
    for el in root.iter():
        tag = el.tag if isinstance(el.tag, str) else ""
        if any(tag.startswith("{" + ns + "}") for ns in XACRO_NS):
            raise RobotSpecError(
                f"a xacro element <xacro:{tag.split('}', 1)[1]}> in a plain URDF (it would be ignored): expand it "
                "first (init --urdf FILE.xacro does)",
                src,
            )


def check_counts(links: int, joints: int, src: str) -> None:
    """Refuse more than :data:`MAX_URDF_LINKS` links or joints (before any model is built)."""
    if max(links, joints) > MAX_URDF_LINKS:
        raise RobotSpecError(
            f"{links} links and {joints} joints: expected at most {MAX_URDF_LINKS} of each (a robot arm with its "
            "grippers, head and base has a few hundred at most)",
            src,
        )


def check_name(name: str, src: str, key: str) -> None:
    """Refuse a name holding a control character (newline, tab, NUL, ...)."""
    if _CONTROL.search(name):
        raise RobotSpecError(f"expected a name without control characters, got {name!r}", src, key)


def tree_index(links: Iterable[str], edges: Iterable[tuple[str, str, str]], src: str) -> tuple[str, dict[str, str]]:
    """(the root link, {child link: joint name}) of the joints ``edges`` (name, parent, child), once
    the links form one tree (module docstring); else one error line."""
    links = list(links)
    parent_joint: dict[str, str] = {}
    children: dict[str, list[str]] = {}
    for name, parent, child in edges:
        if parent == child:
            raise RobotSpecError(
                f"the joint's parent and child are the same link {parent!r} (a cycle)", src, f"joint {name}"
            )
        if child in parent_joint:
            raise RobotSpecError(
                f"the child of two joints ({parent_joint[child]}, {name}): a URDF is a tree, a link has one parent",
                src,
                f"link {child}",
            )
        parent_joint[child] = name
        children.setdefault(parent, []).append(child)
    roots = [n for n in links if n not in parent_joint]
    if len(roots) != 1:
        what = "no root link: the links form a cycle" if not roots else f"{len(roots)} root links {roots[:8]}"
        raise RobotSpecError(f"expected one root link (a tree), got {what}", src)
    seen = {roots[0]}
    stack = [roots[0]]
    while stack:
        for c in children.get(stack.pop(), []):
            if c not in seen:
                seen.add(c)
                stack.append(c)
    lost = [n for n in links if n not in seen]
    if lost:
        raise RobotSpecError(
            f"links {', '.join(lost[:8])}{' …' if len(lost) > 8 else ''} form a cycle not connected to the root link "
            f"{roots[0]!r}",
            src,
        )
    return roots[0], parent_joint

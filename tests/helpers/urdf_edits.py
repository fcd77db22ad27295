"""URDF inputs of the ``init --urdf`` tests: planar3's URDF with text edits, the ``init`` command
line of a URDF text written into a folder, and a one-line refusal naming what it must name."""

from __future__ import annotations

import re
from pathlib import Path

from tests.helpers.cli import one_line_refusal, run_cli
from tests.helpers.paths import ROOT


def refused(argv: list, *expected: str) -> str:
    """``dcmap ARGV`` (in-process) is refused with exit 2 and one ``error:`` line holding every
    ``expected`` text: that line."""
    line = one_line_refusal(run_cli(argv))
    for e in expected:
        assert e in line, line
    return line


def planar3_urdf(**edits: tuple[str, str]) -> str:
    """planar3's URDF with drives (effort 40 N*m, 2 rad/s), then each ``(old, new)`` text edit."""
    text = (ROOT / "configs/urdf/planar3.urdf").read_text()
    text = re.sub(r'effort="[^"]*" velocity="[^"]*"', 'effort="40.0" velocity="2.0"', text)
    for old, new in edits.values():
        assert old in text, old
        text = text.replace(old, new)
    return text


#: planar3 with joint2 made a slide along its link (x), 0 to 0.3 m, 100 N and 0.5 m/s: the
#: prismatic-units tests' arm (text edits applied in order by :func:`planar3_urdf`).
SLIDE = {
    "type": ('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">'),
    "axis": (
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1.0 0"/>',
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <axis xyz="1 0 0"/>',
    ),
    "limit": (
        '<axis xyz="1 0 0"/>\n    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="40.0" '
        'velocity="2.0"/>',
        '<axis xyz="1 0 0"/>\n    <limit lower="0" upper="0.3" effort="100.0" velocity="0.5"/>',
    ),
}


def slide_urdf() -> str:
    """planar3's URDF with joint2 a slide (:data:`SLIDE`)."""
    return planar3_urdf(**SLIDE)


def init_argv(tmp: Path, urdf_text: str | bytes, *extra: str) -> list:
    """``init --urdf`` of ``urdf_text`` written to ``tmp/arm.urdf`` (frame ``tip``, 20 samples,
    ``tmp/arm.toml``), then ``extra``."""
    p = tmp / "arm.urdf"
    p.write_bytes(urdf_text if isinstance(urdf_text, bytes) else urdf_text.encode())
    return ["init", "--urdf", p, "--frame", "tip", "--to", tmp / "arm.toml", "--samples", "20", *extra]

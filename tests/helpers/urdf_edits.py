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


def init_argv(tmp: Path, urdf_text: str | bytes, *extra: str) -> list:
    """``init --urdf`` of ``urdf_text`` written to ``tmp/arm.urdf`` (frame ``tip``, 20 samples,
    ``tmp/arm.toml``), then ``extra``."""
    p = tmp / "arm.urdf"
    p.write_bytes(urdf_text if isinstance(urdf_text, bytes) else urdf_text.encode())
    return ["init", "--urdf", p, "--frame", "tip", "--to", tmp / "arm.toml", "--samples", "20", *extra]

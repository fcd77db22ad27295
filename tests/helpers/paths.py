"""Where the repository is, and what it tracks."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def tracked_robot_names() -> list[str]:
    """The built-in robots as the repository tracks them (``git ls-files configs/*.toml``), not as
    the working tree's glob sees them (a stray hidden or untracked ``.toml`` there is not one)."""
    out = subprocess.run(
        ["git", "ls-files", "--", "configs/*.toml"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    names = sorted(Path(p).stem for p in out if Path(p).parent == Path("configs"))
    assert names, "no tracked configs/*.toml: not a git checkout?"
    return names

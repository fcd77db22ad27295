"""``init ROBOT --to FILE``: an annotated config to start from, written from a built-in robot's spec."""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.errors import OutputError

GRID_EXAMPLE = """# Configuration grid. This starter samples {count} configurations uniformly within the URDF joint
# limits; `seed` makes the sample reproducible. Other kinds:
#   kind = "sets",   unit = "deg", values = [[0], [45, 0, -45], ...]        one value set per joint, all combinations
#   kind = "ranges", unit = "deg", ranges = [[-160, 160, 9], ...]           per joint [start, stop, count] (inclusive)
#   kind = "file",   path = "grid.parquet"                                  a CSV/Parquet of columns q1..qn (rad)
[grid]
kind = "random"
count = {count}
seed = 1
"""

#: Annotated examples appended when the robot's own config has no such table.
EXAMPLES = {
    "actuator_sets": """# Actuator sets to compare; each is mapped over the whole grid. No other key: the robot's own.
[[actuator_sets]]
name = "original"

# [[actuator_sets]]
# name = "stronger"
# scale_peak_torque = [1.5, 1.0, 1.0]   # one factor per motor (or actuators = [...] from the catalogue)
""",
    "levels": """# DCCs at these speeds/forces, besides rest: vel_lin m/s, vel_ang rad/s, force N, moment N*m.
# Columns get the level tag, e.g. acc_lin_max_v0p5_w0_f0_m0 for vel_lin = 0.5.
# [[levels]]
# vel_lin = 0.5
""",
    "points": """# Performance points (seed 001 eq. 5): the map reports their scale alpha_i per configuration.
# acc_lin m/s^2, acc_ang rad/s^2, force N, moment N*m, vel_lin m/s, vel_ang rad/s.
# [[points]]
# name = "p1"
# acc_lin = 2.0
""",
    "run": """# Configurations per task: each task writes one Parquet part per actuator set.
[run]
chunk = 20000
""",
}

HEADER = """# dcmap run configuration, written by `python -m pipeline init {robot} --to {to}`.
# Units are SI throughout: m, kg, s, rad, N, N*m (grids of kind "sets"/"ranges" may use unit = "deg").
# Tables: [robot] the arm (URDF, operational frame, task rows, gear ratios, actuators);
#         [grid] the configurations; [[actuator_sets]] the actuators to compare;
#         [[levels]] speeds/forces at which extra DCCs are drawn; [[points]] performance points;
#         [run] chunk size; [stats] hypersurface settings; [selection] actuator selection.
# The map's fingerprint covers robot, grid, actuator sets, levels, points and run: editing [stats]
# or [selection] does not invalidate a map. Map it:   python -m pipeline map {to}
# Started from {source}.
"""


#: Keys whose values are file paths relative to the config file (urdf, mjcf, catalogues, a grid file).
PATH_KEYS = ("urdf", "mjcf", "catalog", "path", "optimize_catalog")


def _absolute_paths(text: str, base: Path) -> str:
    """Make every relative path value (:data:`PATH_KEYS`) absolute (relative to ``base``): the new
    file may live anywhere. ``erd:`` paths are kept (valid from anywhere)."""

    def fix(m: re.Match) -> str:
        key, val = m.group(1), m.group(2)
        if val.startswith("erd:") or Path(val).is_absolute():
            return m.group(0)
        return f'{key} = "{(base / val).resolve()}"'

    return re.sub(rf'^({"|".join(PATH_KEYS)})\s*=\s*"([^"]+)"', fix, text, flags=re.M)


def _strip_header(text: str) -> str:
    """``text`` without a header written by ``init`` (so that ``init FILE --to FILE2`` writes one)."""
    first = HEADER.splitlines()[0].split("{robot}")[0]
    if not text.startswith(first):
        return text
    lines = text.splitlines(keepends=True)
    while lines and lines[0].startswith("#"):
        lines.pop(0)
    return "".join(lines).lstrip("\n")


def _replace_grid(text: str, grid: str) -> str:
    """Replace the ``[grid]`` table (up to the next table header) by ``grid``."""
    lines = text.splitlines(keepends=True)
    out: list[str] = []
    skip = False
    for ln in lines:
        if re.match(r"^\s*\[\[?[A-Za-z_]", ln):
            if re.match(r"^\s*\[grid\]", ln):
                skip = True
                # drop the comment block right above the old grid
                while out and out[-1].lstrip().startswith("#"):
                    out.pop()
                out.append(grid + "\n")
                continue
            skip = False
        if not skip:
            out.append(ln)
    if not any(re.match(r"^\s*\[grid\]", ln) for ln in lines):
        out.append("\n" + grid)
    return "".join(out)


def write_starter(robot: str, to: Path, force: bool = False) -> Path:
    """Write the annotated starter config of ``robot`` to ``to`` and check that it loads."""
    from pipeline.model.config import load_config
    from pipeline.model.robot import read_toml, spec_path

    src = spec_path(robot)
    to = Path(to)
    if to.suffix != ".toml":
        raise OutputError("expected a file name ending in .toml", str(to), "--to")
    if to.exists() and not force:
        raise OutputError("exists; use --force to replace it", str(to), "--to")
    text = _strip_header(src.read_text())
    text = _absolute_paths(text, src.parent)
    text = _replace_grid(text, GRID_EXAMPLE.format(count=1000))
    raw = read_toml(src)
    for table, example in EXAMPLES.items():
        if table not in raw:
            text = text.rstrip() + "\n\n" + example
    text = HEADER.format(robot=robot, to=to, source=src.resolve()) + "\n" + text.lstrip()
    with staged_config(to) as tmp:
        tmp.write_text(text)
        load_config(str(tmp))  # the starter must be a valid config (a bug here is ours, not the user's)
    return to


@contextmanager
def staged_config(to: Path) -> Iterator[Path]:
    """The one write of a config file ``init`` makes: the block writes (and checks) the hidden
    sibling ``.STEM.tmp-PID.toml`` that replaces ``to`` (fsynced, renamed) only when the block
    ends without an exception, so a failing, full or killed ``init --force`` leaves the old
    ``to``. A storage failure is one line (exit 2)."""
    from pipeline import faults
    from pipeline.datasets.storage import fsync_dir, storage_error

    tmp = to.with_name(f".{to.stem}.tmp-{os.getpid()}.toml")
    try:
        to.parent.mkdir(parents=True, exist_ok=True)
        clean_dead_init_temps(to)
        yield tmp
        faults.at("init.before-rename")  # the new file whole, not yet in place
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, to)
        fsync_dir(to.parent)
    except OSError as exc:
        raise storage_error(exc, to) from None
    finally:
        tmp.unlink(missing_ok=True)


def clean_dead_init_temps(to: Path) -> list[Path]:
    """Remove the hidden temporary files of the file ``to`` (a config, a staged URDF) that an
    ``init`` killed between its write and its rename left: ``.STEM.tmp-PID.SUFFIX`` (staged:
    :func:`staged_config`, :func:`pipeline.jobs.init_urdf.stage_derived_urdf`), ``.NAME.tmp-PID``
    (an atomic write of ``to``) and ``..STEM.tmp-PID.SUFFIX.tmp-PID`` (the atomic write of a
    staged URDF); only those whose process is dead
    (:func:`pipeline.datasets.storage.clean_dead_temps`: a live ``init``'s are left alone).
    Returns what was removed."""
    import glob

    from pipeline.datasets.storage import clean_dead_temps

    stem, name, suffix = glob.escape(to.stem), glob.escape(to.name), glob.escape(to.suffix)
    patterns = (f".{stem}.tmp-*{suffix}", f".{name}.tmp-*", f"..{stem}.tmp-*{suffix}.tmp-*")
    return [Path(str(p)) for pat in patterns for p in clean_dead_temps(to.parent, pat)]

"""Run configurations as data: a built-in config read into a dict, changed as a dict, written as
TOML (tomli_w). No test edits a config's text.

- :func:`robot_config` reads ``configs/NAME.toml`` with its relative paths made absolute, so the
  dict can be written anywhere;
- :func:`merged` changes a config table by table (nested dicts merge, anything else replaces);
- :func:`write_config` writes a dict as TOML;
- :func:`small_config` writes one of the suite's small runs (:data:`SMALL`), optionally changed;
- :func:`planar3_config` writes the planar3 run of the reliability and cluster tests;
- :func:`task_config` writes a task-space config with another ``[grid]`` table.
"""

from __future__ import annotations

import copy
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import tomli_w
import tomllib

from tests.helpers.paths import ROOT

CONFIGS = ROOT / "configs"

#: Keys (table, key) whose string value is a path relative to the config file.
PATH_KEYS = (("robot", "urdf"), ("robot", "catalog"), ("grid", "path"), ("selection", "optimize_catalog"))

# A small PUMA 560 grid (AKB angles, deg): 2 x 2 x 2 x 3 = 24 configurations, q5 = 0 is the wrist
# singularity (8 singular configurations per actuator set); chunk 5: 5 parts per actuator set.
_PUMA_SMALL = {
    "grid": {"kind": "sets", "unit": "deg", "values": [[0], [45, -90], [0, 90], [0, 90], [0, 45, 90], [0]]},
    "run": {"chunk": 5},
}

# planar3: 300 random configurations (3 parts of 100), two actuator sets, a speed level and a point.
_PLANAR3_SMALL = {
    "grid": {"kind": "random", "count": 300, "seed": 1},
    "run": {"chunk": 100},
    "actuator_sets": [{"name": "original"}, {"name": "half", "scale_peak_torque": [0.5, 0.5, 0.5]}],
    "levels": [{"vel_lin": 0.1}],
    "points": [{"name": "p1", "acc_lin": 2.0}],
}

#: The small runs of the suite: the built-in config of the arm with these tables changed.
SMALL: dict[str, dict[str, Any]] = {"puma560": _PUMA_SMALL, "planar3": _PLANAR3_SMALL}


def robot_config(name: str) -> dict[str, Any]:
    """``configs/NAME.toml`` as a dict, every path of :data:`PATH_KEYS` absolute."""
    data = tomllib.loads((CONFIGS / f"{name}.toml").read_text())
    for table, key in PATH_KEYS:
        value = data.get(table, {}).get(key)
        if isinstance(value, str) and not Path(value).is_absolute() and not re.match(r"^[a-z][a-z0-9+]*:", value):
            data[table][key] = str((CONFIGS / value).resolve())
    return data


def merged(base: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with ``changes`` applied: a dict value merges into the table of the same name, any
    other value (a list of tables, a number) replaces it; ``None`` removes the key."""
    out = copy.deepcopy(dict(base))
    for key, value in changes.items():
        if value is None:
            out.pop(key, None)
        elif isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def write_config(path: Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as TOML to ``path``; returns ``path``."""
    path.write_text(tomli_w.dumps(dict(data)))
    return path


def small_config(tmp: Path, arm: str = "puma560", *, name: str | None = None, **changes: Any) -> Path:
    """``tmp/NAME`` (default ``small.toml`` for puma560, ``p3.toml`` for planar3): the small run
    of ``arm`` (:data:`SMALL`) with ``changes`` merged table by table (:func:`merged`), e.g.
    ``small_config(tmp, "planar3", grid={"seed": 2}, stats={"rays": 66})``."""
    data = merged(merged(robot_config(arm), SMALL[arm]), changes)
    return write_config(tmp / (name or {"planar3": "p3.toml"}.get(arm, "small.toml")), data)


def planar2_config(tmp: Path, count: int = 12, chunk: int = 6, *, name: str = "p2.toml") -> Path:
    """``tmp/NAME``: planar2 (the built-in config) on ``count`` random configurations in chunks of
    ``chunk``: the small run of the query-sandbox and input-gate tests."""
    changes = {"grid": {"count": count}, "run": {"chunk": chunk}}
    return write_config(tmp / name, merged(robot_config("planar2"), changes))


def planar3_config(
    tmp: Path, count: int, *, seed: int = 7, name: str = "cfg.toml", urdf: Path | str | None = None
) -> Path:
    """``tmp/NAME``: planar3 on ``count`` random configurations (``seed``), two actuator sets
    (original, half), a speed level and a point: the run of the reliability and cluster tests.
    ``urdf``: another URDF path (e.g. a relative one, as a user writes it)."""
    robot = robot_config("planar3")["robot"]
    if urdf is not None:
        robot["urdf"] = str(urdf)
    data = {
        "robot": robot,
        "grid": {"kind": "random", "count": count, "seed": seed},
        "actuator_sets": [{"name": "original"}, {"name": "half", "scale_peak_torque": [0.5, 0.5, 0.5]}],
        "levels": [{"vel_lin": 0.2}],
        "points": [{"name": "p1", "acc_lin": 2.0}],
    }
    return write_config(tmp / name, data)


def task_config(
    tmp: Path,
    grid: str | Mapping[str, Any],
    robot: str = "puma560_task",
    task: list[str] | None = None,
    name: str = "c",
) -> Path:
    """``tmp/NAME.toml``: ``configs/ROBOT.toml`` with ``grid`` in place of its ``[grid]`` table (a
    dict, or the TOML text of a ``[grid]`` table, parsed) and, if given, the task rows ``task``."""
    table = tomllib.loads(grid)["grid"] if isinstance(grid, str) else dict(grid)
    data = robot_config(robot)
    data["grid"] = table
    if task is not None:
        data["robot"]["task"] = list(task)
    return write_config(tmp / f"{name}.toml", data)

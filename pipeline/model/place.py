"""The ``[place]`` table: the search space of base placement (``dcmap place CONFIG TASK``).

Lengths in m, yaw in rad (or degrees with ``unit = "deg"``, as in ``[grid]``)::

    [place]
    x = [-0.5, 0.5]          # m, base x range (world frame)
    y = [-0.5, 0.5]          # m, base y range
    step = 0.05              # m, the x and y step
    z = 0.0                  # m, a fixed base height; or z = [0.0, 0.4] with z_step = 0.1
    yaw = [0, 345]           # base yaw about world z; with yaw_step (a single value needs none)
    yaw_step = 15
    unit = "deg"             # of yaw and yaw_step (default "rad")
    seeds = 16               # IK seeds per target (numeric IK only; the closed forms need none)
    seed = 0                 # their random seed

Candidate values of each axis are ``lo + i·step`` (i = 0, 1, … while ≤ hi + 1e-9), as a task
grid's box (:mod:`pipeline.model.taskgrid`). A candidate is (x, y, z, ψ): the robot's base frame
at (x, y, z) turned by ψ about the world z axis; candidate ids run x slowest, then y, z, ψ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import ConfigError

#: Keys of the ``[place]`` table.
PLACE_KEYS = ("x", "y", "step", "z", "z_step", "yaw", "yaw_step", "unit", "seeds", "seed")
#: Largest number of candidate base poses (a typo in a step is one line, not an hour).
MAX_CANDIDATES = 10**6
#: Stated ranges (m): every coordinate within ±MAX_COORD, steps from MIN_STEP.
MAX_COORD, MIN_STEP = 1e3, 1e-6


@dataclass(frozen=True)
class PlaceSpace:
    """The candidate base poses: ranges (lo, hi) [m] of x, y, z with their steps [m], yaw
    (lo, hi) and its step [rad] (a single value: step 0), and the numeric IK's seeds."""

    x: tuple[float, float]
    y: tuple[float, float]
    step: float
    z: tuple[float, float]
    z_step: float
    yaw: tuple[float, float]
    yaw_step: float
    seeds: int = 16
    seed: int = 0

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The candidate values of x, y, z [m] and yaw [rad] (module docstring)."""
        return (
            _values(self.x, self.step),
            _values(self.y, self.step),
            _values(self.z, self.z_step),
            _values(self.yaw, self.yaw_step),
        )

    def candidates(self) -> np.ndarray:
        """(C, 4) base poses [x, y, z (m), yaw (rad)], x slowest, yaw fastest."""
        mesh = np.meshgrid(*self.axes(), indexing="ij")
        return np.stack([m.ravel() for m in mesh], axis=1)

    @property
    def size(self) -> int:
        return math.prod(len(a) for a in self.axes())


def _values(r: tuple[float, float], step: float) -> np.ndarray:
    if step <= 0 or r[1] <= r[0]:
        return np.array([r[0]])
    k = int(math.floor((r[1] - r[0]) / step + 1e-9)) + 1
    return np.round(r[0] + step * np.arange(k), 12)  # 5.6e-17 is 0


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _range(t: dict, key: str, src: str, unit: str, fixed_ok: bool) -> tuple[float, float]:
    v: Any = t.get(key, 0.0 if fixed_ok else None)
    if fixed_ok and _number(v):
        return float(v), float(v)
    ok = isinstance(v, list) and len(v) == 2 and all(_number(a) for a in v) and v[0] <= v[1]
    if not ok or max(abs(v[0]), abs(v[1])) > MAX_COORD:
        what = f"a number or [min, max] ({unit})" if fixed_ok else f"[min, max] ({unit}) with min <= max"
        raise ConfigError(f"expected {what}, within ±{MAX_COORD:g}, got {v!r}", src, f"place.{key}")
    return float(v[0]), float(v[1])


def _step(t: dict, key: str, src: str, unit: str, needed: bool) -> float:
    if key not in t:
        if needed:
            raise ConfigError(f"expected a step ({unit}) > 0 for the range", src, f"place.{key}")
        return 0.0
    v = t[key]
    if not _number(v) or not (MIN_STEP <= v <= MAX_COORD):
        raise ConfigError(f"expected a step from {MIN_STEP:g} to {MAX_COORD:g} ({unit}), got {v!r}", src,
                          f"place.{key}")  # fmt: skip
    return float(v)


def _count(t: dict, key: str, default: int, lo: int, hi: int, src: str) -> int:
    v = t.get(key, default)
    if not isinstance(v, int) or isinstance(v, bool) or not (lo <= v <= hi):
        raise ConfigError(f"expected an integer from {lo} to {hi}, got {v!r}", src, f"place.{key}")
    return v


def place_from_table(t: Any, src: str) -> PlaceSpace:
    """Parse and validate a ``[place]`` table (module docstring); one-line ConfigError naming the key."""
    if not isinstance(t, dict):
        raise ConfigError("expected a table [place] (x, y, step, z, yaw, yaw_step)", src, "place")
    for k in t:
        if k not in PLACE_KEYS:
            raise ConfigError(f"unknown key; expected {', '.join(PLACE_KEYS)}", src, f"place.{k}")
    unit = t.get("unit", "rad")
    if unit not in ("rad", "deg"):
        raise ConfigError(f'expected unit = "rad" or "deg", got {unit!r}', src, "place.unit")
    x, y = _range(t, "x", src, "m", False), _range(t, "y", src, "m", False)
    step = _step(t, "step", src, "m", x[1] > x[0] or y[1] > y[0])
    z = _range(t, "z", src, "m", True)
    z_step = _step(t, "z_step", src, "m", z[1] > z[0])
    yaw = _range(t, "yaw", src, unit, True)
    yaw_step = _step(t, "yaw_step", src, unit, yaw[1] > yaw[0])
    k = math.pi / 180.0 if unit == "deg" else 1.0
    space = PlaceSpace(x, y, step, z, z_step, (yaw[0] * k, yaw[1] * k), yaw_step * k,
                       _count(t, "seeds", 16, 1, 4096, src), _count(t, "seed", 0, 0, 2**31, src))  # fmt: skip
    if space.size > MAX_CANDIDATES:
        raise ConfigError(f"{space.size} candidate base poses; at most {MAX_CANDIDATES}: use larger steps", src,
                          "place")  # fmt: skip
    return space

"""The ``[selection]`` table of a run config, validated when the config is loaded (actuator
selection, seed 001 §3: :mod:`pipeline.selection`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.model.fields import choice, is_number, string, table

#: The keys of ``[selection]``.
SELECTION_KEYS = ("q", "unit", "description", "mode", "weights", "optimize_catalog")
#: The workspace modes a config may set (``single`` is the one-configuration case, not a mode).
WORKSPACE_MODES = ("average", "all")


@dataclass(frozen=True)
class SelectionSettings:
    """The validated ``[selection]`` table of a run config."""

    q: np.ndarray | None = None  # (n,) rad
    description: str = ""
    mode: str = "average"
    weights: np.ndarray | None = None
    optimize_catalog: Path | None = None  # the optimiser's catalogue (must be monotonic)


def _numbers(v: Any, n: int, src: str, key: str) -> np.ndarray:
    if (
        not isinstance(v, list)
        or len(v) != n
        or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
    ):
        raise ConfigError(f"expected a list of {n} numbers", src, key)
    if not all(is_number(x) for x in v):
        raise ConfigError("values must be finite", src, key)
    return np.array(v, dtype=float)


def _weights(t: dict, grid_size: int, src: str) -> np.ndarray | None:
    if "weights" not in t:
        return None
    w = _numbers(t["weights"], grid_size, src, "selection.weights")
    if np.any(w < 0) or not w.sum() > 0:
        raise ConfigError("weights must be >= 0 with a positive sum", src, "selection.weights")
    return w


def _catalog(t: dict, src: str) -> Path | None:
    cat = t.get("optimize_catalog")
    if cat is None:
        return None
    if not isinstance(cat, str) or not cat:
        raise ConfigError(f"expected a path to a catalogue CSV, got {cat!r}", src, "selection.optimize_catalog")
    return Path(cat) if Path(cat).is_absolute() else Path(src).parent / cat


def parse_selection_table(t: Any, n: int, grid_size: int, src: str) -> SelectionSettings:
    """Validate ``[selection]``::

    [selection]
    q = [0, -45, 45, 0, 45, 0]     # the single-configuration case, in `unit`
    unit = "deg"                   # "rad" (default) or "deg"
    description = "why this q"
    mode = "average"               # workspace mode: "average" (eq. 18) or "all"
    weights = [...]                # optional, one per grid configuration (eq. 18), >= 0
    optimize_catalog = "x.csv"     # optional: the catalogue of --method optimize (monotonic),
                                   # relative to the config file; default: the robot's
    """
    t = table(t, "selection", SELECTION_KEYS, src)
    unit = choice(t, "unit", ("rad", "deg"), src, "selection")
    q = _numbers(t["q"], n, src, "selection.q") if "q" in t else None
    if q is not None and unit == "deg":
        q = np.deg2rad(q)
    return SelectionSettings(
        q,
        string(t, "description", src, "selection", default=""),
        choice(t, "mode", WORKSPACE_MODES, src, "selection"),
        _weights(t, grid_size, src),
        _catalog(t, src),
    )

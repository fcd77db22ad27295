"""The one JSON encoding of every document dcmap writes (inspect, selection, manifest, metadata).

Non-finite numbers, the only values plain JSON cannot hold, are encoded as:

- NaN (*not applicable*, e.g. the angular capability of an arm with no angular task rows) → ``null``;
- +∞ (*unbounded*, e.g. ``point.scale`` where no DCE row ever binds) → the string ``"inf"``;
- −∞ → the string ``"-inf"``.

So "not applicable" and "unbounded" stay distinct, the string ``"nan"`` never appears, and every
document parses with a strict parser (``json.loads(text, parse_constant=...)`` that rejects
``NaN``/``Infinity``). numpy scalars and arrays are converted to Python numbers and lists.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

INF, NEG_INF = "inf", "-inf"


def number(x: float | np.floating) -> float | str | None:
    """One float in the encoding above."""
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return INF if x > 0 else NEG_INF
    return x


def plain(obj: Any) -> Any:
    """``obj`` with every float, numpy scalar and array replaced by its JSON-ready form."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return number(obj)
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)  # paths and other scalars


def dumps(obj: Any, *, indent: int | None = 2, sort_keys: bool = False) -> str:
    """Strict JSON text of ``obj`` (raises if anything non-finite slipped through)."""
    return json.dumps(plain(obj), indent=indent, sort_keys=sort_keys, allow_nan=False)


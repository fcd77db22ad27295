"""Colours of the recordings: the limiting actuator's tab10 colour, and colour maps of values."""

from __future__ import annotations

import numpy as np

TAB10 = np.array(
    [
        (31, 119, 180),
        (255, 127, 14),
        (44, 160, 44),
        (214, 39, 40),
        (148, 103, 189),
        (140, 86, 75),
        (227, 119, 194),
        (127, 127, 127),
        (188, 189, 34),
        (23, 190, 207),
    ],
    dtype=np.uint8,
)
GREY = np.array((160, 160, 160), dtype=np.uint8)


def actuator_colors(actuator: np.ndarray) -> np.ndarray:
    """(N, 3) uint8: tab10 colour of 1-based actuator i (colour i - 1), grey where null / 0."""
    a = np.nan_to_num(np.asarray(actuator, dtype=float), nan=0.0).astype(np.int64)
    return np.where((a > 0)[:, None], TAB10[(a - 1) % 10], GREY)


#: The RGBA of a value that is not finite in :func:`colormap` (``missing=MISSING``): faint grey.
MISSING = (128, 128, 128, 70)


def colormap(values: np.ndarray, name: str = "viridis", missing: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """RGBA uint8 (N, 4) of values scaled to their finite range; ``missing``: the RGBA of the
    values that are not finite (None: the colour map's lowest colour)."""
    import matplotlib

    v = np.asarray(values, dtype=float)
    fin = np.isfinite(v)
    lo, hi = (np.min(v[fin]), np.max(v[fin])) if fin.any() else (0.0, 1.0)
    t = np.where(fin, (v - lo) / (hi - lo) if hi > lo else 0.5, 0.0)
    rgba = (matplotlib.colormaps[name](t) * 255).astype(np.uint8)
    if missing is not None:
        rgba[~fin] = missing
    return rgba

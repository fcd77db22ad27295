"""The one tolerance of the suite: how two computations of the same floating-point number compare.

Two computations of the same number (the API's one block of N and the map's blocks of 5, one
part or five, Dask blocks or one process, another CPU's BLAS kernels) agree to the last few bits,
not bit for bit: OpenBLAS's AVX-512 kernels change the last bits with the batch length, and
``DCMAP_JITTER`` (pipeline.dce.dynamics) makes every machine show that. So:

- floats, arrays, nested lists (list columns, recording rows) compare with :func:`assert_close`:
  relative ``RTOL`` = 1e-9 per element, plus an absolute floor of ``RTOL · floor`` times the
  largest magnitude of the compared collection, for entries that are zero up to round-off (a
  gravity torque about a vertical axis, a cancelled sum). A column of scalars (rows of unrelated
  magnitudes) uses ``floor = FLOOR`` = 1e-3; one cell of a list column (the 2n rows of ℂ, 𝔸, a
  vertex list: one vector) is compared normwise, ``floor = 1``: ‖a − b‖∞ ≤ RTOL ‖b‖∞. ℂ shows
  why: its small eigenvalues are differences of entries 10³ times larger, amplified by the
  conditioning of J, so their relative error is that much larger than the vector's;
- a label decided by a near-tie (a limiting actuator, an argmax) is compared through its value:
  :func:`assert_label_within_tie` accepts any label whose value is within the tolerance of the
  extremum;
- exact comparisons stay where the product promises bit-equality (a resumed map and a clean run
  of the same blocks), and for integers, labels and flags whose deciding margin is wider.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence

import numpy as np

#: Relative tolerance between two computations of the same number.
RTOL = 1e-9
#: Absolute floor, as a fraction of RTOL times the largest magnitude compared (module docstring).
FLOOR = 1e-3


def _flat(x) -> np.ndarray:
    """Nested lists / tuples / arrays of numbers (None for null) as one float array (NaN for null)."""
    if x is None:
        return np.array([np.nan])
    if isinstance(x, (list, tuple)):
        parts = [_flat(v) for v in x]
        return np.concatenate(parts) if parts else np.zeros(0)
    return np.asarray(x, dtype=float).ravel()


def _nulls(x) -> list[bool]:
    """Where a nested value holds null (None), element by element as :func:`_flat` lays it out."""
    if x is None:
        return [True]
    if isinstance(x, (list, tuple)):
        return [n for v in x for n in _nulls(v)]
    return [False] * np.asarray(x).size


def close(actual, expected, *, rtol: float = RTOL, atol: float | None = None, floor: float = FLOOR) -> bool:
    """:func:`assert_close` as a predicate."""
    try:
        assert_close(actual, expected, rtol=rtol, atol=atol, floor=floor)
    except AssertionError:
        return False
    return True


def assert_close(
    actual, expected, *, rtol: float = RTOL, atol: float | None = None, floor: float = FLOOR, what: str = ""
) -> None:
    """``actual`` equals ``expected`` within ``rtol`` per element and the absolute floor
    ``rtol · floor · max|expected|`` of the module docstring (``atol`` overrides it); NaN and null
    positions must match exactly."""
    a, b = _flat(actual), _flat(expected)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} and {b.shape}"
    assert _nulls(actual) == _nulls(expected), f"{what}: nulls differ"
    finite = np.isfinite(b) & np.isfinite(a)
    assert np.array_equal(a[~finite], b[~finite], equal_nan=True), f"{what}: non-finite values differ"
    if atol is None:
        scale = float(np.max(np.abs(b[finite]), initial=0.0))
        atol = rtol * floor * scale
    np.testing.assert_allclose(a[finite], b[finite], rtol=rtol, atol=atol, err_msg=what)


def assert_frames_close(
    a,
    b,
    columns: Iterable[str] | None = None,
    *,
    rtol: float = RTOL,
    ties: Mapping[str, Callable[[int, object, object], bool]] | None = None,
    where: Mapping[str, np.ndarray] | None = None,
) -> None:
    """Polars frames ``a`` and ``b`` (same rows, same order) hold the same values: float and
    float-list columns by :func:`assert_close` (list columns row by row), other columns exactly,
    except the label columns of ``ties``: where their labels differ, ``ties[c](row, label_a,
    label_b)`` must say that both labels are within the tolerance of the deciding extremum.
    ``where[c]`` (a boolean mask of rows) compares column ``c`` on those rows only (for example
    ``cond_j`` off the singular rows, where it is round-off: any value ≥ 1e8 flags them)."""
    ties = dict(ties or {})
    where = dict(where or {})
    assert a.height == b.height, f"{a.height} rows against {b.height}"
    for c in columns if columns is not None else a.columns:
        x, y = a[c], b[c]
        if c in where:
            x, y = x.filter(where[c]), y.filter(where[c])
        dtype = x.dtype
        inner = getattr(dtype, "inner", None)
        if dtype.is_float() or (inner is not None and _is_float_list(dtype)):
            xs, ys = x.to_list(), y.to_list()
            if dtype.is_float():
                assert_close(xs, ys, rtol=rtol, what=c)
            else:
                for k, (u, v) in enumerate(zip(xs, ys)):
                    assert_close(u, v, rtol=rtol, floor=1.0, what=f"{c}[{k}]")
        elif c in ties:
            for k, (u, v) in enumerate(zip(x.to_list(), y.to_list())):
                assert u == v or ties[c](k, u, v), f"{c}[{k}]: {u!r} against {v!r} is not a near-tie"
        else:
            assert x.to_list() == y.to_list(), c


def _is_float_list(dtype) -> bool:
    while getattr(dtype, "inner", None) is not None:
        dtype = dtype.inner
    return dtype.is_float()


def assert_label_within_tie(
    got, want, values: Mapping | Sequence[float], *, best: str = "min", rtol: float = RTOL, what: str = ""
) -> None:
    """``got`` is an acceptable label where ``want`` is expected: equal, or its value
    (``values[got]``) within ``rtol`` of the extremum (``best`` = ``"min"`` or ``"max"``) of
    ``values`` (a mapping or a sequence indexed by label), as ``values[want]`` must be too."""
    if got == want:
        return
    vals = list(values.values()) if isinstance(values, Mapping) else list(values)
    ext = min(vals) if best == "min" else max(vals)
    for label in (got, want):
        v = values[label]
        assert math.isclose(v, ext, rel_tol=rtol, abs_tol=rtol * FLOOR * max(abs(ext), 1e-300)), (
            f"{what}: label {label!r} has value {v!r}, the {best} is {ext!r}: not a near-tie"
        )

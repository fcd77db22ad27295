"""Small batched linear algebra: memory layouts and row norms, shared by the maths core.

Two layouts hold the same (N, ...) batch of small arrays: *batch-first* (C order, the public one)
and *component-major* (..., N), where every entry is a contiguous N-vector; elementwise numpy work
over many small arrays is several times faster in the second (see :mod:`pipeline.dce.rigid`).
"""

from __future__ import annotations

import numpy as np


def batch_first(a: np.ndarray) -> np.ndarray:
    """A component-major array (..., N) as a C-contiguous (N, ...) one.

    One strided copy per component: for the small component counts used here this is faster
    than numpy's transposing copy (which walks the (N, ...) output against the source layout)."""
    N = a.shape[-1]
    flat = a.reshape(-1, N)
    out = np.empty((N, len(flat)))
    for k, row in enumerate(flat):
        out[:, k] = row
    return out.reshape((N,) + a.shape[:-1])


def component_major(a: np.ndarray) -> np.ndarray:
    """The inverse of :func:`batch_first`: (N, ...) -> C-contiguous (..., N)."""
    N = a.shape[0]
    flat = a.reshape(N, -1)
    out = np.empty((flat.shape[1], N))
    for k in range(flat.shape[1]):
        out[k] = flat[:, k]
    return out.reshape(a.shape[1:] + (N,))


def norm_last(x: np.ndarray) -> np.ndarray:
    """Euclidean norm over the last axis, as an explicit sum of squares: the same numbers as
    ``np.linalg.norm(x, axis=-1)`` (which reduces in the same order for up to 8 entries) at a
    fraction of its cost on short, strided axes."""
    if x.shape[-1] == 0:
        return np.zeros(x.shape[:-1])
    s = x[..., 0] * x[..., 0]
    for i in range(1, x.shape[-1]):
        s += x[..., i] * x[..., i]
    return np.sqrt(s)


def norm1(A: np.ndarray) -> np.ndarray:
    """Matrix 1-norms (largest column sum of |entries|) of a batch (N, m, n): the same numbers
    as ``np.abs(A).sum(axis=1).max(axis=1)`` (same summation order), about 3x faster."""
    a = np.abs(A)
    s = a[:, 0].copy()
    for i in range(1, a.shape[1]):
        s += a[:, i]
    m = s[:, 0].copy()
    for j in range(1, s.shape[1]):
        np.maximum(m, s[:, j], out=m)
    return m


def batched_inv(M: np.ndarray, fill: float = 0.0) -> np.ndarray:
    """Inverses of a batch (N, k, k); a matrix that is exactly singular gets ``fill`` everywhere.

    numpy's batched inverse fails for the whole batch if one matrix is exactly singular; those
    (rare) batches are redone matrix by matrix."""
    try:
        return np.linalg.inv(M)
    except np.linalg.LinAlgError:
        out = np.empty_like(M)
        for i, Mi in enumerate(M):
            try:
                out[i] = np.linalg.inv(Mi)
            except np.linalg.LinAlgError:
                out[i] = fill
        return out

"""Mergeable per-ray statistics: weighted moments (Chan's update), min/max with ids, log-histograms for quantiles."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.surfaces.settings import HIST_BINS, HIST_HI, HIST_LO

# ---------------------------------------------------------------------------------------------
# Mergeable partial statistics


@dataclass
class Partial:
    """Per-ray partial statistics of one actuator set (all arrays (R,) unless said)."""

    n: int  # configurations included (weight > 0)
    excluded: int  # singular configurations excluded
    W: np.ndarray  # weight sum over finite distances
    mean: np.ndarray  # weighted mean over finite distances
    M2: np.ndarray  # Σ w (s − mean)² over finite distances
    W_inf: np.ndarray  # weight of unbounded (+inf) distances
    n_inf: np.ndarray  # count of unbounded distances
    min: np.ndarray
    max: np.ndarray
    argmin: np.ndarray  # config_id of the minimum (-1 if none)
    argmax: np.ndarray
    hist: np.ndarray  # (R, HIST_BINS + 2) weights
    colliding: int = 0  # configurations in proven collision excluded (capability column colliding)

    @staticmethod
    def empty(R: int) -> Partial:
        z = np.zeros(R)
        return Partial(
            0,
            0,
            z.copy(),
            z.copy(),
            z.copy(),
            z.copy(),
            np.zeros(R, dtype=np.int64),
            np.full(R, np.inf),
            np.full(R, -np.inf),
            np.full(R, -1, dtype=np.int64),
            np.full(R, -1, dtype=np.int64),
            np.zeros((R, HIST_BINS + 2)),
        )


def hist_index(x: np.ndarray) -> np.ndarray:
    """Histogram bin of distances: 0 underflow (< 1e-4, incl. 0), HIST_BINS + 1 overflow (>= 1e4,
    inf); NaN counts as underflow. Bin k in 1..HIST_BINS holds [10^(LO + (k−1) Δ), 10^(LO + k Δ)),
    Δ = (HIST_HI − HIST_LO) / HIST_BINS, computed as ⌊ln(x) / (Δ ln 10)⌋ + 1 − LO/Δ (natural log:
    twice as fast as log10; a value within rounding of an edge may fall in either bin)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.log(x)
    b *= HIST_BINS / ((HIST_HI - HIST_LO) * np.log(10.0))
    b += 1.0 - HIST_LO * HIST_BINS / (HIST_HI - HIST_LO)
    np.floor(b, out=b)
    np.fmax(b, 0.0, out=b)  # -inf (x = 0) and NaN -> underflow
    np.fmin(b, HIST_BINS + 1.0, out=b)
    return b.astype(np.int64)


#: Configurations per pass of :func:`partial_from` (its temporaries stay in the CPU cache).
BLOCK = 256


def partial_from(dist: np.ndarray, w: np.ndarray, ids: np.ndarray, excluded: int) -> Partial:
    """Partial statistics of distances (N, R) with weights (N,) >= 0 and config ids (N,).

    Moments and extremes of :data:`BLOCK` configurations at a time, merged as two partials are
    (:func:`merge`); one weighted bincount for the histograms."""
    R = dist.shape[1]
    keep = w > 0
    if not keep.all():
        dist, w, ids = dist[keep], w[keep], ids[keep]
    p = Partial.empty(R)
    p.excluded = excluded
    if len(w) == 0:
        return p
    uniform = bool(np.all(w == 1.0))
    bins = np.empty(dist.shape, dtype=np.int64)
    offset = np.arange(R) * (HIST_BINS + 2)
    for a in range(0, len(w), BLOCK):
        b = min(len(w), a + BLOCK)
        blk = _moments(dist[a:b], w[a:b], ids[a:b], uniform)
        p = blk if a == 0 else merge(p, blk, hist=False)
        bins[a:b] = hist_index(dist[a:b])
        bins[a:b] += offset
    weights = None if uniform else np.broadcast_to(w[:, None], dist.shape).ravel()
    p.hist = np.bincount(bins.ravel(), weights=weights, minlength=R * (HIST_BINS + 2)).reshape(R, HIST_BINS + 2)
    p.hist = p.hist.astype(float, copy=False)
    p.excluded = excluded
    return p


def _moments(dist: np.ndarray, w: np.ndarray, ids: np.ndarray, uniform: bool) -> Partial:
    """The partial of one block of configurations (weights > 0), without histograms."""
    R = dist.shape[1]
    fin = np.isfinite(dist)
    all_finite = bool(fin.all())
    xf = dist if all_finite else np.where(fin, dist, 0.0)
    if uniform:
        W = np.full(R, float(len(w))) if all_finite else fin.sum(axis=0).astype(float)
        sw = xf.sum(axis=0)
    else:
        wf = np.where(fin, w[:, None], 0.0)
        W = wf.sum(axis=0)
        sw = (wf * xf).sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(W > 0, sw / np.where(W > 0, W, 1.0), 0.0)
    dev = xf - mean
    dev *= dev
    if uniform:
        if not all_finite:
            dev[~fin] = 0.0
        M2 = dev.sum(axis=0)
        n_inf = len(w) - W.astype(np.int64)
        W_inf = n_inf.astype(float)
    else:
        M2 = (wf * dev).sum(axis=0)
        n_inf = (~fin).sum(axis=0)
        W_inf = np.where(fin, 0.0, w[:, None]).sum(axis=0)
    amin, amax = np.argmin(dist, axis=0), np.argmax(dist, axis=0)
    cols = np.arange(R)
    return Partial(
        len(w),
        0,
        W,
        mean,
        M2,
        W_inf,
        n_inf,
        dist[amin, cols],
        dist[amax, cols],
        ids[amin],
        ids[amax],
        np.zeros((0, 0)),
    )


def merge(a: Partial, b: Partial, hist: bool = True) -> Partial:
    """Combine two partials (associative, commutative up to ties of min/max ids); ``hist=False``
    leaves the histograms out (partial_from's blocks have none yet)."""
    W = a.W + b.W
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(W > 0, b.W / np.where(W > 0, W, 1.0), 0.0)
    delta = b.mean - a.mean
    mean = a.mean + delta * frac
    M2 = a.M2 + b.M2 + delta**2 * a.W * frac
    take_b_min = b.min < a.min
    take_b_max = b.max > a.max
    return Partial(
        a.n + b.n,
        a.excluded + b.excluded,
        W,
        mean,
        M2,
        a.W_inf + b.W_inf,
        a.n_inf + b.n_inf,
        np.where(take_b_min, b.min, a.min),
        np.where(take_b_max, b.max, a.max),
        np.where(take_b_min, b.argmin, a.argmin),
        np.where(take_b_max, b.argmax, a.argmax),
        a.hist + b.hist if hist else a.hist,
        a.colliding + b.colliding,
    )


def merge_dicts(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if k in out else v
    return out


def hist_quantiles(p: Partial, qs: Sequence[float]) -> np.ndarray:
    """Quantiles (Q, R) from the per-ray histograms (see module doc for the error bound)."""
    R = p.hist.shape[0]
    out = np.full((len(qs), R), np.nan)
    total = p.hist.sum(axis=1)
    cum = np.cumsum(p.hist, axis=1)
    edges = 10.0 ** np.linspace(HIST_LO, HIST_HI, HIST_BINS + 1)
    for i, q in enumerate(qs):
        for r in range(R):
            if total[r] <= 0:
                continue
            target = q * total[r]
            b = int(np.searchsorted(cum[r], target, side="left"))
            b = min(b, HIST_BINS + 1)
            if b == 0:
                lo, hi = max(p.min[r], 0.0), min(edges[0], p.max[r])
                prev = 0.0
            elif b == HIST_BINS + 1:
                lo, hi = edges[-1], p.max[r]
                prev = cum[r, b - 1]
            else:
                lo, hi = edges[b - 1], edges[b]
                prev = cum[r, b - 1]
            f = (target - prev) / p.hist[r, b] if p.hist[r, b] > 0 else 0.0
            f = min(max(f, 0.0), 1.0)
            if not np.isfinite(hi):
                v = np.inf if f > 0 or lo == np.inf else lo
            elif lo > 0 and b > 0:
                v = lo * (hi / lo) ** f
            else:
                v = lo + (hi - lo) * f
            out[i, r] = min(max(v, p.min[r]), p.max[r])
    return out


def finalize(p: Partial, qs: Sequence[float]) -> dict[str, np.ndarray]:
    """The statistics of a merged partial: min, max, mean, std, mean ± std, quantiles."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(p.W > 0, p.mean, np.nan)
        std = np.sqrt(np.where(p.W > 0, p.M2 / np.where(p.W > 0, p.W, 1.0), np.nan))
    unb = p.W_inf > 0
    mean = np.where(unb, np.inf, mean)
    std = np.where(unb, np.nan, std)
    none = np.full_like(mean, np.nan)
    res = {
        "min": np.where(p.n > 0, p.min, none),
        "max": np.where(p.n > 0, p.max, none),
        "mean": mean,
        "std": std,
        "mean_minus_std": mean - std,
        "mean_plus_std": mean + std,
    }
    for q, v in zip(qs, hist_quantiles(p, qs)):
        res[quantile_name(q)] = v
    return res


def quantile_name(q: float) -> str:
    s = f"{q * 100:g}".replace(".", "_")
    return f"q{s.zfill(2)}"

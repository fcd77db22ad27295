"""Statistical Dynamic Capability Hypersurfaces (seed 001 §2 Fig. 5, §3.4 eq. 18).

**One configuration.** The Dynamic Capability Hypersurface of a configuration is sampled along
rays from the origin in a *section* of p = (‖v̇‖, ‖ω̇‖, ‖F‖, ‖M‖, ‖v‖, ‖ω‖): the axes in the
section vary, the others are 0. Each axis i is scaled by a reference magnitude ref_i (SI), so a
ray is a unit vector u in the dimensionless coordinates x_i = p_i / ref_i and no norm ever mixes
units. The *distance* along ray u is the performance-point scale of the direction
p(u) = (u_i ref_i): the largest s with every DCE row holding on [0, s] (seed 001 eq. 11,
:func:`pipeline.points.point_scale`). The surface point is s·u (dimensionless), i.e. the
performance point s·u_i·ref_i in SI.

**Rays.** 2 axes: ``rays`` angles evenly spaced on [0, π/2]. 3 axes: the triangular lattice of
level k on the simplex x + y + z = 1 (k the smallest with (k+1)(k+2)/2 >= ``rays``), projected
onto the unit sphere; its k² triangles give the meshes. The lattice includes the three
coordinate planes (2-axis sub-sections, used by the figures).

**Across configurations** (optionally weighted, eq. 18 with w_j from the config): per ray and
actuator set the minimum and maximum (over configurations with w_j > 0), the weighted mean
μ = Σ w_j s_j / Σ w_j, the weighted population standard deviation
σ = √(Σ w_j (s_j − μ)² / Σ w_j), the *deviation surfaces* μ − σ and μ + σ, and quantiles.

**Singular configurations** (capability column ``singular``) are excluded when the section has
an acceleration or velocity axis (no balanced acceleration exists there: J⁻¹ is needed); they
are counted in ``n_excluded``. Gravity-infeasible configurations stay in, with distance 0 (their
true capability). Rays where no DCE row ever binds have distance +inf (counted in
``n_unbounded``; then mean = +inf and σ = NaN).

**Computation.** A Dask graph with one task per capability Parquet part (it reads only
config_id, actuator_set, q1..qn, singular and the weight column, evaluates the dynamics once per
block of configurations and vectorises over rays) and a binary tree reduction of mergeable
partials: weight sums, weighted means and squared-deviation sums (Chan's parallel update),
min/max with their configuration ids, and per-ray histograms. Quantiles come from those
histograms: 2048 log-spaced bins on [1e-4, 1e4] plus an underflow and an overflow bin,
log-linear interpolation inside the bin, clipped to [min, max]: the result lies in the bin of the
exact (weighted, inverse-CDF) quantile, so the relative error is <= 0.9 % (bin ratio 10^(8/2048))
for distances in [1e-4, 1e4]; below and above, it is interpolated towards min and max. Memory is bounded by the part size, never the
dataset.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from . import __version__
from .capability import POINT_FIELDS, POINT_UNITS, evaluate
from .config import load_config
from .errors import ConfigError, OutputError
from .points import point_scale
from .robots.spec import read_toml
from .schema import F64, I32, I64, STR, Column, arrow_schema
from .storage import write_atomic

AXIS_SYMBOLS = {"acc_lin": "|v'|", "acc_ang": "|w'|", "force": "|F|", "moment": "|M|", "vel_lin": "|v|", "vel_ang": "|w|"}
AXIS_UNITS = dict(zip(POINT_FIELDS, POINT_UNITS))
DEFAULT_SECTION = ("acc_lin", "acc_ang", "vel_lin")  # seed 001 Fig. 3 and 5
DEFAULT_SECTION_LINEAR = ("acc_lin", "force", "vel_lin")  # robots without angular task rows
DEFAULT_REFERENCE = {"acc_lin": 10.0, "acc_ang": 100.0, "force": 100.0, "moment": 10.0, "vel_lin": 1.0, "vel_ang": 2.0}
DEFAULT_RAYS = 500
DEFAULT_QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
HIST_LO, HIST_HI, HIST_BINS = -4.0, 4.0, 2048  # log10 range and bin count of the quantile histograms
STATS = ("min", "max", "mean", "std", "mean_minus_std", "mean_plus_std")
ACC_VEL = {"acc_lin", "acc_ang", "vel_lin", "vel_ang"}


@dataclass(frozen=True)
class StatsConfig:
    """The validated ``[stats]`` table."""

    section: tuple[str, ...] = DEFAULT_SECTION
    reference: dict = field(default_factory=lambda: {k: DEFAULT_REFERENCE[k] for k in DEFAULT_SECTION})
    rays: int = DEFAULT_RAYS
    quantiles: tuple[float, ...] = DEFAULT_QUANTILES
    weights: str = "uniform"

    @property
    def ref(self) -> np.ndarray:
        return np.array([self.reference[a] for a in self.section])

    def to_json(self) -> str:
        return json.dumps({"section": list(self.section), "reference": self.reference, "rays": self.rays,
                           "quantiles": list(self.quantiles), "weights": self.weights})

    @classmethod
    def from_json(cls, text: str | bytes) -> "StatsConfig":
        """The inverse of :meth:`to_json` (the ``dcmap.stats`` schema metadata of ``stats/``)."""
        d = json.loads(text)
        return cls(tuple(d["section"]), d["reference"], d["rays"], tuple(d["quantiles"]), d["weights"])


def parse_stats_table(t, src: str = "config", angular: bool = True) -> StatsConfig:
    """Validate a ``[stats]`` table::

        [stats]
        section = ["acc_lin", "acc_ang", "vel_lin"]   # 2 or 3 of acc_lin, acc_ang, force, moment, vel_lin, vel_ang
        reference = { acc_lin = 10.0, acc_ang = 100.0, vel_lin = 1.0 }   # SI, > 0, one per axis (defaults exist)
        rays = 500                 # >= 3; 3-axis sections round up to a full simplex lattice
        quantiles = [0.05, 0.5, 0.95]
        weights = "uniform"        # or a numeric column of the capability table, e.g. "alpha_pct"

    ``angular`` False (a robot without angular task rows): the default section is
    (acc_lin, force, vel_lin) and angular axes are refused.
    """
    default = DEFAULT_SECTION if angular else DEFAULT_SECTION_LINEAR
    if t is None:
        t = {}
    if not isinstance(t, dict):
        raise ConfigError("expected a table [stats]", src, "stats")
    extra = set(t) - {"section", "reference", "rays", "quantiles", "weights"}
    if extra:
        raise ConfigError(f"unknown key(s) {sorted(extra)}; expected section, reference, rays, quantiles, weights", src, "stats")
    section = t.get("section", list(default))
    if (not isinstance(section, list) or not 2 <= len(section) <= 3 or not all(isinstance(a, str) and a in POINT_FIELDS for a in section)
            or len(set(section)) != len(section)):
        raise ConfigError(f"expected 2 or 3 distinct axes out of {', '.join(POINT_FIELDS)}", src, "stats.section")
    if not angular and set(section) & {"acc_ang", "moment", "vel_ang"}:
        raise ConfigError("the robot has no angular task rows: use acc_lin, force, vel_lin only", src, "stats.section")
    if "vel_lin" in section and "vel_ang" in section:
        raise ConfigError("vel_lin and vel_ang together need the conservative mixed Coriolis bound per ray; use at most one speed axis", src, "stats.section")
    ref_t = t.get("reference", {})
    if not isinstance(ref_t, dict) or set(ref_t) - set(section):
        raise ConfigError(f"expected a table of reference magnitudes for the section axes {section}", src, "stats.reference")
    reference = {}
    for a in section:
        v = ref_t.get(a, DEFAULT_REFERENCE[a])
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"expected a finite number > 0 ({AXIS_UNITS[a]}), got {v!r}", src, f"stats.reference.{a}")
        reference[a] = float(v)
    rays = t.get("rays", DEFAULT_RAYS)
    if isinstance(rays, bool) or not isinstance(rays, int) or not 3 <= rays <= 100_000:
        raise ConfigError(f"expected an integer number of rays in [3, 100000], got {rays!r}", src, "stats.rays")
    qs = t.get("quantiles", list(DEFAULT_QUANTILES))
    if not isinstance(qs, list) or not all(not isinstance(x, bool) and isinstance(x, (int, float)) and 0 <= x <= 1 for x in qs) or len(set(qs)) != len(qs):
        raise ConfigError("expected a list of distinct numbers in [0, 1]", src, "stats.quantiles")
    weights = t.get("weights", "uniform")
    if not isinstance(weights, str) or not weights:
        raise ConfigError("expected \"uniform\" or a numeric column name of the capability table", src, "stats.weights")
    return StatsConfig(tuple(section), reference, rays, tuple(float(x) for x in qs), weights)


# ---------------------------------------------------------------------------------------------
# Rays


def lattice_level(rays: int) -> int:
    k = 1
    while (k + 1) * (k + 2) // 2 < rays:
        k += 1
    return k


def ray_directions(n_axes: int, rays: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (R, n_axes) >= 0 and triangles (T, 3) (empty for 2 axes); see module doc."""
    if n_axes == 2:
        th = np.linspace(0.0, np.pi / 2, rays)
        d = np.stack([np.cos(th), np.sin(th)], axis=1)
        d[np.abs(d) < 1e-15] = 0.0
        return d, np.zeros((0, 3), dtype=np.int64)
    k = lattice_level(rays)
    idx, pts = {}, []
    for i in range(k + 1):
        for j in range(k + 1 - i):
            idx[i, j] = len(pts)
            pts.append((i, j, k - i - j))
    p = np.array(pts, dtype=float)
    d = p / np.linalg.norm(p, axis=1, keepdims=True)
    tris = []
    for i in range(k):
        for j in range(k - i):
            tris.append((idx[i, j], idx[i + 1, j], idx[i, j + 1]))
            if j < k - i - 1:
                tris.append((idx[i + 1, j], idx[i + 1, j + 1], idx[i, j + 1]))
    return d, np.array(tris, dtype=np.int64)


def ray_points(cfg: StatsConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dirs (R, d), SI performance points (R, 6), triangles)."""
    dirs, tris = ray_directions(len(cfg.section), cfg.rays)
    P = np.zeros((len(dirs), 6))
    for c, a in enumerate(cfg.section):
        P[:, POINT_FIELDS.index(a)] = dirs[:, c] * cfg.reference[a]
    return dirs, P, tris


def ray_distances(cap, P: np.ndarray, block_elems: int = 2_000_000) -> np.ndarray:
    """Distances (N, R): the DCE scale of each SI performance point P[r] (R, 6) per configuration.

    Same terms as :func:`pipeline.capability.evaluate` for a point, vectorised over rays: lin =
    𝔸(‖v̇‖, ‖ω̇‖) + 𝔽(‖F‖, ‖M‖) + 𝕊(‖v‖, ‖ω‖), quad = ℂ_v ‖v‖² + ℂ_ω ‖ω‖² (exact: at most one
    speed is nonzero). Singular configurations are not masked here (the caller excludes them)."""
    dce = cap.dce
    N, m, _ = dce.A.shape
    R = P.shape[0]
    needs_vel = bool(np.any(P[:, 4:] > 0))
    if needs_vel and cap.C_v is None:
        raise ValueError("velocity terms are needed: evaluate(..., velocity=True)")
    out = np.empty((N, R))
    step = max(1, block_elems // max(1, R * m))
    for a in range(0, N, step):
        b = min(N, a + step)
        lin = (np.einsum("nkc,rc->nrk", dce.A[a:b], P[:, 0:2]) + np.einsum("nkc,rc->nrk", dce.F[a:b], P[:, 2:4])
               + cap.S_v[a:b, None, :] * P[None, :, 4, None] + cap.S_w[a:b, None, :] * P[None, :, 5, None])
        if needs_vel:
            quad = cap.C_v[a:b, None, :] * (P[None, :, 4, None] ** 2) + cap.C_w[a:b, None, :] * (P[None, :, 5, None] ** 2)
        else:
            quad = np.zeros_like(lin)
        T = np.broadcast_to(dce.T[a:b, None, :], lin.shape)
        res = point_scale(lin.reshape(-1, m), quad.reshape(-1, m), T.reshape(-1, m))
        out[a:b] = res.scale.reshape(b - a, R)
    return out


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

    @staticmethod
    def empty(R: int) -> "Partial":
        z = np.zeros(R)
        return Partial(0, 0, z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(R, dtype=np.int64), np.full(R, np.inf),
                       np.full(R, -np.inf), np.full(R, -1, dtype=np.int64), np.full(R, -1, dtype=np.int64),
                       np.zeros((R, HIST_BINS + 2)))


def hist_index(x: np.ndarray) -> np.ndarray:
    """Histogram bin of distances: 0 underflow (< 1e-4, incl. 0), HIST_BINS + 1 overflow (>= 1e4, inf)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        lg = np.log10(x)
    b = np.floor((lg - HIST_LO) / (HIST_HI - HIST_LO) * HIST_BINS).astype(np.float64)
    b = np.where(np.isnan(b), -1, b)
    return (np.clip(b, -1, HIST_BINS) + 1).astype(np.int64)


def partial_from(dist: np.ndarray, w: np.ndarray, ids: np.ndarray, excluded: int) -> Partial:
    """Partial statistics of distances (N, R) with weights (N,) >= 0 and config ids (N,)."""
    R = dist.shape[1]
    keep = w > 0
    dist, w, ids = dist[keep], w[keep], ids[keep]
    p = Partial.empty(R)
    p.excluded = excluded
    if len(w) == 0:
        return p
    p.n = len(w)
    fin = np.isfinite(dist)
    wf = np.where(fin, w[:, None], 0.0)
    xf = np.where(fin, dist, 0.0)
    p.W = wf.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        p.mean = np.where(p.W > 0, (wf * xf).sum(axis=0) / np.where(p.W > 0, p.W, 1.0), 0.0)
    p.M2 = (wf * (xf - p.mean) ** 2).sum(axis=0)
    p.W_inf = np.where(fin, 0.0, w[:, None]).sum(axis=0)
    p.n_inf = (~fin).sum(axis=0)
    amin, amax = np.argmin(dist, axis=0), np.argmax(dist, axis=0)
    cols = np.arange(R)
    p.min, p.max = dist[amin, cols], dist[amax, cols]
    p.argmin, p.argmax = ids[amin], ids[amax]
    flat = (cols[None, :] * (HIST_BINS + 2) + hist_index(dist)).ravel()
    p.hist = np.bincount(flat, weights=np.broadcast_to(w[:, None], dist.shape).ravel(), minlength=R * (HIST_BINS + 2)).reshape(R, HIST_BINS + 2)
    return p


def merge(a: Partial, b: Partial) -> Partial:
    """Combine two partials (associative, commutative up to ties of min/max ids)."""
    W = a.W + b.W
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(W > 0, b.W / np.where(W > 0, W, 1.0), 0.0)
    delta = b.mean - a.mean
    mean = a.mean + delta * frac
    M2 = a.M2 + b.M2 + delta ** 2 * a.W * frac
    take_b_min = b.min < a.min
    take_b_max = b.max > a.max
    return Partial(a.n + b.n, a.excluded + b.excluded, W, mean, M2, a.W_inf + b.W_inf, a.n_inf + b.n_inf,
                   np.where(take_b_min, b.min, a.min), np.where(take_b_max, b.max, a.max),
                   np.where(take_b_min, b.argmin, a.argmin), np.where(take_b_max, b.argmax, a.argmax), a.hist + b.hist)


def merge_dicts(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if k in out else v
    return out


def hist_quantiles(p: Partial, qs) -> np.ndarray:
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


def finalize(p: Partial, qs) -> dict[str, np.ndarray]:
    """The statistics of a merged partial: min, max, mean, std, mean ± std, quantiles."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(p.W > 0, p.mean, np.nan)
        std = np.sqrt(np.where(p.W > 0, p.M2 / np.where(p.W > 0, p.W, 1.0), np.nan))
    unb = p.W_inf > 0
    mean = np.where(unb, np.inf, mean)
    std = np.where(unb, np.nan, std)
    none = np.full_like(mean, np.nan)
    res = {
        "min": np.where(p.n > 0, p.min, none), "max": np.where(p.n > 0, p.max, none), "mean": mean, "std": std,
        "mean_minus_std": mean - std, "mean_plus_std": mean + std,
    }
    for q, v in zip(qs, hist_quantiles(p, qs)):
        res[quantile_name(q)] = v
    return res


def quantile_name(q: float) -> str:
    s = f"{q * 100:g}".replace(".", "_")
    return f"q{s.zfill(2)}"


# ---------------------------------------------------------------------------------------------
# Per-part task and the Dask reduction


def part_partial(robot_name: str, config: str | None, part: str, scfg: StatsConfig) -> dict:
    """One Dask task: the partial statistics of one capability part, per actuator set."""

    rc = load_config(robot_name, config)
    rob = rc.robot
    qcols = [f"q{i}" for i in range(1, rob.n + 1)]
    cols = ["config_id", "actuator_set", "singular", *qcols]
    if scfg.weights != "uniform" and scfg.weights not in cols:
        cols.append(scfg.weights)
    tab = pq.read_table(part, columns=cols)
    _, P, _ = ray_points(scfg)
    needs_vel = bool(np.any(P[:, 4:] > 0))
    exclude_singular = bool(set(scfg.section) & ACC_VEL)
    out = {}
    sets = tab.column("actuator_set").to_numpy(zero_copy_only=False)
    for name in dict.fromkeys(sets.tolist()):
        rows = np.nonzero(sets == name)[0]
        sub = tab.take(pa.array(rows))
        q = np.column_stack([sub.column(c).to_numpy() for c in qcols]).astype(float)
        ids = sub.column("config_id").to_numpy().astype(np.int64)
        sing = sub.column("singular").to_numpy(zero_copy_only=False).astype(bool)
        if scfg.weights == "uniform":
            w = np.ones(len(ids))
        else:
            col = sub.column(scfg.weights)
            if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)) or col.null_count:
                raise ConfigError(f"weight column {scfg.weights!r} must be numeric without nulls", str(rc.path), "stats.weights")
            w = col.to_numpy().astype(float)
            if not np.all(np.isfinite(w) & (w >= 0)):
                raise ConfigError(f"weight column {scfg.weights!r} must be finite and >= 0", str(rc.path), "stats.weights")
        excluded = 0
        if exclude_singular and sing.any():
            excluded = int(sing.sum())
            q, ids, w = q[~sing], ids[~sing], w[~sing]
        if len(ids):
            cap = evaluate(rob, q, rc.actuator_set(str(name)), velocity=needs_vel)
            dist = ray_distances(cap, P)
        else:
            dist = np.zeros((0, len(P)))
        out[str(name)] = partial_from(dist, w, ids, excluded)
    return out


def tree_reduce(items: list, combine):
    """Binary tree of ``combine`` over Dask delayed items (depth log2 of the count)."""
    import dask

    comb = dask.delayed(combine, pure=True)
    level = list(items)
    while len(level) > 1:
        nxt = [comb(level[i], level[i + 1]) for i in range(0, len(level) - 1, 2)]
        if len(level) % 2:
            nxt.append(level[-1])
        level = nxt
    return level[0]


@dataclass
class StatsSummary:
    path: Path
    rows: int
    sets: list[str]
    rays: int
    parts: int
    excluded: dict
    seconds: float


def read_run(out: Path) -> dict:
    """The manifest of a complete map run in ``out``, else OutputError."""
    m = out / "manifest.json"
    if not m.is_file():
        raise OutputError("no map output here (manifest.json missing); run `python -m pipeline map ROBOT --out DIR` first", str(out))
    man = json.loads(m.read_text())
    if man.get("status") != "complete":
        raise OutputError(f"the map run is {man.get('status')!r}, not complete; finish `pipeline map` first", str(out), "manifest.json")
    if not sorted((out / "capability").glob("part-*.parquet")):
        raise OutputError("no capability parts", str(out / "capability"))
    return man


def read_stats(out: Path):
    """The ``stats/`` dataset of ``out`` and the settings it was computed with, or None if the
    stats stage has not run: ``(polars.DataFrame, StatsConfig)``."""
    import polars as pl

    parts = sorted((Path(out) / "stats").glob("part-*.parquet"))
    if not parts:
        return None
    meta = pq.read_schema(parts[0]).metadata or {}
    return pl.read_parquet([str(p) for p in parts]), StatsConfig.from_json(meta[b"dcmap.stats"])


def load_stats_config(man: dict, config: str | None = None) -> tuple[StatsConfig, str]:
    """The [stats] table of ``config`` (default: the run's own config file) -> (StatsConfig, path)."""

    path = Path(config) if config else Path(man["config"])
    if not path.is_file():
        raise ConfigError("config file not found", str(path))
    angular = load_config(man["robot"], man["config"]).robot.n_angular > 0
    return parse_stats_table(read_toml(path).get("stats"), str(path), angular), str(path)


def stats_columns(scfg: StatsConfig) -> list[Column]:
    """Columns of ``stats/``: one row per actuator set × ray."""
    cols = [Column("actuator_set", STR, "-", "actuator set name"),
            Column("ray", I32, "-", "ray index (0-based)")]
    for a in scfg.section:
        cols.append(Column(f"dir_{a}", F64, "-", f"ray direction, {AXIS_SYMBOLS[a]} component of the unit vector in reference-scaled coordinates ({a}/ref_{a})"))
    for a in scfg.section:
        cols.append(Column(f"ref_{a}", F64, AXIS_UNITS[a], f"reference magnitude of {AXIS_SYMBOLS[a]}: the section axis is {a}/ref_{a}"))
    cols += [
        Column("n_configs", I64, "-", "configurations included (weight > 0, singular excluded)"),
        Column("n_excluded", I64, "-", "singular configurations excluded (section has an acceleration or velocity axis)"),
        Column("n_unbounded", I64, "-", "configurations where no DCE row binds along the ray (distance +inf)"),
        Column("weight_sum", F64, "-", "sum of the weights w_j of the finite distances (seed 001 eq. 18)"),
    ]
    d = "distance along the ray = performance-point scale of its direction (surface point: distance * dir_i * ref_i in SI)"
    meaning = {
        "min": "minimum surface: min over configurations of the " + d,
        "max": "maximum surface: max over configurations",
        "mean": "average surface: weighted mean sum w_j s_j / sum w_j (seed 001 eq. 18)",
        "std": "weighted population standard deviation sqrt(sum w_j (s_j - mean)^2 / sum w_j)",
        "mean_minus_std": "lower deviation surface: mean - std",
        "mean_plus_std": "upper deviation surface: mean + std",
    }
    for s in STATS:
        cols.append(Column(f"dist_{s}", F64, "-", meaning[s]))
    for q in scfg.quantiles:
        cols.append(Column(f"dist_{quantile_name(q)}", F64, "-", f"weighted {q:g} quantile of the distance (per-ray log-histogram, rel. error <= 0.9 %)"))
    cols += [Column("argmin_config_id", I64, "-", "config_id attaining dist_min"),
             Column("argmax_config_id", I64, "-", "config_id attaining dist_max")]
    return cols


def run_stats(out: str | Path, config: str | None = None, scheduler: str = "threads", workers: int | None = None) -> StatsSummary:
    """Compute ``out/stats/part-<set>.parquet`` from the capability parts of a map run in ``out``."""
    import time

    import dask

    t0 = time.perf_counter()
    out = Path(out)
    man = read_run(out)
    scfg, cfg_path = load_stats_config(man, config)
    if scheduler not in ("threads", "processes", "sync"):
        raise ConfigError(f"expected threads, processes or sync, got {scheduler!r}", "--scheduler")
    parts = sorted(str(p) for p in (out / "capability").glob("part-*.parquet"))
    if scfg.weights != "uniform":
        names = pq.read_schema(parts[0]).names
        if scfg.weights not in names:
            raise ConfigError(f"weight column {scfg.weights!r} is not in the capability table", cfg_path, "stats.weights")
    tasks = [dask.delayed(part_partial, pure=True)(man["robot"], man["config"], p, scfg) for p in parts]
    kw = {"scheduler": scheduler}
    if workers and scheduler != "sync":
        kw["num_workers"] = workers
    total = dask.compute(tree_reduce(tasks, merge_dicts), **kw)[0]
    dirs, _, _ = ray_points(scfg)
    R = len(dirs)
    cols = stats_columns(scfg)
    meta = {"dcmap.version": __version__, "dcmap.robot": man["robot"], "dcmap.dataset": "stats",
            "dcmap.fingerprint": str(man.get("fingerprint")), "dcmap.units": "SI; per-column unit in field metadata 'unit'",
            "dcmap.stats": scfg.to_json(), "dcmap.stats.lattice_level": str(lattice_level(scfg.rays) if len(scfg.section) == 3 else 0),
            "dcmap.stats.quantile_method": f"per-ray log-histogram, {HIST_BINS} bins on [1e{HIST_LO:+.0f}, 1e{HIST_HI:+.0f}]"}
    schema = arrow_schema(cols, meta)
    (out / "stats").mkdir(parents=True, exist_ok=True)
    for old in (out / "stats").glob("part-*.parquet"):
        if old.name[5:-8] not in total:
            old.unlink()
    for name, p in sorted(total.items()):
        st = finalize(p, scfg.quantiles)
        data = {"actuator_set": [name] * R, "ray": np.arange(R, dtype=np.int32)}
        for c, a in enumerate(scfg.section):
            data[f"dir_{a}"] = dirs[:, c]
        for a in scfg.section:
            data[f"ref_{a}"] = np.full(R, scfg.reference[a])
        data.update(n_configs=np.full(R, p.n, dtype=np.int64), n_excluded=np.full(R, p.excluded, dtype=np.int64),
                    n_unbounded=p.n_inf.astype(np.int64), weight_sum=p.W)
        for k, v in st.items():
            data[f"dist_{k}"] = v
        data.update(argmin_config_id=p.argmin, argmax_config_id=p.argmax)
        write_atomic(pa.table(data, schema=schema), out / "stats" / f"part-{name}.parquet")
    return StatsSummary(out / "stats", R * len(total), sorted(total), R, len(parts),
                        {k: v.excluded for k, v in total.items()}, time.perf_counter() - t0)


def stats_markdown(scfg: StatsConfig | None = None) -> str:
    """The stats dataset's columns as a Markdown table (for the README)."""
    lines = ["| column | type | unit | meaning |", "|---|---|---|---|"]
    for c in stats_columns(scfg or StatsConfig()):
        lines.append(f"| `{c.name}` | {c.type} | {c.unit} | {c.description.replace('|', chr(92) + '|')} |")
    return "\n".join(lines)

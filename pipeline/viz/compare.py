"""Figures of a comparison (:mod:`pipeline.datasets.compare`), PNG + SVG like ``plot``'s:

- ``hypersurface_<A>--<B>_<x>_<y>``: the statistical hypersurfaces of both sets on one figure, the
  same axes (SI units): the mean (solid), the minimum (dashed) and the maximum (dotted) of each
  set, one colour per set. Needs ``stats/`` of both runs (fresh) with the same section and
  reference magnitudes; otherwise no overlay is drawn and the reason is returned.
- ``ratio_hist_<A>--<B>``: histograms of the ratio B / A of α, ‖v̇‖_b, ‖ω̇‖_b, ‖F‖_b, ‖M‖_b over
  the configurations (log-spaced bins), with the line ratio = 1.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.compare import Comparison
from pipeline.datasets.schema import HEADLINE, symbol_of
from pipeline.datasets.storage import Location
from pipeline.viz.figures import AXIS_LABELS, style

if TYPE_CHECKING:
    import polars as pl
    from matplotlib.figure import Figure

    from pipeline.surfaces.settings import StatsConfig

#: (stat, line style) of the overlay; colours: one per set.
OVERLAY_STATS = (("mean", "-"), ("min", "--"), ("max", ":"))
SET_COLORS = ("tab:blue", "tab:red")
#: The quantities whose ratio B / A is drawn (their LaTeX symbols: the column spec).
HIST_QUANTITIES = HEADLINE


def _stats_of(cmp: Comparison) -> tuple[pl.DataFrame | None, pl.DataFrame | None, StatsConfig | str]:
    """(stats frame of A, of B, StatsConfig) or (None, None, reason)."""
    import polars as pl

    from pipeline.datasets import derived
    from pipeline.datasets.runs import read_stats

    got = []
    for side in (cmp.a, cmp.b):
        if derived.stale_reason(side.out / "stats", side.manifest):
            return None, None, f"stats/ of {side.out} is stale (rebuild it with `stats`)"
        st = read_stats(side.out)
        if st is None:
            return None, None, f"no stats/ in {side.out} (run `stats` for the hypersurface overlay)"
        got.append((st[0].filter(pl.col("actuator_set") == side.set), st[1]))
    (sa, ca), (sb, cb) = got
    if ca.section != cb.section or ca.reference != cb.reference or ca.rays != cb.rays:
        return None, None, "the two stats/ use other sections or reference magnitudes"
    if not (sa.height and sb.height):
        return None, None, "stats/ lacks one of the sets"
    return sa, sb, ca


def overlay_figure(
    sa: pl.DataFrame, sb: pl.DataFrame, scfg: StatsConfig, a: str, b: str, labels: tuple[str, str]
) -> Figure:
    """The plane cut (a, b) of both sets' hypersurfaces on one figure."""
    import polars as pl

    plt = style()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    others = [c for c in scfg.section if c not in (a, b)]
    for ss, color, label in zip((sa, sb), SET_COLORS, labels, strict=True):
        sub = ss
        for c in others:
            sub = sub.filter(pl.col(f"dir_{c}").abs() < 1e-12)
        sub = sub.with_columns(pl.arctan2(pl.col(f"dir_{b}"), pl.col(f"dir_{a}")).alias("_th")).sort("_th")
        da, db = sub[f"dir_{a}"].to_numpy(), sub[f"dir_{b}"].to_numpy()
        for stat, ls in OVERLAY_STATS:
            d = sub[f"dist_{stat}"].to_numpy()
            d = np.where(np.isfinite(d), d, np.nan)
            ax.plot(d * da * scfg.reference[a], d * db * scfg.reference[b], ls, color=color, label=f"{label}: {stat}")
    ax.set_xlabel(AXIS_LABELS[a])
    ax.set_ylabel(AXIS_LABELS[b])
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    zero = ", ".join(f"{AXIS_LABELS[c].split(' [')[0]} = 0" for c in others)
    ax.set_title(f"statistical hypersurfaces, {labels[0]} vs {labels[1]}" + (f" ({zero})" if zero else ""))
    ax.legend(title="set: statistic", loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    return fig


def ratio_histogram(cmp: Comparison) -> Figure:
    """Histograms of the ratios B / A (log-spaced bins) of :data:`HIST_QUANTITIES`."""
    plt = style()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    series = {q: cmp.frame[f"{q}_ratio"].drop_nulls().to_numpy() for q in HIST_QUANTITIES if f"{q}_ratio" in cmp.frame}
    series = {q: r[np.isfinite(r) & (r > 0)] for q, r in series.items()}
    allr = np.concatenate([r for r in series.values()] or [np.ones(1)])
    lo, hi = (float(np.min(allr)), float(np.max(allr))) if allr.size else (1.0, 1.0)
    lo, hi = min(lo, 1.0) / 1.05, max(hi, 1.0) * 1.05
    bins = np.geomspace(lo, hi, 41)
    for q, r in series.items():
        if r.size:
            label = f"{symbol_of(q, 'latex')} (median {np.median(r):.3g})"
            ax.hist(r, bins=bins, histtype="step", linewidth=1.4, label=label)
    ax.axvline(1.0, color="0.3", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel(f"ratio {cmp.b.label} / {cmp.a.label} (dimensionless)")
    ax.set_ylabel("configurations")
    ax.set_title(f"per-configuration ratio, {cmp.frame.height} configurations")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    ax.grid(alpha=0.3)
    return fig


def compare_figures(cmp: Comparison) -> tuple[list[tuple[str, Figure]], str | None]:
    """The figures of a comparison as (file stem, matplotlib figure), and why the hypersurface
    overlay is missing (None when it is drawn)."""
    figs: list[tuple[str, Figure]] = [(f"ratio_hist_{cmp.name}", ratio_histogram(cmp))]
    sa, sb, scfg = _stats_of(cmp)
    if sa is None or sb is None or isinstance(scfg, str):  # (None, None, the reason)
        return figs, str(scfg)
    for a, b in itertools.combinations(scfg.section, 2):
        figs.append(
            (f"hypersurface_{cmp.name}_{a}_{b}", overlay_figure(sa, sb, scfg, a, b, (cmp.a.label, cmp.b.label)))
        )
    return figs, None


def write_compare_figures(cmp: Comparison, folder: Location) -> tuple[list[Location], str | None]:
    """Write :func:`compare_figures` into ``folder`` (PNG + SVG); the files and the overlay note."""
    from pipeline.viz.figures import _write

    figs, note = compare_figures(cmp)
    folder.mkdir(parents=True, exist_ok=True)
    files: list[Location] = []
    for stem, fig in figs:
        files += _write(fig, folder / stem)
    return files, note


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    """A figure as PNG bytes (closed afterwards): for embedding."""
    import io

    plt = style()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()

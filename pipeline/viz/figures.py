"""Figures (matplotlib, Agg backend): PNG + SVG in ``outputs/ROBOT/figures/``.

- ``dcc_<SET>_<which>.{png,svg}``: the DCC at rest of a selected configuration (seed 000
  Fig. 4, 7c), segments coloured and labelled by limiting actuator, with the other actuator sets'
  curves of the same configuration dashed. ``which`` is ``worst_alpha``, ``median_alpha`` or
  ``best_alpha`` (α of that actuator set); for arms with fewer task rows than joints, where α is
  not defined (null), ``worst_acc_lin``, ``median_acc_lin``, ``best_acc_lin`` (‖v̇‖_b).
- ``dcc_<which>.{png,svg}``: every actuator set's DCC of that configuration overlaid.
- ``hypersurface_<SET>_<A>_<B>.{png,svg}``: the statistical hypersurfaces (min, mean − σ, mean,
  mean + σ, max and the 5–95 % quantile band, seed 001 Fig. 5) cut by the coordinate plane of two
  section axes (the third = 0), in SI units (surface point = distance · dir · ref).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import OutputError
from pipeline.datasets.runs import read_run, read_stats

AXIS_LABELS = {"acc_lin": "|v'| [m/s^2]", "acc_ang": "|w'| [rad/s^2]", "force": "|F| [N]", "moment": "|M| [N*m]",
               "vel_lin": "|v| [m/s]", "vel_ang": "|w| [rad/s]"}
STAT_STYLE = {"min": ("tab:red", "-", "minimum"), "mean_minus_std": ("tab:orange", "--", "mean - std"),
              "mean": ("tab:green", "-", "mean"), "mean_plus_std": ("tab:blue", "--", "mean + std"),
              "max": ("0.4", "-", "maximum")}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> list[Path]:
    out = []
    for ext in ("png", "svg"):
        p = path.with_suffix(f".{ext}")
        fig.savefig(p, dpi=120 if ext == "png" else None, bbox_inches="tight")
        out.append(p)
    return out


def _legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, **kw)


def _dcc_axes(ax, segs, label_segments: bool, color=None, style="-", name=None):
    colors = [f"C{(a - 1) % 10}" for a in segs["actuator"]]
    for k in range(len(segs["actuator"])):
        x = [segs["acc_lin_0"][k], segs["acc_lin_1"][k]]
        y = [segs["acc_ang_0"][k], segs["acc_ang_1"][k]]
        ax.plot(x, y, style, color=color or colors[k], lw=2 if label_segments else 1.2,
                label=name if (name and k == 0) else None)
        if label_segments:
            ax.annotate(f"{segs['actuator'][k]}{'+' if segs['bound'][k] == 'upper' else '-'}", (np.mean(x), np.mean(y)),
                        textcoords="offset points", xytext=(4, 4), fontsize=9, color=colors[k])


def plot_dcc(dcc, cap_row: dict, set_name: str, others: dict, path: Path, title: str) -> list[Path]:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    _dcc_axes(ax, dcc, True)
    for name, segs in others.items():
        _dcc_axes(ax, segs, False, color="0.55", style="--", name=name)
    ax.set_xlabel("balanced linear acceleration |v'| [m/s^2]")
    ax.set_ylabel("balanced angular acceleration |w'| [rad/s^2]")
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    ax.set_title(title, fontsize=10)
    alpha = "n/a (fewer task rows than joints)" if cap_row["alpha_pct"] is None else f"{cap_row['alpha_pct']:.2f} %"
    ax.text(0.98, 0.98, f"alpha = {alpha}\nlabels: limiting actuator (+ upper, - lower bound)",
            transform=ax.transAxes, ha="right", va="top", fontsize=8)
    _legend(ax, loc="lower left")
    ax.grid(alpha=0.3)
    out = _save(fig, path)
    plt.close(fig)
    return out


def plot_hypersurface_section(ss, section: tuple[str, ...], reference: dict, a: str, b: str, set_name: str, path: Path,
                              quantiles: tuple[str, str] | None) -> list[Path]:
    """The plane cut (a, b) of the statistical hypersurfaces of one actuator set."""
    import polars as pl

    plt = _plt()
    others = [c for c in section if c not in (a, b)]
    sub = ss
    for c in others:
        sub = sub.filter(pl.col(f"dir_{c}").abs() < 1e-12)
    sub = sub.with_columns(pl.arctan2(pl.col(f"dir_{b}"), pl.col(f"dir_{a}")).alias("_th")).sort("_th")
    da, db = sub[f"dir_{a}"].to_numpy(), sub[f"dir_{b}"].to_numpy()
    fig, ax = plt.subplots(figsize=(5.5, 4.5))

    def xy(d):  # surface points in SI; unbounded (inf) distances are not drawn
        d = np.where(np.isfinite(d), d, np.nan)
        return d * da * reference[a], d * db * reference[b]

    if quantiles:
        (xl, yl), (xh, yh) = (xy(sub[f"dist_{q}"].to_numpy()) for q in quantiles)
        ax.fill(np.concatenate([xl, xh[::-1]]), np.concatenate([yl, yh[::-1]]), color="tab:green", alpha=0.12,
                label=f"{quantiles[0]}-{quantiles[1]} quantile band")
    for stat, (color, style, label) in STAT_STYLE.items():
        ax.plot(*xy(sub[f"dist_{stat}"].to_numpy()), style, color=color, label=label)
    ax.set_xlabel(AXIS_LABELS[a])
    ax.set_ylabel(AXIS_LABELS[b])
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    n = int(sub["n_configs"][0]) if sub.height else 0
    zero = ", ".join(f"{AXIS_LABELS[c].split(' ')[0]} = 0" for c in section if c not in (a, b))
    ax.set_title(f"statistical hypersurfaces, {set_name}: {n} configurations" + (f" ({zero})" if zero else ""), fontsize=9)
    _legend(ax)
    ax.grid(alpha=0.3)
    out = _save(fig, path)
    plt.close(fig)
    return out


def run_plot(out: str | Path) -> list[Path]:
    """Write the figures of the map run (and its stats, when present) in ``out``."""
    import itertools

    import polars as pl

    out = Path(out)
    read_run(out)
    figdir = out / "figures"
    try:
        figdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the figures directory ({exc})", str(figdir)) from None
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet"),
                          columns=["config_id", "actuator_set", "alpha_pct", "acc_lin_max", "singular"])
    sets = list(dict.fromkeys(cap.sort("actuator_set")["actuator_set"].to_list()))
    # α is null for arms with fewer task rows than joints: rank by |v'|_b there
    key, tag = ("alpha_pct", "alpha") if cap["alpha_pct"].null_count() < cap.height else ("acc_lin_max", "acc_lin")
    chosen: dict[str, list[tuple[str, int]]] = {}
    for s in sets:
        c = cap.filter((pl.col("actuator_set") == s) & ~pl.col("singular")).sort([key, "config_id"])
        if c.height == 0:
            continue
        ids = c["config_id"].to_list()
        chosen[s] = [(f"worst_{tag}", ids[0]), (f"median_{tag}", ids[len(ids) // 2]), (f"best_{tag}", ids[-1])]
    want = sorted({i for v in chosen.values() for _, i in v})
    dcc = (pl.scan_parquet(str(out / "dcc" / "part-*.parquet")).filter((pl.col("level") == "rest") & pl.col("config_id").is_in(want))
           .collect().sort(["actuator_set", "config_id", "segment"]))

    def segs(s, i):
        d = dcc.filter((pl.col("actuator_set") == s) & (pl.col("config_id") == i))
        return {c: d[c].to_list() for c in ("acc_lin_0", "acc_ang_0", "acc_lin_1", "acc_ang_1", "actuator", "bound")}

    written: list[Path] = []
    for s, picks in chosen.items():
        for which, i in picks:
            row = cap.filter((pl.col("actuator_set") == s) & (pl.col("config_id") == i)).row(0, named=True)
            others = {o: segs(o, i) for o in sets if o != s}
            written += plot_dcc(segs(s, i), row, s, others, figdir / f"dcc_{s}_{which}",
                                f"DCC at rest, {s}, config {i} ({which.replace('_', ' ')})")
    if sets and sets[0] in chosen:
        plt = _plt()
        for which, i in chosen[sets[0]]:
            fig, ax = plt.subplots(figsize=(5.5, 4.5))
            for k, s in enumerate(sets):
                _dcc_axes(ax, segs(s, i), k == 0, color=None if k == 0 else f"C{7 + k % 3}", style="-" if k == 0 else "--", name=s)
            ax.set_xlabel("balanced linear acceleration |v'| [m/s^2]")
            ax.set_ylabel("balanced angular acceleration |w'| [rad/s^2]")
            ax.set_xlim(left=0)
            ax.set_ylim(bottom=0)
            ax.set_title(f"DCC at rest, config {i}, all actuator sets ({which.replace('_', ' ')} of {sets[0]})", fontsize=9)
            _legend(ax)
            ax.grid(alpha=0.3)
            written += _save(fig, figdir / f"dcc_{which}")
            plt.close(fig)
    stats = read_stats(out)
    if stats is not None:
        st, scfg = stats
        section, reference = scfg.section, scfg.reference
        qs = sorted(c[5:] for c in st.columns if c.startswith("dist_q"))
        band = (qs[0], qs[-1]) if len(qs) >= 2 else None
        for s in sorted(st["actuator_set"].unique().to_list()):
            ss = st.filter(pl.col("actuator_set") == s)
            for a, b in itertools.combinations(section, 2):
                written += plot_hypersurface_section(ss, section, reference, a, b, s, figdir / f"hypersurface_{s}_{a}_{b}", band)
    keep = set(written)
    for old in [*figdir.glob("dcc_*"), *figdir.glob("hypersurface_*")]:  # figures of an earlier run or section
        if old.suffix in (".png", ".svg") and old not in keep:
            old.unlink()
    return written

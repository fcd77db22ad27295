"""Figures (matplotlib, Agg backend): PNG (:data:`pipeline.viz.canvas.DPI` dpi) + SVG in ``outputs/ROBOT/figures/``.

- ``dcc_<SET>_<which>.{png,svg}``: the DCC at rest of a selected configuration (seed 000 Fig. 4,
  7c), with every other actuator set's DCC of the same configuration. Colour = the limiting
  actuator (tab10: actuator i is colour i - 1; one legend), line style = the actuator set (a
  second legend); segment labels ``i+`` / ``i-`` give the actuator and its bound (upper / lower).
  ``which`` is ``worst_alpha``, ``median_alpha`` or ``best_alpha`` (α of SET). Robots without
  angular task rows (planar2) have no DCC segments: the 1-D case is drawn, the interval
  [0, ‖v̇‖_b] per actuator set, coloured by its limiting actuator.
  For arms with fewer task rows than joints, where α is not defined (null), ``which`` is
  ``worst_acc_lin``, ``median_acc_lin`` or ``best_acc_lin`` (‖v̇‖_b).
- ``hypersurface_<SET>_<A>_<B>.{png,svg}``: the statistical hypersurfaces (min, mean − σ, mean,
  mean + σ, max and the 5–95 % quantile band, seed 001 Fig. 5) cut by the coordinate plane of two
  section axes (the third = 0), in SI units (surface point = distance · dir · ref). Colour = the statistic.
- ``arm_<K>.{png,svg}`` (``plot --config-id K``): the arm and its worst-case arrows
  (:func:`pipeline.viz.pose.render_arm`).

Labels are mathtext (‖v̇‖ in m/s², ‖ω̇‖ in rad/s²); legends sit outside the axes, so they cover no
curve; SVG text stays text (``svg.fonttype = none``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.derived import writes_output
from pipeline.datasets.runs import read_run, read_stats
from pipeline.datasets.storage import (
    Location,
    clean_dead_temps,
    collect_columns,
    out_location,
    read_schema,
    reads_output,
    storage_errors,
)
from pipeline.errors import OutputError
from pipeline.viz.canvas import parts, save, style
from pipeline.viz.payload_map import plot_payload_map

if TYPE_CHECKING:
    import polars as pl
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.legend import Legend

    from pipeline.jobs.progress import Bar
    from pipeline.surfaces.settings import StatsConfig

AXIS_LABELS = {
    "acc_lin": r"$\|\dot{v}\|$ [m/s$^2$]",
    "acc_ang": r"$\|\dot{\omega}\|$ [rad/s$^2$]",
    "force": r"$\|F\|$ [N]",
    "moment": r"$\|M\|$ [N$\cdot$m]",
    "vel_lin": r"$\|v\|$ [m/s]",
    "vel_ang": r"$\|\omega\|$ [rad/s]",
}
DCC_X = r"balanced linear acceleration $\|\dot{v}\|_b$ [m/s$^2$]"
DCC_Y = r"balanced angular acceleration $\|\dot{\omega}\|_b$ [rad/s$^2$]"
STAT_STYLE = {
    "min": ("tab:red", "-", "minimum"),
    "mean_minus_std": ("tab:orange", "--", r"mean $-\ \sigma$"),
    "mean": ("tab:green", "-", "mean"),
    "mean_plus_std": ("tab:blue", "--", r"mean $+\ \sigma$"),
    "max": ("0.4", "-", "maximum"),
}
#: line style of the k-th actuator set in a DCC figure (the selected set first)
SET_STYLES = ("-", "--", ":", "-.")
SEG_COLUMNS = ("acc_lin_0", "acc_ang_0", "acc_lin_1", "acc_ang_1", "actuator", "bound")


def actuator_color(a: int | None) -> str:
    return f"C{(int(a) - 1) % 10}" if a else "0.5"


def _outside_legend(ax: Axes, handles: Sequence[Artist], title: str, y: float) -> Legend:
    leg = ax.legend(
        handles=handles, title=title, loc="upper left", bbox_to_anchor=(1.02, y), borderaxespad=0.0, frameon=False
    )
    ax.add_artist(leg)  # keep it when the next legend is made; add_artist clips to the axes, undo that
    leg.set_clip_on(False)
    return leg


def dcc_figure(
    curves: dict[str, dict], rows: dict[str, dict], set_name: str, title: str, angular: bool = True
) -> Figure:
    """The DCC figure of one configuration: ``curves[SET]`` = segment columns (lists of
    :data:`SEG_COLUMNS`), ``rows[SET]`` = its capability row; ``set_name`` first. Returns the figure
    (the caller saves it); its legends are ``limiting actuator`` (colours) and ``actuator set``
    (line styles)."""
    from matplotlib.lines import Line2D

    plt = style()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    order = [set_name, *[s for s in curves if s != set_name]]
    used: set[int] = set()
    for k, s in enumerate(order):
        ls, lw = SET_STYLES[k % len(SET_STYLES)], 2.2 if k == 0 else 1.4
        if angular:
            seg = curves[s]
            for j, a in enumerate(seg["actuator"]):
                x = [seg["acc_lin_0"][j], seg["acc_lin_1"][j]]
                y = [seg["acc_ang_0"][j], seg["acc_ang_1"][j]]
                ax.plot(x, y, ls, color=actuator_color(a), lw=lw)
                used.add(int(a))
                if k == 0:
                    ax.annotate(
                        f"{a}{'+' if seg['bound'][j] == 'upper' else '-'}",
                        (np.mean(x), np.mean(y)),
                        textcoords="offset points",
                        xytext=(4, 4),
                        fontsize=8,
                        color=actuator_color(a),
                    )
        else:  # 1-D: the interval [0, |v'|_b] of each set, one row per set
            r = rows[s]
            a = r.get("limiting_lin")
            ax.plot(
                [0, r["acc_lin_max"]], [k, k], ls, color=actuator_color(a), lw=3 if k == 0 else 2, solid_capstyle="butt"
            )
            ax.plot([r["acc_lin_max"]], [k], "|", color=actuator_color(a), ms=12, mew=2)
            if a:
                used.add(int(a))
                ax.annotate(
                    f"{a}{'+' if r.get('limiting_lin_bound') == 'upper' else '-'}",
                    (r["acc_lin_max"], k),
                    textcoords="offset points",
                    xytext=(4, 4),
                    fontsize=8,
                    color=actuator_color(a),
                )
    ax.set_xlabel(DCC_X)
    ax.set_xlim(left=0)
    if angular:
        ax.set_ylabel(DCC_Y)
        ax.set_ylim(bottom=0)
    else:
        ax.set_yticks(range(len(order)), order)
        ax.set_ylim(-0.6, len(order) - 0.4)
        ax.set_ylabel("actuator set (no angular task rows: 1-D case)")
    alpha = rows[set_name]["alpha_pct"]
    alpha_text = "n/a (fewer task rows than joints)" if alpha is None else f"{alpha:.2f} %"
    ax.set_title(
        title + "\n" + rf"$\alpha$ = {alpha_text} ({set_name}); labels: limiting actuator, + upper / $-$ lower bound"
    )
    ax.grid(alpha=0.3)
    acts = [Line2D([], [], color=actuator_color(a), lw=2.5, label=f"actuator {a}") for a in sorted(used)]
    sets = [Line2D([], [], color="k", ls=SET_STYLES[k % len(SET_STYLES)], lw=1.5, label=s) for k, s in enumerate(order)]
    _outside_legend(ax, acts, "limiting actuator", 1.0)
    _outside_legend(ax, sets, "actuator set", 0.35)
    return fig


def hypersurface_figure(
    ss: pl.DataFrame,
    section: tuple[str, ...],
    reference: dict,
    a: str,
    b: str,
    set_name: str,
    quantiles: tuple[str, str] | None,
) -> Figure:
    """The plane cut (a, b) of the statistical hypersurfaces of one actuator set (a figure)."""
    import polars as pl

    plt = style()
    others = [c for c in section if c not in (a, b)]
    sub = ss
    for c in others:
        sub = sub.filter(pl.col(f"dir_{c}").abs() < 1e-12)
    sub = sub.with_columns(pl.arctan2(pl.col(f"dir_{b}"), pl.col(f"dir_{a}")).alias("_th")).sort("_th")
    da, db = sub[f"dir_{a}"].to_numpy(), sub[f"dir_{b}"].to_numpy()
    fig, ax = plt.subplots(figsize=(6.4, 4.2))

    def xy(
        d: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:  # surface points in SI; unbounded (inf) distances are not drawn
        d = np.where(np.isfinite(d), d, np.nan)
        return d * da * reference[a], d * db * reference[b]

    if quantiles:
        (xl, yl), (xh, yh) = (xy(sub[f"dist_{q}"].to_numpy()) for q in quantiles)
        ax.fill(
            np.concatenate([xl, xh[::-1]]),
            np.concatenate([yl, yh[::-1]]),
            color="tab:green",
            alpha=0.12,
            label=f"{quantiles[0]}–{quantiles[1]} quantile band",
        )
    for stat, (color, ls, label) in STAT_STYLE.items():
        ax.plot(*xy(sub[f"dist_{stat}"].to_numpy()), ls, color=color, label=label)
    ax.set_xlabel(AXIS_LABELS[a])
    ax.set_ylabel(AXIS_LABELS[b])
    ax.set_xlim(left=0)
    ax.set_ylim(bottom=0)
    n = int(sub["n_configs"][0]) if sub.height else 0
    zero = ", ".join(f"{AXIS_LABELS[c].split(' [')[0]} = 0" for c in others)
    ax.set_title(f"statistical hypersurfaces, {set_name}: {n} configurations" + (f" ({zero})" if zero else ""))
    if ax.get_legend_handles_labels()[0]:
        ax.legend(
            title="statistic over the configurations", loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False
        )
    ax.grid(alpha=0.3)
    return fig


def _write(fig: Figure, path: Location) -> list[Location]:
    plt = style()
    out = save(fig, path)
    plt.close(fig)
    return out


class Figures(list):
    """The figure files :func:`run_plot` wrote, and how many configurations in proven collision it
    left out of the choice of the DCC configurations (None: not checked, or kept)."""

    colliding_excluded: int | None = None


def _pick_configurations(
    out: Location, include_colliding: bool = False
) -> tuple[dict[str, list[tuple[str, int]]], bool, list[str], int | None]:
    """Per actuator set, the worst, median and best configuration by α (by ‖v̇‖_b where α is null:
    arms with fewer task rows than joints) among the non-singular ones not in proven collision
    (unless ``include_colliding``), in the order of a sort by (value, config_id) with nulls first;
    whether the arm has angular rows; the sets, sorted; the configurations in collision left out.

    Reads four columns part by part and keeps 16 bytes per configuration (value, id), not the
    table."""
    import polars as pl

    cols = ["config_id", "actuator_set", "singular", "alpha_pct", "acc_lin_max", "acc_ang_max"]
    vals: dict[str, dict[str, list[np.ndarray]]] = {}
    ids: dict[str, list[np.ndarray]] = {}
    angular = any_alpha = False
    sets: set[str] = set()
    hit: int | None = None
    for p in parts(out, "capability"):
        checked = not include_colliding and "colliding" in read_schema(p).names
        f = collect_columns([p], cols + (["colliding"] if checked else []))
        sets.update(f["actuator_set"].unique().to_list())
        angular = angular or bool(f["acc_ang_max"].is_not_null().any())
        any_alpha = any_alpha or f["alpha_pct"].null_count() < f.height
        if checked and f["colliding"].null_count() < f.height:
            proven = pl.col("colliding").fill_null(False)
            hit = (hit or 0) + int(f.filter(~pl.col("singular") & proven).height)
            f = f.filter(~proven)
        f = f.filter(~pl.col("singular"))
        for (name,), g in f.group_by(["actuator_set"]):
            ids.setdefault(str(name), []).append(g["config_id"].to_numpy())
            per = vals.setdefault(str(name), {"alpha_pct": [], "acc_lin_max": []})
            for c in per:
                per[c].append(g[c].cast(pl.Float64).fill_null(np.nan).to_numpy())
    key, tag = ("alpha_pct", "alpha") if any_alpha else ("acc_lin_max", "acc_lin")
    chosen: dict[str, list[tuple[str, int]]] = {}
    for name in sorted(ids):
        i, v = np.concatenate(ids[name]), np.concatenate(vals[name][key])
        order = np.lexsort((i, np.nan_to_num(v, nan=-np.inf), ~np.isnan(v)))  # nulls first, then value, id
        if not len(order):
            continue
        srt = i[order]
        mid = int(srt[len(srt) // 2])
        chosen[name] = [(f"worst_{tag}", int(srt[0])), (f"median_{tag}", mid), (f"best_{tag}", int(srt[-1]))]
    return chosen, angular, sorted(sets), hit


@storage_errors
@reads_output
@writes_output("plot")
def run_plot(out: str | Location, allow_partial: bool = False, include_colliding: bool = False) -> Figures:
    """Write the figures of the map run (and its stats, when present) in ``out`` (a directory or
    an object-store URL: the figures are uploaded to ``OUT/figures/``); remove the ``dcc_*`` /
    ``hypersurface_*`` figures of an earlier run that this one no longer makes. Refuses an
    incomplete map (unless ``allow_partial``) and stale stats; records its provenance in
    ``figures/provenance.json`` (:mod:`pipeline.datasets.derived`). Reads only the columns it
    needs, part by part."""
    import itertools

    from pipeline.datasets import derived
    from pipeline.jobs import progress

    out = out_location(out)
    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats"])
    derived.require_rows(out, "plot")
    inputs = derived.input_records(out, man, upstream=("stats",))
    figdir = out / "figures"
    try:
        figdir.mkdir(parents=True, exist_ok=True)
        derived.drop_output_manifest(figdir)  # until the new one is written last: no figures
        clean_dead_temps(figdir)
    except OSError as exc:
        raise OutputError(f"cannot create the figures directory ({exc})", str(figdir)) from None
    chosen, angular, sets, hit = _pick_configurations(out, include_colliding)
    stats = read_stats(out)
    nfig = sum(len(v) for v in chosen.values())
    if stats is not None:
        nfig += stats[0]["actuator_set"].n_unique() * len(list(itertools.combinations(stats[1].section, 2)))
    pbar = progress.bar(nfig, "figures", "plot")
    written = _dcc_figures(out, figdir, chosen=chosen, angular=angular, sets=sets, pbar=pbar)
    if stats is not None:
        written += _hypersurface_figures(*stats, figdir=figdir, pbar=pbar)
    written += plot_payload_map(out, figdir)
    pbar.close()
    _remove_stale(figdir, keep=set(written))
    derived.write_output_manifest(
        out,
        figdir,
        derived.provenance(
            man.fingerprint,
            {"stats": (derived.read_provenance(out / "stats") or {}).get("settings_hash")},
            "plot",
            inputs,
        ),
        written,
    )
    files = Figures(written)
    files.colliding_excluded = hit
    return files


def _dcc_figures(
    out: Location,
    figdir: Location,
    *,
    chosen: dict[str, list[tuple[str, int]]],
    angular: bool,
    sets: list[str],
    pbar: Bar,
) -> list[Location]:
    """The ``dcc_<SET>_<which>`` figures of the chosen configurations, every actuator set's DCC at rest
    in each (read from ``out``'s capability and dcc parts, only those configurations)."""
    import polars as pl

    want = sorted({i for v in chosen.values() for _, i in v})
    cols = ["config_id", "actuator_set", "alpha_pct", "acc_lin_max", "acc_ang_max", "limiting_lin"]
    cols.append("limiting_lin_bound")
    cap = collect_columns(parts(out, "capability"), cols, pl.col("config_id").is_in(want))
    dcc = collect_columns(
        parts(out, "dcc"),
        ["config_id", "actuator_set", "level", "segment", *SEG_COLUMNS],
        (pl.col("level") == "rest") & pl.col("config_id").is_in(want),
    ).sort(["actuator_set", "config_id", "segment"])

    def segs(s: str, i: int) -> dict[str, list]:
        d = dcc.filter((pl.col("actuator_set") == s) & (pl.col("config_id") == i))
        return {c: d[c].to_list() for c in SEG_COLUMNS}

    written: list[Location] = []
    for s, picks in chosen.items():
        for which, i in picks:
            pbar.update(1)
            rows = {
                o: r
                for o in sets
                for r in cap.filter((pl.col("actuator_set") == o) & (pl.col("config_id") == i)).iter_rows(named=True)
            }
            fig = dcc_figure(
                {o: segs(o, i) for o in rows},
                rows,
                s,
                f"DCC at rest, config {i} ({which.replace('_', ' ')} of {s})",
                angular,
            )
            written += _write(fig, figdir / f"dcc_{s}_{which}")
    return written


def _hypersurface_figures(st: pl.DataFrame, scfg: StatsConfig, *, figdir: Location, pbar: Bar) -> list[Location]:
    """The ``hypersurface_<SET>_<A>_<B>`` figures of the stats table ``st`` (settings ``scfg``): one
    per actuator set and pair of section axes."""
    import itertools

    import polars as pl

    section, reference = scfg.section, scfg.reference
    qs = sorted(c[5:] for c in st.columns if c.startswith("dist_q"))
    band = (qs[0], qs[-1]) if len(qs) >= 2 else None
    written: list[Location] = []
    for s in sorted(st["actuator_set"].unique().to_list()):
        ss = st.filter(pl.col("actuator_set") == s)
        for a, b in itertools.combinations(section, 2):
            pbar.update(1)
            written += _write(
                hypersurface_figure(ss, section, reference, a, b, s, band), figdir / f"hypersurface_{s}_{a}_{b}"
            )
    return written


def _remove_stale(figdir: Location, *, keep: set[Location]) -> None:
    """Remove the figures of an earlier run or section, and ``plot --config-id`` renders, that are
    not in ``keep`` (the folder is rebuilt whole)."""
    for old in [
        *figdir.glob("dcc_*"),
        *figdir.glob("hypersurface_*"),
        *figdir.glob("payload_map_*"),
        *figdir.glob("arm_*"),
    ]:
        if old.suffix in (".png", ".svg") and old not in keep:
            old.unlink()

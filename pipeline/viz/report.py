"""The run report: one self-contained HTML page per map run (``python -m pipeline report OUT``).

``OUT/report.html`` holds, with nothing loaded from the network (figures as ``data:`` URIs, the
style inline, no script; plain links to the docs only):

- the run: robot, grid, actuator sets, levels, points and provenance (fingerprint, version,
  git commit, dates);
- the headline numbers per actuator set (:func:`headline`): configurations, singular and
  gravity-infeasible counts, min / median / max of α, ‖v̇‖_b, ‖ω̇‖_b, ‖F‖_b, ‖M‖_b, and the share
  of configurations meeting each performance point;
- the figures of ``figures/`` (``plot``; PNG), embedded;
- with two or more sets, each set compared with the first (:mod:`pipeline.datasets.compare`,
  in memory): its summary table, the ratio histogram and the hypersurface overlays;
- the worst configurations per set (lowest α, else ‖v̇‖_b) with their limiting actuators;
- how to open the recording.

Every number cell carries ``data-key`` and ``data-value`` (full precision), so that the page can
be checked against the datasets. The report is a derived output
(:mod:`pipeline.datasets.derived`): ``report.html.provenance.json`` records the map fingerprint;
``stats/`` and ``figures/`` of another map run are refused.
"""

from __future__ import annotations

import base64
import html
from typing import TYPE_CHECKING, Any

from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.storage import Location, out_location

if TYPE_CHECKING:
    import polars as pl

    from pipeline.datasets.compare import Comparison

#: Headline quantities: column -> (label, unit).
HEADLINE = {
    "alpha_pct": ("α", "%"),
    "acc_lin_max": ("‖v̇‖_b", "m/s²"),
    "acc_ang_max": ("‖ω̇‖_b", "rad/s²"),
    "force_max": ("‖F‖_b", "N"),
    "moment_max": ("‖M‖_b", "N·m"),
}
WORST = 5
STYLE = """
body{font-family:system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;color:#222}
table{border-collapse:collapse;margin:.5rem 0 1rem}td,th{border:1px solid #ccc;padding:.2rem .5rem;text-align:right}
th{background:#f3f3f3}td.l,th.l{text-align:left}img{max-width:100%;height:auto;margin:.5rem 0}
figure{margin:0 0 1rem}figcaption{font-size:.85rem;color:#555}code{background:#f3f3f3;padding:0 .2rem}
"""


def esc(x: object) -> str:
    return html.escape(str(x), quote=True)


def num_cell(key: str, v: Any) -> str:  # a JSON number or None
    """A number cell: the value shown to 4 significant digits, in full in ``data-value``."""
    if v is None:
        return f'<td data-key="{esc(key)}" data-value="null">–</td>'
    return f'<td data-key="{esc(key)}" data-value="{float(v)!r}">{float(v):.4g}</td>'


def headline(out: Location, include_colliding: bool = False) -> dict[str, dict]:
    """Per actuator set: ``n``, ``singular``, ``gravity_infeasible``, ``colliding`` (configurations
    in proven collision, left out of everything else unless ``include_colliding``; None: not
    checked), per quantity of :data:`HEADLINE` min / median / max (null values left out), per
    point the share satisfied."""
    import polars as pl

    from pipeline.datasets.storage import read_schema, scan_parts

    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    names = read_schema(parts[0]).names
    qs = [c for c in HEADLINE if c in names]
    pts = [c for c in names if c.startswith("point_") and c.endswith("_satisfied")]
    aggs = [
        pl.len().alias("n"),
        pl.col("singular").sum().alias("singular"),
        (~pl.col("gravity_feasible")).sum().alias("gravity_infeasible"),
    ]
    for c in qs:
        aggs += [pl.col(c).min().alias(f"{c}|min"), pl.col(c).median().alias(f"{c}|median")]
        aggs.append(pl.col(c).max().alias(f"{c}|max"))
    aggs += [pl.col(c).cast(pl.Float64).mean().alias(f"{c}|share") for c in pts]
    lf, hit = _without_colliding(scan_parts(parts), names, include_colliding)
    frame = lf.group_by("actuator_set").agg(aggs).collect().sort("actuator_set")
    out_: dict[str, dict] = {}
    for row in frame.iter_rows(named=True):
        d: dict = {k: int(row[k]) for k in ("n", "singular", "gravity_infeasible")}
        d["colliding"] = None if hit is None else hit.get(str(row["actuator_set"]), 0)
        for c in qs:
            d[c] = {s: row[f"{c}|{s}"] for s in ("min", "median", "max")}
        d["points"] = {c[6:-10]: row[f"{c}|share"] for c in pts}
        out_[str(row["actuator_set"])] = d
    return out_


def _without_colliding(lf: pl.LazyFrame, names: list[str], include: bool) -> tuple[pl.LazyFrame, dict | None]:
    """The capability rows without those in proven collision (unless ``include``), and the count
    left out per actuator set (None: the map has no collision columns checked, or ``include``)."""
    import polars as pl

    if include or "colliding" not in names:
        return lf, None
    proven = pl.col("colliding").fill_null(False)
    counts = lf.group_by("actuator_set").agg(proven.sum().alias("n"), pl.col("colliding").is_null().all().alias("off"))
    c = counts.collect()
    if c.height and bool(c["off"].all()):
        return lf, None
    return lf.filter(~proven), {str(r["actuator_set"]): int(r["n"]) for r in c.iter_rows(named=True)}


def worst_configurations(out: Location, n_joints: int, k: int = WORST, include_colliding: bool = False) -> pl.DataFrame:
    """Per set the ``k`` lowest-α configurations (‖v̇‖_b where α is null), ties by config_id; those
    in proven collision left out unless ``include_colliding``."""
    import polars as pl

    from pipeline.datasets.storage import scan_parts

    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    q = [f"q{i}" for i in range(1, n_joints + 1)]
    lf = scan_parts(parts)
    names = lf.collect_schema().names()
    lf, _ = _without_colliding(lf, names, include_colliding)
    lim = [c for c in ("limiting_lin", "limiting_ang", "limiting_force", "limiting_moment") if c in names]
    cols = ["actuator_set", "config_id", *q, *[c for c in HEADLINE if c in names], *lim]
    key = pl.coalesce(pl.col("alpha_pct"), pl.col("acc_lin_max")) if "alpha_pct" in names else pl.col("acc_lin_max")
    f = lf.select(cols).with_columns(key.alias("_key")).collect()
    f = f.sort(["actuator_set", "_key", "config_id"], nulls_last=True)
    return f.group_by("actuator_set", maintain_order=True).head(k).drop("_key")


def _table(head: list[str], rows: list[str]) -> str:
    ths = "".join(f'<th class="{"l" if i == 0 else ""}">{esc(h)}</th>' for i, h in enumerate(head))
    return f"<table><tr>{ths}</tr>{''.join(rows)}</table>"


def run_section(man: Manifest) -> str:
    """Robot, grid, sets, levels, points and provenance of the run."""
    cfg = man.config_tables
    rob = cfg.get("robot") or {}
    grid = man.grid or GridInfo()
    rows = [
        ("robot", f"{man.robot}: {rob.get('description', '')}"),
        ("grid", f"{grid.kind}, {grid.size} configurations"),
        ("actuator sets", "; ".join(_set_text(s) for s in cfg.get("actuator_sets") or [])),
        ("levels", "; ".join(_kv(lv) for lv in cfg.get("levels") or []) or "none"),
        ("points", "; ".join(_kv(p) for p in cfg.get("points") or []) or "none"),
        ("map fingerprint", man.fingerprint),
        ("dcmap version / schema", f"{man.version} / {man.schema_version}"),
        ("git commit", man.git_commit),
        ("mapped", f"{man.started} – {man.finished} ({man.status})"),
        ("config", man.config),
    ]
    body = "".join(f'<tr><th class="l">{esc(k)}</th><td class="l">{esc(v)}</td></tr>' for k, v in rows)
    return f"<h2>The run</h2><table>{body}</table>"


def _kv(d: dict) -> str:
    return ", ".join(f"{k} = {v}" for k, v in d.items())


def _set_text(s: dict) -> str:
    rest = {k: v for k, v in s.items() if k != "name"}
    return f"{s.get('name')}" + (f" ({_kv(rest)})" if rest else "")


def headline_section(head: dict[str, dict]) -> str:
    """The headline numbers: one row per number, one column per set."""
    sets = list(head)
    first = head[sets[0]]
    spec: list[tuple[str, list[str]]] = [
        ("configurations", ["n"]),
        ("singular", ["singular"]),
        ("gravity-infeasible", ["gravity_infeasible"]),
    ]
    if first.get("colliding") is not None:
        spec.insert(1, ("in proven collision (left out of the rest)", ["colliding"]))
    for c, (label, unit) in HEADLINE.items():
        if c in first:
            spec += [(f"{label} {st} [{unit}]", [c, st]) for st in ("min", "median", "max")]
    spec += [(f"point {p} met (share of configurations)", ["point", p, "share"]) for p in first["points"]]

    def value(d: dict, path: list[str]) -> Any:
        if path[0] == "point":
            return d["points"][path[1]]
        return d[path[0]] if len(path) == 1 else d[path[0]][path[1]]

    rows = [
        f'<tr><td class="l">{esc(label)}</td>'
        + "".join(num_cell("/".join([s, *path]), value(head[s], path)) for s in sets)
        + "</tr>"
        for label, path in spec
    ]
    return "<h2>Headline numbers</h2>" + _table(["", *sets], rows)


def img(png: bytes, caption: str) -> str:
    """An embedded figure (a ``data:`` URI)."""
    data = base64.b64encode(png).decode("ascii")
    cap = esc(caption)
    return f'<figure><img alt="{cap}" src="data:image/png;base64,{data}"><figcaption>{cap}</figcaption></figure>'


def figures_section(out: Location) -> tuple[str, int]:
    """The PNG figures of ``figures/`` embedded; (html, count)."""
    pngs: list[Location] = sorted((out / "figures").glob("*.png")) if (out / "figures").is_dir() else []
    if not pngs:
        return f"<h2>Figures</h2><p>No figures: run <code>python -m pipeline plot ROBOT --out {esc(out)}</code>.</p>", 0
    return "<h2>Figures</h2>" + "".join(img(p.read_bytes(), p.stem) for p in pngs), len(pngs)


def comparison_section(cmp: Comparison) -> tuple[str, int]:
    """One comparison (:class:`~pipeline.datasets.compare.Comparison`): its summary table and
    figures; (html, figure count)."""
    from pipeline.viz.compare import compare_figures, png_bytes

    s = cmp.summary
    rows = []
    for q, d in s["quantities"].items():
        k = f"{cmp.name}/{q}"
        cells = [
            num_cell(f"{k}/ratio/median", d["ratio"]["median"]),
            num_cell(f"{k}/ratio/q05", d["ratio"]["q05"]),
            num_cell(f"{k}/ratio/q95", d["ratio"]["q95"]),
            num_cell(f"{k}/improved", d["improved"]["share"]),
            num_cell(f"{k}/worsened", d["worsened"]["share"]),
            num_cell(f"{k}/worst/a", d["worst_case"]["a"]["value"]),
            num_cell(f"{k}/worst/b", d["worst_case"]["b"]["value"]),
        ]
        rows.append(f'<tr><td class="l">{esc(q)} [{esc(d["unit"])}]</td>{"".join(cells)}</tr>')
    head = ["quantity", "median ratio B/A", "q05", "q95", "improved (share)", "worsened (share)", "worst A", "worst B"]
    changed = [
        f"<li><code>{esc(c)}</code>: {d['changed']} configurations ("
        + ", ".join(f"{t['a']} → {t['b']}: {t['count']}" for t in d["transitions"][:4])
        + ")</li>"
        for c, d in s["limiting"].items()
        if d["changed"]
    ]
    figs, note = compare_figures(cmp)
    body = "".join(img(png_bytes(f), stem) for stem, f in figs)
    text = (
        f"<h3>{esc(cmp.b.set)} compared with {esc(cmp.a.set)}</h3>"
        f"<p>{s['configurations']} configurations, tolerance {100 * s['tolerance']:g} % "
        f"(<code>python -m pipeline compare {esc(cmp.a.out)} --sets {esc(cmp.a.set)},{esc(cmp.b.set)}</code>)</p>"
        + _table(head, rows)
        + (f"<p>Limiting actuators that changed:</p><ul>{''.join(changed)}</ul>" if changed else "")
        + (f"<p>No hypersurface overlay: {esc(note)}</p>" if note else "")
        + body
    )
    return text, len(figs)


def worst_section(worst: pl.DataFrame) -> str:
    """The worst configurations per set with their limiting actuators."""
    cols = [c for c in worst.columns if c != "actuator_set"]
    rows = []
    for r in worst.iter_rows(named=True):
        s, k = r["actuator_set"], r["config_id"]
        cells = []
        for c in cols:
            v = r[c]
            if c.startswith("q") and c[1:].isdigit() and v is not None:
                import math

                v = math.degrees(v)
            cells.append(num_cell(f"worst/{s}/{k}/{c}", v))
        rows.append(f'<tr><td class="l">{esc(s)}</td>{"".join(cells)}</tr>')

    def label(c: str) -> str:
        if c.startswith("q") and c[1:].isdigit():
            return f"{c} [deg]"
        if c in HEADLINE:
            return f"{HEADLINE[c][0]} [{HEADLINE[c][1]}]"
        return c.replace("limiting_", "limiting actuator, ") if c.startswith("limiting_") else c

    head = ["set"] + [label(c) for c in cols]
    return "<h2>Worst configurations</h2><p>Lowest α (‖v̇‖_b where α is null) per set.</p>" + _table(head, rows)


def recording_section(out: Location, robot: str) -> str:
    rrd = out / f"{robot}.rrd"
    if rrd.exists():
        return (
            f"<h2>The recording</h2><p><code>python -m pipeline show {esc(robot)} --out {esc(out)}</code> opens "
            f"<code>{esc(rrd)}</code> in the Rerun viewer (or <code>rerun {esc(rrd)}</code>; rerun-sdk 0.41).</p>"
        )
    return (
        "<h2>The recording</h2><p>Not written yet: "
        f"<code>python -m pipeline record {esc(robot)} --out {esc(out)}</code>,"
        f" then <code>python -m pipeline show {esc(robot)} --out {esc(out)}</code>.</p>"
    )


def build_report(
    out: Location, allow_partial: bool = False, include_colliding: bool = False
) -> tuple[str, Manifest, int]:
    """The report's HTML text, the run's manifest and the number of embedded figures."""
    from pipeline.datasets import derived
    from pipeline.datasets.compare import compare_runs, run_sets
    from pipeline.datasets.runs import read_run

    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats", out / "figures"])
    robot = str(man.robot)
    head = headline(out, include_colliding)
    n_joints = len((man.config_tables.get("robot") or {}).get("actuators") or []) or None
    if n_joints is None:
        from pipeline.model.config import load_config

        n_joints = load_config(robot, man.config).robot.n
    figs, count = figures_section(out)
    sets = [s for s in run_sets(man) if s in head] or sorted(head)
    comparisons = ""
    for other in sets[1:]:
        text, k = comparison_section(compare_runs(str(out), sets=(sets[0], other), include_colliding=include_colliding))
        comparisons += text
        count += k
    parts = [
        f"<h1>dcmap run report: {esc(robot)}</h1>",
        f"<p>{esc(out)} · SI units · the documentation: <code>make docs</code>, then <code>site/index.html</code>"
        " · the method: Bowling &amp; Khatib's Dynamic Capability Equations.</p>",
        run_section(man),
        headline_section(head),
        figs,
        f"<h2>Comparison of the sets</h2>{comparisons}" if comparisons else "",
        worst_section(worst_configurations(out, n_joints, include_colliding=include_colliding)),
        recording_section(out, robot),
    ]
    doc = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="dcmap-fingerprint" content="{esc(man.fingerprint)}">'
        f"<title>dcmap report: {esc(robot)}</title><style>{STYLE}</style></head><body>"
        + "".join(parts)
        + "</body></html>\n"
    )
    return doc, man, count


def write_report(text: str, out: Location, man: Manifest) -> Location:
    """Write ``OUT/report.html`` atomically and its provenance next to it (the one function that
    writes the report)."""
    from pipeline.datasets import derived
    from pipeline.datasets.storage import write_bytes_atomic

    path = out / derived.REPORT
    derived.drop_output_manifest(path)  # absent until its manifest is written last
    data = text.encode("utf-8")
    write_bytes_atomic(path, lambda fh: fh.write(data))
    stats_hash = (derived.read_provenance(out / "stats") or {}).get("settings_hash")
    derived.write_output_manifest(
        out, path, derived.provenance(man.fingerprint, {"stats": stats_hash}, "report"), [path]
    )
    return path


def run_report(
    out: str | Location, allow_partial: bool = False, include_colliding: bool = False
) -> tuple[Location, int]:
    """``dcmap report OUT``: build and write the report; (its path, the embedded figure count).
    ``OUT``: a robot name (``outputs/<name>``), an output directory or an object-store URL."""
    from pipeline.datasets.query import resolve_out

    loc = resolve_out(out) if isinstance(out, str) else out_location(out)
    text, man, count = build_report(loc, allow_partial, include_colliding)
    return write_report(text, loc, man), count

"""The run report: one self-contained HTML page per map run (``python -m pipeline report OUT``).

``OUT/report.html`` holds, with nothing loaded from the network (figures as ``data:`` URIs, the
style inline, no script; plain links to the docs only):

- the run: robot, grid, actuator sets, levels, points and provenance (fingerprint, version,
  git commit, dates);
- the headline numbers per actuator set (:func:`pipeline.jobs.report.headline`): configurations, singular and
  gravity-infeasible counts, min / median / max of α, ‖v̇‖_b, ‖ω̇‖_b, ‖F‖_b, ‖M‖_b, and the share
  of configurations meeting each performance point;
- the figures of ``figures/`` (``plot``; PNG), embedded;
- with two or more sets, each set compared with the first (:mod:`pipeline.datasets.compare`,
  in memory): its summary table, the ratio histogram and the hypersurface overlays;
- the worst configurations per set (lowest α, else ‖v̇‖_b) with their limiting actuators;
- how to open the recording.

Every number cell carries ``data-key`` and ``data-value`` (full precision), so that the page can
be checked against the datasets. This module only draws (:func:`render_report`: the HTML and its
embedded figures, from the data :func:`pipeline.jobs.report.report_inputs` read); the workflow
(reading the run, refusing stale inputs, writing the page as a derived output with its
provenance) is :mod:`pipeline.jobs.report`.
"""

from __future__ import annotations

import base64
import html
import math
import numbers
from typing import TYPE_CHECKING, Any

from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.schema import HEADLINE, symbol_of, unit_of, unit_text
from pipeline.datasets.storage import Location
from pipeline.jobs.report import in_order

if TYPE_CHECKING:
    import polars as pl

    from pipeline.datasets.compare import Comparison
    from pipeline.jobs.report import ReportInputs
    from pipeline.model.config import RunConfig

#: A missing value, as the CLI prints it.
MISSING = "–"
#: Where the documentation site is, once built (``make docs`` in the dcmap source tree).
DOCS = "docs/_build/html/index.html"
STYLE = """
body{font-family:system-ui,sans-serif;max-width:72rem;margin:2rem auto;padding:0 1rem;color:#222}
table{border-collapse:collapse;margin:.5rem 0 1rem}td,th{border:1px solid #ccc;padding:.2rem .5rem;text-align:right}
th{background:#f3f3f3}td.l,th.l{text-align:left}img{max-width:100%;height:auto;margin:.5rem 0}
figure{margin:0 0 1rem}figcaption{font-size:.85rem;color:#555}code{background:#f3f3f3;padding:0 .2rem}
"""


def esc(x: object) -> str:
    return html.escape(str(x), quote=True)


def num_cell(key: str, v: Any) -> str:  # a JSON number or None
    """A number cell: a count as an integer, a float to 4 significant digits (in full in
    ``data-value``), a missing value as "–" (as the CLI prints it)."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return f'<td data-key="{esc(key)}" data-value="null">{MISSING}</td>'
    if isinstance(v, numbers.Integral) and not isinstance(v, bool):
        return f'<td data-key="{esc(key)}" data-value="{int(v)}">{int(v)}</td>'
    return f'<td data-key="{esc(key)}" data-value="{float(v)!r}">{float(v):.4g}</td>'


def text_of(v: object) -> str:
    """A config value as the CLI prints it: "–" when missing, a list as ``a, b, c``."""
    if v is None:
        return MISSING
    if isinstance(v, (list, tuple)):
        return ", ".join(text_of(x) for x in v)
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _table(head: list[str], rows: list[str]) -> str:
    ths = "".join(f'<th class="{"l" if i == 0 else ""}">{esc(h)}</th>' for i, h in enumerate(head))
    return f"<table><tr>{ths}</tr>{''.join(rows)}</table>"


def run_section(man: Manifest) -> str:
    """Robot, grid, levels, points and provenance of the run."""
    cfg = man.config_tables
    rob = cfg.get("robot") or {}
    grid = man.grid or GridInfo()
    rows = [
        ("robot", f"{man.robot}: {rob.get('description', '')}"),
        ("grid", f"{grid.kind}, {text_of(grid.size)} configurations"),
        ("levels", "; ".join(_kv(lv) for lv in cfg.get("levels") or []) or "none"),
        ("points", "; ".join(_point_text(p) for p in cfg.get("points") or []) or "none"),
        ("map fingerprint", man.fingerprint),
        ("dcmap version / schema", f"{man.version} / {man.schema_version}"),
        ("git commit", text_of(man.git_commit)),
        ("mapped", f"{text_of(man.started)} – {text_of(man.finished)} ({man.status})"),
        ("config", text_of(man.config)),
    ]
    body = "".join(f'<tr><th class="l">{esc(k)}</th><td class="l">{esc(v)}</td></tr>' for k, v in rows)
    return f"<h2>The run</h2><table>{body}</table>"


def _kv(d: dict) -> str:
    return ", ".join(f"{k} = {text_of(v)}" for k, v in d.items())


def _point_text(p: dict) -> str:
    rest = {k: v for k, v in p.items() if k != "name"}
    return f"{text_of(p.get('name'))}: {_kv(rest)}"


def actuator_sets_section(man: Manifest, cfg: RunConfig | None, order: list[str]) -> str:
    """The actuator sets, in the config's order: per joint and set the actuator, its peak torque
    (N·m, after ``scale_peak_torque``) and its maximum speed (rad/s), from the run's config when
    its parsed inputs are the mapped ones; otherwise the config tables the map recorded. An arm
    with a prismatic joint gets a units column (N and m/s for that joint's motor,
    :attr:`pipeline.model.robot.Robot.motor_units`) in place of the units in the headers."""
    if cfg is None:
        return "<h2>Actuator sets</h2>" + _raw_sets_table(man.config_tables.get("actuator_sets") or [], order)
    sets = [cfg.actuator_set(s) for s in order if s in {x.name for x in cfg.actuator_sets}]
    units = cfg.robot.motor_units
    mixed = any(u != ("N*m", "rad/s") for u in units)  # a prismatic joint's motor: N, m/s
    head = ["joint", "units"] if mixed else ["joint"]
    for s in sets:
        head += [f"{s.name}: actuator", *(("τ_peak", "ω_max") if mixed else ("τ_peak [N·m]", "ω_max [rad/s]"))]
    rows = []
    for j in range(cfg.robot.n):
        cells = [f'<td class="l">{j + 1}</td>']
        if mixed:
            cells.append(f'<td class="l">{esc(", ".join(unit_text(u) for u in units[j]))}</td>')
        for s in sets:
            act = s.actuators[j]
            cells += [
                f'<td class="l">{esc(act.name)}</td>',
                num_cell(f"sets/{s.name}/{j + 1}/peak_torque", act.peak_torque),
                num_cell(f"sets/{s.name}/{j + 1}/max_speed", act.max_speed),
            ]
        rows.append(f"<tr>{''.join(cells)}</tr>")
    return "<h2>Actuator sets</h2>" + _table(head, rows)


def _raw_sets_table(tables: list, order: list[str]) -> str:
    """The ``[[actuator_sets]]`` tables as recorded: one row per set, one column per key."""
    by_name = {str(t.get("name")): t for t in tables if isinstance(t, dict)}
    names = in_order(list(by_name), order)
    keys = sorted({k for t in by_name.values() for k in t if k != "name"})

    def cell(v: object) -> str:
        if isinstance(v, list):  # actuators: catalogue names or inline tables
            v = [x.get("name", "inline") if isinstance(x, dict) else x for x in v]
        return f'<td class="l">{esc(text_of(v))}</td>'

    rows = [f'<tr><td class="l">{esc(n)}</td>{"".join(cell(by_name[n].get(k)) for k in keys)}</tr>' for n in names]
    return _table(["set", *keys], rows)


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
    for c in HEADLINE:
        label, unit = symbol_of(c, "unicode"), unit_text(unit_of(c))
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


def figures_section(out: Location, sets: list[str]) -> tuple[str, int]:
    """The PNG figures of ``figures/`` embedded, by kind and then in the order of ``sets``; (html, count)."""
    pngs: list[Location] = sorted((out / "figures").glob("*.png")) if (out / "figures").is_dir() else []
    pngs.sort(key=lambda p: figure_key(p.stem, sets))
    if not pngs:
        return f"<h2>Figures</h2><p>No figures: run <code>python -m pipeline plot ROBOT --out {esc(out)}</code>.</p>", 0
    return "<h2>Figures</h2>" + "".join(img(p.read_bytes(), p.stem) for p in pngs), len(pngs)


def figure_key(stem: str, sets: list[str]) -> tuple[str, int, str]:
    """Sort key of a figure named ``<kind>_<set>_<rest>``: the kind, the set's rank in ``sets``
    (figures of no set first), the rest."""
    for rank, name in sorted(enumerate(sets), key=lambda x: -len(x[1])):  # the longest name that fits
        token = f"_{name}_"
        if token in f"_{stem}_":
            kind, _, rest = f"_{stem}_".partition(token)
            return kind, rank, rest
    return stem, -1, ""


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
        + ", ".join(f"{text_of(t['a'])} → {text_of(t['b'])}: {t['count']}" for t in d["transitions"][:4])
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


def worst_section(worst: pl.DataFrame, others: dict[str, int]) -> str:
    """The worst configurations per set with their limiting actuators, among the rows where
    capability is defined (``others``: per set, how many rows are not)."""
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
            return f"{symbol_of(c, 'unicode')} [{unit_text(unit_of(c))}]"
        return c.replace("limiting_", "limiting actuator, ") if c.startswith("limiting_") else c

    head = ["set"] + [label(c) for c in cols]
    left = "; ".join(f"{esc(s)}: {n}" for s, n in others.items())
    return (
        "<h2>Worst configurations</h2><p>Lowest α (‖v̇‖_b where α is null) per set, among the configurations "
        "where capability is defined (gravity-feasible and not singular). Left out, their capabilities being 0 "
        f"or null by definition: {left}.</p>" + _table(head, rows)
    )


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


def place_section(out: Location) -> tuple[str, int]:
    """The section on ``OUT/place/`` (``dcmap place``) when the run has one (its manifest written:
    a complete place output): the best verified candidates and the heat map; (html, figure count)."""
    import math

    import polars as pl

    from pipeline.datasets import derived

    part = out / "place" / "part-000000.parquet"
    if derived.read_provenance(out / "place") is None or not part.exists():
        return "", 0
    df = pl.read_parquet(str(part)).filter(pl.col("verified")).sort(["margin", "candidate"], descending=[True, False])
    rows = []
    for r in df.head(5).iter_rows(named=True):
        cells = [num_cell(f"place/{r['candidate']}/{c}", r[c]) for c in ("base_x", "base_y", "base_z")]
        cells.append(num_cell(f"place/{r['candidate']}/yaw", math.degrees(r["base_yaw"])))
        cells += [num_cell(f"place/{r['candidate']}/{c}", r[c]) for c in ("margin", "limiting_pose")]
        cells.append(num_cell(f"place/{r['candidate']}/limiting_actuator", r["limiting_actuator"]))
        rows.append(f"<tr>{''.join(cells)}</tr>")
    head = ["base x [m]", "base y [m]", "base z [m]", "yaw [deg]", "margin [-]", "limiting pose", "limiting actuator"]
    png = out / "place" / "place.png"
    fig = img(png.read_bytes(), "best margin over yaw per base position") if png.exists() else ""
    text = f"<h2>Base placement</h2><p>The best verified candidates of <code>{esc(out / 'place')}</code>.</p>"
    return text + _table(head, rows) + fig, int(bool(fig))


def render_report(inputs: ReportInputs) -> tuple[str, int]:
    """The report's HTML text and the number of embedded figures, from what
    :func:`pipeline.jobs.report.report_inputs` read (its sets in the config's order)."""
    out, man, sets = inputs.out, inputs.manifest, inputs.sets
    robot = str(man.robot)
    figs, count = figures_section(out, sets)
    comparisons = ""
    for cmp in inputs.comparisons:
        text, k = comparison_section(cmp)
        comparisons += text
        count += k
    placed, k = place_section(out)
    count += k
    parts = [
        f"<h1>dcmap run report: {esc(robot)}</h1>",
        f"<p>{esc(out)} · SI units · the documentation: <code>make docs</code> in the dcmap source tree, then "
        f"<code>{DOCS}</code> · the method: Bowling &amp; Khatib's Dynamic Capability Equations.</p>",
        run_section(man),
        actuator_sets_section(man, inputs.cfg, sets),
        headline_section(inputs.headline),
        figs,
        f"<h2>Comparison of the sets</h2>{comparisons}" if comparisons else "",
        worst_section(inputs.worst, inputs.others),
        placed,
        recording_section(out, robot),
    ]
    doc = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta name="dcmap-fingerprint" content="{esc(man.fingerprint)}">'
        f"<title>dcmap report: {esc(robot)}</title><style>{STYLE}</style></head><body>"
        + "".join(parts)
        + "</body></html>\n"
    )
    return doc, count

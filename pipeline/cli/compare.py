"""Commands that show results: ``compare`` (two designs) and ``report`` (one HTML page per run)."""

from __future__ import annotations

import typer

from pipeline import api
from pipeline.cli.app import allow_partial_option, app, flag, note, quiet, quiet_option
from pipeline.cli.options import OUT_HELP, TARGET_HELP, MapOut, target
from pipeline.errors import InputError


def _sets(text: str | None) -> tuple[str, str] | None:
    if text is None:
        return None
    names = [s.strip() for s in text.split(",")]
    if len(names) != 2 or not all(names):
        raise InputError(f"expected two actuator set names A,B, got {text!r}", "--sets")
    return names[0], names[1]


def _fmt(v: float | None, unit: str = "") -> str:
    return "-" if v is None else f"{v:.4g}{' ' + unit if unit and unit != '-' else ''}"


def summary_lines(summary: dict, rows: list[dict]) -> list[str]:
    """The printed summary: per quantity the shares improved / worsened, the median ratio and its
    5-95 % quantiles, the worst case of each set; the limiting actuators that changed; ``rows``."""
    a, b = summary["a"]["label"], summary["b"]["label"]
    tol = summary["tolerance"]
    lines = [f"compare {a} -> {b}: {summary['configurations']} configurations (tolerance {100 * tol:g} %)"]
    if summary.get("colliding_excluded"):
        lines[0] += f"; {summary['colliding_excluded']} in proven collision excluded"
    if summary.get("joined_on") == "q":
        differ = "; ".join(summary.get("models_differ") or []) or "-"
        lines.append(f"  joined on q, not config_id (--allow-different-models); the models differ: {differ[:300]}")
    for q, s in summary["quantities"].items():  # in the summary's order
        label = s["symbol"] if s.get("headline") else q  # headline symbols (the column spec), else the column
        if not s["n_compared"]:
            continue
        r, w = s["ratio"], s["worst_case"]
        lines.append(
            f"  {label:<16} improved {100 * s['improved']['share']:5.1f} %,"
            f" worsened {100 * s['worsened']['share']:5.1f} %;"
            f" ratio median {_fmt(r['median'])} [q05 {_fmt(r['q05'])}, q95 {_fmt(r['q95'])}];"
            f" worst {_fmt(w['a']['value'], s['unit'])} (config {w['a']['config_id']}) -> "
            f"{_fmt(w['b']['value'], s['unit'])} (config {w['b']['config_id']})"
        )
    for c, s in summary["limiting"].items():
        if s["changed"]:
            tr = ", ".join(f"{t['a'] or '-'}->{t['b'] or '-'}: {t['count']}" for t in s["transitions"][:4])
            lines.append(f"  {c}: changed in {s['changed']} configurations ({tr})")
    for row in rows:
        heads = [q for q, s in summary["quantities"].items() if s.get("headline")]
        parts = [f"{q} {_fmt(row[q]['a'])} -> {_fmt(row[q]['b'])}" for q in heads if q in row]
        lines.append(f"  config {row['config_id']}: " + ", ".join(parts))
    if summary.get("overlay"):
        lines.append(f"  no hypersurface overlay: {summary['overlay']}")
    return lines


@app.command("compare")
def compare_cmd(
    first: str = typer.Argument(..., metavar="TARGET", help=TARGET_HELP),
    second: str | None = typer.Argument(
        None, metavar="[TARGET2]", help="a second run of the same robot and grid (any TARGET form)"
    ),
    sets: str | None = typer.Option(
        None,
        "--sets",
        metavar="A,B",
        help="actuator sets to compare (one run: default its first two; two runs: A of OUT, B of OUT2)",
    ),
    tolerance: float = typer.Option(
        0.01, "--tolerance", metavar="TOL", help="relative tolerance of improved / worsened"
    ),
    config_ids: list[int] | None = typer.Option(
        None, "--config-id", metavar="K", help="also print configuration K's values, repeatable"
    ),
    as_json: bool = flag("print the summary as JSON (key path e.g. quantities.alpha_pct.ratio.median)", "--json"),
    no_figures: bool = flag("skip the figures (hypersurface overlay, ratio histogram)", "--no-figures"),
    include_colliding: bool = flag(
        "keep the configurations in proven collision (column colliding)", "--include-colliding"
    ),
    allow_different_models: bool = flag(
        "compare two runs of different robot models (joints, limits, inertias, task rows): rows joined on q, not "
        "config_id",
        "--allow-different-models",
    ),
    out: MapOut = None,
    quiet_: bool = quiet_option(),
) -> None:
    """Compare two designs: two actuator sets of one run, or two runs of the same robot and grid
    (joined on config_id). Per configuration the ratio B/A and difference B-A of |v'|_b (m/s^2),
    |w'|_b (rad/s^2), |F|_b (N), |M|_b (N*m), alpha (%), each point's scale and m_max (kg), and
    the limiting actuators; a summary (shares improved / worsened beyond the tolerance, median and
    quantiles of each ratio, worst cases, changed limiting actuators). Writes OUT/compare/:
    part-A--B.parquet (units in the field metadata), summary-A--B.json, the hypersurface overlay
    and the ratio histogram (PNG + SVG)."""
    quiet(quiet_)
    a, b = target(first, out), None if second is None else target(second)
    opts = api.CompareOptions(_sets(sets), tolerance, allow_different_models, include_colliding)
    cmp, files, _ = api.write_comparison(a, b, opts, figures=not no_figures)
    rows = cmp.config_rows(config_ids or [])
    if as_json:
        typer.echo(api.dumps(cmp.summary | {"configurations_shown": rows, "files": [str(f) for f in files]}))
        return
    for line in summary_lines(cmp.summary, rows):
        typer.echo(line)
    typer.echo(f"wrote {len(files)} files -> {cmp.a.out / 'compare'}")


@app.command("report")
def report_cmd(
    robot: str | None = typer.Argument(None, metavar="TARGET", help=TARGET_HELP, show_default=False),
    out: str | None = typer.Option(None, "--out", metavar="DIR|URL", help=OUT_HELP),
    allow_partial: bool = allow_partial_option(),
    include_colliding: bool = flag(
        "keep the configurations in proven collision (column colliding)", "--include-colliding"
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """One self-contained HTML page of the run, OUT/report.html (no network needed to open it):
    the run (robot, grid, sets, levels, points, provenance), the headline numbers per set, the
    figures of OUT/figures (embedded), the comparison of the sets, the worst configurations with
    their limiting actuators, how to open the recording."""
    quiet(quiet_)
    if robot is None:
        if out is None:
            raise InputError("give TARGET (a robot, run, config file, output directory or URL)", "report")
        robot = out
    path, n = api.write_report(target(robot, out), allow_partial=allow_partial, include_colliding=include_colliding)
    typer.echo(f"wrote {path} ({n} figures embedded)")
    if robot == out:  # after the result: an error stays one line
        note(f"`report --out {out}` without TARGET is deprecated: give the run as TARGET, `report {out}`")

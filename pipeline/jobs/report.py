"""The run report's workflow (``python -m pipeline report OUT``): read the run, write the page.

This module owns what the report reads and writes: the run's manifest (complete, or
``--allow-partial``), the refusal of stale ``stats/`` and ``figures/`` (of another map run), the
headline numbers per actuator set (:func:`headline`), the worst configurations
(:func:`worst_configurations`), the comparisons of each set with the first
(:func:`pipeline.datasets.compare.compare_runs`, in memory), and the page written atomically as a
derived output with its provenance (:func:`write_report`). The drawing (the HTML, the embedded
figures) is given by the caller as ``render`` (:func:`pipeline.viz.report.render_report`, wired
by :func:`pipeline.api.report`): this module imports nothing of ``viz``. It may import the
datasets and model layers (Polars on the parts); no UI library.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pipeline.datasets.derived import writes_output
from pipeline.datasets.manifest import Manifest
from pipeline.datasets.storage import Location, out_location, storage_errors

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


def headline(out: Location) -> dict[str, dict]:
    """Per actuator set: ``n``, ``singular``, ``gravity_infeasible``, per quantity of
    :data:`HEADLINE` min / median / max (null values left out), per point the share satisfied."""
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
    frame = scan_parts(parts).group_by("actuator_set").agg(aggs).collect().sort("actuator_set")
    out_: dict[str, dict] = {}
    for row in frame.iter_rows(named=True):
        d: dict = {k: int(row[k]) for k in ("n", "singular", "gravity_infeasible")}
        for c in qs:
            d[c] = {s: row[f"{c}|{s}"] for s in ("min", "median", "max")}
        d["points"] = {c[6:-10]: row[f"{c}|share"] for c in pts}
        out_[str(row["actuator_set"])] = d
    return out_


def worst_configurations(out: Location, n_joints: int, k: int = WORST) -> pl.DataFrame:
    """Per set the ``k`` lowest-α configurations (‖v̇‖_b where α is null), ties by config_id."""
    import polars as pl

    from pipeline.datasets.storage import scan_parts

    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    q = [f"q{i}" for i in range(1, n_joints + 1)]
    lf = scan_parts(parts)
    names = lf.collect_schema().names()
    lim = [c for c in ("limiting_lin", "limiting_ang", "limiting_force", "limiting_moment") if c in names]
    cols = ["actuator_set", "config_id", *q, *[c for c in HEADLINE if c in names], *lim]
    key = pl.coalesce(pl.col("alpha_pct"), pl.col("acc_lin_max")) if "alpha_pct" in names else pl.col("acc_lin_max")
    f = lf.select(cols).with_columns(key.alias("_key")).collect()
    f = f.sort(["actuator_set", "_key", "config_id"], nulls_last=True)
    return f.group_by("actuator_set", maintain_order=True).head(k).drop("_key")


@dataclass(frozen=True, kw_only=True)
class ReportInputs:
    """What the report shows, read from the run in ``out``: its manifest, :func:`headline`, the
    :func:`worst_configurations` and the comparison of each actuator set with the first."""

    out: Location
    manifest: Manifest
    headline: dict[str, dict]
    worst: pl.DataFrame
    comparisons: list[Comparison]


def report_inputs(out: Location, allow_partial: bool = False) -> ReportInputs:
    """Read the run in ``out`` (refused when not complete, unless ``allow_partial``; refused when
    its ``stats/`` or ``figures/`` are stale) into :class:`ReportInputs`."""
    from pipeline.datasets import derived
    from pipeline.datasets.compare import compare_runs, run_sets
    from pipeline.datasets.runs import read_run

    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats", out / "figures"])
    derived.require_rows(out, "report")
    head = headline(out)
    n_joints = len((man.config_tables.get("robot") or {}).get("actuators") or []) or None
    if n_joints is None:
        from pipeline.model.config import load_config

        n_joints = load_config(str(man.robot), man.config).robot.n
    sets = [s for s in run_sets(man) if s in head] or sorted(head)
    comparisons = [compare_runs(str(out), sets=(sets[0], other)) for other in sets[1:]]
    return ReportInputs(
        out=out, manifest=man, headline=head, worst=worst_configurations(out, n_joints), comparisons=comparisons
    )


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
        out,
        path,
        derived.provenance(
            man.fingerprint,
            {"stats": stats_hash},
            "report",
            derived.input_records(out, man, upstream=("stats", "figures")),
        ),
        [path],
    )
    return path


@storage_errors
@writes_output("report")
def run_report(
    out: str | Location, allow_partial: bool = False, *, render: Callable[[ReportInputs], tuple[str, int]]
) -> tuple[Location, int]:
    """``dcmap report OUT``: read the run (:func:`report_inputs`), draw the page (``render``: its
    HTML and the embedded figure count) and write it; (its path, the embedded figure count).
    ``OUT``: a robot name (``outputs/<name>``), an output directory or an object-store URL."""
    from pipeline.datasets.query import resolve_out

    loc = resolve_out(out) if isinstance(out, str) else out_location(out)
    inputs = report_inputs(loc, allow_partial)
    text, count = render(inputs)
    return write_report(text, loc, inputs.manifest), count

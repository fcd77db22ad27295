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
from pipeline.datasets.schema import HEADLINE
from pipeline.datasets.storage import Location, out_location, storage_errors
from pipeline.errors import OutputError

if TYPE_CHECKING:
    import polars as pl

    from pipeline.datasets.compare import Comparison
    from pipeline.model.config import RunConfig

WORST = 5


def headline(out: Location, order: list[str] | None = None, include_colliding: bool = False) -> dict[str, dict]:
    """Per actuator set (in ``order``, the config's; sets not in it after, by name): ``n``,
    ``singular``, ``gravity_infeasible``, ``colliding`` (configurations in proven collision, left
    out of everything else unless ``include_colliding``; None: not checked), per quantity of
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
    lf, hit = without_colliding(scan_parts(parts), names, include_colliding)
    frame = lf.group_by("actuator_set").agg(aggs).collect().sort("actuator_set")
    out_: dict[str, dict] = {}
    for row in frame.iter_rows(named=True):
        d: dict = {k: int(row[k]) for k in ("n", "singular", "gravity_infeasible")}
        d["colliding"] = None if hit is None else hit.get(str(row["actuator_set"]), 0)
        for c in qs:
            d[c] = {s: row[f"{c}|{s}"] for s in ("min", "median", "max")}
        d["points"] = {c[6:-10]: row[f"{c}|share"] for c in pts}
        out_[str(row["actuator_set"])] = d
    return {s: out_[s] for s in in_order(list(out_), order)}


def without_colliding(lf: pl.LazyFrame, names: list[str], include: bool) -> tuple[pl.LazyFrame, dict | None]:
    """The capability rows without those in proven collision (column ``colliding`` true; unless
    ``include``), and the count left out per actuator set (None: the map did not check collisions,
    the column null throughout, or ``include``)."""
    import polars as pl

    if include or "colliding" not in names:
        return lf, None
    proven = pl.col("colliding").fill_null(False)
    counts = lf.group_by("actuator_set").agg(proven.sum().alias("n"), pl.col("colliding").is_null().all().alias("off"))
    c = counts.collect()
    if c.height and bool(c["off"].all()):
        return lf, None
    return lf.filter(~proven), {str(r["actuator_set"]): int(r["n"]) for r in c.iter_rows(named=True)}


def in_order(names: list[str], order: list[str] | None) -> list[str]:
    """``names`` in ``order`` (the config's set order), the others after them by name."""
    first = [s for s in order or [] if s in names]
    return first + sorted(s for s in names if s not in first)


def worst_configurations(
    out: Location, n_joints: int, k: int = WORST, order: list[str] | None = None, include_colliding: bool = False
) -> tuple[pl.DataFrame, dict[str, int]]:
    """Per set (in ``order``) the ``k`` lowest-α configurations (‖v̇‖_b where α is null, as for
    m < n), ties by config_id, among the rows where capability is defined: gravity-feasible, not
    singular and the key not null (the others have capabilities 0 or null by definition); and per
    set the count of those other rows. Rows in proven collision are left out first (not counted
    among the others) unless ``include_colliding`` (:func:`without_colliding`)."""
    import polars as pl

    from pipeline.datasets.storage import scan_parts

    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    q = [f"q{i}" for i in range(1, n_joints + 1)]
    lf = scan_parts(parts)
    names = lf.collect_schema().names()
    lf, _ = without_colliding(lf, names, include_colliding)
    lim = [c for c in ("limiting_lin", "limiting_ang", "limiting_force", "limiting_moment") if c in names]
    cols = ["actuator_set", "config_id", *q, *[c for c in HEADLINE if c in names], *lim]
    key = pl.coalesce(pl.col("alpha_pct"), pl.col("acc_lin_max")) if "alpha_pct" in names else pl.col("acc_lin_max")
    defined = pl.col("gravity_feasible") & ~pl.col("singular") & key.is_not_null()
    flags = lf.select([*cols, "gravity_feasible", "singular"]).with_columns(key.alias("_key"), defined.alias("_ok"))
    f = flags.collect()
    others = {str(r[0]): int(r[1]) for r in f.group_by("actuator_set").agg((~pl.col("_ok")).sum()).iter_rows()}
    sets = in_order(list(others), order)
    rank = pl.col("actuator_set").replace_strict(sets, list(range(len(sets))), return_dtype=pl.Int64)
    f = f.filter(pl.col("_ok")).with_columns(rank.alias("_set")).sort(["_set", "_key", "config_id"])
    worst = f.group_by("_set", maintain_order=True).head(k).drop("_key", "_ok", "_set", "gravity_feasible", "singular")
    return worst.select(cols), {s: others[s] for s in sets}


def mapped_config(man: Manifest) -> RunConfig | None:
    """The run's config, loaded again, when what it parses to is what the map used (the
    fingerprint part ``parsed``); else None (the file moved, or was edited since)."""
    from pipeline.errors import DcmapError
    from pipeline.model.config import load_config

    try:
        cfg = load_config(*man.robot_config())
    except DcmapError:
        return None
    same = cfg.fingerprint_parts().get("parsed") == (man.fingerprint_parts or {}).get("parsed")
    return cfg if same else None


def _n_joints(man: Manifest) -> int:
    """The number of joints from the recorded config tables (its robot's actuators, else a set's
    scale factors)."""
    tables = man.config_tables
    n = len((tables.get("robot") or {}).get("actuators") or [])
    for t in tables.get("actuator_sets") or []:
        n = n or len(t.get("scale_peak_torque") or t.get("actuators") or [])
    if not n:
        raise OutputError("the manifest records no joint count and its config does not load", "manifest.json")
    return n


@dataclass(frozen=True, kw_only=True)
class ReportInputs:
    """What the report shows, read from the run in ``out``: its manifest, :func:`headline`, the
    :func:`worst_configurations` and the comparison of each actuator set with the first."""

    out: Location
    manifest: Manifest
    #: the run's config loaded again when it parses to what the map used (:func:`mapped_config`), else None
    cfg: RunConfig | None
    #: the actuator sets, in the config's order
    sets: list[str]
    headline: dict[str, dict]
    worst: pl.DataFrame
    #: per set, the rows where capability is not defined (left out of :attr:`worst`)
    others: dict[str, int]
    comparisons: list[Comparison]


def report_inputs(out: Location, allow_partial: bool = False, include_colliding: bool = False) -> ReportInputs:
    """Read the run in ``out`` (refused when not complete, unless ``allow_partial``; refused when
    its ``stats/`` or ``figures/`` are stale) into :class:`ReportInputs`; configurations in proven
    collision left out of the headline, the worst configurations and the comparisons unless
    ``include_colliding``."""
    from pipeline.datasets import derived
    from pipeline.datasets.compare import compare_runs, run_sets
    from pipeline.datasets.compare_options import CompareOptions
    from pipeline.datasets.runs import read_run

    man = read_run(out, allow_partial)
    derived.require_fresh(out, man, [out / "stats", out / "figures"])
    derived.require_rows(out, "report")
    cfg = mapped_config(man)
    head = headline(out, run_sets(man), include_colliding)
    sets = list(head)
    n_joints = cfg.robot.n if cfg is not None else _n_joints(man)
    worst, others = worst_configurations(out, n_joints, order=sets, include_colliding=include_colliding)
    comparisons = [
        compare_runs(str(out), opts=CompareOptions((sets[0], other), include_colliding=include_colliding))
        for other in sets[1:]
    ]
    return ReportInputs(
        out=out,
        manifest=man,
        cfg=cfg,
        sets=sets,
        headline=head,
        worst=worst,
        others=others,
        comparisons=comparisons,
    )


def write_report(text: str, out: Location, man: Manifest) -> Location:
    """Write ``OUT/report.html`` atomically and its provenance next to it (the one function that
    writes the report), through the derived-output protocol
    (:func:`pipeline.datasets.derived.rewrite_locked`; the caller holds the ``report`` lock): a
    ``report.html`` that is neither listed in its manifest nor journalled by a ``report`` cut
    short (a user's own page) is refused, untouched."""
    from pipeline.datasets import derived
    from pipeline.datasets.storage import write_bytes_atomic

    path = out / derived.REPORT
    stats_hash = (derived.read_provenance(out / "stats") or {}).get("settings_hash")
    prov = derived.provenance(
        man.fingerprint,
        {"stats": stats_hash},
        "report",
        derived.input_records(out, man, upstream=("stats", "figures")),
    )
    data = text.encode("utf-8")
    with derived.rewrite_locked(out, path, prov, [path], "report") as written:
        write_bytes_atomic(path, lambda fh: fh.write(data))
        written.append(path)
    return path


@storage_errors
@writes_output("report")
def run_report(
    out: str | Location,
    allow_partial: bool = False,
    *,
    render: Callable[[ReportInputs], tuple[str, int]],
    include_colliding: bool = False,
) -> tuple[Location, int]:
    """``dcmap report OUT``: read the run (:func:`report_inputs`), draw the page (``render``: its
    HTML and the embedded figure count) and write it; (its path, the embedded figure count).
    ``OUT``: a robot name (``outputs/<name>``), an output directory or an object-store URL.
    ``include_colliding``: keep the configurations in proven collision (:func:`report_inputs`)."""
    from pipeline.datasets.query import resolve_out

    loc = resolve_out(out) if isinstance(out, str) else out_location(out)
    inputs = report_inputs(loc, allow_partial, include_colliding)
    text, count = render(inputs)
    return write_report(text, loc, inputs.manifest), count

"""Comparing two designs: two actuator sets of one map run, or two runs of the same robot and grid.

Rows are joined on ``config_id`` (inner join). Per configuration and compared quantity ``Q``
(:data:`QUANTITIES`: ‖v̇‖_b, ‖ω̇‖_b, ‖F‖_b, ‖M‖_b, α, each performance point's scale and each
m_max column) the ``compare/`` dataset holds ``Q_a`` (set A), ``Q_b`` (set B), ``Q_diff = Q_b −
Q_a`` (Q's unit; null unless both are finite) and ``Q_ratio = Q_b / Q_a`` (dimensionless; null
unless Q_a > 0 and both are finite); per limiting-actuator column ``L`` (:data:`LIMITING`),
``L_a``, ``L_b`` and ``L_changed``.

The summary (:func:`summarize`), per quantity:

- ``improved`` / ``worsened`` / ``unchanged``: counts and shares of the configurations where both
  values are non-null and ``Q_b > Q_a (1 + tol)`` / ``Q_b < Q_a (1 − tol)`` / neither (``tol``:
  the relative tolerance, default :data:`TOLERANCE`; +inf compares as a number);
- ``ratio``: ``n`` (rows with a ratio), ``median``, ``min``, ``max`` and the quantiles
  :data:`QUANTILES` (``q05`` …, linear interpolation) of ``Q_ratio``; ``diff``: the same of
  ``Q_diff``;
- ``worst_case`` / ``best_case``: per set, the min / max over the configurations (ties up to 1e-9 relative: the
  smallest ``config_id``), where (``config_id``), and the other set's value there; ``change`` =
  worst_b − worst_a.

Per limiting column: how many configurations changed actuator, and the transitions (a → b, count).

Two runs are compared only when they map the same robot on the same grid (the manifests' robot
and grid fingerprint parts, ``config.grid`` and ``grid_file``, agree); otherwise refused (exit 2).

``compare/`` is a derived output of the first run (:mod:`pipeline.datasets.derived`): its
Parquet schema metadata carries that run's map fingerprint (``dcmap.fingerprint``), the settings
hash (``dcmap.settings_hash``: sets, tolerance, the other run's fingerprint) and, for two runs,
``dcmap.other_fingerprint``; ``map --overwrite`` removes it, ``verify`` reports it when stale.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pipeline.datasets import derived
from pipeline.datasets.derived import provenance, settings_hash
from pipeline.datasets.manifest import Manifest
from pipeline.datasets.runs import read_run
from pipeline.datasets.schema import BOOL, F64, I32, I64, STR, Column, arrow_schema, dataset_metadata
from pipeline.datasets.storage import Location, collect_columns, write_atomic, write_json_atomic
from pipeline.errors import InputError, OutputError

if TYPE_CHECKING:
    import polars as pl

#: Relative tolerance of "improved" / "worsened" (1 %).
TOLERANCE = 0.01
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
#: Fixed compared quantities: column -> (unit, symbol).
FIXED = {
    "acc_lin_max": ("m/s^2", "|v'|_b"),
    "acc_ang_max": ("rad/s^2", "|w'|_b"),
    "force_max": ("N", "|F|_b"),
    "moment_max": ("N*m", "|M|_b"),
    "alpha_pct": ("%", "alpha"),
}
FIXED_LIMITING = ("limiting_lin", "limiting_ang", "limiting_force", "limiting_moment")
GRID_PARTS = ("config.grid", "grid_file")


def quantities(names: list[str]) -> dict[str, tuple[str, str]]:
    """The compared quantities among the capability columns ``names``: column -> (unit, symbol)."""
    out = {c: v for c, v in FIXED.items() if c in names}
    for c in names:
        if c.startswith("point_") and c.endswith("_scale"):
            out[c] = ("-", f"scale of point {c[6:-6]}")
        elif c.startswith("payload_max_"):
            out[c] = ("kg", f"m_max ({c[12:]})")
    return out


def limiting(names: list[str]) -> list[str]:
    """The limiting-actuator columns among ``names``."""
    extra = [
        c for c in names if (c.startswith("point_") and c.endswith("_actuator")) or c.startswith("payload_limiting_")
    ]
    return [c for c in FIXED_LIMITING if c in names] + extra


@dataclass(frozen=True)
class Side:
    """One side of a comparison: a run (``out``, its manifest) and one of its actuator sets."""

    out: Location
    manifest: Manifest
    set: str
    label: str


@dataclass
class Comparison:
    """A comparison: the per-configuration frame, its columns, the summary and the two sides."""

    a: Side
    b: Side
    tolerance: float
    frame: pl.DataFrame
    columns: list[Column] = field(default_factory=list)
    quantities: dict[str, tuple[str, str]] = field(default_factory=dict)
    limiting: list[str] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        """``<A>--<B>``: the stem of this comparison's files in ``compare/``."""
        return f"{self.a.label}--{self.b.label}"

    def config_rows(self, ids: list[int]) -> list[dict]:
        """Per configuration ``ids``: {quantity: {a, b, diff, ratio}}; an unknown id is an error."""
        import polars as pl

        last = self.frame["config_id"].max()
        rows = []
        for k in ids:
            f = self.frame.filter(pl.col("config_id") == k)
            if not f.height:
                raise InputError(
                    f"configuration {k} is not in the comparison (config_id 0..{str(last)})",
                    "--config-id",
                )
            r = f.row(0, named=True)
            row: dict = {"config_id": k}
            for q in self.quantities:
                row[q] = {s: r[f"{q}_{s}"] for s in ("a", "b", "diff", "ratio")}
            rows.append(row)
        return rows


def run_sets(man: Manifest) -> list[str]:
    """The actuator sets a run mapped (``map --actuators``, default all), in the config's order."""
    sets = man.config_tables.get("actuator_sets") or []
    names = [str(s.get("name")) for s in sets if isinstance(s, dict)]
    chosen = man.actuator_sets
    if chosen:
        names = [n for n in names if n in chosen] or [str(c) for c in chosen]
    return names


def _pick(man: Manifest, name: str | None, default: int, where: str) -> str:
    known = run_sets(man)
    if name is None:
        if len(known) <= default:
            hint = "give a second run: compare OUT OUT2" if len(known) < 2 else "give --sets A,B"
            raise InputError(f"the run has {len(known)} actuator set(s) ({', '.join(known)}); {hint}", where)
        return known[default]
    if name not in known:
        raise InputError(f"unknown actuator set {name!r}; known: {', '.join(known)}", "--sets")
    return name


def resolve_sides(out: str, out2: str | None = None, sets: tuple[str, str] | None = None) -> tuple[Side, Side]:
    """The two sides: with one run, sets A and B of it (default: its first two); with two runs,
    set A of the first and B of the second (default: the first set of each), after checking they
    map the same robot on the same grid."""
    from pipeline.datasets.query import resolve_out

    loc = resolve_out(out)
    man = read_run(loc)
    a_name, b_name = sets if sets else (None, None)
    if out2 is None:
        a = _pick(man, a_name, 0, "--sets")
        b = _pick(man, b_name, 1, "--sets")
        if a == b:
            raise InputError(f"compare two different actuator sets, got {a!r} twice", "--sets")
        return Side(loc, man, a, a), Side(loc, man, b, b)
    loc2 = resolve_out(out2)
    man2 = read_run(loc2)
    if man.robot != man2.robot:
        raise OutputError(f"another robot ({man2.robot!r}, the first run maps {man.robot!r})", str(loc2))
    p1, p2 = man.fingerprint_parts or {}, man2.fingerprint_parts or {}
    differ = [k for k in GRID_PARTS if p1.get(k) != p2.get(k)]
    if differ:
        raise OutputError(f"another grid ({', '.join(differ)} differ): runs are compared on the same grid", str(loc2))
    a, b = _pick(man, a_name, 0, "--sets"), _pick(man2, b_name, 0, "--sets")
    return Side(loc, man, a, f"{loc.name}.{a}"), Side(loc2, man2, b, f"{loc2.name}.{b}")


def _read_side(side: Side, cols: list[str]) -> pl.DataFrame:
    import polars as pl

    parts: list[Location] = sorted((side.out / "capability").glob("part-*.parquet"))
    return collect_columns(parts, ["actuator_set", *cols], pl.col("actuator_set") == side.set).drop("actuator_set")


def colliding_ids(side: Side) -> set[int] | None:
    """The config ids of a side in proven collision (capability column ``colliding`` true); None
    when the map did not check collisions (no column, or null throughout)."""
    import polars as pl

    from pipeline.datasets.storage import read_schema

    parts: list[Location] = sorted((side.out / "capability").glob("part-*.parquet"))
    if not parts or "colliding" not in read_schema(parts[0]).names:
        return None
    f = _read_side(side, ["config_id", "colliding"])
    if f["colliding"].null_count() == f.height:
        return None
    return set(f.filter(pl.col("colliding").fill_null(False))["config_id"].to_list())


def compare_frame(a: Side, b: Side) -> tuple[pl.DataFrame, list[Column], dict[str, tuple[str, str]], list[str]]:
    """The per-configuration comparison frame of two sides, its columns (with units), the
    compared quantities and the limiting columns."""
    import polars as pl

    from pipeline.datasets.storage import read_schema

    first_a: list[Location] = sorted((a.out / "capability").glob("part-*.parquet"))
    first_b: list[Location] = sorted((b.out / "capability").glob("part-*.parquet"))
    names_a, names_b = read_schema(first_a[0]).names, read_schema(first_b[0]).names
    common = [c for c in names_a if c in names_b]
    qs, lims = quantities(common), limiting(common)
    pos = [c for c in ("op_x", "op_y", "op_z") if c in common]
    fa = _read_side(a, ["config_id", *pos, *qs, *lims])
    fb = _read_side(b, ["config_id", *qs, *lims]).rename({c: f"{c}_b" for c in [*qs, *lims]})
    fa = fa.rename({c: f"{c}_a" for c in [*qs, *lims]})
    j = fa.join(fb, on="config_id", how="inner").sort("config_id")
    cols = [
        Column("config_id", I64, "-", "row of the configuration grid (0-based; the join key)"),
        Column("set_a", STR, "-", "actuator set A"),
        Column("set_b", STR, "-", "actuator set B"),
    ]
    cols += [Column(c, F64, "m", f"operational point, world {c[-1]} (run A)") for c in pos]
    exprs: list[pl.Expr] = [pl.lit(a.set).alias("set_a"), pl.lit(b.set).alias("set_b")]
    for c, (unit, sym) in qs.items():
        x, y = pl.col(f"{c}_a").cast(pl.Float64), pl.col(f"{c}_b").cast(pl.Float64)
        both = x.is_finite() & y.is_finite()
        exprs += [
            x.alias(f"{c}_a"),
            y.alias(f"{c}_b"),
            pl.when(both).then(y - x).otherwise(None).alias(f"{c}_diff"),
            pl.when(both & (x > 0)).then(y / x).otherwise(None).alias(f"{c}_ratio"),
        ]
        cols += [
            Column(f"{c}_a", F64, unit, f"{sym}, set A ({c})"),
            Column(f"{c}_b", F64, unit, f"{sym}, set B ({c})"),
            Column(f"{c}_diff", F64, unit, f"{sym}: B - A (null unless both finite)"),
            Column(f"{c}_ratio", F64, "-", f"{sym}: B / A (null unless A > 0 and both finite)"),
        ]
    for c in lims:
        x, y = pl.col(f"{c}_a").cast(pl.Int32), pl.col(f"{c}_b").cast(pl.Int32)
        exprs += [x.alias(f"{c}_a"), y.alias(f"{c}_b"), x.ne_missing(y).alias(f"{c}_changed")]
        cols += [
            Column(f"{c}_a", I32, "-", f"{c}, set A (actuator, 1-based)"),
            Column(f"{c}_b", I32, "-", f"{c}, set B (actuator, 1-based)"),
            Column(f"{c}_changed", BOOL, "-", f"{c} differs between A and B"),
        ]
    frame = j.select("config_id", *pos, *exprs).select([c.name for c in cols])
    return frame, cols, qs, lims


def _num(v: Any) -> float | None:  # a Polars scalar
    return None if v is None else float(v)


def _extreme(frame: pl.DataFrame, c: str, side: str, other: str, best: bool) -> dict:
    import polars as pl

    f = frame.filter(pl.col(f"{c}_{side}").is_not_null() & pl.col(f"{c}_{side}").is_not_nan())
    if not f.height:
        return {"value": None, "config_id": None, "other": None}
    col = f[f"{c}_{side}"]
    ext = float(col.max() if best else col.min())  # type: ignore[arg-type]
    # ties, up to round-off (1e-9 relative: symmetric configurations of a grid), go to the lowest id
    near = f.filter((pl.col(f"{c}_{side}") - ext).abs() <= 1e-9 * abs(ext))
    row = near.sort("config_id").row(0, named=True)
    return {"value": _num(row[f"{c}_{side}"]), "config_id": int(row["config_id"]), "other": _num(row[f"{c}_{other}"])}


def _spread(s: pl.Series) -> dict:
    s = s.drop_nulls()
    out: dict = {"n": s.len()}
    if not s.len():
        return out | {"median": None, "min": None, "max": None} | {f"q{round(100 * q):02d}": None for q in QUANTILES}
    out |= {"median": _num(s.median()), "min": _num(s.min()), "max": _num(s.max())}
    out |= {f"q{round(100 * q):02d}": _num(s.quantile(q, interpolation="linear")) for q in QUANTILES}
    return out


def quantity_summary(frame: pl.DataFrame, c: str, unit: str, tol: float) -> dict:
    """The summary of one compared quantity ``c`` (see the module docstring)."""
    import polars as pl

    x, y = pl.col(f"{c}_a"), pl.col(f"{c}_b")
    ok = frame.filter(x.is_not_null() & y.is_not_null() & x.is_not_nan() & y.is_not_nan())
    n = ok.height
    up = ok.filter(y > x * (1 + tol)).height
    down = ok.filter(y < x * (1 - tol)).height

    def share(k: int) -> dict:
        return {"count": k, "share": k / n if n else None}

    worst_a, worst_b = _extreme(frame, c, "a", "b", False), _extreme(frame, c, "b", "a", False)
    change = None if worst_a["value"] is None or worst_b["value"] is None else worst_b["value"] - worst_a["value"]
    return {
        "unit": unit,
        "n_compared": n,
        "improved": share(up),
        "worsened": share(down),
        "unchanged": share(n - up - down),
        "ratio": _spread(frame[f"{c}_ratio"]),
        "diff": _spread(frame[f"{c}_diff"]),
        "worst_case": {"a": worst_a, "b": worst_b, "change": change},
        "best_case": {"a": _extreme(frame, c, "a", "b", True), "b": _extreme(frame, c, "b", "a", True)},
    }


def limiting_summary(frame: pl.DataFrame, c: str) -> dict:
    """How many configurations changed limiting actuator in column ``c``, and the transitions."""
    import polars as pl

    ch = frame.filter(pl.col(f"{c}_changed"))
    tr = ch.group_by(f"{c}_a", f"{c}_b").len().sort(["len", f"{c}_a", f"{c}_b"], descending=[True, False, False])
    return {
        "changed": ch.height,
        "share": ch.height / frame.height if frame.height else None,
        "transitions": [{"a": r[0], "b": r[1], "count": int(r[2])} for r in tr.iter_rows()],
    }


def summarize(cmp: Comparison) -> dict:
    """The summary of a comparison (JSON-able; see the module docstring)."""
    f = cmp.frame
    return {
        "a": {"run": str(cmp.a.out), "set": cmp.a.set, "label": cmp.a.label},
        "b": {"run": str(cmp.b.out), "set": cmp.b.set, "label": cmp.b.label},
        "robot": cmp.a.manifest.robot,
        "configurations": f.height,
        "tolerance": cmp.tolerance,
        "quantiles": list(QUANTILES),
        "quantities": {q: quantity_summary(f, q, u, cmp.tolerance) for q, (u, _) in cmp.quantities.items()},
        "limiting": {q: limiting_summary(f, q) for q in cmp.limiting},
    }


def compare_runs(
    out: str,
    out2: str | None = None,
    *,
    sets: tuple[str, str] | None = None,
    tolerance: float = TOLERANCE,
    include_colliding: bool = False,
) -> Comparison:
    """Compare two sides (:func:`resolve_sides`) in memory: the frame, its columns, the summary.
    Configurations in proven collision on either side are left out (their count in the summary's
    ``colliding_excluded``) unless ``include_colliding``."""
    import polars as pl

    if not (0 <= tolerance < 1):
        raise InputError(f"expected a relative tolerance in [0, 1), got {tolerance!r}", "--tolerance")
    a, b = resolve_sides(out, out2, sets)
    frame, cols, qs, lims = compare_frame(a, b)
    ids = (None, None) if include_colliding else (colliding_ids(a), colliding_ids(b))
    hit = (ids[0] or set()) | (ids[1] or set())
    n_hit = 0
    if hit:
        gone = pl.col("config_id").is_in(sorted(hit))
        n_hit = int(frame.select(gone.sum()).item())
        frame = frame.filter(~gone)
    if not frame.height:
        raise OutputError("no configuration in common (joined on config_id)", str(b.out))
    cmp = Comparison(a, b, tolerance, frame, cols, qs, lims)
    cmp.summary = summarize(cmp)
    if ids != (None, None):  # collisions checked: say how many were left out
        cmp.summary["colliding_excluded"] = n_hit
    elif include_colliding:
        cmp.summary["colliding_excluded"] = None
    return cmp


def compare_settings(cmp: Comparison) -> dict:
    """The settings a ``compare/`` output is built with (their hash is its settings hash)."""
    other = None if cmp.a.out == cmp.b.out else cmp.b.manifest.fingerprint
    out = {"a": cmp.a.set, "b": cmp.b.set, "tolerance": cmp.tolerance, "other_fingerprint": other}
    if cmp.summary.get("colliding_excluded", 0) is None:
        out["include_colliding"] = True  # another result: the derived output says so
    return out


def write_compare(cmp: Comparison, figures: list[Location] | None = None) -> list[Location]:
    """Write a comparison into ``compare/`` of the first run: ``part-<A>--<B>.parquet`` (units in
    the field metadata, provenance in the schema metadata) and ``summary-<A>--<B>.json`` (the
    summary, its provenance, the figure files). The one function that writes ``compare/``."""
    folder: Location = cmp.a.out / "compare"
    folder.mkdir(parents=True, exist_ok=True)
    settings = compare_settings(cmp)
    extra = {"settings_hash": settings_hash(settings), "compare": json.dumps(settings, sort_keys=True)}
    if settings["other_fingerprint"] is not None:
        extra |= {"other_fingerprint": settings["other_fingerprint"], "other_run": str(cmp.b.out)}
    meta = dataset_metadata(str(cmp.a.manifest.robot), "compare", cmp.a.manifest.fingerprint, **extra)
    schema = arrow_schema(cmp.columns, meta)
    table = pa.Table.from_pydict({c.name: cmp.frame[c.name].to_list() for c in cmp.columns}, schema=schema)
    part = folder / f"part-{cmp.name}.parquet"
    write_atomic(table, part)
    doc = dict(cmp.summary)
    doc["provenance"] = provenance(cmp.a.manifest.fingerprint, settings, "compare")
    doc["figures"] = [str(Path(str(f)).name) for f in figures or []]
    summary = folder / f"summary-{cmp.name}.json"
    write_json_atomic(doc, summary)
    # the folder's manifest, last (pipeline.datasets.derived): every file in compare/, this
    # comparison's and those of other pairs of sets compared before with the same map
    listed: list[Location] = [
        f for f in folder.iterdir() if f.is_file() and not f.name.startswith(".") and f.name != derived.PROVENANCE
    ]
    prov = provenance(cmp.a.manifest.fingerprint, {"compare": "folder"}, "compare")
    derived.write_output_manifest(cmp.a.out, folder, prov, sorted(listed, key=str))
    return [part, summary]


def compare_markdown() -> str:
    """The compare dataset's columns as a Markdown table, for one PUMA 560 comparison."""
    lines = ["| column | type | unit | meaning |", "|---|---|---|---|"]
    names = ["config_id", "op_x", "acc_lin_max", "point_p1_scale", "payload_max_p1", "limiting_lin"]
    qs = quantities(names)
    cols = [Column("config_id", I64, "-", "row of the configuration grid (the join key)")]
    for c, (unit, sym) in qs.items():
        cols += [
            Column(f"{c}_a / {c}_b", F64, unit, f"{sym}, set A / set B"),
            Column(f"{c}_diff", F64, unit, f"{sym}: B - A (null unless both finite)"),
            Column(f"{c}_ratio", F64, "-", f"{sym}: B / A (null unless A > 0 and both finite)"),
        ]
    for c in limiting(names):
        cols.append(
            Column(f"{c}_a / {c}_b / {c}_changed", I32, "-", "limiting actuator of A / B, and whether it changed")
        )
    for col in cols:
        lines.append(f"| `{col.name}` | {col.type} | {col.unit} | {col.description.replace('|', chr(92) + '|')} |")
    return "\n".join(lines)

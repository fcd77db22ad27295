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

Two runs are compared like with like, or refused with one line naming what differs (exit 2):

- the robot: its name, and its model (:func:`model_signature`: the joints, their types, limits,
  speed and effort limits, placements, every link's mass, centre of mass and inertia, the
  operational frame and the task rows; a 6-joint config named "planar3" is not the 3-joint arm);
- the grid: its config (``config.grid``, ``grid_file``) and, row by row, the **actual q** of each
  ``config_id`` (two grids of one config but other joint limits put other q under one id).

``--allow-different-models`` compares two models anyway, joining the rows **on q** (each joint
angle rounded to :data:`Q_DECIMALS` decimals) instead of ``config_id``, and says so (the
summary's ``joined_on`` and ``models_differ``, the first printed line).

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
from pipeline.datasets.compare_options import TOLERANCE, CompareOptions
from pipeline.datasets.derived import provenance, settings_hash
from pipeline.datasets.manifest import Manifest
from pipeline.datasets.runs import read_run
from pipeline.datasets.schema import (
    BOOL,
    F64,
    HEADLINE,
    I32,
    I64,
    STR,
    Column,
    arrow_schema,
    dataset_metadata,
    symbol_of,
    unit_of,
)
from pipeline.datasets.storage import Location, collect_columns, storage_errors, write_atomic, write_json_atomic
from pipeline.errors import InputError, OutputError

if TYPE_CHECKING:
    import polars as pl

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
FIXED_LIMITING = ("limiting_lin", "limiting_ang", "limiting_force", "limiting_moment")
GRID_PARTS = ("config.grid", "grid_file")
#: Decimals of the joint angles [rad or m] that join two runs on q (--allow-different-models), and
#: the largest ``|Δq|`` two runs may have under one config_id to be joined on it.
Q_DECIMALS = 9
Q_TOL = 1e-9


def _num_text(x: Any) -> str:
    """Numbers as text, 12 significant digits (round-off of a URDF reader does not differ)."""
    import numpy as np

    return " ".join(f"{v:.12g}" for v in np.ravel(np.asarray(x, dtype=float)))


def _joint_text(jm: Any) -> str:
    """A joint's type; a ``<mimic>`` follower's with its multiplier and offset (its leader is the
    joint whose coordinate it shares: the limits item of the signature)."""
    name = jm.shortname()
    if name != "JointModelMimic":
        return name
    e = jm.extract()
    return f"{name}({_num_text([e.scaling, e.offset])}, q{jm.idx_q + 1})"


def model_signature(robot: Any) -> dict[str, str]:
    """What makes a robot model (``robot``: a :class:`pipeline.model.robot.Robot`), item by item:
    ``joints`` (names and types; a ``<mimic>`` follower with its coupling), per joint its
    ``limits`` (lower, upper [rad or m], speed, effort)
    and ``placement``, per link its ``inertia`` (mass [kg], centre of mass [m], inertia [kg·m²]),
    the operational ``frame`` and the ``task rows``. Two runs' signatures are compared item by item
    (:func:`model_differences`)."""
    m = robot.model
    names = list(m.names)[1:]
    sig = {"joints": " ".join(f"{n}:{_joint_text(m.joints[i + 1])}" for i, n in enumerate(names))}
    for i, n in enumerate(names, start=1):
        idx = m.joints[i].idx_q
        lim = [m.lowerPositionLimit[idx], m.upperPositionLimit[idx], m.velocityLimit[idx], m.effortLimit[idx]]
        sig[f"joint {n} limits"] = _num_text(lim)
        sig[f"joint {n} placement"] = _num_text(m.jointPlacements[i].homogeneous)
        y = m.inertias[i]
        sig[f"link of {n} inertia"] = _num_text([y.mass, *y.lever, *y.inertia.ravel()])
    sig["frame"] = str(robot.frame_name)
    sig["task rows"] = " ".join(map(str, robot.task_rows))
    return sig


def model_differences(a: dict[str, str], b: dict[str, str]) -> list[str]:
    """The items of two :func:`model_signature` that differ, each as ``item (A vs B)``."""
    keys = list(dict.fromkeys([*a, *b]))
    return [f"{k} ({a.get(k, '-')} vs {b.get(k, '-')})" for k in keys if a.get(k) != b.get(k)]


def _signature(man: Manifest, where: Location) -> dict[str, str]:
    """The model signature of a run's robot, from its config as the manifest names it."""
    from pipeline.errors import DcmapError
    from pipeline.model.config import load_config

    try:
        return model_signature(load_config(*man.robot_config()).robot)
    except DcmapError as exc:
        raise OutputError(
            f"cannot load the run's robot to compare its model ({' '.join(str(exc).split())[:200]})", str(where)
        ) from None


def quantities(names: list[str]) -> dict[str, tuple[str, str]]:
    """The compared quantities among the capability columns ``names``: column -> (unit, plain
    symbol), both from the column spec: the headline quantities
    (:data:`pipeline.datasets.schema.HEADLINE`), then each point's scale and each m_max."""
    extra = [c for c in names if (c.startswith("point_") and c.endswith("_scale")) or c.startswith("payload_max_")]
    return {c: (unit_of(c), symbol_of(c)) for c in [*(c for c in HEADLINE if c in names), *extra]}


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
    joined_on: str = "config_id"
    models_differ: list[str] = field(default_factory=list)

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


def resolve_sides(
    out: str, out2: str | None = None, sets: tuple[str, str] | None = None, allow_different_models: bool = False
) -> tuple[Side, Side, list[str]]:
    """The two sides and how their models differ: with one run, sets A and B of it (default: its
    first two); with two runs, set A of the first and B of the second (default: the first set of
    each), after checking they map the same robot model on the same grid (module docstring);
    ``allow_different_models``: another model is compared (joined on q), its differences returned."""
    from pipeline.datasets.query import resolve_out

    loc = resolve_out(out)
    man = read_run(loc)
    a_name, b_name = sets if sets else (None, None)
    if out2 is None:
        a = _pick(man, a_name, 0, "--sets")
        b = _pick(man, b_name, 1, "--sets")
        if a == b:
            raise InputError(f"compare two different actuator sets, got {a!r} twice", "--sets")
        return Side(loc, man, a, a), Side(loc, man, b, b), []
    loc2 = resolve_out(out2)
    man2 = read_run(loc2)
    a, b = _pick(man, a_name, 0, "--sets"), _pick(man2, b_name, 0, "--sets")
    models = model_differences(_signature(man, loc), _signature(man2, loc2))
    if man.robot != man2.robot:
        models.insert(0, f"robot name ({man.robot} vs {man2.robot})")
    if models and not allow_different_models:
        more = f" (and {len(models) - 1} more)" if len(models) > 1 else ""
        raise OutputError(
            f"another robot model: {models[0]}{more}; compare like with like, or pass --allow-different-models "
            "(joins the rows on q, not config_id)",
            str(loc2),
        )
    p1, p2 = man.fingerprint_parts or {}, man2.fingerprint_parts or {}
    differ = [k for k in GRID_PARTS if p1.get(k) != p2.get(k)]
    if differ and not allow_different_models:
        raise OutputError(f"another grid ({', '.join(differ)} differ): runs are compared on the same grid", str(loc2))
    return Side(loc, man, a, f"{loc.name}.{a}"), Side(loc2, man2, b, f"{loc2.name}.{b}"), models


def _read_side(side: Side, cols: list[str]) -> pl.DataFrame:
    import polars as pl

    parts: list[Location] = sorted((side.out / "capability").glob("part-*.parquet"))
    return collect_columns(parts, ["actuator_set", *cols], pl.col("actuator_set") == side.set).drop("actuator_set")


def _q_columns(names: list[str]) -> list[str]:
    """The joint-angle columns ``q1..qn`` among ``names``, in joint order."""
    import re

    return sorted((c for c in names if re.fullmatch(r"q\d+", c)), key=lambda c: int(c[1:]))


def _join(fa: pl.DataFrame, fb: pl.DataFrame, qa: list[str], on_q: bool, where: Location) -> pl.DataFrame:
    """Join the two sides' rows: on ``config_id`` after checking that each id has the same q on
    both sides (``|Δq|`` <= :data:`Q_TOL`; refused, naming the first id and joint, otherwise), or
    (``on_q``) on q rounded to :data:`Q_DECIMALS` decimals (the id of side A kept)."""
    import polars as pl

    if on_q:
        keys = [f"_k{c}" for c in qa]
        ka = fa.with_columns(pl.col(c).round(Q_DECIMALS).alias(k) for c, k in zip(qa, keys))
        kb = fb.drop("config_id").with_columns(pl.col(f"{c}_q").round(Q_DECIMALS).alias(k) for c, k in zip(qa, keys))
        kb = kb.drop(f"{c}_q" for c in qa)
        return ka.join(kb, on=keys, how="inner").drop(keys).unique("config_id", keep="first").sort("config_id")
    j = fa.join(fb, on="config_id", how="inner").sort("config_id")
    for c in qa:
        bad = j.filter((pl.col(c) - pl.col(f"{c}_q")).abs() > Q_TOL)
        if bad.height:
            r = bad.row(0, named=True)
            raise OutputError(
                f"the grids put another q under one config_id: config {r['config_id']}, {c} = {r[c]:.9g} vs "
                f"{r[f'{c}_q']:.9g} (other joint limits or grid); compare like with like, or pass "
                "--allow-different-models (joins the rows on q)",
                str(where),
            )
    return j.drop(f"{c}_q" for c in qa)


def compare_frame(
    a: Side, b: Side, on_q: bool = False, collisions: bool = False
) -> tuple[pl.DataFrame, list[Column], dict[str, tuple[str, str]], list[str]]:
    """The per-configuration comparison frame of two sides (joined on ``config_id``, checking q;
    ``on_q``: on q, :func:`_join`), its columns (with units), the compared quantities and the
    limiting columns. ``collisions``: the frame also holds :data:`COLLIDING_EITHER` (proven
    collision on either side; null where neither side checked), when both maps have the
    ``colliding`` column (:func:`without_colliding` drops it)."""
    import polars as pl

    from pipeline.datasets.storage import read_schema

    first_a: list[Location] = sorted((a.out / "capability").glob("part-*.parquet"))
    first_b: list[Location] = sorted((b.out / "capability").glob("part-*.parquet"))
    names_a, names_b = read_schema(first_a[0]).names, read_schema(first_b[0]).names
    common = [c for c in names_a if c in names_b]
    qs, lims = quantities(common), limiting(common)
    pos = [c for c in ("op_x", "op_y", "op_z") if c in common]
    qa = _q_columns(common) if a.out != b.out else []  # two sets of one run: one grid
    coll = ["colliding"] if collisions and "colliding" in common else []
    fa = _read_side(a, ["config_id", *qa, *pos, *qs, *lims, *coll])
    fb = _read_side(b, ["config_id", *qa, *qs, *lims, *coll]).rename({c: f"{c}_b" for c in [*qs, *lims, *coll]})
    fb = fb.rename({c: f"{c}_q" for c in qa})
    fa = fa.rename({c: f"{c}_a" for c in [*qs, *lims, *coll]})
    j = _join(fa, fb, qa, on_q, b.out)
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
    exprs += [_either_colliding()] if coll else []
    frame = j.select("config_id", *pos, *exprs).select([c.name for c in cols] + ([COLLIDING_EITHER] if coll else []))
    return frame, cols, qs, lims


#: The comparison frame's transient column: proven collision on side A or B (see :func:`compare_frame`).
COLLIDING_EITHER = "_colliding"


def _either_colliding() -> pl.Expr:
    """``colliding_a`` or ``colliding_b`` (a null side counts as not proven), null when both are null."""
    import polars as pl

    a, b = pl.col("colliding_a"), pl.col("colliding_b")
    both_null = a.is_null() & b.is_null()
    return pl.when(both_null).then(None).otherwise(a.fill_null(False) | b.fill_null(False)).alias(COLLIDING_EITHER)


def without_colliding(frame: pl.DataFrame) -> tuple[pl.DataFrame, int | None]:
    """The comparison frame without its rows in proven collision on either side, and their count
    (None: no side checked collisions, or ``--include-colliding``: no :data:`COLLIDING_EITHER`)."""

    if COLLIDING_EITHER not in frame.columns:
        return frame, None
    c = frame[COLLIDING_EITHER]
    if c.null_count() == frame.height:
        return frame.drop(COLLIDING_EITHER), None
    hit = c.fill_null(False)
    return frame.filter(~hit).drop(COLLIDING_EITHER), int(hit.sum())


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
        "joined_on": cmp.joined_on,
        "models_differ": cmp.models_differ,
        "tolerance": cmp.tolerance,
        "quantiles": list(QUANTILES),
        "quantities": {
            q: quantity_summary(f, q, u, cmp.tolerance) | {"symbol": sym, "headline": q in HEADLINE}
            for q, (u, sym) in cmp.quantities.items()
        },
        "limiting": {q: limiting_summary(f, q) for q in cmp.limiting},
    }


@storage_errors
def compare_runs(out: str, out2: str | None = None, opts: CompareOptions = CompareOptions()) -> Comparison:
    """Compare two sides (:func:`resolve_sides`) in memory, as ``opts`` says
    (:class:`CompareOptions`): the frame, its columns, the summary. Configurations in proven
    collision on either side are left out (their count in the summary's ``colliding_excluded``;
    :func:`without_colliding`) unless ``opts.include_colliding``."""
    tolerance = TOLERANCE if opts.tolerance is None else opts.tolerance
    if not (0 <= tolerance < 1):
        raise InputError(f"expected a relative tolerance in [0, 1), got {tolerance!r}", "--tolerance")
    sets = (str(opts.sets[0]), str(opts.sets[1])) if opts.sets else None
    a, b, models = resolve_sides(out, out2, sets, opts.allow_different_models)
    on_q = opts.allow_different_models and out2 is not None
    frame, cols, qs, lims = compare_frame(a, b, on_q, collisions=not opts.include_colliding)
    frame, n_hit = without_colliding(frame)
    joined = "q" if on_q else "config_id"
    if not frame.height:
        raise OutputError(f"no configuration in common (joined on {joined})", str(b.out))
    cmp = Comparison(a, b, tolerance, frame, cols, qs, lims)
    cmp.joined_on, cmp.models_differ = joined, models
    cmp.summary = summarize(cmp)
    if n_hit is not None:  # collisions checked: say how many were left out
        cmp.summary["colliding_excluded"] = n_hit
    elif opts.include_colliding:
        cmp.summary["colliding_excluded"] = None
    return cmp


def compare_settings(cmp: Comparison) -> dict:
    """The settings a ``compare/`` output is built with (their hash is its settings hash)."""
    other = None if cmp.a.out == cmp.b.out else cmp.b.manifest.fingerprint
    settings = {"a": cmp.a.set, "b": cmp.b.set, "tolerance": cmp.tolerance, "other_fingerprint": other}
    if cmp.summary.get("colliding_excluded", 0) is None:
        settings["include_colliding"] = True  # another result: the derived output says so
    return settings | ({"joined_on": "q"} if cmp.joined_on == "q" else {})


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

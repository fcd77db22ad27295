"""The stats job: statistical hypersurfaces of a finished map, a Dask tree reduction over its parts.

The maths (sections, rays, mergeable statistics) is :mod:`pipeline.surfaces`; this module reads
the capability parts, runs one task per part and writes ``stats/part-<set>.parquet``. With
payload columns in the map (a ``[payload_capacity]`` table) it also writes the payload summary
``stats/payload-<set>.parquet`` (:func:`payload_summary`): one row per payload column, a Polars
lazy aggregation over the parts (bounded memory). The stats readers glob ``part-*.parquet`` and
do not see it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline import faults
from pipeline.datasets import derived
from pipeline.datasets.derived import stats_hash
from pipeline.datasets.manifest import Manifest
from pipeline.datasets.runs import read_run
from pipeline.datasets.schema import F64, I32, I64, STR, Column, arrow_schema, dataset_metadata, payload_stats_columns
from pipeline.datasets.storage import (
    Location,
    clean_dead_temps,
    open_input,
    out_location,
    reads_output,
    storage_error,
    storage_errors,
    write_atomic,
)
from pipeline.dce.capability import evaluate
from pipeline.errors import ConfigError
from pipeline.jobs import progress
from pipeline.model.config import load_config
from pipeline.model.robot import read_toml
from pipeline.surfaces.moments import finalize, merge, merge_dicts, partial_from, quantile_name
from pipeline.surfaces.rays import RayTerms, lattice_level, ray_distances, ray_points
from pipeline.surfaces.settings import (
    ACC_VEL,
    AXIS_SYMBOLS,
    AXIS_UNITS,
    HIST_BINS,
    HIST_HI,
    HIST_LO,
    STATS,
    StatsConfig,
    parse_stats_table,
)

if TYPE_CHECKING:
    import polars as pl
    from dask.delayed import Delayed

# ---------------------------------------------------------------------------------------------
# Per-part task and the Dask reduction


#: Capability columns holding the terms of the rays (full-column maps, pipeline.datasets.tables).
TERM_COLUMNS = ("dce_A", "dce_F", "dce_T", "speed_torque_v", "speed_torque_w", "dce_C_v", "dce_C_w")
#: Configurations evaluated (or read) and reduced at once in a stats task: bounds its memory.
STATS_BLOCK = 4096


def _list_matrix(col: pa.ChunkedArray, N: int, last: int | None = None) -> np.ndarray | None:
    """A fixed-length list column as (N, k) (or (N, k/last, last)); None if it holds nulls."""
    arr = col.combine_chunks()
    if arr.null_count:
        return None
    flat = arr.flatten().to_numpy()
    return flat.reshape(N, -1) if last is None else flat.reshape(N, -1, last)


def stored_terms(tab: pa.Table, angular: bool, needs_velocity: bool) -> RayTerms | None:
    """The ray terms the map stored (full columns: dce_A, dce_F, dce_T, speed_torque_*, dce_C_*),
    or None when ``tab`` lacks them (a summary map) or, for a section with a speed, the map ran
    without velocity terms (null dce_C_*)."""
    if not all(c in tab.column_names for c in TERM_COLUMNS):
        return None
    N = tab.num_rows
    A, F = _list_matrix(tab["dce_A"], N, 2), _list_matrix(tab["dce_F"], N, 2)
    T, S_v, S_w = (_list_matrix(tab[c], N) for c in ("dce_T", "speed_torque_v", "speed_torque_w"))
    C_v, C_w = (_list_matrix(tab[c], N) for c in ("dce_C_v", "dce_C_w"))
    if A is None or F is None or T is None or S_v is None or S_w is None:
        return None
    if needs_velocity and (C_v is None or C_w is None):
        return None
    return RayTerms(A, F, T, S_v, S_w, C_v, C_w, angular)


def part_partial(
    robot_name: str, config: str | None, part: str, scfg: StatsConfig, include_colliding: bool = False
) -> dict:
    """One Dask task: the partial statistics of one capability part, per actuator set.

    The ray terms are read from the part when the map stored them (full columns, velocity terms
    when the section has a speed: the very numbers of the map), else the DCE are evaluated
    again from the joint angles; :data:`STATS_BLOCK` configurations at a time. A section with a
    speed on an arm with m < n is always evaluated again: its rays are capped at the joints'
    speed limits, which need J⁺ (not stored)."""

    rc = load_config(robot_name, config)
    rob = rc.robot
    qcols = [f"q{i}" for i in range(1, rob.n + 1)]
    cols = ["config_id", "actuator_set", "singular", *qcols]
    if scfg.weights != "uniform" and scfg.weights not in cols:
        cols.append(scfg.weights)
    _, P, _ = ray_points(scfg)
    needs_vel = bool(np.any(P[:, 4:] > 0))
    angular = rob.n_task > rob.n_linear
    with open_input(out_location(part)) as src:
        pf = pq.ParquetFile(src)
        names = pf.schema_arrow.names
        stored = all(c in names for c in TERM_COLUMNS)
        checked = "colliding" in names and not include_colliding
        tab = pf.read(columns=cols + (list(TERM_COLUMNS) if stored else []) + (["colliding"] if checked else []))
    exclude_singular = bool(set(scfg.section) & ACC_VEL)
    out = {}
    sets = tab.column("actuator_set").to_numpy(zero_copy_only=False)
    for name in dict.fromkeys(sets.tolist()):
        rows = np.nonzero(sets == name)[0]
        sub = tab.take(pa.array(rows)) if len(rows) < tab.num_rows else tab
        ids = sub.column("config_id").to_numpy().astype(np.int64)
        sing = sub.column("singular").to_numpy(zero_copy_only=False).astype(bool)
        if scfg.weights == "uniform":
            w = np.ones(len(ids))
        else:
            col = sub.column(scfg.weights)
            if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)) or col.null_count:
                raise ConfigError(
                    f"weight column {scfg.weights!r} must be numeric without nulls", str(rc.path), "stats.weights"
                )
            w = col.to_numpy().astype(float)
            if not np.all(np.isfinite(w) & (w >= 0)):
                raise ConfigError(
                    f"weight column {scfg.weights!r} must be finite and >= 0", str(rc.path), "stats.weights"
                )
        keep = ~sing if exclude_singular else np.ones(len(ids), dtype=bool)
        excluded = int((~keep).sum())
        colliding = proven_colliding(sub) if checked else np.zeros(len(ids), dtype=bool)
        n_colliding = int((colliding & keep).sum())
        keep &= ~colliding
        sub, ids, w = sub.filter(pa.array(keep)) if excluded + n_colliding else sub, ids[keep], w[keep]
        acc = None
        for a in range(0, max(1, len(ids)), STATS_BLOCK):
            blk = sub.slice(a, STATS_BLOCK)
            # the stored terms hold no rotor speeds: a redundant arm's speed limits need J⁺ again
            terms = (
                stored_terms(blk, angular, needs_vel)
                if stored and blk.num_rows and not (needs_vel and rob.redundant)
                else None
            )
            if terms is None and blk.num_rows:
                q = np.column_stack([blk.column(c).to_numpy() for c in qcols]).astype(float)
                terms = RayTerms.of(evaluate(rob, q, rc.actuator_set(str(name)), velocity=needs_vel))
            dist = ray_distances(terms, P) if terms is not None else np.zeros((0, len(P)))  # None: no rows
            part_ = partial_from(dist, w[a : a + STATS_BLOCK], ids[a : a + STATS_BLOCK], 0)
            acc = part_ if acc is None else merge(acc, part_)
        assert acc is not None  # the loop runs at least once
        acc.excluded, acc.colliding = excluded, n_colliding
        out[str(name)] = acc
    return out


def proven_colliding(tab: pa.Table) -> np.ndarray:
    """(N,) bool: the rows of a capability table in proven collision (column ``colliding`` true;
    null, not checked, is not a collision; no column: False everywhere). Consumers exclude these
    by default (``--include-colliding`` keeps them)."""
    if "colliding" not in tab.column_names:
        return np.zeros(tab.num_rows, dtype=bool)
    return tab.column("colliding").fill_null(False).to_numpy(zero_copy_only=False).astype(bool)


def tree_reduce(items: list[Delayed], combine: Callable[[dict, dict], dict]) -> Delayed:
    """Binary tree of ``combine`` over Dask delayed items (depth log2 of the count)."""
    import dask

    comb = dask.delayed(combine, pure=True)
    level = list(items)
    while len(level) > 1:
        nxt = [comb(level[i], level[i + 1]) for i in range(0, len(level) - 1, 2)]
        if len(level) % 2:
            nxt.append(level[-1])
        level = nxt
    return level[0]


@dataclass
class StatsSummary:
    path: Location
    rows: int
    sets: list[str]
    rays: int
    parts: int
    excluded: dict
    seconds: float
    #: per actuator set, configurations in proven collision excluded (None: collisions not checked)
    colliding: dict | None = None


def load_stats_config(man: Manifest, config: str | None = None) -> tuple[StatsConfig, str]:
    """The [stats] table of ``config`` (default: the run's own config file) -> (StatsConfig, path)."""
    robot, run_config = man.robot_config()
    path = Path(config) if config else Path(run_config)
    if not path.is_file():
        raise ConfigError("config file not found", str(path))
    angular = load_config(robot, run_config).robot.n_angular > 0
    return parse_stats_table(read_toml(path).get("stats"), str(path), angular), str(path)


def stats_columns(scfg: StatsConfig) -> list[Column]:
    """Columns of ``stats/``: one row per actuator set × ray."""
    cols = [Column("actuator_set", STR, "-", "actuator set name"), Column("ray", I32, "-", "ray index (0-based)")]
    for a in scfg.section:
        cols.append(
            Column(
                f"dir_{a}",
                F64,
                "-",
                f"ray direction, {AXIS_SYMBOLS[a]} component of the unit vector in reference-scaled coordinates "
                f"({a}/ref_{a})",
            )
        )
    for a in scfg.section:
        cols.append(
            Column(
                f"ref_{a}",
                F64,
                AXIS_UNITS[a],
                f"reference magnitude of {AXIS_SYMBOLS[a]}: the section axis is {a}/ref_{a}",
            )
        )
    cols += [
        Column("n_configs", I64, "-", "configurations included (weight > 0, singular excluded)"),
        Column(
            "n_excluded", I64, "-", "singular configurations excluded (section has an acceleration or velocity axis)"
        ),
        Column("n_unbounded", I64, "-", "configurations where no DCE row binds along the ray (distance +inf)"),
        Column("weight_sum", F64, "-", "sum of the weights w_j of the finite distances (seed 001 eq. 18)"),
    ]
    d = (
        "distance along the ray = performance-point scale of its direction (surface point: distance * dir_i * ref_i "
        "in SI)"
    )
    meaning = {
        "min": "minimum surface: min over configurations of the " + d,
        "max": "maximum surface: max over configurations",
        "mean": "average surface: weighted mean sum w_j s_j / sum w_j (seed 001 eq. 18)",
        "std": "weighted population standard deviation sqrt(sum w_j (s_j - mean)^2 / sum w_j)",
        "mean_minus_std": "lower deviation surface: mean - std",
        "mean_plus_std": "upper deviation surface: mean + std",
    }
    for s in STATS:
        cols.append(Column(f"dist_{s}", F64, "-", meaning[s]))
    for q in scfg.quantiles:
        cols.append(
            Column(
                f"dist_{quantile_name(q)}",
                F64,
                "-",
                f"weighted {q:g} quantile of the distance (per-ray log-histogram, rel. error <= 0.9 %)",
            )
        )
    cols += [
        Column("argmin_config_id", I64, "-", "config_id attaining dist_min"),
        Column("argmax_config_id", I64, "-", "config_id attaining dist_max"),
    ]
    return cols


PAYLOAD_PREFIXES = ("payload_max_", "payload_min_")


def payload_summary(parts: list[str], names: list[str]) -> pl.DataFrame | None:
    """Per actuator set × payload column (``payload_max_*``, ``payload_min_*`` of ``names``, in
    schema order): n_configs, n_null and min / mean / max of the non-null values, as a Polars
    DataFrame sorted by set and column order; None without payload columns."""
    import polars as pl

    cols = [n for n in names if n.startswith(PAYLOAD_PREFIXES)]
    if not cols or not parts:
        return None
    aggs = [pl.len().cast(pl.Int64).alias("n_configs")]
    for c in cols:
        x = pl.col(c).cast(pl.Float64)
        aggs += [
            x.null_count().cast(pl.Int64).alias(f"{c}|n_null"),
            x.min().alias(f"{c}|min"),
            x.mean().alias(f"{c}|mean"),
            x.max().alias(f"{c}|max"),
        ]
    wide = pl.scan_parquet(parts).select("actuator_set", *cols).group_by("actuator_set").agg(aggs).collect()
    frames = [
        wide.select(
            "actuator_set",
            pl.lit(c).alias("column"),
            pl.lit(i).alias("_order"),
            "n_configs",
            *[pl.col(f"{c}|{k}").alias(k) for k in ("n_null", "min", "mean", "max")],
        )
        for i, c in enumerate(cols)
    ]
    return pl.concat(frames).sort("actuator_set", "_order").drop("_order")


@storage_errors
@reads_output
@derived.writes_output("stats")
def run_stats(
    out: str | Location,
    config: str | None = None,
    scheduler: str = "threads",
    workers: int | None = None,
    allow_partial: bool = False,
    include_colliding: bool = False,
) -> StatsSummary:
    """Compute ``out/stats/part-<set>.parquet`` from the capability parts of a map run in ``out``
    (an incomplete map only with ``allow_partial``). The parts record the map's fingerprint and
    the hash of the ``[stats]`` settings (:mod:`pipeline.datasets.derived`)."""
    import time

    import dask

    t0 = time.perf_counter()
    loc = out_location(out)
    man = read_run(loc, allow_partial)
    scfg, cfg_path = load_stats_config(man, config)
    if scheduler not in ("threads", "processes", "sync"):
        raise ConfigError(f"expected threads, processes or sync, got {scheduler!r}", "--scheduler")
    parts = sorted(str(p) for p in (loc / "capability").glob("part-*.parquet"))
    inputs = derived.input_records(loc, man, [Path(p).name for p in parts])  # the exact parts read
    if scfg.weights != "uniform":
        with open_input(out_location(parts[0])) as src:
            names = pq.read_schema(src).names
        if scfg.weights not in names:
            raise ConfigError(
                f"weight column {scfg.weights!r} is not in the capability table", cfg_path, "stats.weights"
            )
    robot, run_config = man.robot_config()
    tasks = [dask.delayed(part_partial, pure=True)(robot, run_config, p, scfg, include_colliding) for p in parts]
    kw: dict[str, object] = {"scheduler": scheduler}
    if workers and scheduler != "sync":
        kw["num_workers"] = workers
    with progress.bar(len(tasks), "parts", "stats") as pbar:
        total = _compute(tree_reduce(tasks, merge_dicts), kw, pbar)
    dirs, _, _ = ray_points(scfg)
    R = len(dirs)
    cols = stats_columns(scfg)
    meta = dataset_metadata(
        robot,
        "stats",
        man.fingerprint,
        **{
            "stats": scfg.to_json(),
            "settings_hash": stats_hash(scfg),
            "stats.lattice_level": str(lattice_level(scfg.rays) if len(scfg.section) == 3 else 0),
            "stats.quantile_method": f"per-ray log-histogram, {HIST_BINS} bins on [1e{HIST_LO:+.0f}, 1e{HIST_HI:+.0f}]",
        },
    )
    schema = arrow_schema(cols, meta)
    with open_input(out_location(parts[0])) as src:
        cap_names = pq.read_schema(src).names
    payload = payload_summary(parts, cap_names)
    folder = loc / "stats"
    prov = _provenance(man, scfg, inputs, include_colliding)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        derived.drop_output_manifest(folder)  # from here until the manifest is written last: no stats
        clean_dead_temps(folder)
        for old in [*folder.glob("part-*.parquet"), *folder.glob("payload-*.parquet")]:
            old.unlink()
        written = _write_payload_parts(folder, total, payload, meta)
        written += _write_stats_parts(folder, total, scfg, schema)
        derived.write_output_manifest(loc, folder, prov, written)
    except OSError as exc:
        raise storage_error(exc, folder) from None
    return StatsSummary(
        folder,
        R * len(total),
        sorted(total),
        R,
        len(parts),
        {k: v.excluded for k, v in total.items()},
        time.perf_counter() - t0,
        {k: v.colliding for k, v in total.items()} if _checked(man) and not include_colliding else None,
    )


def _checked(man: Manifest) -> bool:
    """Whether the map checked collisions (its manifest has not the note
    :data:`~pipeline.model.collision_geometry.NOT_CHECKED`)."""
    from pipeline.model.collision_geometry import NOT_CHECKED

    return NOT_CHECKED not in (man.notes or [])


def _provenance(man: Manifest, scfg: StatsConfig, inputs: dict[str, str], include_colliding: bool) -> dict:
    """The stats output's provenance: the map's fingerprint, the settings (``include_colliding``
    when set: another result), the exact inputs read (:func:`pipeline.datasets.derived.input_records`)."""
    settings = json.loads(scfg.to_json())
    if include_colliding:
        settings["include_colliding"] = True
    return derived.provenance(man.fingerprint, settings, "stats", inputs)


def _write_payload_parts(folder: Location, total: dict, payload: pl.DataFrame | None, meta: dict) -> list[Location]:
    """Write ``stats/payload-<set>.parquet`` of every actuator set (none without payload columns)."""
    if payload is None:
        return []
    pschema = arrow_schema(payload_stats_columns(), {**meta, "dcmap.dataset": "stats_payload"})
    written: list[Location] = []
    for name in sorted(total):
        sub = payload.filter(payload["actuator_set"] == name)
        written.append(folder / f"payload-{name}.parquet")
        table = pa.Table.from_pydict({f.name: sub[f.name].to_list() for f in pschema}, schema=pschema)
        write_atomic(table, written[-1])
    return written


def _write_stats_parts(folder: Location, total: dict, scfg: StatsConfig, schema: pa.Schema) -> list[Location]:
    """Write ``stats/part-<set>.parquet`` of every actuator set of ``total`` (finalised partials)."""
    dirs, _, _ = ray_points(scfg)
    R = len(dirs)
    written: list[Location] = []
    for i, (name, p) in enumerate(sorted(total.items())):
        if i:
            faults.at("stats.between-sets")
        st = finalize(p, scfg.quantiles)
        data = {"actuator_set": [name] * R, "ray": np.arange(R, dtype=np.int32)}
        for c, a in enumerate(scfg.section):
            data[f"dir_{a}"] = dirs[:, c]
        for a in scfg.section:
            data[f"ref_{a}"] = np.full(R, scfg.reference[a])
        data.update(
            n_configs=np.full(R, p.n, dtype=np.int64),
            n_excluded=np.full(R, p.excluded, dtype=np.int64),
            n_unbounded=p.n_inf.astype(np.int64),
            weight_sum=p.W,
        )
        for k, v in st.items():
            data[f"dist_{k}"] = v
        data.update(argmin_config_id=p.argmin, argmax_config_id=p.argmax)
        written.append(folder / f"part-{name}.parquet")
        write_atomic(pa.table(data, schema=schema), written[-1])
    return written


def _compute(graph: Delayed, kw: dict, pbar: progress.Bar) -> dict:
    """``dask.compute(graph)``, advancing ``pbar`` by one per finished per-part task."""
    import dask
    from dask.callbacks import Callback

    def done(key: str | tuple, result: object, dsk: dict, state: dict, worker_id: object) -> None:
        name = key[0] if isinstance(key, tuple) else key
        if str(name).startswith("part_partial"):
            pbar.update(1)
            faults.at("stats.part_done")

    with Callback(posttask=done):
        return dask.compute(graph, **kw)[0]


def stats_markdown(scfg: StatsConfig | None = None) -> str:
    """The stats dataset's columns as a Markdown table (for the docs' dataset reference)."""
    lines = ["| column | type | unit | meaning |", "|---|---|---|---|"]
    for c in stats_columns(scfg or StatsConfig()):
        lines.append(f"| `{c.name}` | {c.type} | {c.unit} | {c.description.replace('|', chr(92) + '|')} |")
    return "\n".join(lines)

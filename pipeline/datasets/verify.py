"""Validation on read of a finished output directory (``python -m pipeline verify ROBOT``).

Checks, from ``manifest.json`` and the config it names:

- the manifest is readable and its status is ``complete``; the config still has the manifest's
  fingerprint (config, URDF, catalogue and code version unchanged);
- every expected part (one per actuator set × chunk, :func:`pipeline.datasets.plan.plan`) exists in
  ``capability/`` and ``dcc/``, is readable Parquet and carries the run's fingerprint; no
  unexpected part files;
- each part's schema equals the documented one (:func:`pipeline.datasets.schema.capability_columns` /
  :func:`~pipeline.datasets.schema.dcc_columns`): names, Arrow types and the ``unit`` field metadata;
- capability row counts per part and in total match the plan and the manifest's ``rows``; no
  duplicate ``(config_id, actuator_set)`` key; config ids of a part are its chunk's ids;
- each part's bytes are those written (the CRC-32 or, on an object store, the MD5/ETag recorded
  in the manifest's ``checksums``: a part damaged behind an intact footer is found);
- no NaN in a float column of ``capability`` (not-applicable values are null, never NaN);
- dcc rows refer to config ids of their own chunk;
- every derived output (``stats/``, ``figures/``, ``*.rrd``, ``selection/``) carries the map's
  fingerprint, and ``stats/`` the hash of the config's ``[stats]`` settings
  (:mod:`pipeline.datasets.derived`).

:func:`verify` returns the list of problems (empty: the directory is good).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pipeline.datasets.manifest import Manifest
from pipeline.datasets.schema import Column, schema_problems
from pipeline.datasets.storage import (
    DATASETS,
    TEMP_GLOB,
    Location,
    checksum_problem,
    default_out,
    load_part,
    out_location,
    part_name,
    part_sizes,
    storage_errors,
)
from pipeline.errors import DcmapError, OutputError

if TYPE_CHECKING:
    from concurrent.futures import Future

    from pipeline.datasets.plan import Task
    from pipeline.model.config import RunConfig
    from pipeline.model.robot import Robot

MAX_LISTED = 20  # problems of one kind listed before "... and N more"
#: (problem, table) of one part (:func:`pipeline.datasets.storage.load_part`)
Loaded = tuple[str | None, pa.Table | None]


def capability_value_columns(robot: Robot) -> list[str]:
    """The capability values every row that is neither singular nor gravity-infeasible has, finite:
    ``acc_lin_max`` (with linear task rows), ``acc_ang_max`` (with angular rows), ``alpha_pct``
    (square task: m = n)."""
    cols = ["acc_lin_max"] if robot.n_linear else []
    if robot.n_angular:
        cols.append("acc_ang_max")
    if robot.n_task == robot.n:
        cols.append("alpha_pct")
    return cols


def unflagged_nonfinite(tab: pa.Table, columns: list[str]) -> dict[str, int]:
    """``{column: rows}``: rows not flagged (``singular`` false, ``gravity_feasible`` true) whose
    value in ``column`` is null, NaN or infinite, a defect: a non-finite value needs a flag."""
    if "singular" not in tab.column_names or "gravity_feasible" not in tab.column_names:
        return {}
    plain = pc.and_(pc.invert(tab.column("singular")), tab.column("gravity_feasible"))
    found = {}
    for c in columns:
        if c in tab.column_names:
            ok = pc.fill_null(pc.is_finite(tab.column(c)), False)
            n = int(pc.sum(pc.and_(plain, pc.invert(ok))).as_py() or 0)
            if n:
                found[c] = n
    return found


def _derived_problems(out: Location, man: Manifest, cfg: RunConfig) -> list[str]:
    """Stale or unstamped derived outputs (stats, figures, recordings, selection reports)."""
    from pipeline.datasets.derived import problems, stats_hash

    try:
        want = stats_hash(cfg.stats)
    except DcmapError:
        want = None
    return problems(out, man, want)


class Findings:
    """Problems grouped by kind (listed kind by kind, at most :data:`MAX_LISTED` each; thread-safe
    enough for the loader threads: ``list.append`` is atomic)."""

    def __init__(self) -> None:
        self.kinds: dict[str, list[str]] = {}

    def add(self, kind: str, msg: str) -> None:
        self.kinds.setdefault(kind, []).append(msg)

    def has(self, kind: str) -> bool:
        return bool(self.kinds.get(kind))

    def lines(self) -> list[str]:
        out: list[str] = []
        for msgs in self.kinds.values():
            out += msgs[:MAX_LISTED]
            if len(msgs) > MAX_LISTED:
                out.append(f"... and {len(msgs) - MAX_LISTED} more like the above")
        return out


@storage_errors
def verify(robot: str, out: str | Location | None = None) -> tuple[list[str], dict]:
    """Problems of the output directory of ``robot`` (``outputs/<robot>`` or ``out``), and a
    summary dict (rows, parts) for the ok line. Raises :class:`OutputError` when ``out`` is not a
    directory at all (bad input, exit 2)."""
    from pipeline.model.config import load_config

    loc: Location = out_location(out) if out else default_out(robot)
    if not loc.is_dir():
        raise OutputError("no such output directory; run `python -m pipeline map ROBOT` first", str(loc), "--out")
    try:
        man = Manifest.load(loc)
    except OutputError as exc:
        return [str(exc)], {}
    if man is None:
        return [f"{loc}: no manifest.json (not a map output, or the run never started)"], {}
    problems = _state_problems(loc, man)
    try:
        cfg = load_config(man.robot or robot, man.config or None)
    except DcmapError as exc:
        return problems + [f"cannot load the run's config: {' '.join(str(exc).split())}"], {}
    fp_check = man.fingerprint if cfg.fingerprint() == man.fingerprint else None
    if fp_check is None:  # then not every part is flagged for the same reason
        problems.append(
            f"{cfg.path}: config, URDF (or MJCF), catalogue or code version changed since the map (fingerprint differs)"
        )
    if man.is_task_map:  # a task-space map (pipeline.datasets.taskspace)
        from pipeline.datasets.taskspace import verify_taskspace

        found, rows = verify_taskspace(loc, man, cfg, fp_check)
        problems += found + _derived_problems(loc, man, cfg)
        return problems, {"rows": rows, "parts": man.parts, "out": str(loc), "robot": cfg.robot.name}
    return _verify_joint(loc, man, cfg, fp_check, problems)


def _state_problems(loc: Location, man: Manifest) -> list[str]:
    """The run is not ``complete``, or its lock is still there."""
    problems = []
    if not man.complete:
        problems.append(
            f"{loc}/manifest.json: status is {man.status!r}, not 'complete' (interrupted run: re-run map to resume)"
        )
    if (loc / ".lock").exists():
        problems.append(f"{loc}/.lock: present (a map run is going on, or was killed: re-run map to finish)")
    return problems


def _verify_joint(
    loc: Location, man: Manifest, cfg: RunConfig, fp_check: str | None, problems: list[str]
) -> tuple[list[str], dict]:
    """:func:`verify` of a joint map: the plan, the folders, every part, the row counts, the derived outputs."""
    from pipeline.datasets.plan import plan

    opts = man.options
    sets = opts.get("actuator_sets") or [s.name for s in cfg.actuator_sets]
    try:
        tasks = plan(cfg, sets, opts.get("chunk") or cfg.chunk)
    except DcmapError as exc:
        return problems + [" ".join(str(exc).split())], {}
    expected_rows = (man.rows or {}).get("capability")
    planned_rows = sum(t.stop - t.start for t in tasks)
    if expected_rows is not None and expected_rows != planned_rows:
        problems.append(f"manifest rows.capability = {expected_rows}, but the grid × actuator sets has {planned_rows}")
    found = Findings()
    _folder_problems(loc, {part_name(t.actuator_set, t.chunk) for t in tasks}, found)
    checks = PartChecks(loc, man, cfg, fp_check, opts.get("columns") == "summary", found)
    total = checks.run(tasks, sets)
    if expected_rows is not None and total != expected_rows and not found.has("part"):
        problems.append(f"capability: {total} rows, manifest says {expected_rows}")
    problems += found.lines()
    problems += _derived_problems(loc, man, cfg)
    return problems, {"rows": total, "parts": len(tasks), "out": str(loc), "robot": cfg.robot.name}


def _folder_problems(loc: Location, names: set[str], found: Findings) -> None:
    """A dataset folder missing, a part file not in the plan (``names``), a leftover temporary file."""
    for ds in DATASETS:
        folder = loc / ds
        if not folder.is_dir():
            found.add("missing", f"{folder}: dataset folder missing")
            continue
        parts: list[Location] = sorted(folder.glob("part-*.parquet"))
        for p in parts:
            if p.name not in names:
                found.add("unexpected", f"{p}: part file not in the run's plan")
        temps: list[Location] = sorted(folder.glob(TEMP_GLOB))
        for p in temps:
            found.add("temp", f"{p}: leftover temporary file (removed by the next map run)")


class PartChecks:
    """The checks of every part of a joint map (:func:`verify`): present, readable, of the run, the
    bytes written, the documented schema, the keys of its chunk, no NaN, no unflagged non-finite value."""

    def __init__(
        self, loc: Location, man: Manifest, cfg: RunConfig, fp: str | None, summary_cols: bool, found: Findings
    ) -> None:
        from pipeline.datasets.schema import arm_capability_columns, dcc_columns

        self.loc, self.fp, self.found = loc, fp, found
        rob, payload = cfg.robot, cfg.payload_capacity is not None
        self.cap_cols = arm_capability_columns(rob, cfg.levels, cfg.points, payload=payload, summary=summary_cols)
        self.dcc_cols = dcc_columns()
        self.float_cols = [c.name for c in self.cap_cols if c.type == pa.float64()]
        self.values = capability_value_columns(cfg.robot)
        # one listing each: no per-part request for a missing part
        self.sizes = {ds: part_sizes(loc / ds) for ds in DATASETS}
        self.sums = man.checksums  # None: an older version's map

    def run(self, tasks: list[Task], sets: list[str]) -> int:
        """Check every part of ``tasks``; the capability rows read."""
        total = 0
        ids_by_set: dict[str, list[np.ndarray]] = {s: [] for s in sets}
        for t, cap_l, dcc_l in self.loaded_parts(tasks):
            name = part_name(t.actuator_set, t.chunk)
            tab = self.read_part(self.loc / "capability" / name, cap_l, self.cap_cols)
            if tab is None:
                continue
            total += tab.num_rows
            self.check_capability(t, tab, ids_by_set)
            dtab = self.read_part(self.loc / "dcc" / name, dcc_l, self.dcc_cols)
            if dtab is not None:
                self.check_dcc(t, dtab)
            del tab, dtab
        self.check_duplicates(ids_by_set)
        return total

    def load(self, path: Location, rows: int | None) -> Loaded:
        """(problem, table): the part's table if it is complete, readable and has the bytes
        recorded in the manifest (thread-safe)."""
        if path.name not in self.sizes[path.parent.name]:
            return "missing", None
        rec = self.sums.get(f"{path.parent.name}/{path.name}") if self.sums is not None else None
        why = checksum_problem(path, rec) if self.sums is not None else None
        loaded = load_part(path, rows, self.fp)
        if why and loaded[0] is None:  # readable, but not the bytes written: reported with the other checks
            self.found.add("checksum", f"{path}: {why}")
        return loaded

    def read_part(self, path: Location, loaded: Loaded, columns: list[Column]) -> pa.Table | None:
        """The loaded part's table (schema problems are recorded), else None (problem recorded)."""
        why, table = loaded
        if why is not None or table is None:
            self.found.add("part", f"{path}: {why}")
            return None
        for msg in schema_problems(table.schema, columns, str(path)):
            self.found.add("schema", msg)
        return table

    def loaded_parts(self, tasks: list[Task]) -> Iterator[tuple[Task, Loaded, Loaded]]:
        """(task, capability, dcc) loaded in order; on an object store a few parts ahead, in
        parallel (bounded: memory stays flat in the number of parts)."""
        from collections import deque
        from concurrent.futures import ThreadPoolExecutor

        def both(t: Task) -> tuple[Task, Loaded, Loaded]:
            name = part_name(t.actuator_set, t.chunk)
            return (
                t,
                self.load(self.loc / "capability" / name, t.stop - t.start),
                self.load(self.loc / "dcc" / name, None),
            )

        if isinstance(self.loc, Path):
            yield from map(both, tasks)
            return
        with ThreadPoolExecutor(8) as ex:
            window: deque[Future[tuple[Task, Loaded, Loaded]]] = deque()
            for t in tasks:
                window.append(ex.submit(both, t))
                if len(window) >= 16:
                    yield window.popleft().result()
            while window:
                yield window.popleft().result()

    def check_capability(self, t: Task, tab: pa.Table, ids_by_set: dict[str, list[np.ndarray]]) -> None:
        """The part's keys (its set, its chunk's config ids), no NaN, no unflagged non-finite value."""
        cap_p = self.loc / "capability" / part_name(t.actuator_set, t.chunk)
        if "config_id" in tab.column_names and "actuator_set" in tab.column_names:
            ids = tab.column("config_id").to_numpy(zero_copy_only=False)
            sset = set(tab.column("actuator_set").to_pylist())
            if sset != {t.actuator_set}:
                self.found.add(
                    "keys", f"{cap_p}: actuator_set values {sorted(map(str, sset))}, expected {t.actuator_set!r}"
                )
            if not np.array_equal(np.sort(ids), np.arange(t.start, t.stop)):
                self.found.add("keys", f"{cap_p}: config ids are not exactly {t.start}..{t.stop - 1}")
            ids_by_set.setdefault(t.actuator_set, []).append(ids)
        for c in self.float_cols:
            if c in tab.column_names:
                nan = int(pc.sum(pc.is_nan(tab.column(c))).as_py() or 0)
                if nan:
                    self.found.add(
                        "nan", f"{cap_p}: {nan} NaN value(s) in column {c} (not-applicable values must be null)"
                    )
        for c, bad in unflagged_nonfinite(tab, self.values).items():
            self.found.add(
                "nonfinite",
                f"{cap_p}: {bad} row(s) neither singular nor gravity-infeasible with a null or infinite {c}",
            )

    def check_dcc(self, t: Task, dtab: pa.Table) -> None:
        """The dcc rows refer to config ids of their own chunk."""
        if "config_id" in dtab.column_names and dtab.num_rows:
            dids = dtab.column("config_id").to_numpy(zero_copy_only=False)
            if dids.min() < t.start or dids.max() >= t.stop:
                dcc_p = self.loc / "dcc" / part_name(t.actuator_set, t.chunk)
                self.found.add("keys", f"{dcc_p}: config ids outside its chunk {t.start}..{t.stop - 1}")

    def check_duplicates(self, ids_by_set: dict[str, list[np.ndarray]]) -> None:
        """No (config_id, actuator_set) key twice."""
        for s, arrs in ids_by_set.items():
            if arrs:
                allids = np.concatenate(arrs)
                dup = allids.size - np.unique(allids).size
                if dup:
                    self.found.add(
                        "keys", f"capability: {dup} duplicate (config_id, actuator_set) key(s) for actuator set {s!r}"
                    )

"""The output protocol of the map jobs: what a map may find, write and remove in its output.

This module owns the run's manifest from start to finish (:func:`running_manifest`,
:class:`Checkpoints`: the checksum of every part recorded as its task reports and rewritten at
most every :data:`CHECKPOINT_S`; :func:`mark_failed`, :func:`finish_manifest`), the refusal to
mix two runs in one output (:func:`refuse_mix`, :func:`check_output`), ``--overwrite``
(:func:`remove_for_overwrite`: only files it can prove are dcmap's), the run lock and the
readers' lock taken while an output is replaced (:func:`prepare_output`), and which stored parts
a resume may keep (:func:`parts_intact`: footer, rows, fingerprint and the recorded checksum).
The joint map (:mod:`pipeline.jobs.mapping`) and the task-space map (:mod:`pipeline.jobs.taskspace`)
both go through it. It may import ``pipeline.datasets`` (storage, manifest, derived outputs),
``pipeline.model.config`` and :mod:`pipeline.jobs.resume`; nothing of Dask, of the job spec or
of the UI.
"""

from __future__ import annotations

import importlib.metadata
import subprocess
import time
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline import SCHEMA_VERSION, __version__, faults
from pipeline.datasets import derived
from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.storage import (
    DATASETS,
    Location,
    check_writable,
    checksum_problem,
    clean_temp_files,
    overwrite_lock,
    part_complete,
    part_names,
)
from pipeline.errors import OutputError
from pipeline.jobs import resume
from pipeline.model.config import RunConfig

if TYPE_CHECKING:
    from pipeline.datasets.storage import RunLock

#: Seconds between two rewrites of the manifest with the checksums of the parts written so far.
CHECKPOINT_S = 2.0


@dataclass(frozen=True, kw_only=True)
class RunIdentity:
    """Which run a map is: its fingerprint, what it reads (:func:`pipeline.jobs.resume.inputs`) and
    its options as the manifest records them (what must match on resume)."""

    fingerprint: str
    inputs: dict
    options: dict


def git_commit() -> str:
    try:
        return (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent, timeout=5
            ).stdout.strip()
            or "unknown"
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _versions() -> dict[str, str]:
    out = {}
    for pkg in ("pin", "numpy", "polars", "pyarrow", "dask", "distributed", "rerun-sdk"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            out[pkg] = "missing"
    return out


def running_manifest(cfg: RunConfig, loc: Location, options: dict, inputs: dict, size: int) -> Manifest:
    """The manifest a run writes first (status ``running``): what it maps, with what, where."""
    return Manifest(
        status="running",
        fingerprint=cfg.fingerprint(),
        fingerprint_parts=cfg.fingerprint_parts(),
        schema_version=SCHEMA_VERSION,
        robot=cfg.robot.name,
        config=str(cfg.path.resolve()),
        options=options,
        inputs=inputs,
        grid=GridInfo(kind=cfg.grid.kind, size=size),
        version=__version__,
        git_commit=git_commit(),
        packages=_versions(),
        started=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        out=str(loc),
    )


class Checkpoints:
    """Records the checksums of each finished task's parts in ``manifest.checksums`` and rewrites
    the manifest at most every :data:`CHECKPOINT_S` (a SIGKILL loses only the latest records;
    resume computes those parts again); then checks that the run lock is still held."""

    def __init__(self, manifest: Manifest, loc: Location, lock: RunLock) -> None:
        self.manifest, self.loc, self.lock = manifest, loc, lock
        self.last = time.monotonic()

    def record(self, checksums: dict) -> None:
        if self.manifest.checksums is None:
            self.manifest.checksums = {}
        self.manifest.checksums.update(checksums)
        if time.monotonic() - self.last > CHECKPOINT_S:
            self.manifest.save(self.loc)
            self.last = time.monotonic()
        self.lock.check()


def mark_failed(loc: Location, manifest: Manifest, exc: Exception) -> None:
    """The run stops on ``exc``: the manifest says ``failed`` with the reason (best effort: the
    storage may be what failed). A re-run resumes from the complete parts."""
    manifest.status = "failed"
    manifest.failure = " ".join(str(exc).split())[:300] or type(exc).__name__
    try:
        manifest.save(loc)
    except Exception:
        pass


def finish_manifest(manifest: Manifest, loc: Location, seconds: float, parts: int, written: int) -> None:
    """Mark the run ``complete`` (finish time, ``seconds`` s, ``parts`` planned, ``written`` by it) and save it."""
    manifest.status = "complete"
    manifest.finished = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    manifest.seconds = seconds
    manifest.parts = parts
    manifest.parts_written_this_run = written
    manifest.save(loc)


def parts_intact(
    out: Location,
    parts: list[tuple[str, int | None]],
    fingerprint: str,
    checksums: dict,
    listing: dict[str, tuple[int, str | None]] | None = None,
) -> bool:
    """Every part ``(dataset/name, rows or None)`` of ``parts`` is stored and complete (footer, row
    count, ``fingerprint``) and has the bytes recorded in ``checksums`` (the manifest's, from the
    run that wrote it: :func:`pipeline.datasets.storage.checksum_problem`; a part with no record
    is computed again). ``listing``: size and ETag per part from a listing (no request per part
    for them). A resume keeps a task's parts only then."""
    got = listing or {}
    none: tuple[int | None, str | None] = (None, None)
    if not all(part_complete(out / rel, rows, fingerprint, got.get(rel, none)[0]) for rel, rows in parts):
        return False
    return all(checksum_problem(out / rel, checksums.get(rel), got.get(rel, none)[1]) is None for rel, _ in parts)


def old_manifest(loc: Location, overwrite: bool) -> Manifest | None:
    """The map manifest in ``loc``; with ``overwrite`` a damaged or foreign ``manifest.json``
    is None (:func:`remove_for_overwrite` then decides whether it may go)."""
    try:
        return Manifest.load(loc)
    except OutputError:
        if overwrite:
            return None
        raise


def _footer_fingerprint(path: Location) -> str | None:
    """The ``dcmap.fingerprint`` of a Parquet file's schema metadata (None: none, or not Parquet)."""
    from pipeline.datasets.storage import read_parquet_metadata

    try:
        meta = read_parquet_metadata(path).metadata or {}
    except Exception:
        return None
    fp = meta.get(b"dcmap.fingerprint")
    return fp.decode(errors="replace") if fp is not None else None


def _unprovable(loc: Location, ours: list[Location], old: Manifest | None, fingerprints: set[str]) -> list[Location]:
    """The files of ``ours`` (dcmap's by :func:`pipeline.datasets.derived.overwrite_plan`) that
    ``--overwrite`` cannot prove belong to the run being replaced: a symlink (never removed, nor
    anything through it), or a Parquet file that neither carries one of ``fingerprints`` (the
    replaced run's, the new run's) nor is listed in the replaced manifest's ``checksums`` with its
    bytes."""
    from concurrent.futures import ThreadPoolExecutor

    listed = (old.checksums if old is not None else None) or {}

    def rel(p: Location) -> str:
        return str(p)[len(str(loc)) :].lstrip("/")

    def unprovable(f: Location) -> bool:
        if isinstance(f, Path) and f.is_symlink():
            return True
        if f.suffix != ".parquet" or _footer_fingerprint(f) in fingerprints:
            return False
        return rel(f) not in listed or checksum_problem(f, listed[rel(f)]) is not None

    with ThreadPoolExecutor(1 if isinstance(loc, Path) else 16) as ex:  # object stores: footers in parallel
        verdicts = list(ex.map(unprovable, ours))
    return [f for f, bad in zip(ours, verdicts) if bad]


def _refuse_foreign(f: Location, more: int, why: str) -> None:
    extra = f" (and {more} more)" if more else ""
    raise OutputError(
        f"{why}{extra}, and --overwrite removes only dcmap's files (Parquet with dcmap's metadata and the "
        "replaced run's fingerprint, files listed in a dcmap manifest; never a symlink): move it away or "
        "choose another --out",
        str(f),
    )


def remove_for_overwrite(
    loc: Location,
    old: Manifest | None,
    keep_parts: bool,
    datasets: tuple[str, ...] = DATASETS,
    fingerprint: str | None = None,
) -> None:
    """``--overwrite``: remove only the files it can prove are dcmap's and of the run being replaced
    (``old``, None: a damaged or foreign ``manifest.json``; ``fingerprint``: the new run's):
    :func:`pipeline.datasets.derived.overwrite_plan`, less what :func:`_unprovable` finds. Anything
    in the way is refused, one line naming it, nothing touched: a file not verifiably dcmap's in a
    directory without a dcmap manifest, a foreign file where the map writes its parts (the folders
    ``datasets``: a task-space map adds its own), a symlinked dataset folder, and a dcmap-looking
    file it cannot prove. ``keep_parts`` (an unchanged run: same fingerprint and options): nothing
    is removed at all; the resume keeps every intact part and the derived outputs stay."""
    linked = [loc / ds for ds in datasets if isinstance(loc, Path) and (loc / ds).is_symlink()]
    if linked:
        _refuse_foreign(linked[0], len(linked) - 1, "a symlink where the map writes its parts")
    ours, others = derived.overwrite_plan(loc, old is not None)
    accepted = {fp for fp in (fingerprint, old.fingerprint if old is not None else None) if fp}
    foreign = _unprovable(loc, ours, old, accepted)
    mine = tuple(f"{ds}/" for ds in datasets)

    def rel(p: Location) -> str:
        return str(p)[len(str(loc)) :].lstrip("/")

    in_the_way = foreign + [f for f in others if rel(f).startswith(mine) and f.name.startswith("part-")]
    if in_the_way:
        _refuse_foreign(in_the_way[0], len(in_the_way) - 1, "not a file dcmap wrote for this run")
    if others and old is None:
        _refuse_foreign(others[0], len(others) - 1, "not a file dcmap wrote")
    if keep_parts:
        return
    faults.at("overwrite.before-remove")
    derived.remove_files(loc, ours)


def refuse_mix(old: Manifest | None, run: RunIdentity, overwrite: bool, out: Location) -> None:
    """Refuse to write into ``out`` when it holds another run; the message names what differs."""
    if old is None or overwrite:
        return
    if old.schema_version != SCHEMA_VERSION:
        raise OutputError(
            f"holds a run of dataset schema {old.schema_version} (dcmap {old.version or '?'}); "
            f"this dcmap {__version__} writes schema {SCHEMA_VERSION}: rebuild it with --overwrite, "
            "or use another --out",
            str(out),
            "manifest.json",
        )
    if "compute_version" not in (old.fingerprint_parts or {}):
        raise OutputError(
            f"holds a run of dcmap {old.version or '?'}, written before the fingerprint of what changes the "
            "numbers (COMPUTE_VERSION): rebuild it with --overwrite, or use another --out",
            str(out),
            "manifest.json",
        )
    if old.same_run(run.fingerprint, run.options):
        return
    diff = resume.differences(old, run.fingerprint, run.inputs, run.options)
    raise OutputError(
        f"holds another run; differs: {'; '.join(diff)}; refusing to mix: "
        "use another --out, or --overwrite to replace it",
        str(out),
        "manifest.json",
    )


def check_output(loc: Location, run: RunIdentity, overwrite: bool) -> None:
    """Before anything is written: refuse a file at ``loc`` or another run in it
    (:func:`refuse_mix`), and check that it is writable."""
    local = isinstance(loc, Path)
    if local and loc.exists() and not loc.is_dir():
        raise OutputError("exists and is not a directory", str(loc), "--out")
    old = old_manifest(loc, overwrite) if not local or loc.exists() else None
    refuse_mix(old, run, overwrite, loc)
    check_writable(loc)


def prepare_output(
    loc: Location, run: RunIdentity, *, overwrite: bool, datasets: tuple[str, ...], held: ExitStack
) -> Manifest | None:
    """Under the run lock: re-read the manifest (another run may have finished or started since
    :func:`check_output`) and refuse another run or unknown parts in ``datasets``; with
    ``overwrite`` take the readers' lock for the rest of the run (into ``held``) and remove the
    replaced run's files (:func:`remove_for_overwrite`); remove temporary files of killed runs.
    Returns the old manifest (None: a new output, or one being replaced)."""
    old = old_manifest(loc, overwrite)
    refuse_mix(old, run, overwrite, loc)
    if old is None and not overwrite and any(part_names(loc / ds) for ds in datasets):
        raise OutputError(
            "holds part files but no manifest.json; refusing to mix with an unknown run. "
            "Use another --out, or --overwrite to replace it",
            str(loc),
            "manifest.json",
        )
    if overwrite:
        held.enter_context(overwrite_lock(loc))  # no reader while the output is replaced
        keep_parts = old is not None and old.same_run(run.fingerprint, run.options)
        remove_for_overwrite(loc, old, keep_parts, datasets, run.fingerprint)
    clean_temp_files(loc)  # hidden .part-*.tmp-PID of killed runs/workers
    return old

"""Derived outputs of a map run, and the rules that keep them from mixing with another run.

A map run writes ``capability/``, ``dcc/`` and ``manifest.json``. Everything else in its output
directory is *derived* from it:

============  =======================================  ====================================
kind          path (in ``OUT``)                         rebuilt by
============  =======================================  ====================================
stats         ``stats/part-<set>.parquet``              ``python -m pipeline stats ROBOT``
figures       ``figures/*.png|svg``                     ``python -m pipeline plot ROBOT``
recording     ``<robot>.rrd``                           ``python -m pipeline record ROBOT``
selection     ``selection/<method>_<mode>.json|.rrd``   ``python -m pipeline select ROBOT ...``
compare       ``compare/part-<A>--<B>.parquet``, …      ``python -m pipeline compare OUT ...``
report        ``report.html``                           ``python -m pipeline report OUT``
============  =======================================  ====================================

Rules:

- Every derived output records the **fingerprint of the map** it was built from
  (:func:`map_fingerprint`) and a **hash of its own settings** (``[stats]``, ``[selection]``, the
  recording options; :func:`settings_hash`) in its manifest (provenance file):
  ``stats/provenance.json`` (the stats Parquet metadata carry them too), ``figures/provenance.json``,
  ``<file>.rrd.provenance.json``, ``report.html.provenance.json``; ``compare/`` keeps them in its
  Parquet schema metadata (``dcmap.fingerprint``, ``dcmap.settings_hash``); selection reports in
  their JSON (``provenance``).
- Every derived output has a **manifest of its own** (its provenance file; for ``stats/``:
  ``stats/provenance.json``), written *last*, fsynced and renamed into place, naming every file
  the command wrote with its size and (local files) CRC-32 (:func:`write_output_manifest`). The
  command removes the old manifest *first*, so an output cut short (disk full, SIGKILL) has
  none: it is absent, never a mix of two runs. Readers and ``verify`` check every file against it
  (:func:`stale_reason`); outputs without one (older versions) are stale, with the rebuild hint.
- Every derived output records its **exact inputs** (``inputs``, :func:`input_records`, taken when
  its command starts): the checksum (in the map manifest) of every capability part it read, and
  for ``record``/``plot``/``report`` a hash of the ``stats/`` (and ``figures/``) manifest they
  drew from. Once a part changed, went, or a part was added, or the stats were rebuilt with other
  settings or results, the output is stale (:func:`inputs_problem`): ``stats --allow-partial`` on
  3 of 10 parts, and the figures drawn from them, are stale once the map has its 10. (Older
  outputs recorded ``map_parts``, the names only; still read.)
- One writer per output: ``stats``, ``record``, ``plot``, ``report``, ``compare``, ``voxels``,
  ``select``, ``check``, ``place`` and ``retime`` hold an exclusive lock (``OUT/.<command>.lock``,
  :func:`output_lock`) while they write; a second writer is refused, one line naming the
  holder's pid and host. Under the lock, a file in the way that is not dcmap's is refused
  (:func:`refuse_foreign`, :func:`in_the_way`).
- ``check``, ``place`` and ``retime`` write through :func:`rewrite_output` (the protocol as one
  block: lock, nothing foreign touched, the files about to be written and the old ones
  journalled (:func:`pending_path`), old manifest and files removed, manifest last);
  ``record``, ``report`` and ``select``, which hold their lock already, through its body
  :func:`rewrite_locked` (a selection's report is its manifest). A named file (``ROBOT.rrd``,
  ``record --output FILE.rrd``, ``report.html``, ``selection/<method>_<tag>.json|.rrd``) is
  replaced only when its manifest lists it or a cut-short run of the same command journalled it:
  a user's own file of that name is refused, untouched. ``voxels`` and ``plot --config-id`` add
  their files to ``plot``'s ``figures/`` through :func:`extend_output` (journalled too).
- ``map --overwrite`` removes only dcmap's files (:func:`overwrite_plan`).
- ``record``, ``plot``, ``show`` (and ``query`` naming ``stats``) refuse a stale input
  (:func:`require_fresh`): exit 2, one line naming the stale output and the command that
  rebuilds it. ``stats`` rebuilds its own output. ``verify`` checks them all (:func:`problems`).
- A map that is not complete (interrupted, killed, or still running) is refused by ``query``,
  ``stats``, ``record`` and ``plot`` unless ``--allow-partial`` is given (:func:`require_complete`).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar, cast

from pipeline.datasets.manifest import Manifest
from pipeline.datasets.storage import Location, open_input, out_location, part_names
from pipeline.errors import OutputError

if TYPE_CHECKING:
    from pipeline.model.stats_config import StatsConfig

F = TypeVar("F", bound=Callable)


def _loc(out: str | Location) -> Location:
    """A local path or an object-store location (:func:`pipeline.datasets.storage.out_location`)."""
    return out_location(out) if isinstance(out, str) else out


CMD = "python -m pipeline"
PROVENANCE = "provenance.json"
#: The run report (``python -m pipeline report OUT``), in OUT.
REPORT = "report.html"


def map_fingerprint(manifest: Manifest) -> str:
    """The fingerprint a derived output must carry: the map's, from its manifest. (Its scope,
    what the map uses, is defined by :meth:`pipeline.model.config.RunConfig.fingerprint`.)"""
    return manifest.fingerprint


def settings_hash(settings: Any) -> str:
    """sha256 (16 hex digits) of a JSON-able settings object, keys sorted: the identity of a
    derived output's own settings."""
    text = json.dumps(settings, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def stats_hash(scfg: StatsConfig) -> str:
    """The :func:`settings_hash` of ``[stats]`` settings (a :class:`~pipeline.model.stats_config.StatsConfig`):
    what ``stats`` records in its output, and what ``verify`` and ``query`` compare it with."""
    return settings_hash(json.loads(scfg.to_json()))


def provenance(fingerprint: str, settings: Any, command: str, inputs: dict[str, str] | None = None) -> dict:
    """The provenance record of a derived output built from the map of ``fingerprint`` (its
    manifest's, :func:`map_fingerprint`; ``select`` without a map: its config's). ``inputs``: the
    exact inputs it read (:func:`input_records`, taken when the command started); once any of them
    differs, the output is stale (:func:`stale_reason`)."""
    prov = {
        "map_fingerprint": fingerprint,
        "settings_hash": settings_hash(settings),
        "settings": settings,
        "command": command,
        "built": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if inputs is not None:
        prov["inputs"] = inputs
    return prov


def _part_token(rel: str, checksums: dict, sizes: dict[str, int]) -> str:
    """What identifies the map part ``rel`` (``capability/part-….parquet``) now: its checksum as
    the map manifest records it (``crc32:…``), else its size (``bytes:…``), else ``absent``."""
    rec = checksums.get(rel)
    if isinstance(rec, dict) and rec.get("crc32"):
        return f"crc32:{rec['crc32']}"
    name = rel.split("/", 1)[1]
    return f"bytes:{sizes[name]}" if name in sizes else "absent"


def _derived_token(output: Location) -> str:
    """What identifies an upstream derived output (``stats``) now: a hash of its manifest's
    settings and files (not of its build time: the same stats rebuilt alike stay the same input),
    or ``absent``."""
    prov = read_provenance(output)
    if prov is None:
        return "absent"
    return "sha256:" + settings_hash({"settings": prov.get("settings_hash"), "files": prov.get("files")})


def input_records(
    out: Location, manifest: Manifest, parts: Sequence[str] | None = None, upstream: Sequence[str] = ()
) -> dict[str, str]:
    """The exact inputs of a derived output, taken when its command starts: per capability part it
    reads (``parts``: names; default every part on disk) its checksum in the map manifest (or
    size), and per ``upstream`` derived output (``"stats"``) a hash of its manifest. Recorded in
    the output's provenance (:func:`provenance`) and compared again by :func:`stale_reason`:
    ``stats --allow-partial`` on 3 of 10 parts is stale once the map has the 10."""
    from pipeline.datasets.storage import part_sizes

    out = _loc(out)
    return _records(out, manifest, parts, upstream, part_sizes(out / "capability"))


def _records(
    out: Location, manifest: Manifest, parts: Sequence[str] | None, upstream: Sequence[str], sizes: dict[str, int]
) -> dict[str, str]:
    """:func:`input_records` with the capability parts on disk listed (``sizes``: {name: bytes})."""
    names = sorted(sizes) if parts is None else sorted(parts)
    checks = manifest.checksums or {}
    rec = {f"capability/{n}": _part_token(f"capability/{n}", checks, sizes) for n in names}
    rec |= {name: _derived_token(out / name) for name in upstream}
    return rec


def inputs_problem(out: Location, manifest: Manifest, recorded: dict) -> str | None:
    """How the inputs ``recorded`` in a derived output's provenance differ from the inputs now
    (None when they are the same): a part changed, missing or added, an upstream output rebuilt."""
    from pipeline.datasets.storage import part_sizes

    parts = sorted(k.split("/", 1)[1] for k in recorded if k.startswith("capability/"))
    upstream = [k for k in recorded if "/" not in k]
    sizes = part_sizes(_loc(out) / "capability")  # listed once: the parts read, and those added since
    now = _records(_loc(out), manifest, parts, upstream, sizes)
    for k in sorted(recorded):
        was, is_ = str(recorded[k]), str(now.get(k))
        if is_ == was:
            continue
        if was.startswith("bytes:") and is_.startswith("crc32:"):  # the map checksummed the part since
            return (
                f"its input {k} had no checksum in the map's manifest when this output was built "
                f"(recorded {was}; now {is_}), so it cannot be shown to be the same part"
            )
        what = "was rebuilt since" if "/" not in k else "changed since"
        return f"its input {k} {what} (recorded {was}, now {is_})"
    added = sorted(set(sizes) - set(parts)) if parts else []
    if added:
        return f"built from {len(parts)} capability parts; the map now has {len(parts) + len(added)}"
    return None


#: The lock file of a derived output's writer in its output folder: ``.stats.lock`` ...
OUTPUT_LOCK = ".{command}.lock"


#: Commands that write one output share its lock (the first names the lock file): ``plot``,
#: ``plot --config-id`` and ``voxels`` all write ``figures/`` and its manifest.
SHARED_LOCKS = {"plot": ("plot", "voxels"), "voxels": ("plot", "voxels")}


@contextmanager
def output_lock(out: Location, command: str) -> Iterator[None]:
    """Exclusive lock of ``command``'s output in ``out`` while it writes: a second writer of the
    same output (:data:`SHARED_LOCKS`: of another command writing it too) is refused with one line
    naming the holder (pid and host), exit 2. A kernel
    ``flock`` locally (dropped however the holder dies), a leased object on an object store
    (:func:`pipeline.datasets.storage.run_lock`)."""
    from pipeline.datasets.storage import run_lock

    lock = SHARED_LOCKS.get(command, (command,))
    with run_lock(_loc(out), OUTPUT_LOCK.format(command=lock[0]), " or ".join(f"`{c}`" for c in lock)):
        yield


def writes_output(command: str) -> Callable[[F], F]:
    """Decorate a derived output's writer (``run_stats`` …): it holds :func:`output_lock` on its
    ``out`` argument (an existing output folder or an object store) while it runs."""

    def deco(func: F) -> F:
        import functools
        import inspect

        from pipeline.datasets.storage import ObjectPath, target_of

        sig = inspect.signature(func)

        @functools.wraps(func)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            loc = target_of(sig.bind_partial(*args, **kwargs).arguments.get("out"))
            if loc is None or not (isinstance(loc, ObjectPath) or loc.is_dir()):
                return func(*args, **kwargs)
            with output_lock(loc, command):
                refuse_foreign(loc, command)
                return func(*args, **kwargs)

        return cast(F, wrapper)

    return deco


#: The derived outputs (in ``OUT``) a :func:`writes_output` command replaces.
OUTPUTS = {
    "stats": ("stats",),
    "plot": ("figures",),
    "voxels": ("figures",),
    "compare": ("compare",),
    "report": (REPORT,),
}


def _outputs_of(out: Location, command: str) -> list[Location]:
    """What ``command`` replaces in ``out``: :data:`OUTPUTS`; ``record``: the recordings there."""
    if command == "record":
        return recordings(out)
    return [out / rel for rel in OUTPUTS.get(command, ())]


def refuse_foreign(out: Location, command: str) -> None:
    """Refuse (one ``error:`` line, exit 2, nothing touched) a file in the way of ``command``'s
    outputs that is not provably dcmap's (:func:`in_the_way`): a user's Parquet in ``stats/`` or
    ``compare/``, a figure of theirs in ``figures/``. An output without a manifest (cut short:
    absent) is the command's to rebuild, but in ``stats/`` only dcmap's Parquet is."""
    for output in _outputs_of(out, command):
        if not output.exists() or (read_provenance(output) is None and output.name != "stats"):
            continue
        foreign = in_the_way(out, output, [])
        if foreign:
            _refuse(out, foreign, command)


def _refuse(out: Location, foreign: Sequence[Location], command: str) -> NoReturn:
    more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
    raise OutputError(
        f"{_rel(out, foreign[0])}{more} is not dcmap's (not in the {command} output's manifest, "
        "no dcmap metadata); move it away or choose another --out",
        str(out),
    )


def file_record(path: Location) -> dict:
    """``{"bytes": size, "crc32": hex}`` of a written file (object store: size only; a CRC
    would mean downloading it again)."""
    from pipeline.datasets.storage import ObjectPath, file_crc32

    if isinstance(path, ObjectPath):
        return {"bytes": _size(path)}
    return {"bytes": path.stat().st_size, "crc32": file_crc32(path)}


def _rel(out: Location, p: Location) -> str:
    """``p`` relative to ``out`` (``out / _rel(out, p)`` is ``p``); a local path outside ``out``
    stays absolute."""
    o, f = str(out).rstrip("/"), str(p)
    return f[len(o) + 1 :] if f.startswith(o + "/") else f


def write_output_manifest(out: Location, output: Location, prov: dict, files: Sequence[Location]) -> None:
    """Write the manifest of a derived output, last: ``prov`` (:func:`provenance`) plus
    ``files``, every file the command wrote (relative to ``out``) with :func:`file_record`.
    Atomic, fsynced, directory fsynced (:func:`pipeline.datasets.storage.write_json_atomic`)."""
    from pipeline import faults

    out = _loc(out)
    faults.at("derived.before-manifest")  # every file written, the lock held, no manifest yet
    write_provenance(output, {**prov, "files": {_rel(out, f): file_record(f) for f in files}})
    pending_path(output).unlink(missing_ok=True)  # whole again: a journal of a run cut short is moot


@contextmanager
def extend_output(
    out: Location, output: Location, prov: dict, *, planned: Sequence[Location] = (), command: str = "plot"
) -> Iterator[list[Location]]:
    """Add files to the derived output ``output`` that another command owns too (``voxels``'
    figures and ``plot --config-id``'s in ``plot``'s ``figures/``), whole or absent, for a caller
    that holds its lock:

    1. a file of ``planned`` (the files the block writes) already there that is neither listed in
       the output's manifest nor journalled by an extension cut short is refused (one ``error:``
       line, nothing touched);
    2. the journal (:func:`pending_path`) records the files about to be written and the manifest's
       records of the others (``kept``), then the manifest is removed: a run cut short leaves the
       output *absent*, never the old manifest over new files;
    3. the block writes its files (atomically) and appends them to the list it is given;
    4. the manifest is written last, listing the files it listed before (their records as they
       were) and the new ones; a new output gets ``prov`` (:func:`provenance`).

    Re-run after a cut-short extension, the same command finds the records in its journal and
    makes the output whole again (:func:`_extension_base`)."""
    from pipeline import faults
    from pipeline.datasets.storage import write_json_atomic

    out, output = _loc(out), _loc(output)
    base, before = _extension_base(out, output, prov)
    pending, mine = _pending(out, output), {_rel(out, f) for f in planned}
    foreign = [f for f in planned if f.exists() and _rel(out, f) not in before and _rel(out, f) not in pending]
    if foreign:
        _refuse(out, foreign, command)
    journal = pending_path(output)
    journal.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(
        {**base, "files": sorted(pending | mine), "kept": before, **_journal_folder(out, journal)}, journal
    )
    drop_output_manifest(output)
    for r in sorted(pending - mine - set(before)):  # the files of an extension cut short, not made again
        (out / r).unlink(missing_ok=True)
    written: list[Location] = []
    yield written
    faults.at("derived.before-manifest")
    files = {r: rec for r, rec in before.items() if (out / r).exists()}
    write_provenance(output, {**base, "files": files | {_rel(out, f): file_record(f) for f in written}})
    journal.unlink(missing_ok=True)


def _extension_base(out: Location, output: Location, prov: dict) -> tuple[dict, dict]:
    """(the provenance, without ``files``, and the file records that an extension of ``output``
    keeps): its manifest's; without one, those an extension cut short journalled (``kept``);
    else ``prov`` and none."""
    old = read_provenance(output)
    doc = _doc(pending_path(output))
    if old is not None and _is_dcmap_json(old) and isinstance(old.get("files"), dict):
        src, records = old, old["files"]
    elif _is_dcmap_json(doc) and isinstance(doc, dict) and isinstance(doc.get("kept"), dict):
        src, records = doc, doc["kept"]
    else:
        src, records = prov, {}
    base = {k: v for k, v in src.items() if k not in ("files", "kept", "folder")}  # the journal's own keys
    return base, {r: rec for r, rec in records.items() if _safe_rel(r) and isinstance(rec, dict)}


def write_selection_report(path: Location, doc: dict, files: Sequence[Location]) -> None:
    """Write a selection report (JSON, ``doc["provenance"]`` from :func:`provenance`), last: it is
    the selection output's manifest, naming the files written with it (relative to its folder)."""
    from pipeline import faults
    from pipeline.datasets.storage import write_json_atomic

    path = _loc(path)
    faults.at("derived.before-manifest")
    doc["provenance"]["files"] = {_rel(path.parent, f): file_record(f) for f in files}
    write_json_atomic(doc, path)


def drop_output_manifest(output: Location) -> None:
    """Remove the manifest of ``output`` before rewriting it: until the new one is written last,
    the output is incomplete (absent), never a mix of the old and the new files."""
    from pipeline.datasets.storage import fsync_dir

    p = provenance_path(output)
    try:
        p.unlink(missing_ok=True)
    except OSError:
        return
    fsync_dir(p.parent)


def provenance_path(output: Location) -> Location:
    """Where the provenance of ``output`` lives: ``figures/provenance.json`` for a folder,
    ``<file>.provenance.json`` for a file, the report itself for a selection report (``.json``:
    its ``provenance``)."""
    output = _loc(output)
    if output.suffix == ".json":
        return output
    return output / PROVENANCE if output.suffix == "" else output.with_name(output.name + "." + PROVENANCE)


def write_provenance(output: Location, prov: dict) -> None:
    from pipeline.datasets.storage import write_json_atomic

    p = provenance_path(output)
    p.parent.mkdir(parents=True, exist_ok=True)
    write_json_atomic(prov, p)


def read_provenance(output: Location) -> dict | None:
    """The provenance of a figures folder, a recording, a stats folder or a selection report
    (its ``provenance``); None when it records none."""
    output = _loc(output)
    p = provenance_path(output)
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if output.suffix == ".json" and isinstance(doc, dict):
        doc = doc.get("provenance")
    return doc if isinstance(doc, dict) else None


def rebuild_command(kind: str, robot: str, out: Location) -> str:
    if kind in ("compare", "report"):
        return f"{CMD} {kind} {out}" + (" --sets A,B" if kind == "compare" else "")
    sub = {"stats": "stats", "figures": "plot", "recording": "record", "selection": "select"}[kind]
    return f"{CMD} {sub} {robot} --out {out}" + (" --method ..." if kind == "selection" else "")


def _kind(output: Location) -> str:
    output = _loc(output)
    if output.suffix == ".rrd":
        return "selection" if output.parent.name == "selection" else "recording"
    if output.suffix == ".json":
        return "selection"
    if output.suffix == ".html":
        return "report"
    return {"stats": "stats", "figures": "figures", "compare": "compare"}.get(output.name, "figures")


def _own_files(output: Location) -> list[Location]:
    """The files that make up ``output`` besides its manifest (what must be listed in it)."""
    from pipeline.datasets.storage import walk_files

    output = _loc(output)
    if output.suffix:  # a recording: the file itself
        return [output] if output.exists() else []
    files = walk_files(output)
    if output.name == "stats":
        return [f for f in files if f.suffix == ".parquet"]
    return [f for f in files if f.name != PROVENANCE and not f.name.startswith(".")]


#: Names of the figures ``plot`` writes: a figures folder without a manifest holding one of
#: them is reported stale (names decide a warning only, never a deletion).
FIGURE_GLOBS = ("dcc_*", "hypersurface_*", "payload_map_*")


def _looks_built(output: Location) -> bool:
    """Without a manifest: does ``output`` hold what a derived command wrote (a recording; stats
    Parquet with dcmap metadata; figures named as :data:`FIGURE_GLOBS`)?"""
    import fnmatch

    files = _own_files(output)
    if output.suffix:
        return bool(files)
    if output.name == "stats":
        return any(_is_dcmap_parquet(f) for f in files)
    return any(fnmatch.fnmatch(f.name, g) for f in files for g in FIGURE_GLOBS)


def _files_problem(out: Location, output: Location, listed: dict, deep: bool, unlisted: bool = True) -> str | None:
    """A file of ``output`` missing, changed, or (``unlisted``) not listed in its manifest ``listed``."""
    for rel, rec in sorted(listed.items()):
        f = out / rel
        if not f.exists():
            return f"{rel} is missing (the command was cut short, or the file was removed)"
        got = file_record(f) if deep else {"bytes": _size(f)}
        if got["bytes"] != rec.get("bytes") or ("crc32" in got and "crc32" in rec and got["crc32"] != rec["crc32"]):
            return f"{rel} differs from its manifest (damaged, or rewritten by a run cut short)"
    for f in _own_files(output) if unlisted else []:
        if _rel(out, f) not in listed:
            return f"{_rel(out, f)} is not in its manifest (left by another run)"
    return None


def _size(path: Location) -> int:
    from pipeline.datasets.storage import ObjectPath

    if isinstance(path, ObjectPath):
        return int((path.info() or {}).get("size") or 0)
    return path.stat().st_size


def stale_reason(output: Location, manifest: Manifest, deep: bool = False, out: Location | None = None) -> str | None:
    """Why ``output`` (a stats or figures folder, a recording) does not belong, whole, to the map
    of ``manifest``; None when it does (or does not exist). Checks its manifest: the map
    fingerprint, every file listed (size; ``deep``, as ``verify`` does, and always for the small
    stats files: the CRC-32 too), no file unlisted, and for stats built with ``--allow-partial``
    the capability parts they read against the map's parts now. ``out``: the map's output
    location (default: the parent of ``output``)."""
    output = _loc(output)
    if not output.exists():
        return None
    root = _loc(out) if out is not None else output.parent
    prov = read_provenance(output)
    if prov is None and not _looks_built(output):
        return None  # nothing of dcmap's here (e.g. a user's file in stats/): absent, not stale
    if prov is None or not prov.get("map_fingerprint"):
        return "has no manifest (built by an older version, or cut short)"
    got, want = prov["map_fingerprint"], map_fingerprint(manifest)
    if got != want:
        return f"built from another map run (fingerprint {got[:12]}, the map's is {want[:12]})"
    if not isinstance(prov.get("files"), dict):
        return "its manifest lists no files (built by an older version)"
    why = _files_problem(root, output, prov["files"], deep or output.name == "stats")
    if why:
        return why
    if isinstance(prov.get("inputs"), dict):
        return inputs_problem(root, manifest, prov["inputs"])
    read = prov.get("map_parts")
    if isinstance(read, list):
        now = sorted(part_names(root / "capability"))
        if now != sorted(read):
            return f"built with --allow-partial from {len(read)} capability parts; the map now has {len(now)}"
    return None


def require_fresh(out: Location, manifest: Manifest, outputs: Sequence[Location]) -> None:
    """Refuse (OutputError, exit 2) the first of ``outputs`` that is stale, naming it and the
    command that rebuilds it."""
    out = _loc(out)
    for o in outputs:
        why = stale_reason(o, manifest, out=out)
        if why:
            cmd = rebuild_command(_kind(o), manifest.robot or "ROBOT", out)
            raise OutputError(f"stale: {why}; rebuild it with `{cmd}`", str(o))


def _worker_log(out: Location) -> str | None:
    """The worker log named in the map manifest of ``out`` (None: none, or a damaged manifest)."""
    try:
        man = Manifest.load(out)
    except OutputError:
        return None
    return man.worker_log if man is not None else None


def recordings(out: Location) -> list[Location]:
    return sorted(_loc(out).glob("*.rrd"))


def _doc(p: Location) -> object:
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def _is_dcmap_parquet(p: Location) -> bool:
    """A Parquet file carrying dcmap's schema metadata (``dcmap.dataset``, ``dcmap.fingerprint``)."""
    from pipeline.datasets.storage import read_parquet_metadata

    try:
        meta = read_parquet_metadata(p).metadata or {}
    except Exception:
        return False
    return b"dcmap.dataset" in meta and b"dcmap.fingerprint" in meta


def _is_dcmap_json(doc: object) -> bool:
    """A derived output's manifest (provenance file) or a selection report carrying one."""
    if isinstance(doc, dict) and isinstance(doc.get("provenance"), dict):
        doc = doc["provenance"]
    return isinstance(doc, dict) and all(k in doc for k in ("map_fingerprint", "settings_hash", "command"))


def _listed(out: Location, files: list[Location]) -> set[str]:
    """Files (relative to ``out``) named by the derived outputs' manifests among ``files``."""
    names: set[str] = set()
    for f in files:
        if f.suffix == ".json":
            doc = _doc(f)
            if _is_dcmap_json(doc):
                assert isinstance(doc, dict)
                report = isinstance(doc.get("provenance"), dict)  # a selection report: names relative to it
                listed = (doc["provenance"] if report else doc).get("files") or {}
                base = f.parent if report else _journal_base(f, doc)  # a journal: relative to its rewrite's folder
                names.update(_rel(out, base / n) if base is not None else n for n in listed if _safe_rel(n))
    return names


def overwrite_plan(out: Location, has_manifest: bool) -> tuple[list[Location], list[Location]]:
    """``(dcmap's files, the others)`` of ``out``, for ``map --overwrite``, which removes only the
    first. A file is dcmap's when it is verifiably so, never by its name alone: a Parquet file
    with dcmap's metadata; the map manifest (``has_manifest``: ``out/manifest.json`` is one) or
    a derived output's manifest; a file listed in one of those; a hidden temporary file
    (``.NAME.tmp-PID``) of a directory that has a dcmap manifest. ``out/.lock`` (held by the
    caller) is in neither list. An unreadable ``manifest.json`` counts as dcmap's (damaged) when
    the directory holds dcmap parts, so that a damaged manifest has a way out."""
    import fnmatch
    from pathlib import Path

    from pipeline.datasets.storage import TEMP_GLOB, walk_files

    out = _loc(out)
    files = [f for f in walk_files(out) if _rel(out, f) != ".lock"]
    listed = _listed(out, files)
    worker_log = _worker_log(out) if has_manifest else None
    if worker_log:
        listed.add(worker_log)  # named in the map manifest
    from concurrent.futures import ThreadPoolExecutor

    def mine(f: Location) -> bool:
        return (
            _rel(out, f) in listed
            or (f.suffix == ".parquet" and _is_dcmap_parquet(f))
            or (f.suffix == ".json" and _is_dcmap_json(_doc(f)))
            or (has_manifest and fnmatch.fnmatchcase(f.name, TEMP_GLOB))
            or (has_manifest and fnmatch.fnmatchcase(f.name, OUTPUT_LOCK.format(command="*")))
        )

    files = [f for f in files if _rel(out, f) != "manifest.json"]  # decided below, once the parts are known
    with ThreadPoolExecutor(1 if isinstance(out, Path) else 16) as ex:  # object stores: footers in parallel
        verdicts = list(ex.map(mine, files))
    ours = [f for f, m in zip(files, verdicts) if m]
    others = [f for f, m in zip(files, verdicts) if not m]
    man = out / "manifest.json"
    if man.exists():
        damaged = _doc(man) is None and any(_rel(out, f).startswith(("capability/", "dcc/")) for f in ours)
        (ours if has_manifest or damaged else others).append(man)
    return ours, others


def named_output(path: str | Location, run: Location, suffix: str, option: str = "--output") -> Location:
    """A named output file of a command reading ``run`` (``record --output``), through the input
    gate: it must end in ``suffix`` (so it never replaces a manifest or a part), and lie in no map
    run folder other than ``run`` (where it would replace another run's outputs)."""
    from pathlib import Path

    from pipeline.datasets.storage import inside_run

    loc = out_location(path, option)
    if loc.suffix != suffix:
        raise OutputError(f"expected a file name ending in {suffix}", str(loc), option)
    holder = inside_run(loc)
    same = holder is not None and (
        holder == run or (isinstance(holder, Path) and isinstance(run, Path) and holder.resolve() == run.resolve())
    )
    if holder is not None and not same:
        raise OutputError(f"is inside another map run folder ({holder}); write it outside any run", str(loc), option)
    return loc


def _previous(out: Location, output: Location) -> set[str]:
    """The files (relative to ``out``) the manifest of ``output`` lists: what its last run wrote."""
    prov = read_provenance(output)
    files = prov.get("files") if _is_dcmap_json(prov) and prov is not None else None
    names = files if isinstance(files, dict) else {}
    return {r for r in names if _safe_rel(r)}


def _safe_rel(r: object) -> bool:
    """``r`` is a path relative to its output's folder that stays inside it (never outside ``out``)."""
    return isinstance(r, str) and not r.startswith("/") and ".." not in r.split("/")


#: A proof by content that a file is dcmap's, for files the datasets layer does not read (a Rerun
#: recording: :func:`pipeline.viz.stream.is_dcmap_recording`), given by the command that writes them.
Owned = Callable[[Location], bool]


def in_the_way(
    out: Location, output: Location, planned: Sequence[Location], owned: Owned | None = None
) -> list[Location]:
    """The files that a rewrite of ``output`` would replace or leave mixed with its own but cannot
    prove are dcmap's: among ``planned`` (the files the command writes) and the files in the output
    folder, those neither listed in its manifest (nor its dcmap manifest itself: a selection
    report), nor journalled by a rewrite cut short (:func:`pending_path`), nor Parquet with
    dcmap's metadata, nor proven dcmap's by ``owned`` (a recording's application id). A user's
    ``check.png``, ``summary.json``,
    ``part-my-experiment-2024.parquet``, ``report.html`` or ``ROBOT.rrd`` is one."""
    out, output = _loc(out), _loc(output)
    prov = read_provenance(output)
    ours = prov is not None and _is_dcmap_json(prov)
    files = prov.get("files") if prov is not None and ours else None
    listed = files if isinstance(files, dict) else {}
    pending = _pending(out, output)
    present = [f for f in planned if f.exists()] + _own_files(output)  # a file output: the file itself
    return [
        f
        for f in dict.fromkeys(present)
        if _rel(out, f) not in pending
        and not _as_listed(f, listed.get(_rel(out, f)))
        and not (ours and f == provenance_path(output))
        and not (f.suffix == ".parquet" and _is_dcmap_parquet(f))
        and not (owned is not None and owned(f))
    ]


def _as_listed(f: Location, rec: object) -> bool:
    """``f`` is listed in its output's manifest (``rec``: its record there, None when not): the
    output's own, damaged or not (its next run repairs it)."""
    return isinstance(rec, dict)


def pending_path(output: Location) -> Location:
    """The journal of a rewrite of ``output`` under way (:func:`rewrite_output`): hidden, beside
    its manifest (``check/.provenance.json.pending.json``), listing the files it is about to write;
    removed once the manifest is written. Left by a run cut short, it proves those files are
    dcmap's, so the same command can replace them."""
    p = provenance_path(output)
    return p.with_name("." + p.name + ".pending.json")


def _journal_folder(out: Location, journal: Location) -> dict[str, str]:
    """``{"folder": F}``: where ``journal`` lies, relative to ``out``, the folder its names are
    relative to (``""``: ``out`` itself; ``selection/``'s journal, whose rewrite runs in that
    folder). Recorded in the journal, so that a reader rooted elsewhere (``map --overwrite`` in the
    run) finds the files it names (:func:`_journal_base`)."""
    o, j = str(out).rstrip("/"), str(journal.parent).rstrip("/")
    return {"folder": "" if j == o else _rel(out, journal.parent)}


def _journal_base(journal: Location, doc: dict) -> Location | None:
    """The folder the names of ``journal`` (its parsed ``doc``) are relative to: its own folder with
    the recorded ``folder`` taken off its end (:func:`_journal_folder`); None for a journal that
    records none (the names are then read as relative to the reader's folder) or a ``folder``
    that does not match where the journal lies."""
    folder = doc.get("folder")
    if not journal.name.endswith(".pending.json") or not isinstance(folder, str) or not _safe_rel(folder):
        return None
    base = journal.parent
    for part in reversed([p for p in folder.split("/") if p]):
        if base.name != part:
            return None
        base = base.parent
    return base


def _pending(out: Location, output: Location) -> set[str]:
    """The files (relative to ``out``) a cut-short rewrite of ``output`` journalled."""
    doc = _doc(pending_path(output))
    names = doc.get("files") if _is_dcmap_json(doc) and isinstance(doc, dict) else None
    files = names if isinstance(names, list) else []
    return {r for r in files if _safe_rel(r)}


@contextmanager
def rewrite_output(
    out: Location, output: Location, prov: dict, planned: Sequence[Location], command: str
) -> Iterator[list[Location]]:
    """The derived-output protocol for one output of ``command`` (``check`` …), as a block: the
    writer's exclusive lock (:func:`output_lock`: a concurrent writer is refused), then
    :func:`rewrite_locked` under it. A storage failure (a full disk, a path taken, an unwritable
    folder) is one line."""
    from pipeline.datasets.storage import storage_error

    out, output = _loc(out), _loc(output)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with output_lock(out, command), rewrite_locked(out, output, prov, planned, command) as written:
            yield written
    except OSError as exc:
        raise storage_error(exc, out) from None


@contextmanager
def rewrite_locked(
    out: Location,
    output: Location,
    prov: dict,
    planned: Sequence[Location],
    command: str,
    *,
    manifest: Callable[[Sequence[Location]], None] | None = None,
    owned: Owned | None = None,
) -> Iterator[list[Location]]:
    """The derived-output protocol for one output of ``command``, for a caller that holds
    :func:`output_lock` already (:func:`rewrite_output`; ``record`` and ``report``, locked by
    :func:`writes_output`; ``select``):

    1. anything in the way that is not dcmap's (:func:`in_the_way`: neither listed in the
       output's manifest nor journalled by a cut-short run of ``command``, nor dcmap's Parquet)
       is one ``error:`` line, nothing touched;
    2. the files about to be written and the old run's files are journalled
       (:func:`pending_path`), before anything is removed;
    3. the old manifest is removed, then the old run's files (those it listed or journalled,
       dcmap's Parquet): from here on a run cut short leaves the output *absent*, never the
       old summary beside the new parts, and its journal lets the same command replace them;
    4. the block writes its files (atomically) and appends them to the list it is given;
    5. the manifest is written last (``manifest(files)``; default :func:`write_output_manifest`
       of ``prov``), naming them with their sizes and CRC-32; then the journal goes.
    """
    from pipeline.datasets.storage import write_json_atomic

    out, output = _loc(out), _loc(output)
    foreign = in_the_way(out, output, planned, owned)
    if foreign:
        _refuse(out, foreign, command)
    journal = pending_path(output)
    pending, mine = _pending(out, output), {_rel(out, f) for f in planned}
    old = [
        out / r for r in sorted(_previous(out, output) | (pending - mine))
    ]  # listed, or journalled and not made again
    old += [f for f in ([] if output.suffix else _own_files(output)) if f.suffix == ".parquet"]
    journal.parent.mkdir(parents=True, exist_ok=True)
    files = pending | mine | {_rel(out, f) for f in old}
    write_json_atomic({**prov, "files": sorted(files), **_journal_folder(out, journal)}, journal)  # before any removal
    drop_output_manifest(output)
    for f in dict.fromkeys(old):
        f.unlink(missing_ok=True)
    written: list[Location] = []
    yield written
    if manifest is None:
        write_output_manifest(out, output, prov, written)
    else:
        manifest(written)
    journal.unlink(missing_ok=True)


def remove_files(out: Location, files: Sequence[Location]) -> None:
    """Remove ``files`` (dcmap's, :func:`overwrite_plan`), then the local folders they leave empty."""
    from pathlib import Path

    from pipeline.datasets.storage import ObjectPath

    out = _loc(out)
    if isinstance(out, ObjectPath):
        if files:
            out.fs.rm([cast(ObjectPath, f).key for f in files])  # batched deletes (s3fs: 1 000 a request)
        return
    for f in files:
        f.unlink(missing_ok=True)
    if isinstance(out, Path):
        for d in sorted({f.parent for f in files if isinstance(f, Path)}, key=lambda p: -len(p.parts)):
            while d != out and d.is_dir() and not any(d.iterdir()):
                d.rmdir()
                d = d.parent


def problems(out: Location, manifest: Manifest, stats_settings_hash: str | None = None) -> list[str]:
    """Problems of the derived outputs of ``out`` (for ``verify``): stale or unstamped outputs,
    and a ``stats/`` built with other ``[stats]`` settings than ``stats_settings_hash``."""
    out = _loc(out)
    robot = manifest.robot or "ROBOT"
    found = [p for p in (out / "stats", out / "figures", out / "compare") if p.is_dir()] + recordings(out)
    found += [out / REPORT] if (out / REPORT).exists() else []
    msgs = []
    for o in found:
        why = stale_reason(o, manifest, deep=True, out=out)
        if why:
            msgs.append(f"{o}: stale derived output: {why}; rebuild it with `{rebuild_command(_kind(o), robot, out)}`")
    st = out / "stats"
    other = stats_settings_problem(out, robot, stats_settings_hash)
    if other and not any(m.startswith(f"{st}:") for m in msgs):
        msgs.append(other)
    msgs += _leftover_problems(out) + _other_run_problems(out)
    reports: list[Location] = sorted((out / "selection").glob("*.json")) if (out / "selection").is_dir() else []
    for j in [j for j in reports if not j.name.startswith(".")]:  # not the journal of a `select` cut short
        why = _selection_problem(j, manifest)
        if why:
            msgs.append(f"{j}: {why}; rebuild it with `{rebuild_command('selection', robot, out)}`")
    return msgs


def stats_settings_problem(out: Location, robot: str, stats_settings_hash: str | None) -> str | None:
    """The line saying that ``out/stats`` was built with ``[stats]`` settings other than those
    whose hash is ``stats_settings_hash`` (the config's: ``stats --config OTHER.toml``), or None
    (no stats, no hash to compare, or the same settings). Not stale (the stats are whole and built
    from this run's parts), but not the config's: ``verify`` reports it, ``query`` warns."""
    st = _loc(out) / "stats"
    prov = (read_provenance(st) or {}) if stats_settings_hash and st.is_dir() else {}
    if not prov.get("settings_hash") or prov["settings_hash"] == stats_settings_hash:
        return None
    return (
        f"{st}: built with [stats] settings other than the config's; "
        f"rebuild it with `{rebuild_command('stats', robot, _loc(out))}`"
    )


def _leftover_problems(out: Location) -> list[str]:
    """Temporary files that a killed command left in ``out`` (its next run removes them)."""
    from pipeline.datasets.storage import TEMP_GLOB

    msgs = []
    for folder in (out / "stats", out / "figures", out / "selection"):
        for t in sorted(folder.glob(TEMP_GLOB)) if folder.is_dir() else []:
            msgs.append(f"{t}: leftover temporary file of a killed command (removed by its next run)")
    for t in sorted(out.glob(".*.rrd.tmp-*")):
        msgs.append(f"{t}: leftover temporary file of a killed `record` (removed by its next run)")
    sel = out / "selection"  # a select cut short: no report says so (the report is its manifest), its journal does
    for j in sorted(sel.glob(".*.json.pending.json")) if sel.is_dir() else []:
        msgs.append(f"{j}: a `select` was cut short: its selection is absent until it runs again (which replaces it)")
    return msgs


def _selection_problem(j: Location, manifest: Manifest) -> str | None:
    """Why the selection report ``j`` is stale (unreadable, another map, files changed), or None."""
    try:
        doc = json.loads(j.read_text())
    except (OSError, ValueError):
        return "unreadable selection report"
    prov = (doc.get("provenance") or {}) if isinstance(doc, dict) else {}
    fp = prov.get("map_fingerprint")
    why = None
    if fp != map_fingerprint(manifest):
        why = "records no map fingerprint" if not fp else "built for another map config (fingerprint differs)"
    elif isinstance(prov.get("files"), dict):
        why = _files_problem(j.parent, j.parent / "-", prov["files"], deep=True, unlisted=False)
    return None if why is None else f"stale derived output: {why}"


def _other_run_problems(out: Location) -> list[str]:
    """A ``compare/`` part of two runs whose second run (``dcmap.other_run``) now holds another
    map than the one it was compared with (``dcmap.other_fingerprint``)."""
    import pyarrow.parquet as pq

    msgs = []
    parts: list[Location] = sorted((out / "compare").glob("part-*.parquet")) if (out / "compare").is_dir() else []
    for p in parts:
        try:
            with open_input(p) as src:
                meta = pq.read_schema(src).metadata or {}
        except Exception:
            continue
        other, fp = meta.get(b"dcmap.other_run"), meta.get(b"dcmap.other_fingerprint")
        if other is None or fp is None:
            continue
        loc = _loc(other.decode())
        man = Manifest.load(loc) if loc.is_dir() else None
        if man is None or man.fingerprint != fp.decode():
            why = "is gone" if man is None else "holds another map run now"
            msgs.append(
                f"{p}: stale derived output: the compared run {loc} {why}; "
                f"rebuild it with `{CMD} compare {out} {loc} --sets A,B`"
            )
    return msgs


# ---------------------------------------------------------------------------------------------
# Partial runs


def completeness(out: Location, manifest: Manifest) -> tuple[int, int | None]:
    """(complete capability parts on disk, planned parts or None when the manifest does not say)."""
    done = len(part_names(_loc(out) / "capability"))
    return done, manifest.parts


def partial_line(out: Location, manifest: Manifest) -> str:
    """``the map run is 'interrupted': 7 of 40 parts complete (17 %)``."""
    done, total = completeness(out, manifest)
    status = manifest.status
    frac = f"{done} of {total} parts complete ({100 * done / total:.0f} %)" if total else f"{done} parts on disk"
    return f"the map run is {status!r}, not complete: {frac}"


def require_rows(out: Location, command: str) -> None:
    """Refuse (one line, exit 2) to draw a map without a single capability row (a task-space map
    that reached no target pose), read from the parts' footers: nothing to ``command``."""
    from pipeline.datasets.storage import read_parquet_metadata

    out = _loc(out)
    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    if sum(read_parquet_metadata(p).num_rows for p in parts) == 0:
        raise OutputError(
            f"the map has no capability rows (a task-space map that reached no target pose): nothing to {command}; "
            f"`{CMD} voxels ROBOT --out {out}` draws what was reached",
            str(out / "capability"),
        )


def require_complete(out: Location, allow_partial: bool = False) -> tuple[Manifest, str | None]:
    """The manifest of the map in ``out`` and, for an incomplete run allowed by
    ``allow_partial``, the warning to print. An incomplete run without ``allow_partial`` is an
    OutputError (exit 2) saying how complete it is and both ways out."""
    out = _loc(out)
    man = Manifest.load(out) if out.is_dir() else None
    if man is None:
        raise OutputError(
            f"no map output here (manifest.json missing); run `{CMD} map ROBOT --out DIR` first", str(out)
        )
    if man.complete:
        return man, None
    line = partial_line(out, man)
    if not allow_partial:
        raise OutputError(
            f"{line}; run the same `map` command again to finish it, or pass --allow-partial", str(out), "manifest.json"
        )
    return man, (
        f"warning: {out}: {line}; using the parts on disk (--allow-partial): the result covers those parts only. "
        "No action needed if that is what you want; otherwise run the same `map` command again to finish it"
    )

"""The map manifest (``OUT/manifest.json``) as a typed record: :class:`Manifest`.

A map run writes it first (status ``running``: what it maps, with what, where), rewrites it with
the checksums of the parts written so far, and last with ``complete`` (or ``interrupted`` /
``failed``) and the timings. Every reader goes through :meth:`Manifest.load`, which wraps
:func:`pipeline.datasets.storage.read_manifest` (a ``manifest.json`` that is not JSON, not an
object or not dcmap's is an :class:`~pipeline.errors.OutputError`) and checks the JSON type of
every known key (one line naming the key and what was expected).

**Version.** The manifest has no version of its own: its layout is part of the output's layout,
whose version is ``schema_version`` (:data:`pipeline.SCHEMA_VERSION`, also in every Parquet
part's metadata). A change that an older reader cannot read (a key renamed, removed or given
another meaning) bumps :data:`pipeline.SCHEMA_VERSION`, and outputs of another schema are refused
with the rebuild hint. A new *optional* key needs no bump: it is a field with a default of None
here, which older manifests load without, and an older dcmap keeps it (below).

**Round trip.** Keys this version does not know (written by a newer or older dcmap) are kept in
:attr:`Manifest.extra` and written back as they were; a known key is written back when it was
present (even as ``null``) or has been set since. So ``Manifest.load(out).save(out)`` rewrites the
same JSON content. The JSON is written as before (sorted keys, :mod:`pipeline.jsonio`), so outputs
of earlier runs keep working.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from pipeline.datasets.storage import Location, read_manifest, write_json_atomic
from pipeline.errors import OutputError

#: Status of a map run: written first, then one of the three ends (a SIGKILLed client leaves
#: ``running``, which the next run detects as stale through the run lock).
STATUSES = ("running", "complete", "interrupted", "failed")

_JSON_TYPES: dict[str, tuple[type, ...]] = {
    "str": (str,),
    "int": (int,),
    "float": (int, float),
    "dict": (dict,),
    "list": (list,),
}
_EXPECTED = {"str": "a string", "int": "an integer", "float": "a number", "dict": "an object", "list": "a list"}


def _kind(f: dataclasses.Field) -> str:
    """The JSON kind a plain field holds, from its annotation's first type (``dict[...] | None`` → dict)."""
    return str(f.type).split("|")[0].strip().split("[")[0]


R = TypeVar("R", bound="_Record")


class _Record:
    """Shared load/dump of :class:`Manifest` and :class:`GridInfo`: known keys typed, unknown keys in
    ``extra``; a known key is dumped when it is not None or was present when loaded."""

    #: Keys that must be present (and not null).
    REQUIRED: ClassVar[tuple[str, ...]] = ()
    #: Keys that hold a record of their own.
    NESTED: ClassVar[dict[str, type[_Record]]] = {}
    extra: dict[str, Any]
    _loaded: frozenset[str]

    @classmethod
    def _fields(cls) -> list[dataclasses.Field]:
        return [f for f in dataclasses.fields(cls) if f.name not in ("extra", "_loaded")]  # type: ignore[arg-type]

    @classmethod
    def _values(cls, doc: dict, where: str, key_prefix: str = "") -> dict[str, Any]:
        values: dict[str, Any] = {}
        for f in cls._fields():
            if f.name not in doc:
                if f.name in cls.REQUIRED:
                    raise OutputError(f"not a dcmap manifest: key {key_prefix}{f.name!r} missing", where)
                continue
            v = doc[f.name]
            kind = "dict" if f.name in cls.NESTED else _kind(f)
            if v is None and f.name not in cls.REQUIRED:
                values[f.name] = None
                continue
            if not isinstance(v, _JSON_TYPES[kind]) or (kind in ("int", "float") and isinstance(v, bool)):
                raise OutputError(
                    f"key {key_prefix}{f.name!r}: expected {_EXPECTED[kind]}, got {type(v).__name__}; "
                    "if this is a dcmap output, map it again with --overwrite",
                    where,
                )
            values[f.name] = v
        return values

    @classmethod
    def from_dict(cls: type[R], doc: dict, where: str = "manifest.json", key_prefix: str = "") -> R:
        """The record of the parsed JSON ``doc`` (an :class:`OutputError` naming ``where`` and the
        key for a known key missing or of the wrong type); unknown keys go to ``extra``."""
        values = cls._values(doc, where, key_prefix)
        for name, kind in cls.NESTED.items():
            if isinstance(values.get(name), dict):
                values[name] = kind.from_dict(values[name], where, f"{key_prefix}{name}.")
        known = {f.name for f in cls._fields()}
        extra = {k: v for k, v in doc.items() if k not in known}
        return cls(**values, extra=extra, _loaded=frozenset(values))  # type: ignore[call-arg]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: unknown keys as loaded, then every known key that is set or was loaded."""
        out = dict(self.extra)
        for f in self._fields():
            v = getattr(self, f.name)
            if v is not None or f.name in self._loaded or f.name in self.REQUIRED:
                out[f.name] = v.to_dict() if isinstance(v, _Record) else v
        return out


@dataclass(kw_only=True)
class GridInfo(_Record):
    """The manifest's ``grid``: what was mapped. Task-space maps (``kind = "task"``) add the voxel,
    orientation, chunk and branch counts (None for a joint-space grid)."""

    REQUIRED: ClassVar[tuple[str, ...]] = ()
    #: ``sets`` | ``ranges`` | ``random`` | ``file`` (joint space) or ``task`` (target poses).
    kind: str | None = None
    #: configurations of a joint grid, or target poses (voxels × orientations) of a task grid.
    size: int | None = None
    #: task grids: voxels (positions) of the grid.
    voxels: int | None = None
    #: task grids: orientations per voxel.
    orientations: int | None = None
    #: task grids: chunks of whole voxels (tasks per actuator set).
    chunks: int | None = None
    #: task grids: B, the most IK branches a target can have (config id = pose id × B + branch).
    problems_per_target: int | None = None
    extra: dict[str, Any] = field(default_factory=dict, repr=False)
    _loaded: frozenset[str] = field(default=frozenset(), repr=False, compare=False)


@dataclass(kw_only=True)
class Manifest(_Record):
    """A map output's ``manifest.json``: one typed field per key (times are local ISO 8601,
    ``%Y-%m-%dT%H:%M:%S%z``; durations in s). Fields other than the four every manifest has
    (:data:`pipeline.datasets.storage.MANIFEST_KEYS`) are None when an older run did not write them."""

    REQUIRED: ClassVar[tuple[str, ...]] = ("status", "fingerprint", "schema_version", "options")
    NESTED: ClassVar[dict[str, type[_Record]]] = {"grid": GridInfo}

    # -- written first (status "running"), by pipeline.jobs.protocol.running_manifest
    #: one of :data:`STATUSES`.
    status: str
    #: sha256 of what changes the numbers (:meth:`pipeline.model.config.RunConfig.fingerprint`);
    #: every part's metadata carries it, and a run of another fingerprint is refused.
    fingerprint: str
    #: version of the output's layout (:data:`pipeline.SCHEMA_VERSION`): the manifest's version too.
    schema_version: int
    #: the map options that must match on resume: ``actuator_sets`` (list), ``chunk``
    #: (configurations, or target poses, per task), ``velocity`` (bool), ``columns`` (full | summary).
    options: dict[str, Any]
    #: the fingerprint's parts (token hashes of the compute code, ``compute_version``, inputs).
    fingerprint_parts: dict[str, str] | None = None
    #: the robot's name.
    robot: str | None = None
    #: absolute path of the run config (TOML) the map read.
    config: str | None = None
    #: what the map read (:func:`pipeline.jobs.resume.inputs`): config tables, file hashes, code.
    inputs: dict[str, Any] | None = None
    #: what was mapped.
    grid: GridInfo | None = None
    #: dcmap's version (recorded, not hashed).
    version: str | None = None
    #: the git commit of dcmap's source, or "unknown".
    git_commit: str | None = None
    #: versions of the numeric packages (pin, numpy, polars, pyarrow, dask, distributed, rerun-sdk).
    packages: dict[str, str] | None = None
    #: when the run started (local time).
    started: str | None = None
    #: the output location (local path or URL).
    out: str | None = None
    #: planned parts: tasks (grid chunks × actuator sets).
    parts: int | None = None
    #: ``dataset/part-….parquet`` → its checksum record (``crc32``, and ``md5`` on an object store),
    #: checked on resume and by ``verify``; rewritten every :data:`pipeline.jobs.protocol.CHECKPOINT_S`.
    checksums: dict[str, dict[str, str]] | None = None
    #: the local workers' log file (relative to the output), when the run had local workers.
    worker_log: str | None = None
    #: the config's warnings (one line each), when it had any.
    warnings: list[str] | None = None
    #: facts worth keeping with the run (one line each), written with ``warnings``.
    notes: list[str] | None = None
    # -- written at the end
    #: when the run completed (local time).
    finished: str | None = None
    #: wall time of the run, s.
    seconds: float | None = None
    #: rows per dataset (``capability``: configurations × actuator sets) of a complete joint map.
    rows: dict[str, int] | None = None
    #: parts this run wrote (the others were kept from an earlier run: resume).
    parts_written_this_run: int | None = None
    #: capability rows per second of this run (null when it took no time).
    rate_cfg_per_s: float | None = None
    #: task-space maps: targets, reached_targets, solutions, ik_seconds, collision_seconds, dce_seconds (s) of this run.
    taskspace_this_run: dict[str, float] | None = None
    #: status "interrupted": the complete parts in the store when the run stopped.
    parts_complete: int | None = None
    #: status "failed": the reason, one line (at most 300 characters).
    failure: str | None = None
    #: keys this dcmap does not know, kept as loaded (written back unchanged).
    extra: dict[str, Any] = field(default_factory=dict, repr=False)
    _loaded: frozenset[str] = field(default=frozenset(), repr=False, compare=False)

    @classmethod
    def load(cls, out: Location) -> Manifest | None:
        """The manifest of the map output ``out``; None when it has none. Not JSON, not an object,
        not dcmap's, or a key of the wrong type: :class:`OutputError` (one line)."""
        doc = read_manifest(out)
        return None if doc is None else cls.from_dict(doc, str(out / "manifest.json"))

    def save(self, out: Location) -> None:
        """Write ``out/manifest.json`` atomically (temp + fsync + rename locally, one PUT on an object store)."""
        write_json_atomic(self.to_dict(), out / "manifest.json")

    def same_run(self, fingerprint: str, options: dict) -> bool:
        """This manifest's run is the one asked for: same fingerprint and options (resume)."""
        return self.fingerprint == fingerprint and self.options == options

    @property
    def complete(self) -> bool:
        return self.status == "complete"

    @property
    def is_task_map(self) -> bool:
        """A task-space map (``[grid] kind = "task"``, :mod:`pipeline.jobs.taskspace`)."""
        return self.grid is not None and self.grid.kind == "task"

    @property
    def actuator_sets(self) -> list[str]:
        """The actuator sets the run mapped (``options.actuator_sets``; empty if not recorded)."""
        return list(self.options.get("actuator_sets") or [])

    def robot_config(self) -> tuple[str, str]:
        """(robot name, config path) of the run, to load its config again
        (:func:`pipeline.model.config.load_config`); every map writes both."""
        if self.robot is None or self.config is None:
            raise OutputError("names no robot or config (written by an older dcmap): map it again", "manifest.json")
        return self.robot, self.config

    @property
    def config_tables(self) -> dict[str, Any]:
        """The config tables the map read, as parsed (``inputs.config``; empty if not recorded)."""
        return dict((self.inputs or {}).get("config") or {})

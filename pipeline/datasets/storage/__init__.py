"""Output locations and their I/O, one module per concern (all names re-exported here).

- :mod:`~pipeline.datasets.storage.location`: what ``--out`` means (:func:`out_location`: a local
  path, ``file://`` or an object-store URL; any other scheme refused), the default output folder
  (:func:`default_out`) and the layout of an output (:data:`DATASETS`, :func:`part_name`).
- :mod:`~pipeline.datasets.storage.objects`: the object stores: :class:`ObjectPath`, a pathlib-like
  handle over fsspec; one client per scheme and store environment; the one-PUT upload;
  :func:`download`.
- :mod:`~pipeline.datasets.storage.atomic`: the one atomic write of every writer
  (:func:`atomic_file`, :func:`write_bytes_atomic`, :func:`write_atomic`, :func:`write_json_atomic`:
  temporary file and rename, or one PUT), the checksums of what was written
  (:func:`checksum_problem`), the cleaning of killed runs' temporary files, :func:`fsync_dir`,
  :func:`check_writable`.
- :mod:`~pipeline.datasets.storage.lock`: the run lock (:func:`run_lock`: a kernel ``flock``
  locally, a leased lock object on an object store) and the readers' lock against
  ``map --overwrite`` (:func:`reads_output`, :func:`overwrite_lock`).
- :mod:`~pipeline.datasets.storage.reading`: reading an output: the listing of its parts
  (:func:`part_listing`), its manifest (:func:`read_manifest`), Parquet footers, columns and parts
  (:func:`read_parquet_metadata`, :func:`read_columns`, :func:`scan_parts`), and whether a part is
  complete (:func:`part_problem`, :func:`load_part`).
- :mod:`~pipeline.datasets.storage.errors`: failures of the storage as one-line
  :class:`~pipeline.errors.OutputError` with the advice that fits their cause
  (:func:`storage_error`), and the entry points' decorator that routes them
  (:func:`storage_errors`).

The modules read their tunables (:data:`STREAM_UPLOAD`, :data:`UPLOAD_PART`, …) from their own
namespace: to change one in a test, patch it on its module (``storage.atomic``), not here.
"""

from pipeline.datasets.storage.atomic import (
    COMPRESSION,
    STREAM_UPLOAD,
    TEMP_GLOB,
    UPLOAD_PART,
    atomic_file,
    check_writable,
    checksum_problem,
    clean_dead_temps,
    clean_temp_files,
    file_crc32,
    fsync_dir,
    temp_owner_alive,
    write_atomic,
    write_bytes_atomic,
    write_json_atomic,
)
from pipeline.datasets.storage.errors import STORAGE_PACKAGES, F, is_storage_failure, storage_error, storage_errors
from pipeline.datasets.storage.location import (
    DATASETS,
    OUTPUTS,
    Location,
    default_out,
    inside_run,
    local_out,
    out_location,
    part_name,
)
from pipeline.datasets.storage.lock import LOCK_LEASE_S, RunLock, overwrite_lock, reads_output, run_lock, target_of
from pipeline.datasets.storage.objects import SCHEMES, STORE_ENV_PREFIXES, ObjectPath, download
from pipeline.datasets.storage.reading import (
    FOOTER_SAMPLE,
    MANIFEST_KEYS,
    collect_columns,
    is_map_manifest,
    load_part,
    open_input,
    part_complete,
    part_listing,
    part_names,
    part_problem,
    part_sizes,
    read_columns,
    read_manifest,
    read_parquet,
    read_parquet_metadata,
    read_schema,
    scan_parts,
    walk_files,
)

__all__ = [
    "COMPRESSION",
    "DATASETS",
    "F",
    "FOOTER_SAMPLE",
    "LOCK_LEASE_S",
    "MANIFEST_KEYS",
    "OUTPUTS",
    "SCHEMES",
    "STORAGE_PACKAGES",
    "STORE_ENV_PREFIXES",
    "STREAM_UPLOAD",
    "TEMP_GLOB",
    "UPLOAD_PART",
    "Location",
    "ObjectPath",
    "RunLock",
    "atomic_file",
    "check_writable",
    "checksum_problem",
    "clean_dead_temps",
    "clean_temp_files",
    "collect_columns",
    "default_out",
    "inside_run",
    "local_out",
    "download",
    "file_crc32",
    "fsync_dir",
    "is_map_manifest",
    "is_storage_failure",
    "load_part",
    "open_input",
    "out_location",
    "overwrite_lock",
    "part_complete",
    "part_listing",
    "part_name",
    "part_names",
    "part_problem",
    "part_sizes",
    "read_columns",
    "read_manifest",
    "read_parquet",
    "read_parquet_metadata",
    "read_schema",
    "reads_output",
    "run_lock",
    "scan_parts",
    "storage_error",
    "storage_errors",
    "target_of",
    "temp_owner_alive",
    "walk_files",
    "write_atomic",
    "write_bytes_atomic",
    "write_json_atomic",
]

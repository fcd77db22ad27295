"""A Rerun recording being written: the stream and the entity paths logged to it.

The stages of a recording (:mod:`pipeline.viz.clouds`, :mod:`~pipeline.viz.arrows`,
:mod:`~pipeline.viz.curves`, :mod:`~pipeline.viz.series`, :mod:`~pipeline.viz.hypersurfaces`)
log through a :class:`Stream`, which remembers every entity path it was given: the
:class:`RecordSummary` lists them.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.datasets.storage import Location
from pipeline.viz.sampling import Sample

if TYPE_CHECKING:
    from pathlib import Path

    from rerun import AsComponents, ComponentColumn, RecordingStream

#: Name of the timeline of a map recording: the configuration id.
TIMELINE = "config"
#: The Rerun application id of every recording dcmap writes (``rr.RecordingStream(APPLICATION_ID, ...)``).
APPLICATION_ID = "dcmap"


def open_recording(
    tmp: Path, recording_id: str, *, path: Location, blueprint: Any = None, what: str = "the recording"
) -> RecordingStream:
    """A dcmap recording stream (:data:`APPLICATION_ID`, ``recording_id``) saving to ``tmp``, the
    temporary file of ``path`` (:func:`pipeline.datasets.storage.atomic_file`), with the default
    ``blueprint`` if given: the one way every recording of dcmap starts. OutputError naming
    ``path`` (one line, exit 2) when the file cannot be written."""
    import rerun as rr

    from pipeline.errors import OutputError

    try:
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id, send_properties=False)
        rec.save(str(tmp), default_blueprint=blueprint)
    except OSError as exc:
        raise OutputError(f"cannot write {what} ({exc})", str(path)) from None
    return rec


def is_dcmap_recording(path: Location) -> bool:
    """Whether ``path`` is a Rerun recording dcmap wrote, by its content: an ``.rrd`` whose
    recording stores all carry :data:`APPLICATION_ID` (Rerun's own reader, ``rerun.chunk.RrdReader``,
    which lists the store entries; a recording on an object store is copied to a temporary local
    file first). An older dcmap's recording without a manifest is one; a user's own recording
    (another application id) or a file that is not a recording is not. The output protocol's proof
    by content for recordings (:func:`pipeline.datasets.derived.in_the_way`'s ``owned``), as
    dcmap's metadata is for Parquet."""
    import tempfile
    from pathlib import Path

    from pipeline.datasets.storage import download

    if path.suffix != ".rrd" or not path.is_file():
        return False
    with tempfile.TemporaryDirectory(prefix="dcmap-rrd-") as tmp:
        try:
            local = path if isinstance(path, Path) else download(path, Path(tmp) / "r.rrd")
            from rerun.chunk import RrdReader

            stores = RrdReader(str(local)).recordings()
        except Exception:  # unreadable, not a recording, or damaged: not provably dcmap's
            return False
    return bool(stores) and all(s.application_id == APPLICATION_ID for s in stores)


@dataclass
class RecordSummary:
    path: Location
    configs: int
    sets: list[str]
    entities: list[str]
    seconds: float
    sample: Sample | None = None
    #: note lines for stderr (e.g. visual meshes missing: the kinematic frames drawn instead)
    notes: tuple[str, ...] = ()


@dataclass
class Stream:
    """A ``rerun.RecordingStream`` and the entity paths logged to it (:attr:`entities`)."""

    rec: Any
    entities: set[str] = field(default_factory=set)

    def log(self, path: str, obj: AsComponents, static: bool = False) -> None:
        """``rec.log(path, obj)``: one row (``static``: for every time)."""
        self.entities.add(path)
        self.rec.log(path, obj, static=static)

    def send(self, path: str, times: np.ndarray, cols: Iterable[ComponentColumn]) -> None:
        """``rec.send_columns``: one row per value of ``times`` on the ``config`` timeline."""
        import rerun as rr

        self.entities.add(path)
        self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=times)], columns=cols)

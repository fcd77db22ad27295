"""A robot's description: the URDF text its Pinocchio model is built from, and the file it came from.

The ``[robot]`` table of a config names ``urdf = "arm.urdf"`` (the file's bytes are the text) or
``mjcf = "arm.xml"`` without ``urdf`` (the text is the URDF that
:func:`pipeline.model.mjcf.read_mjcf` derives from the MJCF, held in memory: nothing is written
when a config loads). Everything that reads the robot's description reads it here, through the
:class:`Description` of :attr:`pipeline.model.robot.Robot.description`: the workers (the same
bytes, :class:`pipeline.jobs.job.RobotSpec`), the collision geometry (coal), the recording's
visual meshes, the run fingerprint and the resume check (:attr:`Description.sha256`, of the
file's own bytes: the URDF, or the MJCF).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, kw_only=True)
class Description:
    """The URDF text of a robot and its origin.

    Attributes:
        kind: ``"urdf"`` (``xml`` is the file's bytes) or ``"mjcf"`` (``xml`` is derived from the
            MJCF file in memory).
        file: the file read (resolved path): the URDF, or the MJCF.
        xml: the URDF text (bytes, as Pinocchio and :mod:`pipeline.model.urdf_load` read it).
        sha256: hex sha256 of ``file``'s bytes as read (the fingerprint's item ``kind``).
    """

    kind: str
    file: Path
    xml: bytes
    sha256: str

    @property
    def base(self) -> Path:
        """The folder that relative mesh paths of the URDF text resolve against (the file's)."""
        return self.file.parent

    @property
    def text(self) -> str:
        """The URDF text as a string, for the parsers that take one (coal's geometry): the bytes as
        UTF-8, or, for a file in another encoding it declares (ISO-8859-1, UTF-16: the input gate
        reads those, :func:`pipeline.model.urdf_tree.read_urdf_bytes`), the document as parsed, as
        :func:`pipeline.model.urdf_load.parse_urdf` gives it to Pinocchio."""
        try:
            return self.xml.decode("utf-8")
        except UnicodeDecodeError:
            import xml.etree.ElementTree as ET

            return ET.tostring(ET.fromstring(self.xml), encoding="unicode")

    @property
    def label(self) -> str:
        """``URDF <file>`` or ``MJCF <file>``: how messages and the resume check name the file."""
        return f"{self.kind.upper()} {self.file}"

    @property
    def in_memory(self) -> bool:
        """True when the URDF text exists in memory only (derived from an MJCF file)."""
        return self.kind != "urdf"


def urdf_description(file: Path, xml: bytes) -> Description:
    """The :class:`Description` of URDF file ``file`` whose bytes are ``xml``."""
    return Description(kind="urdf", file=file, xml=xml, sha256=hashlib.sha256(xml).hexdigest())


def derived_description(kind: str, file: Path, source: bytes, urdf: str) -> Description:
    """The :class:`Description` of the URDF text ``urdf`` derived from file ``file`` (of ``kind``,
    e.g. ``"mjcf"``) whose bytes are ``source``."""
    return Description(kind=kind, file=file, xml=urdf.encode("utf-8"), sha256=hashlib.sha256(source).hexdigest())

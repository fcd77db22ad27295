"""Commands: statistical hypersurfaces, Rerun recordings, figures (stats, record, plot, show)."""

from __future__ import annotations

from . import app  # noqa: F401

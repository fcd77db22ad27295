"""Commands: validation of finished outputs (verify)."""

from __future__ import annotations

from . import app  # noqa: F401

"""Commands: actuator selection (select)."""

from __future__ import annotations

from . import app  # noqa: F401

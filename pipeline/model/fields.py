"""Validators of config tables: each checks one key of one table and, on a bad value, raises one
:class:`~pipeline.errors.ConfigError` naming the file, the dotted key (``stats.rays``) and what the
key accepts. The table parsers (:mod:`pipeline.model.config`, :mod:`pipeline.model.stats_config`,
:mod:`pipeline.model.selection_config`) are built from them, so that every table reports an unknown
key, a misspelt choice and a wrong type in the same words."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from pipeline.errors import ConfigError


def unknown_key(t: dict, accepted: Iterable[str]) -> tuple[str, str] | None:
    """The first key of ``t`` not in ``accepted`` and the message that names it and the accepted
    keys, or None when every key is accepted."""
    keys = tuple(accepted)
    for k in t:
        if k not in keys:
            return k, f"unknown key {k!r}; accepted: {', '.join(keys)}"
    return None


def table(t: Any, name: str, accepted: Iterable[str], src: str) -> dict:
    """``t`` (the table ``[name]``; absent: ``{}``) as a dict whose keys are all in ``accepted``;
    else ConfigError naming the first unknown key (``name.key``) and the accepted ones."""
    if t is None:
        return {}
    if not isinstance(t, dict):
        raise ConfigError(f"expected a table [{name}]", src, name)
    bad = unknown_key(t, accepted)
    if bad is not None:
        raise ConfigError(bad[1], src, f"{name}.{bad[0]}")
    return t


def choice(t: dict, key: str, accepted: tuple[str, ...], src: str, name: str) -> str:
    """``t[key]`` (default: the first of ``accepted``), one of ``accepted``."""
    v = t.get(key, accepted[0])
    if not isinstance(v, str) or v not in accepted:
        raise ConfigError(f"expected one of {', '.join(map(repr, accepted))}, got {v!r}", src, f"{name}.{key}")
    return v


def integer(t: dict, key: str, src: str, name: str, *, default: int, low: int, high: int | None = None) -> int:
    """``t[key]`` (default ``default``): an integer in [low, high] (no upper bound when None)."""
    v = t.get(key, default)
    ok = isinstance(v, int) and not isinstance(v, bool) and v >= low and (high is None or v <= high)
    if not ok:
        span = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ConfigError(f"expected an integer {span}, got {v!r}", src, f"{name}.{key}")
    return v


def is_number(v: object) -> bool:
    """A finite int or float (not a bool)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def string(t: dict, key: str, src: str, name: str, *, default: str, empty: bool = True) -> str:
    """``t[key]`` (default ``default``): a string (non-empty unless ``empty``)."""
    v = t.get(key, default)
    if not isinstance(v, str) or (not empty and not v):
        raise ConfigError(f"expected a {'' if empty else 'non-empty '}string, got {v!r}", src, f"{name}.{key}")
    return v

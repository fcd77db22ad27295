"""What differs between a directory's run and the run asked for: the reason a resume is refused.

The manifest stores, besides the fingerprint, what the map reads (:func:`inputs`): the config
tables the map uses (as parsed), a hash per file (URDF, catalogue, grid file), the package
version and a hash of the code. A refused resume then names what changed (``cfg.toml:
grid.seed (was 1, now 2)``, ``URDF … changed``, ``the code version``) and which option differs
(``option --actuators (was original,half, now original)``), instead of "a different run".
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pipeline.datasets.manifest import Manifest
    from pipeline.model.config import RunConfig

#: manifest option -> the command-line option that sets it.
OPTION_FLAGS = {
    "actuator_sets": "--actuators",
    "chunk": "--chunk",
    "velocity": "--velocity/--no-velocity",
    "columns": "--columns",
}


def _h(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def inputs(cfg: RunConfig) -> dict:
    """What the map of ``cfg`` (a RunConfig) reads: ``config`` (its tables, as parsed),
    ``files`` (short sha256 per URDF or MJCF, catalogue, grid file), ``compute_version`` and ``code``
    (the package version is in the manifest, not among what must match)."""
    from pipeline import COMPUTE_VERSION
    from pipeline.model.config import MAP_KEYS, code_hash

    desc = cfg.robot.description
    files = {desc.label: desc.sha256[:16]}  # the URDF's (or the MJCF's) bytes as read
    if cfg.robot.catalog is not None:
        files[f"catalogue {cfg.robot.catalog.path}"] = _h(Path(cfg.robot.catalog.path).read_bytes())
    if cfg.grid.kind == "file":
        files[f"grid file {cfg.grid.path}"] = _h(Path(cfg.grid.path).read_bytes())
    config = {t: cfg.written(t) for t in MAP_KEYS}
    return {
        "config_path": str(cfg.path),
        "config": config,
        "files": files,
        "compute_version": COMPUTE_VERSION,
        "code": code_hash()[:16],
    }


def _show(v: Any) -> str:  # a config value (TOML)
    if isinstance(v, list):
        return ",".join(map(str, v))
    text = json.dumps(v, default=str) if isinstance(v, dict) else str(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _key_diff(a: Any, b: Any, key: str) -> list[str]:
    """Dotted keys where the config values ``a`` (old) and ``b`` (new) differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in dict.fromkeys([*a, *b]):
            out += _key_diff(a.get(k), b.get(k), f"{key}.{k}" if key else k)
        return out
    if a == b:
        return []
    if a is None:
        return [f"{key} (added: {_show(b)})"]
    if b is None:
        return [f"{key} (removed)"]
    return [f"{key} (was {_show(a)}, now {_show(b)})"]


def differences(old: Manifest, fingerprint: str, new: dict, options: dict) -> list[str]:
    """Human-readable differences between the manifest ``old`` and the run asked for (empty:
    same run). A manifest that recorded no inputs (older version) gives one generic item."""
    diff: list[str] = []
    if old.fingerprint != fingerprint:
        rec = old.inputs
        if isinstance(rec, dict) and "config" in rec:
            keys = _key_diff(rec.get("config"), new["config"], "")
            if keys:
                diff.append(
                    f"{Path(new.get('config_path', 'config')).name}: "
                    + ", ".join(keys[:4])
                    + (f" and {len(keys) - 4} more" if len(keys) > 4 else "")
                )
            of, nf = rec.get("files") or {}, new["files"]
            diff += [f"{k} changed" for k in nf if k in of and of[k] != nf[k]]
            diff += [f"{k} (new)" for k in nf if k not in of] + [f"{k} (no longer used)" for k in of if k not in nf]
            if rec.get("compute_version") != new["compute_version"]:
                diff.append(f"COMPUTE_VERSION (was {rec.get('compute_version')}, now {new['compute_version']})")
            if rec.get("code") != new["code"]:
                diff.append("the code version (pipeline source changed since the run)")
            if not diff:
                diff.append("an input outside the recorded ones (fingerprint differs)")
        else:
            diff.append("the config, URDF, catalogue or code version (the old manifest does not record which)")
    for k, v in options.items():
        was = old.options.get(k)
        if was != v:
            diff.append(f"option {OPTION_FLAGS.get(k, k)} (was {_show(was)}, now {_show(v)})")
    return diff

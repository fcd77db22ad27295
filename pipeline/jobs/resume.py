"""What differs between a directory's run and the run asked for: the reason a resume is refused.

The manifest stores, besides the fingerprint, a hash per input the map uses (:func:`inputs`):
each config table the map reads, the URDF, the catalogue, the grid file, the package version and
the code. A refused resume then names what changed (``config [grid]``, ``URDF …``, ``the code
version``) and which option differs (``--actuators``: was …, now …), instead of "a different run".
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

#: Config tables the map uses (its fingerprint covers them); [stats] and [selection] are not.
MAP_TABLES = ("robot", "grid", "actuator_sets", "levels", "points", "run")

#: manifest option -> the command-line option that sets it.
OPTION_FLAGS = {"actuator_sets": "--actuators", "chunk": "--chunk", "velocity": "--velocity/--no-velocity",
                "columns": "--columns"}


def _h(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:16]


def inputs(cfg) -> dict[str, str]:
    """Input name -> short sha256, for every input of the map of ``cfg`` (a RunConfig)."""
    from pipeline import __version__
    from pipeline.model.config import code_hash

    out = {f"config [{t}]": _h(json.dumps(cfg.raw.get(t), sort_keys=True, default=str).encode()) for t in MAP_TABLES}
    out[f"URDF {cfg.robot.urdf}"] = _h(Path(cfg.robot.urdf).read_bytes())
    if cfg.robot.catalog is not None:
        out[f"catalogue {cfg.robot.catalog.path}"] = _h(Path(cfg.robot.catalog.path).read_bytes())
    if cfg.grid.kind == "file":
        out[f"grid file {cfg.grid.path}"] = _h(Path(cfg.grid.path).read_bytes())
    out["package version"] = __version__
    out["code version"] = code_hash()[:16]
    return out


def _show(v) -> str:
    if isinstance(v, list):
        return ",".join(map(str, v))
    return str(v)


def differences(old: dict, fingerprint: str, new_inputs: dict[str, str], options: dict) -> list[str]:
    """Human-readable differences between the manifest ``old`` and the run asked for (empty:
    same run). Inputs the old manifest did not record are reported as one generic item."""
    diff: list[str] = []
    if old.get("fingerprint") != fingerprint:
        rec = old.get("inputs")
        if isinstance(rec, dict):
            keys = [k for k in new_inputs if rec.get(k) != new_inputs[k]]
            keys += [k for k in rec if k not in new_inputs]
            diff += [k.replace("config [", f"{Path(old.get('config', 'config')).name} [", 1) if k.startswith("config [") else k
                     for k in dict.fromkeys(keys)]
            if not keys:
                diff.append("an input outside the recorded ones (fingerprint differs)")
        else:
            diff.append("the config, URDF, catalogue or code version (the old manifest does not record which)")
    for k, v in options.items():
        was = (old.get("options") or {}).get(k)
        if was != v:
            diff.append(f"option {OPTION_FLAGS.get(k, k)} (was {_show(was)}, now {_show(v)})")
    return diff

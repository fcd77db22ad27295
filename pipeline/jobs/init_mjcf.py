"""``dcmap init --mjcf FILE --frame NAME --max-speed V``: a config for an MJCF arm.

The MJCF file is read by :func:`pipeline.model.mjcf.read_mjcf` (Pinocchio's kinematics and
inertias, MuJoCo's defaults and ranges, torque limits from the joints' ``actuatorfrcrange`` and
the actuators) and written as an equivalent URDF beside the config (``<config stem>.from-mjcf.urdf``, which
the map reads and the fingerprint covers); the config is then written by the URDF path
(:func:`pipeline.jobs.init_urdf.write_urdf_starter`), with the joint armature as each actuator's
``rotor_inertia`` (joint side, gear 1) and ``[robot] mjcf`` naming the original. MJCF has no speed
limits: ``--max-speed`` gives one (rad/s; m/s for a slide) for every joint, or one per joint in
the file's order; without it ``init`` refuses with one line.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from pipeline.errors import InputError
from pipeline.jobs.init_urdf import Derived, InitOptions, InitResult, Rotor, stage_derived_urdf, write_urdf_starter
from pipeline.model.urdf_tree import resolve_file

#: What to do about a chain joint with no torque limit in the MJCF file.
NO_LIMIT_HINT = "set actuatorfrcrange on the joint, or forcerange (or a motor's ctrlrange) on an actuator of it"


def _speeds(names: list[str], given: tuple[float, ...]) -> dict[str, float]:
    """{joint: max speed} from ``--max-speed`` (one value, or one per joint of the file)."""
    if not given:
        raise InputError(
            "an MJCF file has no speed limits: give --max-speed V (rad/s, m/s for a slide joint), one value or "
            f"one per joint ({', '.join(names)})",
            "--max-speed",
        )
    if len(given) not in (1, len(names)):
        raise InputError(f"expected 1 or {len(names)} speeds ({', '.join(names)}), got {len(given)}", "--max-speed")
    if not all(math.isfinite(v) and v > 0 for v in given):
        raise InputError("expected speeds > 0 (rad/s or m/s)", "--max-speed")
    vals = given * len(names) if len(given) == 1 else given
    return dict(zip(names, vals, strict=True))


def write_mjcf_starter(opts: InitOptions, mjcf: str, max_speed: tuple[float, ...]) -> InitResult:
    """Write ``<to stem>.urdf`` and the config (module docstring); the URDF is removed again if
    the config cannot be written (and had not been there before)."""
    from pipeline.model.mjcf import read_joints_of, read_mjcf

    path = resolve_file(mjcf, "--mjcf")
    names = read_joints_of(path, str(path))
    arm = read_mjcf(path, str(path), _speeds(names, max_speed))
    to = Path(opts.to) if opts.to else Path(f"{path.stem}.toml")
    tmp, urdf = stage_derived_urdf(to, "mjcf", arm.urdf, opts.force)
    rotor = Rotor({n: j.armature for n, j in arm.joints.items()})
    derived = Derived("mjcf", str(path), rotor, arm.limits, NO_LIMIT_HINT, arm.notes, (tmp, urdf))
    try:
        return write_urdf_starter(replace(opts, urdf=str(tmp.resolve()), to=to), derived)
    finally:
        tmp.unlink(missing_ok=True)

"""``dcmap init --mjcf FILE --frame NAME --max-speed V``: a config for an MJCF arm.

The MJCF file is read by :func:`pipeline.model.mjcf.read_mjcf` (Pinocchio's kinematics and
inertias, MuJoCo's defaults and ranges, torque limits from the joints' ``actuatorfrcrange`` and
the actuators) and written as an equivalent URDF beside the config (``<config stem>.from-mjcf.urdf``, which
the map reads and the fingerprint covers); the config is then written by the URDF path
(:func:`pipeline.jobs.init_urdf.write_urdf_starter`), with the joint armature as each actuator's
``rotor_inertia`` (joint side, gear 1) and ``[robot] mjcf`` naming the original. MJCF has no speed
limits: ``--max-speed`` gives one (rad/s; m/s for a slide) for every joint, or one per joint in
the file's order; without it ``init`` refuses with one line, unless ``--no-velocity``: the config then
says ``[run] velocity = false`` (why, in a comment), has no speed level and no moving point, and its
map has no velocity terms (the actuators' ``max_speed`` is :data:`SPEED_STANDIN`, which nothing then
depends on).
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

from pipeline.errors import InputError
from pipeline.jobs.init_urdf import Derived, InitOptions, InitResult, Rotor, stage_derived_urdf, write_urdf_starter
from pipeline.model.actuators import RANGES
from pipeline.model.urdf_tree import resolve_file

#: What to do about a chain joint with no torque limit in the MJCF file.
NO_LIMIT_HINT = "set actuatorfrcrange on the joint, or forcerange (or a motor's ctrlrange) on an actuator of it"


#: The actuators' ``max_speed`` [rad/s or m/s] of ``init --mjcf --no-velocity`` without ``--max-speed``:
#: the top of the catalogue's range (:data:`pipeline.model.actuators.RANGES`), a stand-in that no column
#: of a map with ``[run] velocity = false`` and no speed level depends on (the speed–torque curve is
#: "flat", evaluated at rest).
SPEED_STANDIN = RANGES["max_speed"][2]
STANDIN_NOTE = (
    f"--no-velocity: no speed limits; the map runs without velocity terms ([run] velocity = false) and the "
    f"velocity {SPEED_STANDIN:g} above is a stand-in that no column depends on"
)


def _speeds(names: list[str], given: tuple[float, ...], no_velocity: bool = False) -> dict[str, float]:
    """{joint: max speed} from ``--max-speed`` (one value, or one per joint of the file); without it,
    :data:`SPEED_STANDIN` for ``--no-velocity``, else refused."""
    if given and no_velocity:
        raise InputError("give --max-speed or --no-velocity, not both", "--no-velocity")
    if no_velocity:
        return dict.fromkeys(names, SPEED_STANDIN)
    if not given:
        raise InputError(
            "an MJCF file has no speed limits: give --max-speed V (rad/s, m/s for a slide joint), one value or "
            f"one per joint ({', '.join(names)}), or --no-velocity to map without velocity terms",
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
    arm = read_mjcf(path, str(path), _speeds(names, max_speed, opts.no_velocity))
    to = Path(opts.to) if opts.to else Path(f"{path.stem}.toml")
    tmp, urdf = stage_derived_urdf(to, "mjcf", arm.urdf, opts.force)
    rotor = Rotor({n: j.armature for n, j in arm.joints.items()})
    notes = arm.notes + ((STANDIN_NOTE,) if opts.no_velocity else ())
    derived = Derived("mjcf", str(path), rotor, arm.limits, NO_LIMIT_HINT, notes, (tmp, urdf))
    try:
        return write_urdf_starter(replace(opts, urdf=str(tmp.resolve()), to=to), derived)
    finally:
        tmp.unlink(missing_ok=True)

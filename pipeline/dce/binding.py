"""The binding constraint of a trajectory as given (issue 33): at s = 1, before any time scaling.

Per sample k, joint j and kind of limit (:data:`pipeline.dce.trajectory.KINDS`), the usage u (-):

- ``torque``: |τ_m| / capacity(θ̇) (:func:`pipeline.dce.velocity.torque_capacity`), where the rotor
  speed is within its limit (beyond it the capacity is 0 and the cause is the speed);
- ``motor speed``: |θ̇| / θ̇_max (θ̇ = G q̇, rad/s; m/s for the linear motor of a prismatic joint);
- ``joint speed``: |q̇| / q̇_max, where the URDF gives a speed limit.

u > 1 is a violated limit. :func:`constraints` gives, per kind, the (sample, joint) of largest
usage, sorted by usage (largest first, ties in the order of the kinds); the first is the binding
one: the limit the trajectory as given comes closest to, or exceeds most. A sample of q̇ = 0 with
τ = 0 has usage 0 on every kind.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.dce.velocity import torque_usage

#: Per kind (in this order): the unit of ``value`` and ``limit`` of a revolute joint and its rotary
#: motor (a prismatic joint: m/s; its linear motor: N, m/s; per joint: :func:`constraint_dicts`'s ``units``).
UNITS = {"torque": "N*m", "motor speed": "rad/s", "joint speed": "rad/s or m/s"}


@dataclass(frozen=True, kw_only=True)
class Constraint:
    """One limit at one sample and joint (0-based): its kind, usage (value / limit, -), the value
    and the limit (:data:`UNITS`)."""

    kind: str
    sample: int
    joint: int
    usage: float
    value: float
    limit: float


def usages(
    torque: np.ndarray,
    capacity: np.ndarray,
    rotor_speed: np.ndarray,
    max_speed: np.ndarray,
    qd: np.ndarray,
    joint_limit: np.ndarray,
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per kind (value, limit, usage), each (N, n): τ_m and capacity [N·m], θ̇ [rad/s] and θ̇_max
    (n,), q̇ and q̇_max (n,, inf where none). Torque usage is NaN where the rotor speed is over its
    limit; joint-speed usage NaN where the URDF gives no limit."""
    shape = torque.shape
    over = np.abs(rotor_speed) > max_speed
    tu = torque_usage(torque, capacity)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.abs(rotor_speed) / max_speed
        ju = np.where(np.isfinite(joint_limit), np.abs(qd) / joint_limit, np.nan)
    return {
        "torque": (np.abs(torque), capacity, np.where(over, np.nan, tu)),
        "motor speed": (np.abs(rotor_speed), np.broadcast_to(max_speed, shape), mu),
        "joint speed": (np.abs(qd), np.broadcast_to(joint_limit, shape), ju),
    }


def constraints(per_kind: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]) -> list[Constraint]:
    """Per kind of ``per_kind`` (:func:`usages`: kind -> (value, limit, usage), each (N, n)) the
    constraint of largest usage, largest first; a kind with no usage defined (no joint speed
    limit) is left out. Ties of (sample, joint) go to the earliest sample, then the lowest joint."""
    out = []
    for kind, (value, limit, u) in per_kind.items():
        if not np.any(~np.isnan(u)):
            continue
        flat = int(np.nanargmax(u))
        k, j = divmod(flat, u.shape[1])
        out.append(
            Constraint(
                kind=kind,
                sample=k,
                joint=j,
                usage=float(u[k, j]),
                value=float(value[k, j]),
                limit=float(limit[k, j]),
            )
        )
    order = {k: i for i, k in enumerate(UNITS)}
    return sorted(out, key=lambda c: (-c.usage, order[c.kind]))


def constraint_dicts(
    cons: list[Constraint], t: np.ndarray, units: Mapping[str, Sequence[str]] | None = None
) -> list[dict]:
    """The constraints as plain values (joint and sample as printed: joint 1-based, sample
    0-based with its time t [s]; usage -, value and limit in ``unit``: ``units[kind][joint]``,
    :func:`pipeline.dce.trajectory.kind_units`, or :data:`UNITS` without ``units``)."""
    return [
        {
            "kind": c.kind,
            "sample": c.sample,
            "t": float(t[c.sample]),
            "joint": c.joint + 1,
            "usage": c.usage,
            "value": c.value,
            "limit": c.limit,
            "unit": UNITS[c.kind] if units is None else units[c.kind][c.joint],
            "violated": c.usage > 1.0,
        }
        for c in cons
    ]

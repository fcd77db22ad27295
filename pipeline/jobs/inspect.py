"""``dcmap inspect``: every intermediate of one configuration (issue 33: the limits and the set).

:func:`inspect_configuration` evaluates q with one actuator set of the robot's config and returns
the JSON document (:func:`pipeline.datasets.inspect_json.inspect_dict`) with

- ``actuator_set``: the config's name of the set used (``--actuators``; default the config's first
  ``[[actuator_sets]]`` entry, the set ``map`` and ``compare`` take first);
- ``within_limits``: whether every joint of q is within the URDF limits (continuous joints always
  are), and ``outside_limits``: per joint outside them, its value and its limits (rad, m for a
  prismatic joint). The DCE is computed anyway, as the map does for such rows.

and the warnings to print (one line each; the robot's, then q outside the limits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.model.config import RunConfig
from pipeline.model.levels import PerformancePoint
from pipeline.model.robot import Robot


@dataclass(frozen=True)
class Inspection:
    """The JSON document of one configuration and the warning lines (without ``warning:``)."""

    doc: dict
    warnings: tuple[str, ...]


def outside_limits(rob: Robot, q: np.ndarray, tol: float = 1e-12) -> list[dict]:
    """Per joint of q (n,) outside the URDF limits (± ``tol``; never a continuous joint): its
    1-based index, value and limits (rad, or m for a prismatic joint)."""
    lo, hi = np.asarray(rob.lower, float), np.asarray(rob.upper, float)
    cont = np.asarray(rob.continuous, bool) if rob.continuous_joints else np.zeros(rob.n, bool)
    bad = ((q < lo - tol) | (q > hi + tol)) & ~cont
    return [
        {"joint": j + 1, "q": float(q[j]), "lower": float(lo[j]), "upper": float(hi[j])} for j in np.flatnonzero(bad)
    ]


def limits_warning(out: list[dict]) -> str:
    """The one stderr line for joints outside their limits: what, what was done, what to do."""
    joints = ", ".join(f"joint {d['joint']}: {d['q']:.6g} not in [{d['lower']:.6g}, {d['upper']:.6g}]" for d in out)
    return (
        f"q is outside the URDF joint limits ({joints}; rad, m for a prismatic joint): computed anyway, as the map "
        "does for such rows (within_limits = false). No action needed if this is the pose you meant; otherwise "
        "check --q"
    )


def inspect_configuration(
    cfg: RunConfig, q: np.ndarray, actuators: str | None = None, point: PerformancePoint | None = None
) -> Inspection:
    """Evaluate q (n,) [rad] of the config's robot with its set ``actuators`` (default: the first)
    and the optional performance ``point``; see the module docstring."""
    from pipeline.datasets.inspect_json import inspect_dict
    from pipeline.dce.capability import evaluate

    rob = cfg.robot
    acts = cfg.actuator_set(actuators) if actuators else cfg.actuator_sets[0]
    points = (point,) if point is not None else ()
    settings = cfg.payload_capacity
    cap = evaluate(rob, q[None, :], acts, velocity=True, points=points, payload_capacity=settings)
    doc = inspect_dict(cap, cap.payload, settings)
    out = outside_limits(rob, q)
    doc |= {"actuator_set": acts.name, "within_limits": not out, "outside_limits": out}
    warnings = list(rob.warnings) + ([limits_warning(out)] if out else [])
    return Inspection(doc, tuple(warnings))

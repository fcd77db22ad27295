"""The map's manifest notes on collisions: what was checked (or that nothing was), and the pairs
that touch everywhere, found on a sample of the configuration space (:data:`SAMPLE`
configurations, uniform within the joint limits, ±π for continuous joints, fixed seed) checked pair
by pair (:func:`pipeline.dce.collision.always_touching`). Such a pair makes every configuration
"not clear"; it is reported, never dropped silently."""

from __future__ import annotations

import numpy as np

from pipeline.dce.collision import always_touching
from pipeline.model.config import RunConfig

#: configurations of the sample ("exact" meshes: a quarter of them, their distances cost 100x)
SAMPLE = 64


def touching_notes(cfg: RunConfig) -> list[str]:
    """The collision notes of the config (:meth:`RunConfig.collision_notes`), then one note per
    pair within the margin at every configuration of the sample."""
    cm = cfg.collision()
    if cm is None:
        return list(cfg.collision_notes())
    rob = cfg.robot
    lo = np.where(rob.continuous | ~np.isfinite(rob.lower), -np.pi, rob.lower)
    hi = np.where(rob.continuous | ~np.isfinite(rob.upper), np.pi, rob.upper)
    n = SAMPLE if cm.meshes == "convex" else SAMPLE // 4
    q = np.random.default_rng(0).uniform(lo, hi, (n, rob.n))
    return [*cfg.collision_notes()] + [
        f"collisions: pair {p} is within the margin in all {n} configurations of a random sample (touching "
        "whatever the joints do: every configuration is flagged not clear; an SRDF can disable it)"
        for p in always_touching(cm, rob.model, q)
    ]

"""The plan of a run: one part per actuator set × grid chunk.

Both the map job (which writes the parts) and :mod:`pipeline.datasets.verify` (which checks them)
derive the expected parts from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.model.config import RunConfig


@dataclass(frozen=True)
class Task:
    """One part: configurations [start, stop) of the grid for one actuator set."""

    actuator_set: str
    chunk: int
    start: int
    stop: int


def plan(cfg: RunConfig, sets: list[str], chunk: int) -> list[Task]:
    """Every part of a run, in order: actuator sets outer, grid chunks inner."""
    return [Task(s, k, a, b) for s in sets for k, a, b in cfg.grid.chunks(chunk)]

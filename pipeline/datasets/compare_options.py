"""The options of a comparison (``dcmap compare``): one record for the API, the workflow and the CLI.

Light on purpose (no pyarrow, no polars): the CLI builds it before anything heavy is imported.
"""

from __future__ import annotations

from dataclasses import dataclass

#: Relative tolerance of "improved" / "worsened" (1 %).
TOLERANCE = 0.01


@dataclass(frozen=True)
class CompareOptions:
    """What a comparison compares and how: ``sets`` (A, B; None: the run's first two, or set A
    of each run), ``tolerance`` (relative, in [0, 1); None: :data:`TOLERANCE`),
    ``allow_different_models`` (two runs of different robot models, joined on q, not
    ``config_id``), ``include_colliding`` (keep the configurations in proven collision)."""

    sets: tuple[str, str] | None = None
    tolerance: float | None = None
    allow_different_models: bool = False
    include_colliding: bool = False

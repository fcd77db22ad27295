"""Which configurations a recording shows: at most K, the extremes first, then an even spread."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from pipeline.datasets.schema import HEADLINE, symbol_of
from pipeline.viz import DEFAULT_MAX_CONFIGS  # noqa: F401  (re-exported: the sampler's default)

if TYPE_CHECKING:
    import polars as pl

#: The columns whose worst (min) and best (max) configuration per actuator set is always recorded
#: (named by their plain symbols: the column spec).
EXTREMES = HEADLINE[:3]


@dataclass
class Sample:
    """The recorded configuration ids (sorted) and why each extreme is there."""

    ids: np.ndarray  # (K,) int64, sorted
    total: int  # configurations in the map
    extremes: dict[str, dict[str, int]] = field(default_factory=dict)  # set -> "worst alpha" -> config_id

    def describe(self) -> str:
        """One line per actuator set, e.g. ``original: worst alpha 17, best alpha 401, ...``."""
        if len(self.ids) == self.total:
            return f"all {self.total} configurations"
        n_ext = len({i for e in self.extremes.values() for i in e.values()})
        lines = [
            f"{len(self.ids)} of {self.total} configurations: the worst and best per actuator set, "
            + f"plus {len(self.ids) - n_ext} evenly spaced by config_id"
        ]
        for s, e in self.extremes.items():
            lines.append(f"  {s}: " + ", ".join(f"{k} {v}" for k, v in e.items()))
        return "\n".join(lines)


class Chooser:
    """:func:`choose`, fed one piece of the capability table at a time (e.g. one part), so that a
    recording of a big map never holds its rows: it keeps the config ids seen (8 bytes each) and,
    per actuator set and :data:`EXTREMES` column, the worst and best ``(value, config_id)`` so far.

    The result equals :func:`choose` on the whole table: the worst is the smallest value (the
    smallest config id among ties), the best the largest (the largest config id among ties), among
    the non-singular rows with a finite value."""

    def __init__(self) -> None:
        self._ids: list[np.ndarray] = []
        self._ext: dict[str, dict[str, list[tuple[float, int]]]] = {}

    def add(self, set_name: str, rows: pl.DataFrame) -> None:
        """Rows of actuator set ``set_name``: a polars frame with ``config_id``, ``singular`` and
        the :data:`EXTREMES` columns (any row order), and optionally ``colliding`` (rows in proven
        collision are never an extreme)."""
        ids = rows["config_id"].to_numpy()
        self._ids.append(np.unique(ids))
        ext = self._ext.setdefault(set_name, {})
        ok = ~rows["singular"].fill_null(True).to_numpy()  # as polars: a null flag is not "non-singular"
        if "colliding" in rows.columns:  # proven collisions are no worst case (pipeline.dce.collision)
            ok &= ~rows["colliding"].fill_null(False).to_numpy()
        for col in EXTREMES:
            v = rows[col].cast(float).to_numpy()
            m = ok & np.isfinite(v)
            if not m.any():
                continue
            vm, im = v[m], ids[m]
            lo, hi = float(vm.min()), float(vm.max())
            worst, best = (lo, int(im[vm == lo].min())), (hi, int(im[vm == hi].max()))
            if col in ext:
                ext[col] = [min(ext[col][0], worst), max(ext[col][1], best)]
            else:
                ext[col] = [worst, best]

    def sample(self, max_configs: int | None) -> Sample:
        """The :class:`Sample` of every row added (see :func:`choose`)."""
        all_ids = np.unique(np.concatenate(self._ids)) if self._ids else np.zeros(0, dtype=np.int64)
        if max_configs is None or len(all_ids) <= max_configs:
            return Sample(all_ids, len(all_ids))
        extremes: dict[str, dict[str, int]] = {}
        for s, ext in self._ext.items():
            e: dict[str, int] = {}
            for col in EXTREMES:
                label = symbol_of(col)
                if col in ext:
                    e[f"worst {label}"] = ext[col][0][1]
                    e[f"best {label}"] = ext[col][1][1]
            extremes[s] = e
        keep = np.unique([i for e in extremes.values() for i in e.values()]).astype(np.int64)[:max_configs]
        rest = np.setdiff1d(all_ids, keep)
        n = max_configs - len(keep)
        spread = (
            rest[np.unique(np.linspace(0, len(rest) - 1, n).round().astype(np.int64))]
            if n > 0 and len(rest)
            else rest[:0]
        )
        return Sample(np.union1d(keep, spread).astype(np.int64), len(all_ids), extremes)


def choose(cap: pl.DataFrame, max_configs: int | None) -> Sample:
    """At most ``max_configs`` config ids of the capability table ``cap`` (polars; all if None).

    The worst (min) and best (max) configuration of each :data:`EXTREMES` column per actuator set,
    among the non-singular rows, are always in; the rest are evenly spaced over the sorted ids
    (``numpy.linspace`` over their ranks), so the timeline spans the whole grid. (A big map is fed
    to a :class:`Chooser` part by part instead: the same result.)"""
    import polars as pl

    ch = Chooser()
    for s in cap["actuator_set"].unique(maintain_order=True).to_list():
        ch.add(s, cap.filter(pl.col("actuator_set") == s))
    return ch.sample(max_configs)

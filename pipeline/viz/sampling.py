"""Which configurations a recording shows: at most K, the extremes first, then an even spread."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Default number of configurations put on the ``config`` timeline of a recording.
DEFAULT_MAX_CONFIGS = 5000

#: (column, label) whose worst (min) and best (max) configuration per actuator set is always recorded.
EXTREMES = (("alpha_pct", "alpha"), ("acc_lin_max", "|v'|_b"), ("acc_ang_max", "|w'|_b"))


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


def choose(cap, max_configs: int | None) -> Sample:
    """At most ``max_configs`` config ids of the capability table ``cap`` (polars; all if None).

    The worst (min) and best (max) configuration of each :data:`EXTREMES` column per actuator set,
    among the non-singular rows, are always in; the rest are evenly spaced over the sorted ids
    (``numpy.linspace`` over their ranks), so the timeline spans the whole grid."""
    import polars as pl

    all_ids = np.unique(cap["config_id"].to_numpy())
    if max_configs is None or len(all_ids) <= max_configs:
        return Sample(all_ids, len(all_ids))
    extremes: dict[str, dict[str, int]] = {}
    for s in cap["actuator_set"].unique(maintain_order=True).to_list():
        c = cap.filter((pl.col("actuator_set") == s) & ~pl.col("singular"))
        e: dict[str, int] = {}
        for col, label in EXTREMES:
            v = c.filter(pl.col(col).is_not_null() & pl.col(col).is_finite()).sort([col, "config_id"])
            if v.height:
                e[f"worst {label}"] = int(v["config_id"][0])
                e[f"best {label}"] = int(v["config_id"][-1])
        extremes[s] = e
    keep = np.unique([i for e in extremes.values() for i in e.values()]).astype(np.int64)[:max_configs]
    rest = np.setdiff1d(all_ids, keep)
    n = max_configs - len(keep)
    spread = (
        rest[np.unique(np.linspace(0, len(rest) - 1, n).round().astype(np.int64))] if n > 0 and len(rest) else rest[:0]
    )
    return Sample(np.union1d(keep, spread).astype(np.int64), len(all_ids), extremes)

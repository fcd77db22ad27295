"""The whole run's row counts, read from the parts on disk (issue 33).

A map that resumes writes only the parts that were missing, so the counts a task returns cover
only this call. :func:`run_counts` scans the complete ``capability`` parts of the run (a column
scan of a few boolean columns, one part in memory at a time: on an object store only those column
chunks are fetched) and returns, over every part:

- ``rows``: capability rows (configurations or IK solutions × actuator sets);
- ``singular``: rows with ``singular`` true;
- ``gravity_infeasible``: rows with ``gravity_feasible`` false;
- ``outside_limits``: rows with ``within_limits`` false;
- ``colliding``: rows with :data:`COLLIDING` true (proven in contact, issue 35); ``None`` when the
  parts have no such column or it is null throughout (a map without collision geometry: not
  checked, so not "0 colliding");
- ``sets``: the actuator sets found, in the order of their first part.

The CLI prints these as the run's line of the map summary, and what this call wrote on the next.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.datasets.storage import Location

#: The collision flag's column (a boolean per row, true when the arm collides), counted when the
#: parts carry it. The one place the map summary learns about collisions.
COLLIDING = "colliding"
#: Flag columns: count name -> (column, the value that is counted).
FLAGS = {
    "singular": ("singular", True),
    "gravity_infeasible": ("gravity_feasible", False),
    "outside_limits": ("within_limits", False),
    "colliding": (COLLIDING, True),
}


@dataclass(frozen=True, kw_only=True)
class RunCounts:
    """Row counts over every complete part of a run (see the module docstring)."""

    rows: int = 0
    singular: int = 0
    gravity_infeasible: int = 0
    outside_limits: int = 0
    colliding: int | None = None
    sets: tuple[str, ...] = ()
    parts: int = 0


def part_counts(part: Location) -> RunCounts:
    """The counts of one ``capability`` part (``colliding`` None when it has no such column, or
    only nulls: collisions not checked)."""
    import pyarrow.compute as pc

    from pipeline.datasets.storage import read_columns, read_schema

    names = set(read_schema(part).names)
    cols = [c for c, _ in FLAGS.values() if c in names]
    t = read_columns(part, ["actuator_set", *cols])
    got: dict[str, int | None] = {}
    for k, (c, value) in FLAGS.items():
        col = t.column(c) if c in names else None
        if col is not None and (col.null_count < t.num_rows or not t.num_rows):  # all null: not checked
            got[k] = int(pc.sum(col if value else pc.invert(col)).as_py() or 0)
        else:
            got[k] = None
    sets = tuple(str(s) for s in t.column("actuator_set").unique().to_pylist())
    return RunCounts(
        rows=t.num_rows,
        singular=got["singular"] or 0,
        gravity_infeasible=got["gravity_infeasible"] or 0,
        outside_limits=got["outside_limits"] or 0,
        colliding=got["colliding"],
        sets=sets,
        parts=1,
    )


def add(a: RunCounts, b: RunCounts) -> RunCounts:
    """The counts of two disjoint sets of parts (``colliding``: None unless both have it; an
    empty ``a`` takes ``b``'s)."""
    if not a.parts:
        return b
    both = None if a.colliding is None or b.colliding is None else a.colliding + b.colliding
    return RunCounts(
        rows=a.rows + b.rows,
        singular=a.singular + b.singular,
        gravity_infeasible=a.gravity_infeasible + b.gravity_infeasible,
        outside_limits=a.outside_limits + b.outside_limits,
        colliding=both,
        sets=a.sets + tuple(s for s in b.sets if s not in a.sets),
        parts=a.parts + b.parts,
    )


def run_counts(out: Location) -> RunCounts:
    """:class:`RunCounts` of the run in ``out``: over its complete ``capability/part-*.parquet``."""
    total = RunCounts()
    parts: list[Location] = sorted((out / "capability").glob("part-*.parquet"))
    for p in parts:
        total = add(total, part_counts(p))
    return total

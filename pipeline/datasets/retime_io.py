"""``retime/`` Parquet, ``retimed.csv`` and the summary out (``dcmap retime``), as one derived output.

Under ``OUT``: ``retime/part-<set>-000000.parquet`` (:data:`pipeline.datasets.schema.RETIME`, units
in the field metadata), ``retime/summary.json``, ``retimed.csv`` (``t, q1..qn, qd1..qdn,
qdd1..qddn`` [s, rad, rad/s, rad/s²; m, m/s, m/s² for a prismatic joint]: what ``dcmap check``
reads) and, from the figure,
``retime.png``/``.svg``. Written through the derived-output protocol
(:func:`pipeline.datasets.derived.rewrite_output`: the ``.retime.lock``, nothing foreign touched, the
manifest ``retime/provenance.json`` removed first and written last, naming every file with its size
and CRC-32): a retime cut short leaves no manifest, never a mix of two runs.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pipeline.datasets.derived import provenance, rewrite_output
from pipeline.datasets.schema import arrow_schema, retime_columns
from pipeline.datasets.storage import part_name, write_atomic, write_bytes_atomic, write_json_atomic
from pipeline.dce.retime import KINDS

if TYPE_CHECKING:
    from pipeline.dce.retime import Retime


def _nullable_int(x: np.ndarray) -> pa.Array:
    return pa.array(np.where(x >= 0, x + 1, 0).astype(np.int32), mask=x < 0)


def _per_joint(get: Callable[[Any], np.ndarray]) -> Callable[[Any, int], pa.Array]:
    return lambda r, i: pa.array(get(r)[:, i])


#: source of :data:`pipeline.datasets.schema.RETIME` -> builder (result, expansion key) -> column.
RETIME_BUILDERS: dict[str, Callable[[Any, Any], pa.Array]] = {
    "Retime.actuators.name": lambda r, _: pa.array([r.actuators.name] * len(r.t), pa.string()),
    "stage index": lambda r, _: pa.array(np.arange(len(r.t)), pa.int64()),
    "Path.s": lambda r, _: pa.array(r.path.s),
    "Retime.sd": lambda r, _: pa.array(r.sd),
    "Retime.sdd": lambda r, _: pa.array(r.sdd),
    "Retime.sd_max": lambda r, _: pa.array(r.sd_max),
    "Retime.t": lambda r, _: pa.array(r.t),
    "Path.t": lambda r, _: pa.array(r.path.t),
    "Path.q": _per_joint(lambda r: r.path.q),
    "Retime.qd": _per_joint(lambda r: r.qd),
    "Retime.qdd": _per_joint(lambda r: r.qdd),
    "Retime.torque": _per_joint(lambda r: r.torque),
    "Retime.usage": _per_joint(lambda r: r.usage),
    "Retime.active_kind": lambda r, _: pa.array(
        [KINDS[k] if k >= 0 else None for k in r.active_kind.tolist()], pa.string()
    ),
    "Retime.active_joint": lambda r, _: _nullable_int(r.active_joint),
}


def retime_table(res: Retime, metadata: dict | None = None) -> pa.Table:
    """The ``retime`` rows of a :class:`pipeline.dce.retime.Retime` (one per stage)."""
    specs = retime_columns(res.robot.n, res.robot.prismatic, res.robot.linear_motors)
    meta = {"dcmap.robot": res.robot.name, "dcmap.dataset": "retime", **(metadata or {})}
    return pa.table([RETIME_BUILDERS[c.source](res, c.key) for c in specs], schema=arrow_schema(specs, meta))


def retimed_csv(res: Retime) -> bytes:
    """``retimed.csv``: t, q1..qn, qd1..qdn, qdd1..qddn (check's trajectory format), 17 digits."""
    n = res.robot.n
    head = ["t", *(f"{p}{i}" for p in ("q", "qd", "qdd") for i in range(1, n + 1))]
    data = np.column_stack([res.t, res.path.q, res.qd, res.qdd])
    buf = io.StringIO()
    np.savetxt(buf, data, delimiter=",", header=",".join(head), comments="", fmt="%.17g")
    return buf.getvalue().encode()


def write_retime(
    res: Retime, out: str | Path, metadata: dict[str, str], settings: dict, figure: Callable[[Path], list[Path]] | None
) -> list[Path]:
    """Write the retime output under ``out`` (module docstring); ``figure(path)`` draws
    ``path.png``/``.svg``. Returns the files written."""
    target = Path(out)
    folder = target / "retime"
    part, summary, csv = folder / part_name(res.actuators.name, 0), folder / "summary.json", target / "retimed.csv"
    planned = [part, summary, csv]
    planned += [target / "retime.png", target / "retime.svg"] if figure is not None else []
    prov = provenance("-", settings, "dcmap retime")
    with rewrite_output(target, folder, prov, planned, "retime") as files:
        write_atomic(retime_table(res, metadata), part)
        write_json_atomic(res.summary(), summary)
        data = retimed_csv(res)
        write_bytes_atomic(csv, lambda fh: fh.write(data))
        files += [part, summary, csv]
        if figure is not None:
            files += figure(target / "retime")
    return [Path(str(f)) for f in files]

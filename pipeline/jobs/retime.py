"""``dcmap retime``: read a trajectory file, retime its path, write the retime output (the I/O).

The maths is :mod:`pipeline.dce.retime`; the files are :mod:`pipeline.datasets.retime_io`. The
config may set joint acceleration limits in a ``[retime]`` table, ``acc_limit = [a1, ..., an]``
[rad/s² or m/s²] (a ``--acc-limit`` option overrides it); without, none apply.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.dce.retime import Options, Retime, retime_trajectory
from pipeline.model.config import RunConfig, load_config, parse_numbers


def config_acc_limit(cfg: RunConfig) -> np.ndarray | None:
    """The ``[retime] acc_limit`` of the config (checked when it was loaded), (n,) [rad/s² or m/s²], or None."""
    return None if cfg.acc_limit is None else np.asarray(cfg.acc_limit, dtype=float)


@dataclass(frozen=True)
class RetimeFile:
    """What :func:`retime_file` did: the result and the files it wrote (``out``: their folder)."""

    retime: Retime
    out: Path
    files: list[Path]


@dataclass(frozen=True)
class FileOptions:
    """``dcmap retime``'s options: actuator set name (None: the config's first), stages, payload
    [kg], acceleration limits (n,) [rad/s²] (None: the config's), output folder (None: the default)."""

    actuator_set: str | None = None
    stages: int = 1000
    payload: float | None = None
    acc_limit: np.ndarray | str | None = None  # a str: "a1,...,an" as typed after --acc-limit
    out: str | Path | None = None


def retime_file(
    config: str | Path | RunConfig,
    trajectory: str | Path,
    options: FileOptions,
    figure: Callable[[Retime, Path], list[Path]] | None,
) -> RetimeFile:
    """Read ``trajectory`` (CSV/Parquet, as ``check`` reads it), retime it for the config's
    actuator set and write, under ``out`` (default ``outputs/retime/<robot>-<file stem>``), the
    retime output (:mod:`pipeline.datasets.retime_io`; ``figure(res, path)`` draws
    ``path.png``/``.svg``). Everything is validated, and the path solved, before anything is
    written: bad input raises InputError, a path that cannot be run PathInfeasible."""
    from pipeline.datasets.retime_io import write_retime
    from pipeline.datasets.schema import dataset_metadata
    from pipeline.datasets.storage import local_out
    from pipeline.datasets.trajectory_io import read_trajectory

    cfg = config if isinstance(config, RunConfig) else load_config(str(config))
    o = options
    acts = cfg.actuator_set(o.actuator_set) if o.actuator_set else cfg.actuator_sets[0]
    acc = config_acc_limit(cfg) if o.acc_limit is None else o.acc_limit
    if isinstance(acc, str):
        n = cfg.robot.n
        acc = np.array(parse_numbers(acc, "--acc-limit", n, "joint acceleration limits", "(rad/s^2 or m/s^2)"))
    t, q, qd, qdd = read_trajectory(trajectory, cfg.robot.n)
    payload = 0.0 if o.payload is None else float(o.payload)
    opts = Options(stages=o.stages, payload=payload, acc_limit=acc)
    res = retime_trajectory(cfg.robot, t, q, qd, qdd, acts, opts, source=str(trajectory))
    target = local_out(o.out, "retime", Path("outputs") / "retime" / f"{cfg.robot.name}-{Path(trajectory).stem}")
    meta = dataset_metadata(cfg.robot.name, "retime", "-", trajectory=str(trajectory), payload_kg=f"{payload:g}")
    settings = {
        "config": str(cfg.path),
        "trajectory": str(trajectory),
        "actuator_set": acts.name,
        "stages": o.stages,
        "payload": payload,
        "acc_limit": None if acc is None else acc.tolist(),
    }
    draw = None if figure is None else (lambda p: figure(res, p))
    files = write_retime(res, target, meta, settings, draw)
    return RetimeFile(res, target, files)

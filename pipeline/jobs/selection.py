"""The selection job: actuator selection for one configuration or a whole workspace (seed 001 §3).

:func:`run_selection` takes a loaded :class:`~pipeline.model.config.RunConfig` and returns a
:class:`Selection` (the problem, the heuristic's result and, for ``optimize``, the optimiser's).
In workspace mode the configurations are evaluated as Dask tasks on ``client`` (or a local cluster
started for the call). Writing the JSON report and the recording is the caller's (the CLI's) job.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from pipeline.errors import CatalogError, InputError
from pipeline.model.actuators import Catalog, load_catalog
from pipeline.model.config import RunConfig
from pipeline.model.levels import PayloadGeometry, PerformancePoint
from pipeline.model.robot import Robot
from pipeline.selection import (
    Problem,
    SelectionResult,
    SelectionSettings,
    heuristic,
    optimize,
)

if TYPE_CHECKING:
    from distributed import Client

METHODS = ("heuristic", "optimize")


@dataclass(frozen=True)
class DaskRunner:
    """A :class:`pipeline.selection.problem.BlockRunner` on a Dask client: one task per block, on
    the same scheduler as the map job (the selection layer itself knows no scheduler)."""

    client: Any

    def run(self, fn: Callable[..., Any], args: list[tuple], done: Callable[[int], None] | None = None) -> list:
        futures = self.client.map(fn, *(list(col) for col in zip(*args)), pure=False)
        if done is not None:
            for i, f in enumerate(futures):
                f.add_done_callback(lambda _f, i=i: done(i))
        return self.client.gather(futures)


@dataclass
class Selection:
    """A finished selection: ``result`` is the chosen method's, ``heuristic`` the heuristic's (the
    optimiser's start; the same object as ``result`` for ``method="heuristic"``)."""

    method: str
    problem: Problem
    catalog: Catalog
    heuristic: SelectionResult
    result: SelectionResult
    where: str

    @property
    def tag(self) -> str:
        """``single`` or ``workspace_<mode>``: the report's file stem after the method."""
        return "single" if self.problem.mode == "single" else f"workspace_{self.problem.mode}"

    def to_dict(self) -> dict:
        """The JSON report: the result with units, the configurations, weights and the start."""
        doc = self.result.to_dict()
        assert self.problem.weights is not None  # Problem.__post_init__ replaces None by ones
        doc.update(
            robot=self.problem.robot.name,
            configurations=self.problem.q.tolist(),
            where=self.where,
            weights=self.problem.weights.tolist(),
            original=[a.name for a in self.problem.robot.actuators.actuators],
            heuristic=self.heuristic.to_dict() if self.method == "optimize" else None,
        )
        return doc


def run_selection(
    config: RunConfig,
    *,
    method: str = "heuristic",
    catalog: str | Path | Catalog | None = None,
    points: tuple[PerformancePoint, ...] | None = None,
    q: np.ndarray | None = None,
    workspace: bool = False,
    mode: str | None = None,
    scheduler: str = "processes",
    workers: int | None = None,
    client: Client | None = None,
    include_colliding: bool = False,
) -> Selection:
    """Choose actuators from ``catalog`` (default: the robot's) that meet ``points`` (default: the
    config's ``[[points]]``) at ``q`` [rad] (default: ``[selection] q``), or over the config's grid
    with ``workspace=True`` (``mode`` average | all, default ``[selection] mode``): the grid's
    configurations in proven collision are left out unless ``include_colliding``."""
    _check_options(method=method, mode=mode, workspace=workspace)
    rob = config.robot
    settings = config.selection
    pts = tuple(points) if points is not None else config.points
    if not pts:
        raise InputError("no performance points: give --points or [[points]] in the config", "--points")
    cat = _catalog(config, catalog, method=method, settings=settings)
    geometry = config.payload_capacity.geometry if config.payload_capacity else None
    with contextlib.ExitStack() as stack:
        if workspace:
            if q is not None:
                raise InputError("--q and --workspace exclude each other (the workspace is the config's grid)", "--q")
            md = mode or settings.mode
            client = _dask_client(stack, scheduler=scheduler, workers=workers, client=client)
            weights = settings.weights if md == "average" else None
            Q, weights, note = collision_free_grid(config, weights, include_colliding)
            problem = _workspace_problem(config, Q, pts, md, weights, geometry=geometry, client=client, stack=stack)
            n_q = len(problem.q)
            where = (
                f"workspace ({n_q} configurations of the grid{note}, mode {md}, evaluated on the {scheduler} scheduler)"
            )
        else:
            problem, where = _single_problem(rob, pts, q if q is not None else settings.q, geometry=geometry)
        heur = heuristic(problem, cat)
        res = heur if method == "heuristic" else optimize(problem, cat, heur)
    return Selection(method, problem, cat, heur, res, where)


def _check_options(*, method: str, mode: str | None, workspace: bool) -> None:
    """``--method`` one of :data:`METHODS`; ``--mode`` average or all, and only with ``--workspace``."""
    if method not in METHODS:
        raise InputError(f"expected heuristic or optimize, got {method!r}", "--method")
    if mode is not None and mode not in ("average", "all"):
        raise InputError(f"expected average or all, got {mode!r}", "--mode")
    if mode is not None and not workspace:
        raise InputError("--mode applies only with --workspace", "--mode")


def _catalog(
    config: RunConfig, catalog: str | Path | Catalog | None, *, method: str, settings: SelectionSettings
) -> Catalog:
    """The catalogue to choose from: ``catalog``, else (optimize) ``[selection] optimize_catalog``,
    else the robot's; monotonic for ``optimize``."""
    rob = config.robot
    if isinstance(catalog, Catalog):
        cat = catalog
    elif catalog is not None:
        cat = load_catalog(Path(catalog))
    elif method == "optimize" and settings.optimize_catalog is not None:
        cat = load_catalog(settings.optimize_catalog)
    elif rob.catalog is not None:
        cat = rob.catalog
    else:
        raise InputError("no catalogue: give --catalog (the robot spec names none)", "--catalog")
    if method == "optimize":
        try:
            cat.check_monotonic()
        except CatalogError as exc:
            raise CatalogError(
                f"{exc.message}; --method optimize needs a monotonic catalogue: pass --catalog FILE or set "
                f"[selection] optimize_catalog in {config.path} (e.g. catalogs/seed001_table2_new_monotone.csv)",
                exc.source,
                exc.key,
            ) from None
    return cat


def _dask_client(
    stack: contextlib.ExitStack, *, scheduler: str, workers: int | None, client: Client | None
) -> Client | None:
    """``client``, else a local Dask cluster of ``scheduler`` entered on ``stack`` (None for ``sync``)."""
    if client is None and scheduler != "sync":
        from pipeline.jobs.runner import dask_client

        client = stack.enter_context(dask_client(scheduler, workers or os.cpu_count() or 1))
    return client


def collision_free_grid(
    config: RunConfig, weights: np.ndarray | None, include_colliding: bool
) -> tuple[np.ndarray, np.ndarray | None, str]:
    """The config's grid (N, n) [rad] without its configurations in proven collision
    (:func:`pipeline.dce.collision.check_collisions`; all kept with ``include_colliding`` or without
    collision geometry), the weights of the rows kept, and the note saying what was left out."""
    from pipeline.dce.collision import check_collisions

    Q = config.grid.chunk(0, config.grid.size)
    cm = config.collision()
    if cm is None:
        return Q, weights, ""  # no collision geometry: the map said so
    if include_colliding:
        return Q, weights, ", configurations in collision included"
    keep = ~check_collisions(cm, config.robot.model, Q).colliding
    w = None if weights is None or np.ndim(weights) == 0 else np.asarray(weights)[keep]
    return Q[keep], (weights if w is None else w), f", {int((~keep).sum())} in proven collision excluded"


def _workspace_problem(
    config: RunConfig,
    Q: np.ndarray,
    pts: tuple[PerformancePoint, ...],
    mode: str,
    weights: np.ndarray | None,
    *,
    geometry: PayloadGeometry | None,
    client: Client | None,
    stack: contextlib.ExitStack,
) -> Problem:
    """The problem over the config's whole grid (``weights``: mode average's), evaluated in blocks on
    ``client`` (one per worker; in this process without one), its progress closed with ``stack``;
    ``Q`` (N, n) [rad]: the grid's configurations kept (:func:`collision_free_grid`)."""
    nw = max(1, len(client.scheduler_info().get("workers", {}))) if client is not None else 1
    chunk = max(1, -(-len(Q) // nw)) if client is not None else len(Q)
    from pipeline.jobs import progress

    passes = progress.Passes("select")
    stack.callback(passes.close)
    return Problem(
        config.robot,
        Q,
        pts,
        mode,
        weights,
        runner=DaskRunner(client) if client is not None else None,
        chunk=chunk,
        payload_geometry=geometry,
        progress=passes,
    )


def _single_problem(
    rob: Robot, pts: tuple[PerformancePoint, ...], q: npt.ArrayLike | None, *, geometry: PayloadGeometry | None
) -> tuple[Problem, str]:
    """The problem at one configuration ``q`` [rad] (``--q`` or ``[selection] q``), and its description."""
    if q is None:
        raise InputError("no configuration: give --q (rad) or [selection] q in the config", "--q")
    qv = np.asarray(q, dtype=float).reshape(-1)
    if qv.shape != (rob.n,):
        raise InputError(f"expected {rob.n} joint angles, got {qv.size}", "--q")
    problem = Problem(rob, qv[None], pts, "single", payload_geometry=geometry)
    return problem, "q = [" + ", ".join(f"{v:.4g}" for v in qv) + "] rad"

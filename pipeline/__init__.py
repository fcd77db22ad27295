"""dcmap: the Dynamic Capability Equations of Bowling & Khatib, mapped over workspaces.

Architecture: the folders are layers; each imports only the layers below it (tests/test_layers.py).

- ``model/``         robot specs (TOML + URDF), built-in models, actuators and catalogues, grids,
                     levels and performance points, the run configuration
- ``dce/``           the maths core, batched over configurations (leading axis N): dynamics (the only
                     Pinocchio layer), E/𝔸/𝔽/𝔾/𝕋, ℂ and the speed-torque curve, the DCC, α, point
                     scales, and :func:`~pipeline.dce.capability.evaluate`. numpy + Pinocchio only.
- ``surfaces/``      statistical hypersurfaces: sections, rays, mergeable statistics (pure numpy)
- ``selection/``     actuator selection: problem, heuristic, optimisation, reports (seed 001 §3)
- ``datasets/``      columns with units, Arrow tables, the plan of parts, atomic storage, runs,
                     verification, SQL (pyarrow, polars)
- ``jobs/``          the Dask map and stats jobs
- ``viz/``           Rerun recordings and figures
- ``cli/``           the command line: parses, calls and prints
- ``errors``         the exception hierarchy;  ``bench``  ``make bench``
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from typing import Any

__version__ = "0.2.0"

#: Version of the datasets' layout (columns, names, metadata). Every output records it; an output of
#: another schema version is refused with a message saying how to rebuild it (``--overwrite``).
#: 1: dcmap 0.1; 2: dcmap 0.2 (layered package, fingerprint parts).
SCHEMA_VERSION = 2

#: Version of the numbers: bump it by hand when a change to the compute code changes the numbers on
#: purpose. It is part of every run's fingerprint (with the compute code's token stream and the
#: inputs, pipeline.model.code); the package version is recorded in the manifest, not hashed.
#: 1: dcmap 0.2 (the first fingerprint without the package version). 2: the continuum of a
#: redundant task map follows a run-time refinement rule (pipeline.dce.ik_continuum, issue 33).
COMPUTE_VERSION = 2

#: The public API (PEP 562: loaded on first use, so ``import pipeline`` stays light).
_API = {
    "load_robot": "pipeline.api",
    "load_config": "pipeline.api",
    "evaluate": "pipeline.api",
    "evaluate_sets": "pipeline.api",
    "run_map": "pipeline.api",
    "open_run": "pipeline.api",
    "taskspace_map": "pipeline.api",
    "TaskspaceRun": "pipeline.api",
    "hypersurface": "pipeline.api",
    "select": "pipeline.api",
    "check_trajectory": "pipeline.api",
    "retime": "pipeline.api",
    "Retime": "pipeline.api",
    "place": "pipeline.api",
    "compare": "pipeline.api",
    "report": "pipeline.api",
    "TrajectoryCheck": "pipeline.api",
    "Run": "pipeline.api",
    "MapResult": "pipeline.api",
    "Robot": "pipeline.model.robot",
    "RunConfig": "pipeline.model.config",
    "ActuatorSet": "pipeline.model.actuators",
    "Actuator": "pipeline.model.actuators",
    "Catalog": "pipeline.model.actuators",
    "Level": "pipeline.model.levels",
    "PerformancePoint": "pipeline.model.levels",
    "Capability": "pipeline.api",
    "SelectionResult": "pipeline.selection.result",
    "DcmapError": "pipeline.errors",
    "InputError": "pipeline.errors",
    "RobotSpecError": "pipeline.errors",
    "CatalogError": "pipeline.errors",
    "ConfigError": "pipeline.errors",
    "OutputError": "pipeline.errors",
    "QueryError": "pipeline.errors",
    "SelectionError": "pipeline.errors",
    "PathInfeasible": "pipeline.errors",
}

__all__ = ["COMPUTE_VERSION", "SCHEMA_VERSION", "__version__", *_API]


def __getattr__(name: str) -> Any:  # the API's heterogeneous names (functions, classes)
    if name in _API:
        import importlib

        value = getattr(importlib.import_module(_API[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pipeline' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)

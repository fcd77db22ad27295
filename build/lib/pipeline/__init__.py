"""dcmap: the Dynamic Capability Equations of Bowling & Khatib, mapped over workspaces.

Architecture: the folders are layers; each imports only the layers below it (tests/test_layers.py).

- ``model/``         robot specs (TOML + URDF), built-in models, actuators and catalogues, grids,
                     levels and performance points, the run configuration
- ``dce/``           the maths core, batched over configurations (leading axis N): dynamics (the only
                     Pinocchio layer), E/𝔸/𝔽/𝔾/𝕋, ℂ and the speed-torque curve, the DCC, α, point
                     scales, and :func:`~pipeline.dce.capability.evaluate`. numpy + Pinocchio only.
- ``hypersurface/``  statistical hypersurfaces: sections, rays, mergeable statistics (pure numpy)
- ``selection/``     actuator selection: problem, heuristic, optimisation, reports (seed 001 §3)
- ``datasets/``      columns with units, Arrow tables, the plan of parts, atomic storage, runs,
                     verification, SQL (pyarrow, polars)
- ``jobs/``          the Dask map and stats jobs
- ``viz/``           Rerun recordings and figures
- ``cli/``           the command line: parses, calls and prints
- ``errors``         the exception hierarchy;  ``bench``  ``make bench``
"""

__version__ = "0.1.0"

"""dcmap: the Dynamic Capability Equations of Bowling & Khatib, mapped over workspaces.

Architecture (one concept per module, pure numpy math, I/O at the edges):

Models and inputs
- ``robots/``     robot specs (TOML + URDF), built-in models (PUMA 560 AKB, planar arms)
- ``actuators``   actuators, actuator sets and catalogues (CSV with units)
- ``config``      run configuration: grid, actuator sets, levels, performance points
- ``grid``        configuration grids, streamed in chunks

The math (batched over configurations, leading axis N)
- ``dynamics``    the only Pinocchio layer: A(q), g(q), J(q), Christoffel symbols, J̇
- ``dce``         E, 𝔸, 𝔽, 𝔾, 𝕋 (seed 001 eq. 3-4, A.8-A.16)
- ``velocity``    ℂ (Coriolis bounds, A.17-A.22 and the mixed bound) and the speed-torque curve
- ``dcc``         the Dynamic Capability Curve, intercepts and limiting rows (seed 000 eq. 10-11)
- ``efficiency``  the actuation efficiency α (seed 000 §3)
- ``points``      performance-point scales (seed 001 eq. 10-12)
- ``capability``  one result type composing all of the above for a batch
- ``selection/``  actuator selection: problem, heuristic, optimisation, reports (seed 001 §3)

Datasets and outputs
- ``schema``, ``tables``  columns with units; results -> Arrow tables
- ``storage``     atomic Parquet parts, manifest, run lock
- ``mapping``     the map job: grid x actuator sets -> Dask tasks -> Parquet
- ``verify``      validation of a finished output directory
- ``query``       SQL over the datasets (Polars)
- ``stats``       statistical hypersurfaces (Dask tree reduction)
- ``recording``   Rerun recordings;  ``figures``  PNG/SVG figures
- ``cli``, ``commands/``  the command line;  ``bench``  ``make bench``
"""

__version__ = "0.1.0"

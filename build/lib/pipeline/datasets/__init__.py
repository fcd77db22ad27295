"""Datasets and outputs: columns with units, Arrow tables, atomic Parquet parts, verification, SQL.

Imports pyarrow and polars; no scheduler or UI library.

- :mod:`~pipeline.datasets.schema`   columns with types and units;  :mod:`~pipeline.datasets.tables` results -> Arrow
- :mod:`~pipeline.datasets.plan`     the parts of a run (actuator set × grid chunk)
- :mod:`~pipeline.datasets.storage`  atomic writes, manifest, run lock
- :mod:`~pipeline.datasets.runs`     reading a finished run and its derived outputs
- :mod:`~pipeline.datasets.verify`   validation of an output directory
- :mod:`~pipeline.datasets.query`    SQL over the datasets (Polars)
- :mod:`~pipeline.datasets.inspect_json`  one configuration as JSON
"""

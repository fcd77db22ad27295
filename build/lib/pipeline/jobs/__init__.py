"""Jobs: the Dask map (grid × actuator sets -> Parquet parts) and the stats reduction.

Imports Dask; no UI library.
"""

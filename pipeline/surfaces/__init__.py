"""Statistical Dynamic Capability Hypersurfaces, pure numpy (seed 001 §2 Fig. 5, §3.4 eq. 18).

- :mod:`~pipeline.surfaces.settings`  the ``[stats]`` table: section axes, reference magnitudes, rays
- :mod:`~pipeline.surfaces.rays`      ray directions and the distance along each ray (point scales)
- :mod:`~pipeline.surfaces.moments`   mergeable per-ray statistics (min/max/mean/std/quantiles)

The Dask job that runs them over a map's parts is :mod:`pipeline.jobs.stats`.
"""

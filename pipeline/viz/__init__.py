"""Visualisation: Rerun recordings and matplotlib figures (PNG/SVG). No scheduler or CLI library."""

#: Default number of configurations put on the ``config`` timeline of a recording
#: (:mod:`pipeline.viz.sampling`); here, so that the CLI's option default loads no dataset library.
DEFAULT_MAX_CONFIGS = 5000

"""Output locations and their I/O (being split into one module per concern)."""

from pipeline.datasets.storage.atomic import *  # noqa: F403

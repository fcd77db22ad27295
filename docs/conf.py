"""Sphinx configuration of the dcmap documentation (``make docs``: offline, warnings are errors).

Pages are Markdown (MyST); notebooks are executed at build time (myst-nb); the CLI and dataset
references are generated from the code before the build (``docs/_ext/dcmap_reference.py``); the
API reference comes from the docstrings (autodoc)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent / "_ext"))

import pipeline  # noqa: E402

project = "dcmap"
author = "the dcmap authors"
release = version = pipeline.__version__
copyright = "dcmap authors, BSD-3-Clause"

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.napoleon", "dcmap_reference"]
source_suffix = {".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = [
    "_build",
    "_generated",
    "notebooks/make_notebooks.py",
    "Thumbs.db",
    ".DS_Store",
    "**.ipynb_checkpoints",
    "_ext",
]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

# Notebooks: executed on every build (they map small grids; a few seconds each); an error fails it.
nb_execution_mode = "force"
nb_execution_timeout = 600
nb_execution_raise_on_error = True
nb_execution_show_tb = True

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}

html_theme = "furo"
html_title = f"dcmap {release}"
html_static_path: list[str] = []
# Offline: no external fonts, scripts or search indexes are fetched by the pages themselves.
html_theme_options = {"navigation_with_keys": True}

"""CLI command groups beyond the core ones in :mod:`pipeline.cli`, each registering on :data:`app`."""

from __future__ import annotations

import typer


app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Manipulator dynamic capability (Bowling & Khatib DCE): maps, datasets, recordings. SI units throughout.")

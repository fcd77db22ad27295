"""CLI command groups beyond the core ones in :mod:`pipeline.cli`, each registering on :data:`app`."""

from __future__ import annotations

import typer

from pipeline.errors import InputError

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Manipulator dynamic capability (Bowling & Khatib DCE): maps, datasets, recordings. SI units throughout.")


def parse_floats(text: str, n: int | None, option: str) -> list[float]:
    """Comma-separated finite numbers (exactly n of them when n is given), else InputError."""
    try:
        vals = [float(x) for x in text.replace(" ", "").split(",") if x != ""]
    except ValueError:
        raise InputError(f"expected comma-separated numbers, got {text!r}", option) from None
    if n is not None and len(vals) != n:
        raise InputError(f"expected {n} comma-separated numbers, got {len(vals)}", option)
    if not all(abs(v) < float("inf") for v in vals):
        raise InputError("values must be finite", option)
    return vals

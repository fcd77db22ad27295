"""Commands: validation of finished outputs (verify)."""

from __future__ import annotations

import sys

import typer

from pipeline.cli.app import app, quiet_option


@app.command("verify")
def verify_cmd(
    robot: str = typer.Argument(
        ..., metavar="ROBOT", help="built-in robot or a path to a .toml (the config is read from the manifest)"
    ),
    out: str | None = typer.Option(
        None, metavar="DIR|URL", help="output directory or object-store URL (default: outputs/<robot>)"
    ),
    quiet_: bool = quiet_option(),
) -> None:
    """Check a finished output directory: parts readable, schema and units as documented, row
    counts as in the manifest, no duplicate keys, status complete. Exit 0 (ok) or 1 (problems)."""
    from pipeline.datasets.storage import default_out
    from pipeline.datasets.verify import verify

    problems, info = verify(robot, out)
    if problems:
        typer.echo(f"{len(problems)} problem(s) in {out or default_out(robot)}:", err=True)
        for p in problems:
            typer.echo(f"  - {' '.join(p.split())}", err=True)
        sys.exit(1)
    typer.echo(
        f"ok: {info['out']}: {info['robot']}, {info['parts']} parts x 2 datasets, {info['rows']} capability rows, "
        f"schema and units as documented, no duplicate keys, status complete, derived outputs current"
    )

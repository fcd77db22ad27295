"""Commands: validation of finished outputs (verify)."""

from __future__ import annotations

import sys

import typer

from pipeline import api
from pipeline.cli.app import app, quiet_option
from pipeline.cli.options import MapOut, MapRobot, target


@app.command("verify")
def verify_cmd(robot: MapRobot, out: MapOut = None, quiet_: bool = quiet_option()) -> None:
    """Check a finished output directory: parts readable, schema and units as documented, row
    counts as in the manifest, no duplicate keys, status complete. Exit 0 (ok) or 1 (problems)."""
    t = target(robot, out)
    problems, info = api.verify(t)
    if problems:
        typer.echo(f"{len(problems)} problem(s) in {t.out}:", err=True)
        for p in problems:
            typer.echo(f"  - {' '.join(p.split())}", err=True)
        sys.exit(1)
    typer.echo(
        f"ok: {info['out']}: {info['robot']}, {info['parts']} parts x 2 datasets, {info['rows']} capability rows, "
        f"schema and units as documented, no duplicate keys, status complete, derived outputs current"
    )

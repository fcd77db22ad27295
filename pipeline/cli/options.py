"""Parameters that several commands share, as ``Annotated`` aliases (one line per parameter, one
definition per parameter): ``robot: MapRobot``, ``out: MapOut = None``."""

from __future__ import annotations

from typing import Annotated

import typer

#: ``--out`` of the commands that read a map run.
OUT_HELP = "output directory (or s3://, gs://, abfs:// URL) of the map run (default: outputs/<ROBOT>)"

#: ROBOT of the commands that read a map run (its output is outputs/<ROBOT> unless --out).
MapRobot = Annotated[
    str, typer.Argument(metavar="ROBOT", help="robot name (its map output is outputs/<ROBOT>) or a .toml")
]
#: ``--out DIR|URL``: the map run read (default outputs/<ROBOT>).
MapOut = Annotated[str | None, typer.Option("--out", metavar="DIR|URL", help=OUT_HELP)]

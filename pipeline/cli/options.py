"""Parameters that several commands share, as ``Annotated`` aliases (one line per parameter, one
definition per parameter): ``robot: MapRobot``, ``out: MapOut = None``; and :func:`target`, the
one resolution of TARGET every command that reads a run or a robot uses."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pipeline import api
from pipeline.cli.app import note

if TYPE_CHECKING:
    from pipeline.api import Location, Target

#: TARGET of every command that reads a run or a robot (:mod:`pipeline.datasets.target`).
TARGET_HELP = (
    "a built-in robot (see `robots`), a run's name under outputs/, a config file (.toml), an output directory "
    "or a URL (file://, s3://, gs://, abfs://); a bare name is the run outputs/NAME when it exists, else the "
    "built-in robot"
)
#: ``--out`` of the commands that read a map run: the same meaning everywhere.
OUT_HELP = "the map run's output directory or URL (s3://, gs://, abfs://, file://); default: TARGET's run"

#: TARGET of the commands that read a map run (its output is outputs/<name> unless --out).
MapRobot = Annotated[str, typer.Argument(metavar="TARGET", help=TARGET_HELP, show_default=False)]
#: ``--out DIR|URL``: the map run read (default: TARGET's run).
MapOut = Annotated[str | None, typer.Option("--out", metavar="DIR|URL", help=OUT_HELP)]
#: ``--payload KG`` of ``check`` and ``retime``: a point mass [kg] at the operational point.
Payload = Annotated[
    float | None, typer.Option("--payload", metavar="KG", help="point mass at the operational point [kg]")
]


def target(text: str | Path, out: str | None = None) -> Target:
    """TARGET resolved once (:func:`pipeline.api.resolve_target`), with its note (a bare name that
    is both a run and a built-in config that differ) on stderr unless ``--quiet``."""
    t = api.resolve_target(str(text), out)
    if t.note:
        note(t.note)
    return t


def run_out(text: str | Path, out: str | None = None) -> Location:
    """The output location of TARGET's run (:func:`target`)."""
    return target(text, out).out


def echo_result(summary: dict, lines: list[str], *, as_json: bool, out: Path, files: list[Path]) -> None:
    """A command's summary: as JSON (``--json``), else its ``lines`` and the files it wrote under
    ``out`` (the one form ``check`` and ``retime`` print)."""
    if as_json:
        typer.echo(api.dumps(summary))
        return
    for line in lines:
        typer.echo(line)
    typer.echo(f"wrote {out}: {', '.join(str(p.relative_to(out)) for p in files)}")

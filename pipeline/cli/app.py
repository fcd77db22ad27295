"""The Typer application, its shared options, and the entry point that keeps the CLI's promises.

Exit codes (docs/getting-started.md, "Exit codes"): 0 success; 1 a result that is not what was asked (``verify``
found problems, ``select`` infeasible); 2 a user error (bad input, usage mistake, refused
output), a storage failure or a failed map run (:class:`~pipeline.errors.RunFailed`)
— one line ``error: …`` on stderr and at most one hint line, never a traceback;
130 / 143 interrupted by SIGINT / SIGTERM (``128 + signal``).

Typer 0.29 bundles its own copy of click as ``typer._click``: its exceptions are caught here, not
``click``'s (which are other classes).
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from typer._click import Context  # typer 0.29's bundled click

HELP = (
    "Manipulator dynamic capability (Bowling & Khatib DCE): maps, datasets, recordings. SI units throughout.\n\n"
    "Exit codes: 0 ok, 1 problems found / selection infeasible, 2 usage or input error, "
    "130 / 143 interrupted (SIGINT / SIGTERM)."
)

# Plain (click-style) help: flags print as flags, help texts with brackets ([[points]]) print as
# written (rich markup would swallow them), and the output is the same in a terminal and a pipe.
app = typer.Typer(
    add_completion=True,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
    help=HELP,
)


def _version(value: bool) -> None:
    if value:
        from pipeline import __version__

        typer.echo(f"dcmap {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        "-V",
        help="print the version and exit",
        is_eager=True,
        callback=_version,
        show_default=False,
    ),
) -> None:
    """Manipulator dynamic capability (Bowling & Khatib DCE): maps, datasets, recordings."""


def flag(help: str, *names: str) -> bool:
    """A boolean option that is off unless given (``--overwrite``), shown as a flag in ``--help``."""
    return typer.Option(False, *names, help=help, show_default=False)


def quiet_option() -> bool:
    """``--quiet`` / ``-q``: no progress bar (bars are off anyway when stderr is not a terminal)."""
    return typer.Option(
        False,
        "--quiet",
        "-q",
        help="no progress bar (bars go to stderr, only when it is a terminal)",
        show_default=False,
    )


def allow_partial_option() -> bool:
    return typer.Option(
        False,
        "--allow-partial",
        show_default=False,
        help="use an interrupted (incomplete) map run: warn on stderr instead of refusing",
    )


def quiet(value: bool) -> None:
    """Apply a command's ``--quiet`` to every progress bar it draws."""
    from pipeline.jobs import progress

    progress.configure(value)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def _usage_hint(ctx: Context | None) -> str | None:
    """``usage: python -m pipeline map [OPTIONS] ROBOT  (-h for help)``: one line."""
    if ctx is None:
        return None
    try:
        usage = _one_line(ctx.get_usage())
    except Exception:
        return None
    if usage.lower().startswith("usage:"):
        usage = usage[6:].strip()
    return f"usage: {usage}  (see: {ctx.command_path} --help)"


def main(argv: list[str] | None = None) -> None:
    """Entry point (``dcmap``, ``python -m pipeline``): run the app and map every outcome to its
    exit code and at most two lines on stderr (module docstring)."""
    from typer._click import exceptions as cx  # typer 0.29's bundled click

    from pipeline.errors import DcmapError, InputError
    from pipeline.jobs import interrupt

    code = 0
    try:
        with interrupt.installed():
            rv = app(args=argv, standalone_mode=False)
        code = rv if isinstance(rv, int) else 0
    except interrupt.Interrupted as exc:
        typer.echo(exc.one_line(), err=True)
        code = exc.exit_code
        if argv is None:  # the real command line: do not wait for worker threads still finishing a task
            import os

            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    except KeyboardInterrupt:  # raised by a library before our handler was installed
        typer.echo("interrupted (SIGINT)", err=True)
        code = 130
    except cx.NoArgsIsHelpError as exc:  # bare `dcmap`: the help, on stderr, exit 2 (as click)
        typer.echo(exc.format_message(), err=True)
        code = 2
    except cx.UsageError as exc:  # NoSuchOption, BadParameter, MissingParameter, unknown command
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        hint = _usage_hint(exc.ctx)
        if hint:
            typer.echo(hint, err=True)
        code = 2
    except InputError as exc:
        typer.echo(f"error: {exc.one_line()}", err=True)
        code = 2
    except DcmapError as exc:
        typer.echo(f"error: {_one_line(exc)}", err=True)
        code = getattr(exc, "exit_code", 1)  # RunFailed: 2
    except cx.ClickException as exc:  # e.g. FileError
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        code = 2
    except typer.Exit as exc:
        code = getattr(exc, "exit_code", 0) or 0
    except typer.Abort:
        typer.echo("aborted", err=True)
        code = 130
    except BrokenPipeError:  # `dcmap query ... | head`
        sys.stderr.close()
        code = 0
    if code:
        sys.exit(code)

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
        from pipeline.api import version

        typer.echo(f"dcmap {version}")
        raise typer.Exit(0)


#: ``--quiet`` of this invocation (the app option, or the command's own).
_QUIET = {"on": False}
QUIET_HELP = "no progress bars and no notes on stderr (warning: and error: lines are always printed)"


def quiet(value: bool, *, reset: bool = False) -> None:
    """Apply ``--quiet`` (the app option ``dcmap --quiet CMD`` or the command's ``CMD --quiet``):
    no progress bar, no ``note:`` line; ``warning:`` and ``error:`` lines stay. A command's
    ``quiet(False)`` keeps the app's ``--quiet``; only the app (``reset``, once per invocation) sets
    it afresh."""
    from pipeline.api import configure_progress

    _QUIET["on"] = bool(value) or (not reset and _QUIET["on"])
    configure_progress(_QUIET["on"])


def _quiet_callback(value: bool) -> bool:
    if value:
        quiet(True)
    return value


def note(line: str) -> None:
    """A ``note:`` line on stderr (what was resolved, a deprecated form), unless ``--quiet``."""
    if not _QUIET["on"]:
        typer.echo(f"note: {line}", err=True)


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
    quiet_: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP, show_default=False),
) -> None:
    """Manipulator dynamic capability (Bowling & Khatib DCE): maps, datasets, recordings."""
    quiet(quiet_, reset=True)


def flag(help: str, *names: str) -> bool:
    """A boolean option that is off unless given (``--overwrite``), shown as a flag in ``--help``."""
    return typer.Option(False, *names, help=help, show_default=False)


def quiet_option() -> bool:
    """``CMD --quiet`` / ``-q``: the same as the app option ``dcmap --quiet CMD`` (:func:`quiet`)."""
    return typer.Option(False, "--quiet", "-q", help=QUIET_HELP, show_default=False, callback=_quiet_callback)


def allow_partial_option() -> bool:
    return typer.Option(
        False,
        "--allow-partial",
        show_default=False,
        help="use an interrupted (incomplete) map run: warn on stderr instead of refusing",
    )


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


def _exit_code(exc: BaseException) -> int | None:
    """The exit code of an outcome of the app (module docstring), its line(s) written to stderr;
    None for an exception that is not one of the CLI's outcomes (a bug: re-raised)."""
    from typer._click import exceptions as cx  # typer 0.29's bundled click

    from pipeline.errors import DcmapError, InputError

    if isinstance(exc, KeyboardInterrupt):  # raised by a library before our handler was installed
        typer.echo("interrupted (SIGINT)", err=True)
        return 130
    if isinstance(exc, cx.NoArgsIsHelpError):  # bare `dcmap`: the help, on stderr, exit 2 (as click)
        typer.echo(exc.format_message(), err=True)
        return 2
    if isinstance(exc, cx.UsageError):  # NoSuchOption, BadParameter, MissingParameter, unknown command
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        hint = _usage_hint(exc.ctx)
        if hint:
            typer.echo(hint, err=True)
        return 2
    if isinstance(exc, InputError):
        typer.echo(f"error: {exc.one_line()}", err=True)
        return 2
    if isinstance(exc, DcmapError):
        typer.echo(f"error: {_one_line(exc)}", err=True)
        return getattr(exc, "exit_code", 1)  # RunFailed: 2
    return _other_exit_code(exc)


def _other_exit_code(exc: BaseException) -> int | None:
    """:func:`_exit_code` of click's own outcomes (a file error, Exit, Abort) and a closed pipe."""
    from typer._click import exceptions as cx

    if isinstance(exc, cx.ClickException):  # e.g. FileError
        typer.echo(f"error: {_one_line(exc.format_message())}", err=True)
        return 2
    if isinstance(exc, typer.Exit):
        return getattr(exc, "exit_code", 0) or 0
    if isinstance(exc, typer.Abort):
        typer.echo("aborted", err=True)
        return 130
    if isinstance(exc, BrokenPipeError):  # `dcmap query ... | head`
        sys.stderr.close()
        return 0
    return None


def main(argv: list[str] | None = None) -> None:
    """Entry point (``dcmap``, ``python -m pipeline``): run the app and map every outcome to its
    exit code and at most two lines on stderr (module docstring)."""
    from pipeline.api import Interrupted, interrupt_handlers

    quiet(False, reset=True)  # one invocation's --quiet does not carry over to the next (in-process calls)
    code: int | None = 0
    try:
        with interrupt_handlers():
            rv = app(args=argv, standalone_mode=False)
        code = rv if isinstance(rv, int) else 0
    except Interrupted as exc:
        typer.echo(exc.one_line(), err=True)
        code = exc.exit_code
        if argv is None:  # the real command line: do not wait for worker threads still finishing a task
            import os

            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
    except (KeyboardInterrupt, Exception) as exc:
        code = _exit_code(exc)
        if code is None:
            raise
    if code:
        sys.exit(code)

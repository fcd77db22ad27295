"""Usage mistakes, --version, -h and --help through the real command line (pipeline/cli/app.py)."""

from __future__ import annotations

import re

import pytest

from pipeline import __version__
from tests.helpers import ROOT

USAGE_MISTAKES = [
    ["map"],  # missing robot
    ["inspect", "puma560"],  # missing --q
    ["map", "puma560", "--workers", "abc"],  # wrong type
    ["bogus"],  # unknown command
    ["map", "puma560", "--bogus"],  # unknown option
    ["query", "-- x"],  # no target
    ["query", "SELECT 1 FROM capability"],  # no target (no silent default robot)
    ["map", "puma560", "--chunk"],  # option without its value
]


@pytest.mark.parametrize("argv", USAGE_MISTAKES, ids=lambda a: " ".join(a) or "bare")
def test_usage_mistake_is_one_error_line_and_exit_2(cli, argv):
    r = cli(*argv)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert 1 <= len(lines) <= 2, r.stderr
    assert lines[0].startswith("error: "), r.stderr
    if len(lines) == 2:
        assert lines[1].startswith("usage: "), r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_missing_argument_names_it(cli):
    r = cli("map")
    assert "ROBOT" in r.stderr.splitlines()[0]
    r = cli("inspect", "puma560")
    assert "--q" in r.stderr.splitlines()[0]
    r = cli("query", "SELECT 1 FROM capability")
    assert "no target" in r.stderr and "query ROBOT" in r.stderr


def test_bare_command_prints_the_command_list(cli):
    r = cli()
    assert r.returncode == 2 and "Traceback" not in r.stderr
    for cmd in ("map", "query", "robots", "init", "verify"):
        assert re.search(rf"^\s+{cmd}\s", r.stderr, re.M), cmd


def test_version(cli):
    r = cli("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"dcmap {__version__}" and r.stderr == ""


def test_short_help_is_help(cli):
    a, b = cli("-h"), cli("--help")
    assert a.returncode == b.returncode == 0 and a.stdout == b.stdout and "Commands:" in a.stdout
    m, mh = cli("map", "-h"), cli("map", "--help")
    assert m.returncode == 0 and m.stdout == mh.stdout


def test_help_shows_flags_as_flags_and_readable_defaults(cli):
    text = cli("map", "--help").stdout
    assert re.search(r"^\s+--overwrite\s{2,}\S", text, re.M), text  # no value placeholder
    assert re.search(r"^\s+-q, --quiet\s{2,}\S", text, re.M)
    assert "<bool>" not in text and "no-overwrite" not in text
    text = cli("select", "--help").stdout
    assert "[[points]]" in text  # printed as written, not swallowed as markup
    assert re.search(r"^\s+--workspace\s{2,}\S", text, re.M)
    text = cli("inspect", "--help").stdout
    assert re.search(r"^\s+--json\s{2,}\S", text, re.M)


def test_every_command_has_quiet(cli):
    text = cli("--help").stdout
    cmds = re.findall(r"^  (\w+)\s{2,}", text.split("Commands:")[1], re.M)
    assert {"map", "query", "stats", "record", "plot", "show", "select", "verify", "robots", "init"} <= set(cmds)
    for c in cmds:
        assert "--quiet" in cli(c, "--help").stdout, c


def test_shell_completion_is_available():
    """A bash user's ``--show-completion``. Typer finds the shell from the process tree, so the
    command runs in a real process whose parent is bash (``; true`` keeps bash from exec-ing it),
    whatever runs the suite (make's sh, CI's bash)."""
    import shlex
    import subprocess
    import sys

    cmd = f"{shlex.quote(sys.executable)} -m pipeline --show-completion; true"
    r = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert "complete" in r.stdout.lower(), r.stderr


@pytest.mark.parametrize("argv", [["robots"], ["map", "no-such-robot"], ["--version"]])
def test_a_command_leaves_the_callers_signal_handlers_as_they_were(argv, capsys):
    """The CLI as a library call (the API, a notebook, an in-process test): its SIGINT/SIGTERM
    handlers live only while the command runs, however it ends (ok, an error, an exit)."""
    import signal

    from tests.helpers import run_cli

    def mine(signum, frame):  # the caller's own handler
        pass

    old = {s: signal.signal(s, mine) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        run_cli(argv, capsys)
        assert signal.getsignal(signal.SIGINT) is mine and signal.getsignal(signal.SIGTERM) is mine
    finally:
        for s, h in old.items():
            signal.signal(s, h)

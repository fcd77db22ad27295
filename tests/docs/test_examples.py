"""Every command and query of the docs (README.md, docs/*.md) and of the configs' comments is run,
and its output compared with the one the page shows (timings and paths normalised). A stale
example fails here. The blocks that cannot run here are listed in :data:`NO_RUN`, in one place.

The commands run in a scratch directory holding a copy of ``configs/`` and ``catalogs/`` and the
maps ``make map`` would have written there (``outputs/puma560`` with its stats, ``outputs/panda``).
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.docs.blocks import ROOT, Example, all_examples
from tests.helpers import run_cli

pytestmark = pytest.mark.slow

#: Commands that are not run, by the start of the command, with the reason. One place for all.
NO_RUN = {
    "make ": "make bootstraps .venv/: CI runs make lint, make test and make docs itself, and "
    "`make map ROBOT=puma560` is map + stats + record + plot + report, which the fixture runs",
    "pip install": "installs from the network",
    "dask scheduler": "starts a cluster scheduler (tests/jobs/test_cluster.py starts one on 127.0.0.1)",
    "dask worker": "starts cluster workers on other hosts",
    "python -m pipeline map puma560 --config configs/my.toml --scheduler tcp://HEAD:8786": "a cluster, a real bucket",
    "python -m pipeline verify puma560 --out s3://my-bucket": "a real S3 bucket",
    'python -m pipeline query "SELECT COUNT(*) FROM capability" --out s3://my-bucket': "a real S3 bucket",
}
#: Synopsis lines (the usage summary): placeholders in capitals or alternatives with ``|``.
SYNOPSIS = re.compile(r"\b(ROBOT|TARGET|FILE|TRAJ|SET|PATH|DIR|COMMAND)\b|\[--|stats\|record")


def skipped(e: Example) -> str | None:
    for prefix, why in NO_RUN.items():
        if e.command.startswith(prefix):
            return why
    if SYNOPSIS.search(e.command):
        return "a synopsis line (placeholders), not a command"
    return None


def run_example(command: str, cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """``dcmap ARGS`` and ``python -m pipeline ARGS`` in-process (:func:`run_cli`); any other
    ``python ...`` (a module's generator, an example script) in a subprocess."""
    words = shlex.split(command)
    if words[0] == "dcmap":
        return run_cli(words[1:], cwd=cwd, env=env)
    assert words[0] == "python", command
    if words[1:3] == ["-m", "pipeline"]:
        return run_cli(words[3:], cwd=cwd, env=env)
    return subprocess.run(
        [sys.executable, *words[1:]], cwd=cwd, env={**os.environ, **env}, capture_output=True, text=True, timeout=600
    )


def normalise(text: str, cwd: Path) -> list[str]:
    text = text.replace(str(cwd) + os.sep, "").replace(str(cwd), ".")
    text = re.sub(r"in \d+(\.\d+)? s\b", "in <t> s", text)
    text = re.sub(r"\([\d,.]+ (rows|cfg)/s\)", "(<rate>)", text)
    return [ln.rstrip() for ln in text.strip("\n").splitlines()]


def same(shown: list[str], got: list[str]) -> bool:
    """Line by line; a shown line ending in "…" matches any line that starts like it."""
    if len(shown) != len(got):
        return False
    return all(g.startswith(s[:-1]) if s.endswith("…") else g == s for s, g in zip(shown, got))


@pytest.fixture(scope="module")
def workspace(tmp_path_factory) -> Path:
    """A scratch directory like a checkout after `make map ROBOT=puma560` and `make map ROBOT=panda`."""
    cwd = tmp_path_factory.mktemp("docs")
    for d in ("configs", "catalogs"):
        shutil.copytree(ROOT / d, cwd / d)
    for cmd in (
        "map puma560 --scheduler sync -q",
        "stats puma560 --scheduler sync -q",
        "map panda --scheduler sync -q",
    ):
        r = run_cli(cmd.split(), cwd=cwd)
        assert r.returncode == 0, r.stderr
    return cwd


def test_no_run_entries_are_all_used():
    commands = [e.command for e in all_examples()]
    for prefix in NO_RUN:
        assert any(c.startswith(prefix) for c in commands), f"NO_RUN entry matches no example: {prefix!r}"


def test_every_example_runs_and_prints_what_the_page_shows(workspace):
    env = {"PYTHONPATH": str(ROOT), "COLUMNS": "100"}
    failures, ran, last_code = [], 0, 0
    for e in all_examples():
        if skipped(e):
            continue
        if e.command == "echo $?":
            got = [str(last_code)]
        else:
            r = run_example(e.command, workspace, env)
            last_code, ran = r.returncode, ran + 1
            got = normalise(r.stdout, workspace)
            if e.output is None and r.returncode != 0:
                failures.append(f"{e.where}: `{e.command}` exited {r.returncode}: {r.stderr.strip()[-300:]}")
                continue
        if e.output is not None:
            shown = normalise(e.output, workspace)
            if not same(shown, got):
                failures.append(
                    f"{e.where}: `{e.command}` printed\n" + "\n".join(got) + "\nthe page shows\n" + "\n".join(shown)
                )
    assert not failures, "\n\n".join(failures)
    assert ran >= 15
    # the configs' comments `python -m pipeline.model.puma560 configs/urdf/puma560.urdf` and
    # `python -m pipeline.model.planar configs/urdf` rewrote the scratch copies: equal to the repo's
    for n in ("puma560.urdf", "planar2.urdf", "planar3.urdf"):
        assert (workspace / "configs" / "urdf" / n).read_text() == (ROOT / "configs" / "urdf" / n).read_text(), n

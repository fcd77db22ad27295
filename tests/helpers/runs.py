"""Small map runs, built once and shared: a fixture builds a run into a temporary directory
(``tmp_path_factory``) with :func:`small_run`; no test changes a shared run, a test that must
change one works on its own copy (:func:`copy_run`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, NamedTuple

from tests.helpers.cli import ok, run_cli
from tests.helpers.configs import small_config


class Run(NamedTuple):
    """A run: its config file and its output folder."""

    cfg: Path
    out: Path


def small_run(tmp: Path, arm: str = "puma560", *, derived: tuple[str, ...] = (), **changes: Any) -> Run:
    """The small run of ``arm`` (:func:`tests.helpers.configs.small_config` with ``changes``)
    mapped into ``tmp/out`` (in-process, sync scheduler), then the ``derived`` outputs built in
    that order (``"stats"``, ``"record"``, ``"plot"``)."""
    cfg = small_config(tmp, arm, **changes)
    out = tmp / "out"
    ok(run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"]))
    for cmd in derived:
        ok(run_cli([cmd, arm, "--out", out, *(("--scheduler", "sync") if cmd == "stats" else ()), "-q"]))
    return Run(cfg, out)


def copy_run(run: Run, dest: Path) -> Run:
    """A copy of ``run`` in the new folder ``dest``, for a test that changes it: its config as
    ``dest/NAME.toml`` and its outputs as ``dest/out``, the copy's manifest naming the copied
    config (so that editing it leaves the shared run alone)."""
    dest.mkdir(parents=True, exist_ok=True)
    cfg = Path(shutil.copy(run.cfg, dest / run.cfg.name))
    out = dest / "out"
    shutil.copytree(run.out, out)
    man = out / "manifest.json"
    man.write_text(man.read_text().replace(json.dumps(str(run.cfg.resolve())), json.dumps(str(cfg.resolve()))))
    return Run(cfg, out)

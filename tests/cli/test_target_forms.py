"""One argument convention (issue 33): every command that reads a run or a robot takes TARGET as a
built-in robot, a run's name under outputs/, a config file, an output directory or a URL, and each
form gives the same result; a bare name that is both a run and a built-in config that differ says
which it used; ``--quiet`` (the app option or the command's) leaves only ``warning:``/``error:``
lines on stderr, on every command."""

from __future__ import annotations

import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from pipeline import api
from pipeline.model.robot import CONFIGS, data_dir
from tests.helpers import run_cli, task_config

ROBOT = "planar2"
BUILTIN = CONFIGS / f"{ROBOT}.toml"


def run(argv: list, capsys: pytest.CaptureFixture) -> tuple[int, str, str]:
    """``dcmap ARGV`` in-process (:func:`tests.helpers.run_cli`): (exit code, stdout, stderr)."""
    return tuple(run_cli(argv))  # type: ignore[return-value]


@pytest.fixture(scope="module")
def cwd(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A working directory with ``outputs/planar2`` (the built-in config, mapped, with stats), its
    copy ``outputs/myrun`` (a run's name that is no built-in robot), and ``outputs/planar3``: a
    copy of the planar2 run under the name of another built-in robot (the two differ)."""
    root = tmp_path_factory.mktemp("targets")
    old = os.getcwd()
    os.chdir(root)
    try:
        api.run_map(ROBOT, scheduler="sync")
        api.compute_stats(ROBOT, scheduler="sync")
        shutil.copytree(root / "outputs" / ROBOT, root / "outputs" / "myrun")
        shutil.copytree(root / "outputs" / ROBOT, root / "outputs" / "planar3")
        api.run_map(_task_config(root), scheduler="sync")  # outputs/puma560_task, from another config
        (root / "traj.csv").write_text("t,q1,q2\n0,0,0\n0.5,0.2,0.1\n1,0.4,0.2\n1.5,0.5,0.3\n2,0.5,0.3\n")
        yield root
    finally:
        os.chdir(old)


def _task_config(tmp: Path) -> Path:
    """A small task-space config of the PUMA 560 (8 voxels x 2 orientations), ``[robot] name =
    "puma560_task"``: the name of a built-in robot whose config is another file."""
    grid = (
        '[grid]\nkind = "task"\nbox = { x = [0.3, 0.4], y = [-0.05, 0.05], z = [0.0, 0.1], step = 0.1 }\n'
        'orientations = "any"\norientation_count = 2\nseeds = 8\n'
    )
    cfg = task_config(tmp, grid, name="task")
    return cfg


def forms(root: Path) -> dict[str, str]:
    """TARGET forms of the planar2 run (kind -> text)."""
    d = root / "outputs" / ROBOT
    return {"run": ROBOT, "other name": "myrun", "config": str(BUILTIN), "directory": str(d), "url": d.as_uri()}


def _same(outputs: dict[str, str]) -> None:
    """Every form's normalised output equals the first's (and is not empty)."""
    first = next(iter(outputs.values()))
    assert first.strip()
    for form, text in outputs.items():
        assert text == first, f"{form} differs:\n{text}\n---\n{first}"


def _norm(text: str, root: Path) -> str:
    """Output without what legitimately differs between forms: the run's path as written, its
    folder's name (the copy ``myrun``), times."""
    text = text.replace(str(root) + "/", "").replace("file://", "").replace("myrun", ROBOT)
    text = re.sub(r"outputs/planar2", "OUT", text)
    return re.sub(r"\d+(\.\d+)? s\b|\([\d,]+ (rows|cfg)/s\)", "T", text)


def test_the_resolution_order(cwd):
    f = forms(cwd)
    kinds = {form: api.resolve_target(text).kind for form, text in f.items()}
    assert kinds == {"run": "run", "other name": "run", "config": "config", "directory": "directory", "url": "url"}
    locs = {Path(str(api.resolve_target(t).out)).resolve() for t in f.values()}
    assert locs == {(cwd / "outputs" / ROBOT).resolve()} | {(cwd / "outputs" / "myrun").resolve()}
    assert api.resolve_target("ur5").kind == "robot"  # a built-in robot without a run
    both = api.resolve_target("planar3")  # a run and a built-in config of another file
    assert both.kind == "run" and both.note and "planar3" in both.note and str(BUILTIN) in both.note
    assert api.resolve_target(ROBOT).note is None  # its run is of the built-in config itself


@pytest.mark.parametrize(
    "args",
    [
        ["query", "{T}", "SELECT COUNT(*) AS n, AVG(alpha_pct) AS a FROM capability"],
        ["query", "{T}", "SELECT COUNT(*) AS n FROM stats"],
        ["schema", "{T}"],
        ["inspect", "{T}", "--q", "0.3,-0.4"],
        ["verify", "{T}"],
        ["show", "{T}", "--config-id", "7"],
        ["map", "{T}", "--scheduler", "sync"],
        ["compare", "{T}", "myrun", "--no-figures", "--json"],
        ["check", "{T}", "traj.csv", "--json", "--no-figure", "--no-recording", "--out", "chk"],
    ],
    ids=lambda a: a[0] + ("-stats" if "stats" in a[-1] else ""),
)
def test_every_form_gives_the_same_result(cwd, capsys, args):
    _same_in_every_form(cwd, capsys, args)


@pytest.mark.slow
@pytest.mark.parametrize("args", [["stats", "{T}", "--scheduler", "sync"], ["report", "{T}"]], ids=lambda a: a[0])
def test_every_form_gives_the_same_result_of_a_derived_output(cwd, capsys, args):
    _same_in_every_form(cwd, capsys, args)


def _same_in_every_form(cwd, capsys, args: list[str]) -> None:
    """``args`` with TARGET ({T}) in every form: exit 0 each time, and the same output."""
    results = {}
    for form, text in forms(cwd).items():
        code, out, err = run([a.replace("{T}", text) for a in args], capsys)
        assert code == 0, (form, err)
        results[form] = _norm(out, cwd)
    _same(results)


def test_the_robot_form_gives_what_the_run_forms_give(cwd, capsys, tmp_path, monkeypatch):
    """Where no run exists, a bare name is the built-in robot: schema and inspect match the run's."""
    here = {}
    for args in (["schema", ROBOT], ["inspect", ROBOT, "--q", "0.3,-0.4"]):
        code, out, _ = run(args, capsys)
        here[args[0]] = out
    monkeypatch.chdir(tmp_path)  # no outputs/ here
    assert api.resolve_target(ROBOT).kind == "robot"
    for args in (["schema", ROBOT], ["inspect", ROBOT, "--q", "0.3,-0.4"]):
        code, out, err = run(args, capsys)
        assert code == 0 and out == here[args[0]], err


def test_a_name_that_is_both_says_which_it_used_unless_quiet(cwd, capsys):
    code, out, err = run(["query", "planar3", "SELECT COUNT(*) AS n FROM capability"], capsys)
    assert code == 0 and "2000" in out
    assert err.startswith("note: planar3: the run outputs/planar3") and err.count("\n") == 1
    code, out, err = run(["--quiet", "query", "planar3", "SELECT COUNT(*) AS n FROM capability"], capsys)
    assert code == 0 and err == ""


def test_old_forms_work_with_a_one_line_note(cwd, capsys):
    d = str(cwd / "outputs" / ROBOT)
    code, out, err = run(["query", "SELECT COUNT(*) AS n FROM capability", "--out", d], capsys)
    assert code == 0 and "2000" in out and err.count("\n") == 1 and err.startswith("note: `query SQL --out")
    code, out, err = run(["stats", ROBOT, "--out", d, "--scheduler", "sync"], capsys)  # ROBOT --out: unchanged
    assert code == 0 and err == ""


#: Every command, with arguments that run it on the planar2 run (or its robot).
EVERY_COMMAND = {
    "map": ["map", "myrun", "--scheduler", "sync"],
    "inspect": ["inspect", ROBOT, "--q", "0.1,0.2"],
    "query": ["query", ROBOT, "SELECT COUNT(*) FROM capability"],
    "schema": ["schema", ROBOT],
    "robots": ["robots"],
    "init": ["init", ROBOT, "--to", "{TMP}/start.toml", "--force"],
    "check": ["check", ROBOT, "traj.csv", "--no-figure", "--no-recording", "--out", "{TMP}/chk"],
    "compare": ["compare", ROBOT, "myrun", "--no-figures"],
    "report": ["report", "myrun"],
    "verify": ["verify", ROBOT],
    "select": [
        "select",
        ROBOT,
        "--points",
        "1,0,0,0,0,0",
        "--q",
        "0.1,0.2",
        "--catalog",
        str(data_dir("catalogs") / "panda_joint_drives.csv"),
        "--out",
        "{TMP}/sel",
    ],
    "stats": ["stats", "myrun", "--scheduler", "sync"],
    "record": ["record", "myrun", "--max-configs", "3"],
    "plot": ["plot", "myrun", "--config-id", "2"],
    "show": ["show", ROBOT, "--config-id", "2"],
    "voxels": ["voxels", "puma560_task", "--no-record"],
    "retime": ["retime", ROBOT, "traj.csv", "--no-figure", "--samples", "50", "--out", "{TMP}/rt"],
    "place": [
        "place",
        str(CONFIGS / "place" / "puma560_cell.toml"),
        str(CONFIGS / "place" / "puma560_cell_task.csv"),
        "--no-figure",
        "--out",
        "{TMP}/pl",
    ],
}


def test_every_command_is_listed():
    from pipeline.cli import app

    assert {c.name for c in app.registered_commands} == set(EVERY_COMMAND)


@pytest.mark.slow
@pytest.mark.parametrize("where", ["app", "command"])
@pytest.mark.parametrize("name", sorted(EVERY_COMMAND))
def test_quiet_leaves_only_warning_and_error_lines(cwd, capsys, tmp_path, name, where):
    args = [a.replace("{TMP}", str(tmp_path)) for a in EVERY_COMMAND[name]]
    argv = ["--quiet", *args] if where == "app" else [*args, "--quiet"]
    code, _, err = run(argv, capsys)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    bad = [ln for ln in lines if not ln.startswith(("warning:", "error:"))]
    assert not bad, (name, code, err)
    assert code == 0, (name, code, err)


def test_quiet_is_per_invocation(cwd, capsys):
    """An in-process ``--quiet`` does not silence the next invocation."""
    run(["--quiet", "query", "planar3", "SELECT 1 AS one FROM capability LIMIT 1"], capsys)
    _, _, err = run(["query", "planar3", "SELECT 1 AS one FROM capability LIMIT 1"], capsys)
    assert err.startswith("note: planar3")
    assert np.isfinite(1.0)


def test_voxels_takes_every_form_of_a_task_map(cwd, capsys):
    """``voxels`` of a task-space map: its run name (also a built-in robot, of another config: the
    note says which was used), its config file, its directory and its URL give the same figures."""
    d = cwd / "outputs" / "puma560_task"
    texts = {"run": "puma560_task", "config": str(cwd / "task.toml"), "directory": str(d), "url": d.as_uri()}
    results = {}
    for form, text in texts.items():
        code, out, err = run(["voxels", text, "--aggregate", "reachable_fraction", "--no-record"], capsys)
        assert code == 0, (form, err)
        assert (err.startswith("note: puma560_task: the run") and err.count("\n") == 1) == (form == "run"), err
        results[form] = _norm(out.replace(str(d), "TASK").replace("outputs/puma560_task", "TASK"), cwd)
    _same(results)

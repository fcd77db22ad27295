"""Every warning a first run prints says in the line itself what it means and whether to act
(issue 33). The convention: one line, ``warning: WHAT: what it means …; No action needed if … /
unless …; otherwise …``. A first run of a grid that reaches past the URDF limits (map, stats,
record, plot, report) and of a set whose drives exceed the URDF's effort is checked line by line;
the count of rows outside the limits is checked against the capability dataset."""

from __future__ import annotations

import re
from pathlib import Path

import polars as pl
import pytest

from tests.helpers import small_config

#: the phrase that says whether to act, in every warning line
ADVICE = re.compile(r"no action needed (if|unless|on)\b", re.IGNORECASE)


def run(capsys: pytest.CaptureFixture[str], *argv: object) -> list[str]:
    """The warning lines of one in-process command (exit 0 asserted)."""
    from pipeline.cli import main

    capsys.readouterr()
    try:
        main([str(a) for a in argv])
    except SystemExit as e:
        assert e.code in (0, None), capsys.readouterr().err
    err = capsys.readouterr().err
    return [ln for ln in err.splitlines() if ln.startswith("warning:")]


def check_line(line: str) -> None:
    assert "\n" not in line and ADVICE.search(line), line
    what, _, rest = line.partition(": ")[2].partition(": ")
    assert what and rest, line  # WHAT, then what it means


@pytest.fixture
def config(tmp_path: Path) -> Path:
    """The small PUMA grid with joint 2 at 60 deg (URDF upper limit 45 deg) and a set whose joint-1
    drive gives twice the URDF's effort."""
    sets = [
        {"name": "strong_j1", "scale_peak_torque": [2, 1, 1, 1, 1, 1]},
        {"name": "original"},
        {"name": "redesign_j3_half", "scale_peak_torque": [1, 1, 0.5, 1, 1, 1]},
    ]
    values = [[0], [60, -90], [0, 90], [0, 90], [0, 45, 90], [0]]
    cfg = small_config(tmp_path, grid={"values": values}, actuator_sets=sets)
    assert "60" in cfg.read_text()
    return cfg


@pytest.mark.slow  # map, stats, record, plot and report: about 30 s on 2 shared cores
def test_a_first_run_explains_each_warning(capsys: pytest.CaptureFixture[str], config: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    lines = run(capsys, "map", "puma560", "--config", config, "--out", out, "--scheduler", "sync", "-q")
    for cmd in (("stats", "--scheduler", "sync"), ("record",), ("plot",)):
        lines += run(capsys, cmd[0], "puma560", "--out", out, *cmd[1:], "-q")
    lines += run(capsys, "report", out, "-q")
    for line in lines:
        check_line(line)
    cap = pl.read_parquet(str(out / "capability" / "*.parquet"))
    outside = int((~cap["within_limits"]).sum())
    assert outside > 0
    limits = [ln for ln in lines if "outside the URDF joint limits" in ln]
    assert limits == [
        f"warning: {outside} of {cap.height} rows have joint angles outside the URDF joint limits: the grid spans "
        "angles the URDF does not allow; they are computed anyway and flagged (column within_limits = false). "
        "No action needed if the grid is meant to span them; otherwise narrow [grid] or filter on within_limits"
    ]
    drives = [ln for ln in lines if "drives exceed the URDF limits" in ln]
    assert len(drives) == 1 and "'strong_j1'" in drives[0] and "lower them in [[actuator_sets]]" in drives[0]
    # a resume that writes one part counts the whole run's rows outside the limits
    part = sorted((out / "capability").glob("part-*.parquet"))[0]
    part.unlink()
    (out / "dcc" / part.name).unlink()
    again = run(capsys, "map", "puma560", "--config", config, "--out", out, "--scheduler", "sync", "-q")
    assert [ln for ln in again if "outside the URDF" in ln] == limits


def test_the_other_warnings_follow_the_convention(
    capsys: pytest.CaptureFixture[str], config: Path, tmp_path: Path
) -> None:
    """The warnings a first run can print elsewhere, each produced for real: a non-unit URDF axis, a
    point with both speeds (select), a partial run read with --allow-partial, inspect's q outside
    the limits; and the local --out of a cluster map (its text)."""
    import json

    from pipeline.cli import LOCAL_OUT
    from pipeline.cli.selection import _warn_mixed
    from pipeline.datasets.derived import require_complete
    from pipeline.model.levels import PerformancePoint
    from pipeline.model.robot import load_robot
    from tests.helpers import ROOT

    urdf = (ROOT / "configs" / "urdf" / "puma560.urdf").read_text()
    j3 = urdf.index('<joint name="joint3"')
    k = urdf.index("<axis ", j3)
    end = urdf.index("/>", k) + 2
    bent = tmp_path / "bent.urdf"
    bent.write_text(urdf[:k] + '<axis xyz="0 0 2.5"/>' + urdf[end:])
    cfg = tmp_path / "bent.toml"
    cfg.write_text(re.sub(r'urdf = "[^"]*"', f'urdf = "{bent}"', config.read_text(), count=1))
    robot_lines = load_robot(cfg).warnings
    assert len(robot_lines) == 1 and "normalised" in robot_lines[0]
    check_line("warning: " + robot_lines[0])

    capsys.readouterr()
    _warn_mixed([PerformancePoint(vel_lin=1.0, vel_ang=1.0, name="both")])
    mixed = capsys.readouterr().err.strip().splitlines()
    assert len(mixed) == 1
    check_line(mixed[0])

    out = tmp_path / "out"
    run(capsys, "map", "puma560", "--config", config, "--out", out, "--scheduler", "sync", "-q")
    man = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps(man | {"status": "interrupted"}))
    _, partial = require_complete(out, allow_partial=True)
    assert partial is not None
    check_line(partial)

    inspect_lines = run(capsys, "inspect", "puma560", "--q", "0,1.2,0,0,0.5,0", "--json")
    assert len(inspect_lines) == 1
    check_line(inspect_lines[0])
    check_line("warning: " + LOCAL_OUT)

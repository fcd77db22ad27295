"""`plot` and `report` on a task-space map that reached no target pose: one line, no traceback;
`voxels` draws it and records its outputs in manifests (`verify` calls them current)."""

from __future__ import annotations

import re

import tomllib

from tests.helpers import ROOT, run_cli


def test_plot_and_report_of_a_map_that_reached_nothing_are_one_line(tmp_path, capsys):
    text = (ROOT / "configs" / "puma560_task.toml").read_text()
    text = text.replace('"urdf/', f'"{ROOT / "configs" / "urdf"}/').replace('"../catalogs/', f'"{ROOT / "catalogs"}/')
    text = re.sub(
        r"^box = .*$", "box = { x = [5.0, 5.1], y = [0.0, 0.1], z = [0.0, 0.1], step = 0.1 }", text, count=1, flags=re.M
    )  # fmt: skip  (5 m away: out of the PUMA's reach)
    cfg = tmp_path / "far.toml"
    cfg.write_text(text)
    out = tmp_path / "o"
    code, stdout, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync"], capsys)
    assert code == 0 and "0 reached" in stdout, err
    n_sets = len(tomllib.loads(text)["actuator_sets"])  # the sets mapped, though no row reached the disk
    assert f" x {n_sets} actuator sets: 0 rows" in stdout, stdout
    for argv in (["plot", cfg, "--out", out], ["report", out]):
        code, _, err = run_cli(argv, capsys)
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
        assert "no capability rows" in err
    assert not (out / "report.html").exists()
    code, _, err = run_cli(["voxels", cfg, "--out", out], capsys)
    assert code == 0, err
    code, stdout, err = run_cli(["verify", cfg, "--out", out], capsys)
    assert code == 0 and "derived outputs current" in stdout, err

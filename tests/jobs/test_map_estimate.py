"""`map` estimates the memory and time of a grid or task box before anything is allocated, and
refuses above the stated limits (naming both figures and `--yes`); numeric keys have stated
ranges (a task box of ±1e308, a chunk of 2.5e11, a count of 1e13 are one line, not a traceback)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline.datasets import plan
from pipeline.errors import ConfigError
from pipeline.model.config import load_config
from tests.helpers import ROOT, run_cli


def task_config(tmp: Path, box: str, chunk: int = 2400) -> Path:
    text = (ROOT / "configs" / "puma560_task.toml").read_text()
    text = text.replace('"urdf/', f'"{ROOT / "configs" / "urdf"}/').replace('"../catalogs/', f'"{ROOT / "catalogs"}/')
    text = re.sub(r"^box = .*$", f"box = {box}", text, count=1, flags=re.M)
    text = text.replace("chunk = 2400 ", f"chunk = {chunk} ", 1)
    p = tmp / "task.toml"
    p.write_text(text)
    return p


BIG_BOX = "{ x = [-9.98, 9.98], y = [-9.98, 9.98], z = [-9.98, 9.98], step = 0.02 }"  # 999³ ≈ 10⁹ voxels


def test_the_estimate_is_the_stated_arithmetic(tmp_path):
    cfg = load_config(task_config(tmp_path, BIG_BOX))
    size, sets = cfg.grid.size, len(cfg.actuator_sets)
    assert cfg.grid.n_voxels == 999**3
    est = plan.estimate(cfg, sets, chunk=2400, workers=2)
    tasks = -(-size // 2400) * sets  # ceil, by integer arithmetic
    assert est.rows == size * sets and est.tasks == tasks
    assert est.seconds == pytest.approx(size * sets / plan.TASK_POSES_PER_S, rel=1e-12)
    assert est.memory == pytest.approx(tasks * plan.CLIENT_BYTES_PER_TASK + 2 * 2400 * sets * plan.WORKER_BYTES_PER_ROW)


def test_a_billion_voxel_box_is_refused_before_anything_is_written(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = task_config(tmp_path, BIG_BOX)
    code, _, err = run_cli(["map", cfg, "--out", tmp_path / "o", "--scheduler", "sync"], capsys)
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "memory" in err and " h on 2 cores" in err and "--yes" in err
    assert not (tmp_path / "o").exists()


def test_yes_lets_a_large_map_past_the_estimate(tmp_path):
    cfg = load_config(task_config(tmp_path, BIG_BOX))
    with pytest.raises(ConfigError, match="pass --yes"):
        plan.require_affordable(cfg, None, None)
    assert plan.require_affordable(cfg, None, None, yes=True).rows == cfg.grid.size * len(cfg.actuator_sets)


def test_a_small_map_is_not_asked_about(tmp_path):
    est = plan.require_affordable(load_config("planar3"), None, None)
    assert est.refusal() is None


@pytest.mark.parametrize(
    "box, key",
    [
        ("{ x = [-1e308, 1e308], y = [0.0, 0.1], z = [0.0, 0.1], step = 0.05 }", "grid.box.x"),
        ("{ x = [0.0, 0.1], y = [0.0, 0.1], z = [0.0, 0.1], step = 1e-300 }", "grid.box.step"),
        ("{ x = [0.0, 0.1], y = [0.0, 0.1], z = [0.0, 0.1], step = 1e300 }", "grid.box.step"),
    ],
)
def test_a_task_box_out_of_range_is_one_line(tmp_path, box, key, capsys):
    code, _, err = run_cli(["map", task_config(tmp_path, box), "--out", tmp_path / "o"], capsys)
    assert code == 2 and f": {key}: " in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_a_chunk_beyond_its_range_is_one_line(tmp_path, capsys):
    box = "{ x = [0.3, 0.4], y = [0.0, 0.1], z = [0.2, 0.3], step = 0.05 }"
    code, _, err = run_cli(["map", task_config(tmp_path, box, chunk=250000000000),
                            "--out", tmp_path / "o"], capsys)  # fmt: skip
    assert code == 2 and ": run.chunk: " in err and "10000000" in err, err
    code, _, err = run_cli(["map", "planar3", "--out", tmp_path / "o", "--chunk", "250000000000"], capsys)
    assert code == 2 and "--chunk" in err and not (tmp_path / "o").exists(), err


def test_a_random_count_beyond_its_range_is_one_line(tmp_path, capsys):
    text = (ROOT / "configs" / "planar3.toml").read_text().replace('"urdf/', f'"{ROOT / "configs" / "urdf"}/')
    p = tmp_path / "p3.toml"
    p.write_text(text.replace("count = 2000", "count = 10000000000000"))
    code, _, err = run_cli(["map", p, "--out", tmp_path / "o"], capsys)
    assert code == 2 and ": grid.count: " in err, err

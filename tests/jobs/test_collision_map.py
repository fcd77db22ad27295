"""Collision-aware maps end to end: a UR5 with a table under its base, a box in front and the floor.

Every configuration that touches (brute force: :func:`tests.helpers.collision_reference.brute_force`) is
flagged in the map; ``stats`` and ``select --workspace`` exclude exactly the proven collisions and
say how many; ``--include-colliding`` keeps them; the scene is in the fingerprint; a URDF without
collision geometry maps as before, with ``collision_free`` null and one warning line.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pipeline.cli import app
from pipeline.model.config import load_config
from tests.helpers.collision_reference import brute_force, ur5_scene_config

ROOT = Path(__file__).resolve().parents[2]


def cli(argv: list, capsys) -> tuple[int, str, str]:
    """The command in-process through Typer's runner: (exit code, stdout, stderr)."""
    r = CliRunner().invoke(app, [str(a) for a in argv])
    return r.exit_code, r.stdout, r.stderr


@pytest.fixture(scope="module")
def ur5_map(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("ur5scene")
    cfg = ur5_scene_config(tmp)
    out = tmp / "out"
    from pipeline.api import run_map

    run_map(cfg, out, scheduler="sync", chunk=240)
    return cfg, out


def _capability(out: Path) -> pl.DataFrame:
    return pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort("config_id")


def test_every_touching_configuration_is_flagged(ur5_map):
    cfg_path, out = ur5_map
    cfg = load_config("ur5", cfg_path)
    cap = _capability(out)
    q = cfg.grid.chunk(0, cfg.grid.size, 0)
    dmin, touch, exact_touch = brute_force(cfg.robot.description.file, q, "convex")
    assert cap.height == len(q) and cap["collision_free"].null_count() == 0
    assert np.array_equal(cap["collision_free"].to_numpy(), ~touch)
    assert np.array_equal(cap["colliding"].to_numpy(), exact_touch)
    np.testing.assert_allclose(cap["min_distance"].to_numpy(), dmin, atol=1e-6, rtol=0)
    assert exact_touch.sum() > 0 and touch.sum() > exact_touch.sum()
    hit = cap.filter(~pl.col("collision_free"))["closest_pair"]
    assert hit.null_count() == 0 and all("|" in s for s in hit)
    field = pq.read_schema(sorted((out / "capability").glob("part-*.parquet"))[0]).field("min_distance")
    assert field.metadata[b"unit"] == b"m"
    man = (out / "manifest.json").read_text()
    assert "meshes as convex hulls" in man
    from pipeline.datasets.counts import run_counts

    assert run_counts(out).colliding == int(exact_touch.sum())  # the map summary's whole-run count


def test_stats_exclude_exactly_the_proven_collisions(ur5_map, capsys):
    cfg_path, out = ur5_map
    n_coll = int(_capability(out)["colliding"].sum())
    code, stdout, _ = cli(["stats", "ur5", "--out", out, "--scheduler", "sync", "--quiet"], capsys)
    assert code == 0, stdout
    assert f"in collision excluded (original: {n_coll})" in stdout
    stats = pl.read_parquet(out / "stats" / "part-original.parquet")
    assert set(stats["n_configs"].to_list()) == {720 - n_coll}
    code, stdout, _ = cli(
        ["stats", "ur5", "--out", out, "--scheduler", "sync", "--quiet", "--include-colliding"], capsys
    )
    assert code == 0 and "in collision excluded" not in stdout
    assert set(pl.read_parquet(out / "stats" / "part-original.parquet")["n_configs"].to_list()) == {720}


def test_select_workspace_excludes_exactly_the_proven_collisions(ur5_map):
    from pipeline.jobs.selection import run_selection

    cfg_path, out = ur5_map
    cfg = load_config("ur5", cfg_path)
    colliding = _capability(out)["colliding"].to_numpy()
    cat = ROOT / "catalogs" / "panda_joint_drives.csv"
    sel = run_selection(cfg, workspace=True, mode="all", scheduler="sync", catalog=cat)
    q = cfg.grid.chunk(0, cfg.grid.size, 0)
    assert np.array_equal(sel.problem.q, q[~colliding])
    assert f"{int(colliding.sum())} in proven collision excluded" in sel.where
    sel = run_selection(cfg, workspace=True, mode="all", scheduler="sync", catalog=cat, include_colliding=True)
    assert len(sel.problem.q) == len(q)


def test_scene_and_base_pose_are_in_the_fingerprint(tmp_path):
    cfg = load_config("ur5", ur5_scene_config(tmp_path))
    moved = ur5_scene_config(tmp_path).read_text().replace("position = [0.55, 0.1, 0.2]", "position = [0.56, 0.1, 0.2]")
    p = tmp_path / "moved.toml"
    p.write_text(moved)
    assert load_config("ur5", p).fingerprint() != cfg.fingerprint()
    from pipeline.model.scene import Pose

    turned = dataclasses.replace(cfg, scene=dataclasses.replace(cfg.scene, base=Pose(position=(0.0, 0.0, 0.1))))
    assert turned.fingerprint() != cfg.fingerprint()


def test_a_map_without_collision_geometry_says_so_once(tmp_path, capsys):
    src = (ROOT / "configs" / "planar2.toml").read_text()
    urdf = ROOT / "configs" / "urdf" / "planar2.urdf"
    assert "<collision" not in urdf.read_text()
    text = src.replace('urdf = "urdf/planar2.urdf"', f'urdf = "{urdf}"')
    text = text.split("[grid]")[0] + '[grid]\nkind = "random"\ncount = 6\nseed = 2\n'
    p = tmp_path / "p2.toml"
    p.write_text(text)
    code, stdout, err = cli(["map", "planar2", "--config", p, "--out", tmp_path / "o", "--scheduler", "sync"], capsys)
    assert code == 0, err
    assert err.count("collisions not checked") == 1  # a note line: --quiet leaves it out
    assert "outside the joint limits" in stdout and "colliding" not in stdout  # not checked: no count, not "0"
    cap = pl.read_parquet(sorted((tmp_path / "o" / "capability").glob("*.parquet")))
    assert cap["collision_free"].null_count() == cap.height == 6
    assert cap["colliding"].null_count() == 6


def test_compare_report_and_plot_leave_out_exactly_the_proven_collisions(tmp_path, capsys):
    from pipeline.api import run_map
    from pipeline.datasets.compare import compare_runs
    from pipeline.datasets.compare_options import CompareOptions
    from pipeline.jobs.report import headline
    from pipeline.viz.figures import run_plot

    text = (
        ur5_scene_config(tmp_path)
        .read_text()
        .replace(
            '[[actuator_sets]]\nname = "original"\n',
            '[[actuator_sets]]\nname = "original"\n\n[[actuator_sets]]\nname = "weak"\n'
            "scale_peak_torque = [1, 0.5, 1, 1, 1, 1]\n",
        )
    )
    cfg = tmp_path / "two.toml"
    cfg.write_text(text)
    out = tmp_path / "out"
    run_map(cfg, out, scheduler="sync")
    cap = _capability(out).filter(pl.col("actuator_set") == "original")
    hit = set(cap.filter(pl.col("colliding"))["config_id"].to_list())
    cmp = compare_runs(str(out), opts=CompareOptions(("original", "weak")))
    assert cmp.summary["colliding_excluded"] == len(hit) > 0
    assert set(cmp.frame["config_id"].to_list()) == set(range(720)) - hit
    assert compare_runs(str(out), opts=CompareOptions(("original", "weak"), include_colliding=True)).frame.height == 720
    from tests.helpers import Run, copy_run

    other = copy_run(Run(cfg, out), tmp_path / "copy").out  # a second run: rows joined on q
    on_q = compare_runs(str(out), str(other), CompareOptions(("original", "weak"), allow_different_models=True))
    assert on_q.summary["joined_on"] == "q" and on_q.summary["colliding_excluded"] == len(hit)
    assert set(on_q.frame["config_id"].to_list()) == set(range(720)) - hit  # the rows joined on q, same exclusion
    head = headline(out)
    assert head["original"]["colliding"] == len(hit) and head["original"]["n"] == 720 - len(hit)
    kept = headline(out, include_colliding=True)["original"]
    assert kept["colliding"] is None and kept["n"] == 720
    files = run_plot(out)
    assert files.colliding_excluded == 2 * len(hit)  # both sets

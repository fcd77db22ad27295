"""The map job end to end: real Parquet datasets, manifest, resume, refusal to mix, units."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline.cli import main
from pipeline.datasets.schema import capability_columns
from pipeline.dce.capability import evaluate
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from pipeline.model.config import load_config
from tests.helpers import run_cli

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def puma_map(tmp_path_factory):
    out = tmp_path_factory.mktemp("map") / "puma560"
    s = run_map("puma560", out=out, options=MapOptions(scheduler="processes", workers=2, chunk=100, progress=False))
    return out, s


def test_map_puma_writes_960_capability_rows(puma_map):
    out, s = puma_map
    cap = pl.read_parquet(out / "capability" / "*.parquet")
    assert cap.height == 960 and s.rows == 960
    assert cap.select(["config_id", "actuator_set"]).is_unique().all()
    assert set(cap["actuator_set"]) == {"original", "redesign_j3_half"}
    dcc = pl.read_parquet(out / "dcc" / "*.parquet")
    rest = dcc.filter(pl.col("level") == "rest").group_by(["config_id", "actuator_set"]).len()
    joined = cap.join(rest, on=["config_id", "actuator_set"], how="left").with_columns(pl.col("len").fill_null(0))
    assert (joined["len"] == joined["n_segments"]).all()
    m = json.loads((out / "manifest.json").read_text())
    assert m["status"] == "complete" and m["rows"]["capability"] == 960 and m["grid"]["size"] == 480
    assert m["packages"]["pin"] and m["fingerprint"] == load_config("puma560").fingerprint()


def test_map_values_equal_direct_evaluation(puma_map):
    out, _ = puma_map
    cfg = load_config("puma560")
    q = cfg.grid.chunk(0, 480)
    cap = evaluate(cfg.robot, q, cfg.actuator_set("original"), levels=cfg.levels, points=cfg.points)
    df = (
        pl.read_parquet(out / "capability" / "*.parquet").filter(pl.col("actuator_set") == "original").sort("config_id")
    )
    assert np.allclose(df["acc_lin_max"].to_numpy(), cap.acc.x_intercept)
    assert np.allclose(df["alpha_pct"].to_numpy(), cap.alpha_pct)
    assert np.allclose(np.stack(df["dce_T"].to_list()), cap.dce.T)
    assert np.allclose(df["point_p1_scale"].to_numpy(), cap.point_results[0].scale)
    # payload columns ([payload_capacity] in configs/puma560.toml); null where no payload works
    from pipeline.dce.payload import payload_capacity

    pay = payload_capacity(cap, cfg.payload_capacity)
    for name in ("hold", "p1", "p2", "p3"):
        got = df[f"payload_max_{name}"].to_numpy().astype(float)
        assert np.array_equal(np.isnan(got), np.isnan(pay[name].m_max))
        assert np.allclose(got, pay[name].m_max, equal_nan=True)
    # the satisfied flag at zero payload is the interval containing 0
    assert (df["point_p1_satisfied"] == (df["payload_min_p1"].fill_null(-1.0) == 0.0)).all()


def test_schema_carries_units(puma_map):
    out, _ = puma_map
    part = next((out / "capability").glob("part-*.parquet"))
    schema = pq.read_schema(part)
    assert schema.metadata[b"dcmap.robot"] == b"puma560"
    units = {f.name: f.metadata[b"unit"].decode() for f in schema}
    assert units["acc_lin_max"] == "m/s^2" and units["acc_ang_max"] == "rad/s^2"
    assert units["force_max"] == "N" and units["moment_max"] == "N*m" and units["q1"] == "rad"
    cfg = load_config("puma560")
    assert [f.name for f in schema] == [c.name for c in capability_columns(6, 3, cfg.levels, cfg.points, payload=True)]
    assert units["payload_max_hold"] == "kg" and units["payload_min_p1"] == "kg" and units["payload_limiting_p1"] == "-"


def test_rerun_resumes_and_skips_complete_parts(puma_map, tmp_path):
    out, _ = puma_map
    copy = tmp_path / "p"
    shutil.copytree(out, copy)
    victim = sorted((copy / "capability").glob("part-*.parquet"))[3]
    victim.unlink()
    s = run_map("puma560", out=copy, options=MapOptions(scheduler="sync", chunk=100, progress=False))
    assert s.skipped == s.tasks - 1 and s.rows == 100
    a = pl.read_parquet(out / "capability" / "*.parquet").sort(["actuator_set", "config_id"])
    b = pl.read_parquet(copy / "capability" / "*.parquet").sort(["actuator_set", "config_id"])
    assert a.equals(b)


def test_changed_config_is_refused_not_mixed(puma_map, tmp_path, capsys):
    out, _ = puma_map
    copy = tmp_path / "p"
    shutil.copytree(out, copy)
    before = sorted(p.name for p in (copy / "capability").iterdir())
    with pytest.raises(SystemExit) as e:
        main(["map", "puma560", "--out", str(copy), "--chunk", "50", "--scheduler", "sync", "--quiet"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "refusing to mix" in err
    assert sorted(p.name for p in (copy / "capability").iterdir()) == before


def test_summary_columns_and_actuator_subset(tmp_path):
    s = run_map(
        "puma560",
        out=tmp_path / "s",
        options=MapOptions(
            actuator_sets=["original"], scheduler="threads", workers=2, summary_columns=True, progress=False
        ),
    )
    df = pl.read_parquet(tmp_path / "s" / "capability" / "*.parquet")
    assert df.height == 480 and "dce_A" not in df.columns and "acc_lin_max" in df.columns and s.rows == 480


def test_ur5_and_planar_maps(tmp_path):
    for robot in ("ur5", "planar2"):
        s = run_map(robot, out=tmp_path / robot, options=MapOptions(scheduler="sync", progress=False))
        df = pl.read_parquet(tmp_path / robot / "capability" / "*.parquet")
        assert df.height == load_config(robot).grid.size == s.rows
        if robot == "planar2":  # no angular task rows: not applicable, written as null
            assert df["acc_ang_max"].null_count() == df.height
        floats = [c for c, t in df.schema.items() if t == pl.Float64]
        assert all(df[c].is_nan().sum() == 0 for c in floats)


BAD_CONFIGS = {
    "malformed toml": ("[grid\nkind = 1", "malformed TOML"),
    "unknown key": ("[gird]\nkind='sets'", "gird"),
    "grid wrong dimension": ("[grid]\nkind = 'sets'\nvalues = [[0], [1]]", "grid.values"),
    "unknown actuator": (
        "[grid]\nkind='random'\ncount=5\n[[actuator_sets]]\nname='x'\nactuators=['nope','nope','nope']",
        "nope",
    ),
    "bad unit": ("[grid]\nkind='sets'\nunit='grad'\nvalues=[[0],[0],[0]]", "grid.unit"),
    "huge range count": ("[grid]\nkind='ranges'\nranges=[[0,1,1099511627776],[0,1,2],[0,1,2]]", "grid.ranges[0]"),
}


@pytest.mark.parametrize("case", sorted(BAD_CONFIGS))
def test_bad_configs_one_line_exit_2_nothing_written(tmp_path, capsys, case):
    body, expect = BAD_CONFIGS[case]
    robot = (
        (REPO / "configs/planar3.toml")
        .read_text()
        .split("[grid]")[0]
        .replace('"urdf/planar3.urdf"', f'"{REPO}/configs/urdf/planar3.urdf"')
    )
    cfg = tmp_path / "c.toml"
    cfg.write_text(robot + "\n" + body + "\n")
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        main(["map", "planar3", "--config", str(cfg), "--out", str(out), "--quiet"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and expect in err and "Traceback" not in err
    assert not out.exists()


def test_unknown_robot_and_bad_options(tmp_path, capsys):
    for argv, expect in (
        (["map", "nosuchbot", "--out", str(tmp_path / "o")], "unknown robot"),
        (["map", "planar2", "--out", str(tmp_path / "o"), "--scheduler", "mpi"], "--scheduler"),
        (["map", "planar2", "--out", str(tmp_path / "o"), "--actuators", "zzz"], "zzz"),
    ):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2
        err = capsys.readouterr().err.strip()
        assert expect in err and err.count("\n") == 0
    assert not (tmp_path / "o").exists()


def test_unwritable_output_directory(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(SystemExit) as e:
        main(["map", "planar2", "--out", str(blocker / "out"), "--quiet"])
    assert e.value.code == 2 and "--out" in capsys.readouterr().err


def test_fingerprint_covers_source_code(monkeypatch):
    import pipeline.model.config as config

    assert len(config.code_hash()) == 64
    before = load_config("planar2").fingerprint()
    monkeypatch.setattr(config, "code_hash", lambda: "edited source")
    assert load_config("planar2").fingerprint() != before


def test_default_output_directory_is_the_same_for_every_command(tmp_path, monkeypatch, capsys):
    """map, verify, stats, query... given a spec path all default to outputs/<[robot] name>."""
    from pipeline.datasets.storage import default_out

    spec = tmp_path / "my_arm.toml"
    spec.write_text(
        (REPO / "configs/planar2.toml")
        .read_text()
        .replace('"urdf/planar2.urdf"', f'"{REPO}/configs/urdf/planar2.urdf"')
    )
    assert default_out(str(spec)) == Path("outputs") / "planar2"  # its [robot] name, not the file stem
    assert default_out("puma560") == Path("outputs") / "puma560"
    monkeypatch.chdir(tmp_path)
    run_map(str(spec), config=str(spec), options=MapOptions(scheduler="sync", progress=False))
    assert (tmp_path / default_out(str(spec)) / "manifest.json").is_file()
    code, out, _ = run_cli(["verify", str(spec)], capsys)
    assert code == 0 and out.startswith("ok:")


def _task_variant(tmp_path: Path, robot: str, task: str, grid: str | None = None) -> Path:
    """configs/<robot>.toml with another task line (and grid), as a file in tmp_path."""
    text = (REPO / "configs" / f"{robot}.toml").read_text()
    text = "\n".join(f"task = {task}" if line.startswith("task = ") else line for line in text.splitlines()) + "\n"
    text = text.replace('urdf = "urdf/', f'urdf = "{REPO}/configs/urdf/').replace(
        'catalog = "../', f'catalog = "{REPO}/'
    )
    if grid:
        head, rest = text.split("[grid]", 1)
        text = head + grid + rest[rest.index("\n[[") :]
    p = tmp_path / f"{robot}_variant.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "robot, task, grid",
    [
        ("ur5", '["x", "y", "z"]', None),
        ("planar3", '["x", "z"]', "[grid]\nkind = 'random'\ncount = 200\nseed = 1\n"),
        ("panda", '["x", "y", "z", "wx", "wy", "wz"]', "[grid]\nkind = 'random'\ncount = 120\nseed = 2\n"),
    ],
)
def test_task_reduced_and_redundant_maps(tmp_path, robot, task, grid):
    """m < n arms map end to end: facet rows in the list columns, alpha null, values as evaluate."""
    spec = _task_variant(tmp_path, robot, task, grid)
    s = run_map(str(spec), out=tmp_path / "out", options=MapOptions(scheduler="sync", progress=False))
    cfg = load_config(str(spec))
    assert cfg.robot.redundant
    df = (
        pl.read_parquet(tmp_path / "out" / "capability" / "*.parquet")
        .filter(pl.col("actuator_set") == cfg.actuator_sets[0].name)
        .sort("config_id")
    )
    assert df.height == cfg.grid.size and s.rows == cfg.grid.size * len(cfg.actuator_sets)
    assert df["alpha_pct"].null_count() == df.height
    floats = [c for c, t in df.schema.items() if t == pl.Float64]
    assert all(df[c].is_nan().sum() == 0 for c in floats)
    cap = evaluate(
        cfg.robot,
        cfg.grid.chunk(0, cfg.grid.size),
        cfg.actuator_set(cfg.actuator_sets[0].name),
        levels=cfg.levels,
        points=cfg.points,
    )
    assert np.allclose(df["acc_lin_max"].to_numpy(), cap.acc.x_intercept)
    R = cap.dce.T.shape[1]
    assert R == 2 * math.comb(cfg.robot.n, cfg.robot.n_task - 1)
    assert np.allclose(np.stack(df["dce_T"].to_list()), cap.dce.T)
    lim = df["limiting_lin"].to_numpy()
    sat = df["saturated_lin"].to_list()
    assert all(int(a) in [abs(x) for x in s_] for a, s_ in zip(lim, sat))  # the limiting actuator is saturated
    signed = np.stack(df["dce_row_actuator"].to_list())
    assert signed.shape == (df.height, R) and np.all(np.abs(signed) <= cfg.robot.n)


def test_sets_evaluated_together_write_the_parts_of_sets_mapped_alone(tmp_path):
    """A chunk's actuator sets share the dynamics (run_chunk / evaluate_sets); each part equals
    the part of a map of that set alone, value for value (config levels, points, full columns)."""
    from tests.helpers import small_config

    cfg = small_config(tmp_path)
    together = tmp_path / "together"
    run_map("puma560", str(cfg), together, options=MapOptions(scheduler="sync", progress=False))
    for s in ("original", "redesign_j3_half"):
        alone = tmp_path / s
        run_map("puma560", str(cfg), alone, options=MapOptions(actuator_sets=[s], scheduler="sync", progress=False))
        for ds in ("capability", "dcc"):
            names = sorted(p.name for p in (alone / ds).glob("part-*.parquet"))
            assert names and names == sorted(p.name for p in (together / ds).glob(f"part-{s}-*.parquet"))
            for name in names:
                a, b = pq.read_table(alone / ds / name), pq.read_table(together / ds / name)
                assert a.schema.names == b.schema.names and a.num_rows == b.num_rows
                assert a.equals(b), f"{ds}/{name} differs"

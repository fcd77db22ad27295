"""`compare` compares like with like: two runs whose robot models differ (joint limits, link
inertias, the number of joints under one name) or whose grids put other q under one config_id are
refused, naming what differs; `--allow-different-models` joins the rows on q, not on config_id,
and says so."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq
import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import ROOT, run_cli

GRID = '[grid]\nkind = "sets"\nunit = "rad"\nvalues = [{a}, [0.3, 1.0]]\n'
A_VALUES = "[-0.5, 0.0, 0.5]"


def variant(tmp: Path, name: str, *, values: str = A_VALUES, urdf_edit=None, robot: str = "planar2") -> Path:
    """configs/<robot>.toml with a sets grid (``values`` for joint 1) on a copy of its URDF edited
    by ``urdf_edit`` (text -> text), named "planar2" whatever the arm."""
    urdf = (ROOT / "configs" / "urdf" / f"{robot}.urdf").read_text()
    (tmp / f"{name}.urdf").write_text(urdf_edit(urdf) if urdf_edit else urdf)
    text = (ROOT / "configs" / f"{robot}.toml").read_text()
    text = text.replace(f'"urdf/{robot}.urdf"', f'"{tmp / (name + ".urdf")}"').replace(
        f'name = "{robot}"', 'name = "planar2"'
    )
    head, rest = text.split("[grid]", 1)
    rest = rest.split("[[actuator_sets]]", 1)[1]
    grid = GRID.format(a=values)
    if robot == "planar3":
        grid = grid.replace("[0.3, 1.0]]", "[0.3, 1.0], [0.2]]")
    (tmp / f"{name}.toml").write_text(head + grid + "\n[[actuator_sets]]" + rest)
    return tmp / f"{name}.toml"


def wider_joint2(urdf: str) -> str:
    head, rest = urdf.split('<joint name="joint2"', 1)
    return head + '<joint name="joint2"' + rest.replace('lower="-3.141592653589793" upper="3.141592653589793"',
                                                        'lower="-2.0" upper="2.0"', 1)  # fmt: skip


def heavier_link2(urdf: str) -> str:
    head, rest = urdf.split('<link name="link2">', 1)
    mass = rest.split('<mass value="', 1)[1].split('"', 1)[0]
    return head + '<link name="link2">' + rest.replace(f'<mass value="{mass}"', f'<mass value="{2 * float(mass)}"', 1)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("like")
    cfgs = {
        "a": variant(tmp, "a"),
        "limits": variant(tmp, "limits", urdf_edit=wider_joint2),
        "mass": variant(tmp, "mass", values="[0.5, 0.0, -0.5]", urdf_edit=heavier_link2),  # other order
        "three": variant(tmp, "three", robot="planar3"),
    }
    out = {}
    for k, cfg in cfgs.items():
        out[k] = tmp / k
        run_map(cfg, out=out[k], options=MapOptions(scheduler="sync", progress=False))
    return out


def refusal(res: tuple[int, str, str]) -> str:
    code, out, err = res
    assert code == 2, (out, err)
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_other_joint_limits_are_refused_naming_the_joint(runs, capsys):
    err = refusal(run_cli(["compare", runs["a"], runs["limits"], "--no-figures"], capsys))
    assert "another robot model: joint joint2 limits" in err and "--allow-different-models" in err


def test_other_link_inertias_are_refused(runs, capsys):
    err = refusal(run_cli(["compare", runs["a"], runs["mass"], "--no-figures"], capsys))
    assert "another robot model: link of joint2 inertia" in err


def test_a_three_joint_arm_named_like_the_two_joint_arm_is_refused(runs, capsys):
    err = refusal(run_cli(["compare", runs["a"], runs["three"], "--no-figures"], capsys))
    assert "another robot model: joints (joint1:JointModelRY joint2:JointModelRY vs" in err


def test_a_grid_with_other_q_under_one_config_id_is_refused(runs, tmp_path, capsys):
    other = tmp_path / "shifted"
    shutil.copytree(runs["a"], other)
    part = sorted((other / "capability").glob("part-*.parquet"))[0]
    t = pq.read_table(part)
    q1 = t.column("q1").to_numpy() + 0.01
    pq.write_table(t.set_column(t.schema.get_field_index("q1"), t.schema.field("q1"), [q1]), part)
    err = refusal(run_cli(["compare", runs["a"], other, "--no-figures"], capsys))
    assert "another q under one config_id: config 0, q1" in err


def capability_by_q(out: Path) -> dict[tuple[float, float], float]:
    df = pl.read_parquet(out / "capability" / "*.parquet")
    return {(round(r["q1"], 9), round(r["q2"], 9)): r["acc_lin_max"] for r in df.iter_rows(named=True)}


def test_allow_different_models_joins_on_q_and_says_so(runs, capsys):
    code, out, err = run_cli(
        ["compare", runs["a"], runs["mass"], "--no-figures", "--allow-different-models", "--json"], capsys
    )
    assert code == 0, err
    s = json.loads(out)
    assert s["joined_on"] == "q" and any(d.startswith("link of joint2 inertia") for d in s["models_differ"])
    assert s["configurations"] == 6
    frame = pl.read_parquet(next((runs["a"] / "compare").glob("part-*.parquet")))
    a, b = capability_by_q(runs["a"]), capability_by_q(runs["mass"])  # independent: a dict keyed by q
    ids = pl.read_parquet(runs["a"] / "capability" / "*.parquet").select("config_id", "q1", "q2")
    q_of = {r[0]: (round(r[1], 9), round(r[2], 9)) for r in ids.iter_rows()}
    for r in frame.iter_rows(named=True):
        q = q_of[r["config_id"]]
        assert r["acc_lin_max_a"] == a[q] and r["acc_lin_max_b"] == b[q]
    assert not np.allclose(frame["acc_lin_max_ratio"].to_numpy(), 1.0)  # a heavier link: other values
    code, text, _ = run_cli(["compare", runs["a"], runs["mass"], "--no-figures", "--allow-different-models"], capsys)
    assert code == 0 and "joined on q, not config_id (--allow-different-models)" in text

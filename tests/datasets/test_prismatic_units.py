"""A prismatic joint's position column is in metres (issue 34): the Parquet field metadata of
``q{i}`` follows the joint type of the arm that was mapped, and ``verify`` (which compares the
files with the column spec) accepts the run; the report's actuator table gives that joint's motor
in N and m/s."""

from __future__ import annotations

import pyarrow.parquet as pq

from pipeline.datasets.schema import capability_columns
from pipeline.model.config import load_config
from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, slide_urdf


def test_q_of_a_prismatic_joint_is_in_metres(tmp_path):
    code, _, err = run_cli(init_argv(tmp_path, slide_urdf()))
    assert code == 0, err
    cfg, out = tmp_path / "arm.toml", tmp_path / "out"
    code, _, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync", "-q"])
    assert code == 0, err
    part = sorted((out / "capability").rglob("*.parquet"))[0]
    schema = pq.read_schema(part)
    units = {n: schema.field(n).metadata[b"unit"].decode() for n in ("q1", "q2", "q3")}
    assert units == {"q1": "rad", "q2": "m", "q3": "rad"}
    q2 = pq.read_table(part, columns=["q2"]).column("q2").to_numpy()
    assert q2.min() >= 0.0 and q2.max() <= 0.3  # the URDF's limits, in metres
    code, _, err = run_cli(["verify", cfg, "--out", out])
    assert code == 0, err
    assert load_config(str(cfg)).robot.motor_units == (("N*m", "rad/s"), ("N", "m/s"), ("N*m", "rad/s"))
    for cmd in (["stats", cfg, "--out", out], ["report", cfg, "--out", out]):
        code, _, err = run_cli(cmd)
        assert code == 0, err
    page = (out / "report.html").read_text()
    section = page[page.index("<h2>Actuator sets</h2>") :]
    section = section[: section.index("</table>")]
    assert ">units</th>" in section and "[N·m]" not in section
    assert '<td class="l">2</td><td class="l">N, m/s</td>' in section
    assert '<td class="l">1</td><td class="l">N·m, rad/s</td>' in section


def test_the_spec_keeps_rad_for_revolute_joints():
    """Without joint types (the docs' reference table) every q{i} is in rad; the flags switch only
    the prismatic joints."""
    plain = {c.name: c.unit for c in capability_columns(3, 2) if c.name.startswith("q")}
    flagged = {
        c.name: c.unit for c in capability_columns(3, 2, prismatic=(True, False, False)) if c.name.startswith("q")
    }
    assert plain == {"q1": "rad", "q2": "rad", "q3": "rad"}
    assert flagged == {"q1": "m", "q2": "rad", "q3": "rad"}

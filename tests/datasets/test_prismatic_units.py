"""A prismatic joint's position column is in metres (issue 34): the Parquet field metadata of
``q{i}`` follows the joint type of the arm that was mapped, and ``verify`` (which compares the
files with the column spec) accepts the run; the report's actuator table gives that joint's motor
in N and m/s."""

from __future__ import annotations

import pyarrow.parquet as pq

from pipeline.datasets.schema import capability_columns
from pipeline.model.config import load_config
from tests.helpers import run_cli
from tests.helpers.urdf_edits import init_argv, planar3_urdf

#: planar3 with joint2 made a slide along its link (x), 0 to 0.3 m, 100 N and 0.5 m/s.
SLIDE = {
    "type": ('<joint name="joint2" type="revolute">', '<joint name="joint2" type="prismatic">'),
    "axis": (
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1.0 0"/>',
        '<origin xyz="0.5 0 0" rpy="0 0 0"/>\n    <axis xyz="1 0 0"/>',
    ),  # fmt: skip
}


def _slide_urdf() -> str:
    text = planar3_urdf(**SLIDE)
    old = (
        '<axis xyz="1 0 0"/>\n    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="40.0" '
        'velocity="2.0"/>'
    )
    assert old in text
    return text.replace(old, '<axis xyz="1 0 0"/>\n    <limit lower="0" upper="0.3" effort="100.0" velocity="0.5"/>')


def test_q_of_a_prismatic_joint_is_in_metres(tmp_path):
    code, _, err = run_cli(init_argv(tmp_path, _slide_urdf()))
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

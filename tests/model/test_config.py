"""Run configurations: actuator sets, levels and performance points parsed and validated."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.model.config import load_config

REPO = Path(__file__).resolve().parents[2]


def test_puma_config_reproduces_the_seeds():
    cfg = load_config("puma560")
    orig, half = cfg.actuator_set("original"), cfg.actuator_set("redesign_j3_half")
    assert np.allclose(orig.peak_torque, [1.46, 1.69, 1.62, 0.30, 0.26, 0.26])  # seed 001 Table 3
    assert np.allclose(half.peak_torque, [1.46, 1.69, 0.81, 0.30, 0.26, 0.26])  # seed 000 §4
    assert np.allclose(orig.max_speed, [90, 100, 114, 302, 302, 302])
    assert [(p.name, *p.values) for p in cfg.points] == [
        ("p1", 9.8, 0, 0, 0, 0, 0),
        ("p2", 0, 75.0, 0, 0, 0, 0),
        ("p3", 0, 0, 0, 0, 1.0, 0),
    ]  # seed 001 eq. 15-17


def _cfg(tmp_path, body):
    robot = (
        (REPO / "configs/planar3.toml")
        .read_text()
        .split("[grid]")[0]
        .replace('"urdf/planar3.urdf"', f'"{REPO}/configs/urdf/planar3.urdf"')
    )
    p = tmp_path / "c.toml"
    p.write_text(robot + "\n[grid]\nkind = 'random'\ncount = 3\n" + body)
    return p


def test_inline_actuator_set_and_levels(tmp_path):
    body = """
[[actuator_sets]]
name = "big"
actuators = [{peak_torque = 2.0, max_speed = 100.0, rotor_inertia = 0.0, mass = 0.5},
             {peak_torque = 1.0, max_speed = 100.0, rotor_inertia = 0.0},
             {peak_torque = 0.5, max_speed = 100.0, rotor_inertia = 0.0}]
scale_peak_torque = [2, 1, 1]
[[levels]]
vel_lin = 0.2
force = 3.0
"""
    cfg = load_config("planar3", _cfg(tmp_path, body))
    s = cfg.actuator_set("big")
    assert np.allclose(s.peak_torque, [4.0, 1.0, 0.5]) and s.mass[0] == 0.5
    assert cfg.levels[0].vel_lin == 0.2 and cfg.levels[0].force == 3.0 and cfg.levels[0].tag == "v0p2_w0_f3_m0"


@pytest.mark.parametrize(
    "body,key",
    [
        ("[[actuator_sets]]\nname = 'a'\nscale_peak_torque = [1, -1, 1]\n", "scale_peak_torque"),
        ("[[actuator_sets]]\nname = 'a/b'\n", "actuator_sets[0].name"),
        ("[[actuator_sets]]\nname = 'a'\n[[actuator_sets]]\nname = 'a'\n", "duplicate actuator set"),
        ("[[actuator_sets]]\nname = 'a'\nactuators = [1, 2]\n", "actuator_sets[0].actuators"),
        ("[[levels]]\nvel_lin = -1.0\n", "levels[0].vel_lin"),
        ("[[levels]]\nspeed = 1.0\n", "levels[0]"),
        ("[[points]]\nname = 'p'\n", "nonzero component"),
        ("[[points]]\nname = 'p'\nacc_lin = 1.0\njerk = 2.0\n", "jerk"),
        ("[[points]]\nname = 'p q'\nacc_lin = 1.0\n", "points[0].name"),
        ("[[points]]\nname = 'p'\nacc_lin = 1.0\n[[points]]\nname = 'p'\nacc_ang = 1.0\n", "unique"),
        ("[run]\nchunk = 0\n", "run.chunk"),
        ("[wat]\nx = 1\n", "wat"),
    ],
)
def test_bad_config_values(tmp_path, body, key):
    with pytest.raises(ConfigError) as err:
        load_config("planar3", _cfg(tmp_path, body))
    assert key in str(err.value) and "\n" not in str(err.value)


def test_level_tags_are_plain_sql_identifiers():
    """The documented mapping ('.' -> 'p', 'e-' -> 'em', 'e+' -> 'e'), spelled out by hand."""
    import re

    from pipeline.model.levels import Level, tag_number

    cases = {0.1: "0p1", 2.0: "2", 2.5: "2p5", 0.0: "0", 1e-05: "1em05", 1e6: "1e06", 123.25: "123p25"}
    for x, want in cases.items():
        assert tag_number(x) == want, x
    tag = Level(vel_lin=0.1, vel_ang=2.0, force=1e-05, moment=1e6).tag
    assert tag == "v0p1_w2_f1em05_m1e06"
    assert re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", f"acc_lin_max_{tag}")

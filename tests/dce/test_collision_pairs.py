"""Which pairs are checked: adjacent bodies never; an SRDF's ``reason="Adjacent"`` entries always,
its other entries only with ``srdf_all_reasons``. Example-robot-data's ``ur5.srdf`` (entries without
a reason) disables exactly the pairs behind the built-in UR5 grid's 240 self-contacts."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.dce.collision import check_collisions
from pipeline.model.collision_geometry import package_dirs
from pipeline.model.config import load_config

ROOT = Path(__file__).resolve().parents[2]


def _ur5(tmp: Path, scene: str) -> Path:
    text = (ROOT / "configs" / "ur5.toml").read_text()
    p = tmp / "ur5.toml"
    p.write_text(text + "\n" + scene)
    return p


def _names(cfg) -> set[str]:
    cm = cfg.collision()
    return {cm.pair_names(p) for p in range(len(cm.pairs))}


def test_adjacent_bodies_are_never_paired(tmp_path):
    cfg = load_config("ur5", _ur5(tmp_path, ""))
    names = _names(cfg)
    chain = [
        "base_link",
        "shoulder_link",
        "upper_arm_link",
        "forearm_link",
        "wrist_1_link",
        "wrist_2_link",
        "wrist_3_link",
    ]
    for a, b in zip(chain, chain[1:]):
        assert f"{a}|{b}" not in names
    assert "wrist_3_link|ee_link" not in names  # one body (a fixed joint)
    assert {"forearm_link|wrist_2_link", "base_link|upper_arm_link", "wrist_1_link|ee_link"} <= names


def test_srdf_entries_without_adjacent_reason_need_the_explicit_switch(tmp_path):
    srdf = next(d for d in package_dirs() if (d / "example-robot-data").is_dir())
    srdf = srdf / "example-robot-data" / "robots" / "ur_description" / "srdf" / "ur5.srdf"
    plain = load_config("ur5", _ur5(tmp_path, f'[scene]\nsrdf = "{srdf}"'))
    assert _names(plain) == _names(load_config("ur5", _ur5(tmp_path, "")))  # no reason="Adjacent": none applied
    trusted = load_config("ur5", _ur5(tmp_path, f'[scene]\nsrdf = "{srdf}"\nsrdf_all_reasons = true'))
    dropped = _names(plain) - _names(trusted)
    assert {"forearm_link|wrist_2_link", "forearm_link|wrist_3_link", "base_link|upper_arm_link"} <= dropped
    q = plain.grid.chunk(0, plain.grid.size, 0)
    before = check_collisions(plain.collision(), plain.robot.model, q)
    after = check_collisions(trusted.collision(), trusted.robot.model, q)
    assert int((~before.collision_free).sum()) == 240 and after.collision_free.all()


def test_adjacent_reason_is_applied_by_default(tmp_path):
    srdf = tmp_path / "mine.srdf"
    srdf.write_text(
        '<robot name="ur5"><disable_collisions link1="forearm_link" link2="wrist_2_link" reason="Adjacent"/>'
        '<disable_collisions link1="forearm_link" link2="wrist_3_link" reason="Never"/></robot>'
    )
    cfg = load_config("ur5", _ur5(tmp_path, f'[scene]\nsrdf = "{srdf}"'))
    names = _names(cfg)
    assert "forearm_link|wrist_2_link" not in names and "forearm_link|wrist_3_link" in names
    c = check_collisions(cfg.collision(), cfg.robot.model, cfg.grid.chunk(0, cfg.grid.size, 0))
    assert int((~c.collision_free).sum()) == 120 and np.all(
        np.array(c.pair_names())[~c.collision_free] == "forearm_link|wrist_3_link"
    )

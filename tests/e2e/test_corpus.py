"""The corpus (issue 34): every manipulator chain example-robot-data ships maps from ``init``
alone. For each row of :data:`CORPUS`: ``init --urdf`` with the frame chosen here, ``map`` with
no edit of the config, ``verify``. About 10-15 s per chain on 2 cores: run by ``make test-corpus``
(marker ``corpus``), left out of ``make test`` and ``make test-fast``. Each case prints one line
(joints, seconds for init + map, the notes init printed) for the issue's closing table (``-s``)."""

from __future__ import annotations

import time

import pytest

from tests.helpers import run_cli

#: (name, URDF under example-robot-data, operational frame, extra init options)
CORPUS = [
    ("ur3", "ur_description/urdf/ur3_robot.urdf", "tool0", ()),
    ("ur5", "ur_description/urdf/ur5_robot.urdf", "tool0", ()),
    ("ur10", "ur_description/urdf/ur10_robot.urdf", "tool0", ()),
    ("panda", "panda_description/urdf/panda.urdf", "panda_hand", ()),
    ("kinova", "kinova_description/robots/kinova.urdf", "j2s6s200_end_effector", ()),
    ("z1", "z1_description/urdf/z1.urdf", "gripperStator", ()),
    ("so100", "so_arm_description/urdf/so100.urdf", "gripper", ()),
    ("so101", "so_arm_description/urdf/so101.urdf", "gripper_frame_link", ()),
    ("xarm7", "xarm_description/urdf/xarm7.urdf", "link_eef", ()),
    ("baxter_left", "baxter_description/urdf/baxter.urdf", "left_gripper", ()),
    ("baxter_right", "baxter_description/urdf/baxter.urdf", "right_gripper", ()),
    ("tiago", "tiago_description/robots/tiago.urdf", "arm_tool_link", ()),
    ("tiago_pro_right", "tiago_pro_description/robots/tiago_pro.urdf", "gripper_right_base_link", ()),
    ("talos_left", "talos_data/robots/talos_reduced.urdf", "gripper_left_base_link", ()),
    ("talos_right", "talos_data/robots/talos_reduced.urdf", "gripper_right_base_link", ()),
    ("pr2_left", "pr2_description/urdf/pr2.urdf", "l_gripper_tool_frame", ()),
    ("pr2_right", "pr2_description/urdf/pr2.urdf", "r_gripper_tool_frame", ()),
    ("romeo_left", "romeo_description/urdf/romeo.urdf", "l_gripper", ()),
    ("romeo_right", "romeo_description/urdf/romeo.urdf", "r_gripper", ()),
    ("icub_left", "icub_description/robots/icub.urdf", "l_hand_dh_frame", ()),
    ("icub_right", "icub_description/robots/icub.urdf", "r_hand_dh_frame", ()),
    ("centauro_left", "centauro_description/urdf/centauro.urdf", "arm1_8", ()),
    ("centauro_right", "centauro_description/urdf/centauro.urdf", "arm2_8", ()),
    # no limits in the file (effort, velocity and stops all 0): continuous joints, drives given
    (
        "double_pendulum",
        "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
        "link2",
        ("--effort", "5", "--max-speed", "10"),
    ),
    ("finger_edu", "finger_edu_description/robots/finger_edu.urdf", "finger_tip_link", ()),
    ("asr_twodof", "asr_twodof_description/urdf/TwoDofs.urdf", "Tip", ()),
]


@pytest.mark.corpus
@pytest.mark.parametrize("name,urdf,frame,extra", CORPUS, ids=[c[0] for c in CORPUS])
def test_chain_maps_from_init_alone(name, urdf, frame, extra, tmp_path, capsys):
    cfg, out = tmp_path / f"{name}.toml", tmp_path / "out"
    t0 = time.perf_counter()
    code, stdout, err = run_cli(["init", "--urdf", f"erd:{urdf}", "--frame", frame, "--to", cfg, *extra])
    assert code == 0, err
    code, _, err_map = run_cli(["map", cfg, "--out", out, "-q"])
    seconds = time.perf_counter() - t0
    assert code == 0, err_map
    code, ok, err_v = run_cli(["verify", cfg, "--out", out])
    assert code == 0 and ok.startswith("ok: "), err_v
    joints = int(stdout.splitlines()[0].split(": ")[1].split()[0])
    notes = [
        ln.split(": ", 1)[1]
        for ln in (err.splitlines() + stdout.splitlines())
        if ln.startswith(("note:", "warning:", "hint:"))
    ]
    with capsys.disabled():
        print(
            f"\ncorpus | {name} | {joints} joints | {seconds:.1f} s | " + ("; ".join(_short(n) for n in notes) or "-")
        )


def _short(line: str) -> str:
    """A note without the URDF's absolute path (the table names the arm)."""
    return line.split(".urdf: ", 1)[-1].split(".srdf: ", 1)[-1]

"""An MJCF arm mapped straight from its config (issue 34): ``[robot] mjcf = "arm.xml"`` and no
``urdf``. The MJCF is read when the config loads (its URDF text in memory, nothing written); the
speeds and rotor inertias are the actuators'; the file's armature is not added, and a note says so.

- the map equals, every column to 1e-9 relative, the map of the URDF config ``init --mjcf`` writes
  with the same actuators: the actuator-forms arm (a slide, a continuous hinge) and the collision
  arm (``collision_free``, ``min_distance`` from the MJCF's geoms);
- M and g equal MuJoCo's compiler (``mj_fullM``, ``mj_rne`` at zero velocity) at 20
  configurations: armature zeroed in MuJoCo against rotor inertia 0, and MuJoCo's armature
  against the same value given as rotor inertia; Pinocchio's ``model.armature`` is zero;
- ``verify`` passes; the fingerprint's ``mjcf`` item is the file's sha256 and changes with its bytes;
- no limit becomes 0: a joint without a torque limit has NaN effort, every speed is NaN, and
  ``check`` flags no sample as over a joint speed limit;
- ``check`` and ``record`` draw the kinematic frames and say so in one line;
- bad input (missing, a folder, malformed, not MuJoCo, ``<include>``, Pinocchio's refusal) is one
  line naming the TOML and ``robot.mjcf``, exit 2, nothing written.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.jobs.job import RobotSpec
from pipeline.model.config import load_config
from pipeline.viz.recording import read_recording
from tests.helpers import run_cli
from tests.helpers.mjcf_models import ARM3, FORMS, write_colarm
from tests.helpers.mujoco_reference import check_mass_and_gravity
from tests.helpers.urdf_edits import refused
from tests.tolerance import assert_frames_close

pytest.importorskip("mujoco")

#: The forms arm with a torque limit on j5 (``init --mjcf`` refuses a chain joint without one).
FORMS_LIMITED = FORMS.replace('actuatorfrclimited="false"', 'actuatorfrcrange="-4 4"')
#: Per model: (the MJCF text, its frame, ``--max-speed``, the map's sample size).
MODELS = {
    "forms": (FORMS_LIMITED, "tip", "2,3,0.5,4,5", 40),
    "colarm": (None, "tip", "3", 60),  # None: tests.helpers.mjcf_models.write_colarm (its mesh too)
}

#: A scene object beside the collision arm (m): a vertical post its last link can reach.
SCENE = """
[scene]
margin = 0.005

[[scene.objects]]
name = "post"
shape = "cylinder"
radius = 0.05
length = 1.0
position = [0.0, -0.4, 0.5]
"""


def _xml(tmp: Path, model: str) -> Path:
    text = MODELS[model][0]
    if text is None:
        return write_colarm(tmp)
    (tmp / "arm.xml").write_text(text)
    return tmp / "arm.xml"


def _init(tmp: Path, model: str) -> tuple[Path, Path]:
    """(the MJCF, the URDF config ``init --mjcf`` writes for it as ``tmp/init/arm.toml``)."""
    xml = _xml(tmp, model)
    _, frame, speeds, count = MODELS[model]
    (tmp / "init").mkdir()
    to = tmp / "init" / "arm.toml"
    argv = ["init", "--mjcf", xml, "--frame", frame, "--to", to, "--samples", str(count), "--max-speed", speeds]
    code, _, err = run_cli(argv)
    assert code == 0, err
    return xml, to


def _config_form(init_toml: Path, to: Path, **replace: str) -> Path:
    """``init``'s config without its ``urdf`` key (``mjcf`` names the file): the same actuators,
    grid, levels and points; each ``replace`` (pattern: text) applied to the text."""
    text = re.sub(r"^urdf = .*\n", "", init_toml.read_text(), flags=re.M)
    assert 'mjcf = "' in text and "\nurdf" not in text
    for pattern, new in replace.items():
        text = re.sub(pattern, new, text)
    to.write_text(text)
    return to


def _map(cfg: Path, out: Path) -> tuple[pl.DataFrame, str]:
    code, _, err = run_cli(["map", cfg, "--out", out, "--scheduler", "sync"])
    assert code == 0, err
    return pl.read_parquet(sorted((out / "capability").glob("part-*.parquet"))).sort("config_id"), err


@pytest.mark.parametrize("model", sorted(MODELS))
def test_config_form_maps_as_inits_urdf_config(model, tmp_path):
    xml, init_toml = _init(tmp_path, model)
    if model == "colarm":  # a [scene] object as well as the MJCF's own geoms, in both configs
        init_toml.write_text(init_toml.read_text() + SCENE)
    cf = _config_form(init_toml, tmp_path / "cf.toml")
    before = sorted(p.name for p in tmp_path.iterdir())
    cfg = load_config("x", cf)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # loading writes nothing
    assert cfg.robot.description.kind == "mjcf" and cfg.robot.description.file == xml.resolve()
    assert not np.any(cfg.robot.model.armature)
    spec = pickle.loads(pickle.dumps(RobotSpec.of(cfg.robot)))  # what a worker gets: the same bytes
    assert spec.description == cfg.robot.description
    worker = spec.build()
    assert all(worker.model.inertias[i] == cfg.robot.model.inertias[i] for i in range(cfg.robot.model.njoints))
    a, _ = _map(init_toml, tmp_path / "out_urdf")
    b, _ = _map(cf, tmp_path / "out_mjcf")
    assert a.columns == b.columns and a.height == MODELS[model][3]
    assert_frames_close(b, a)
    if model == "colarm":  # the MJCF's geoms are checked (tests/model/test_mjcf_collisions.py: MuJoCo's contacts)
        assert b["collision_free"].null_count() == 0 and (~b["collision_free"]).any() and b["collision_free"].any()
        pairs = set(b["closest_pair"].to_list())
        assert any("post" in p for p in pairs) and any("obstacle" in p for p in pairs), pairs


def test_config_form_mass_and_gravity_are_mujocos(tmp_path):
    """The forms arm: MuJoCo with its armature zeroed against rotor inertia 0 (the armature is not
    added); MuJoCo's armature against the same values given as the actuators' rotor inertia (init's)."""
    xml, init_toml = _init(tmp_path, "forms")
    no_rotor = {r"rotor_inertia = [0-9.e-]+": "rotor_inertia = 0.0"}
    zero = load_config("z", _config_form(init_toml, tmp_path / "zero.toml", **no_rotor))
    assert not np.any(zero.robot.actuators.rotor_inertia) and not np.any(zero.robot.model.armature)
    check_mass_and_gravity(zero, xml, 20, armature=False)
    same = load_config("s", _config_form(init_toml, tmp_path / "same.toml"))
    np.testing.assert_array_equal(same.robot.actuators.rotor_inertia, [0.05, 0.02, 0.05, 0.05, 0.05])
    check_mass_and_gravity(same, xml, 20, armature=True)


def test_armature_note_and_no_silent_zero_limits(tmp_path):
    """The forms arm as written (j5 has no torque limit): it loads, j5's effort is NaN (not 0 N*m),
    every speed is NaN (MJCF has none), the drives are the actuators'; the armature note names each
    joint and value, is printed by ``map`` and recorded in the manifest."""
    xml = tmp_path / "arm.xml"
    xml.write_text(FORMS)
    (tmp_path / "i").mkdir()
    _, init_toml = _init(tmp_path / "i", "forms")
    cf = _config_form(init_toml, tmp_path / "cf.toml", **{r'mjcf = "[^"]*"': f'mjcf = "{xml.name}"'})
    cfg = load_config("x", cf)
    eff = np.array(cfg.robot.urdf_effort)
    np.testing.assert_array_equal(eff[:4], [11.0, 7.0, 50.0, 32.0])
    assert np.isnan(eff[4]) and np.all(np.isnan(cfg.robot.urdf_velocity))
    assert cfg.robot.actuators.peak_torque[4] == 4.0  # the actuators' (init's of the limited file)
    (note,) = [n for n in cfg.robot.notes if "armature" in n]
    assert str(xml.resolve()) in note and "rotor_inertia" in note and "init --mjcf" in note
    assert all(f"{j} {a:g}" in note for j, a in {"j1": 0.05, "j2": 0.02, "s3": 0.05, "j4": 0.05, "j5": 0.05}.items())
    assert not cfg.warnings  # init's drives are within the file's limits; one beyond them is said
    over = load_config("o", _config_form(cf, tmp_path / "over.toml", **{r"peak_torque = 11.0": "peak_torque = 100.0"}))
    (warning,) = over.warnings
    assert "drives exceed the MJCF limits" in warning and "j1 100 N*m > effort 11" in warning
    slide = load_config("s", _config_form(cf, tmp_path / "slide.toml", **{r"peak_torque = 50.0": "peak_torque = 80.0"}))
    (warning,) = slide.warnings  # s3 is type="slide" in FORMS: a force in N, not N*m
    assert "s3 80 N > effort 50" in warning and "N*m" not in warning
    _, err = _map(cf, tmp_path / "out")
    assert f"note: {note}" in err.splitlines()
    assert note in json.loads((tmp_path / "out" / "manifest.json").read_text())["notes"]


def test_verify_and_fingerprint_follow_the_mjcf_bytes(tmp_path):
    xml, init_toml = _init(tmp_path, "forms")
    cf = _config_form(init_toml, tmp_path / "cf.toml")
    parts = load_config("x", cf).fingerprint_parts()
    assert parts["mjcf"] == hashlib.sha256(xml.read_bytes()).hexdigest() and "urdf" not in parts
    _map(cf, tmp_path / "out")
    code, out, err = run_cli(["verify", tmp_path / "out"])
    assert code == 0 and out.startswith("ok: "), (out, err)
    xml.write_text(xml.read_text() + "<!-- edited: same arm, other bytes -->\n")
    edited = load_config("x", cf).fingerprint_parts()
    assert {k for k in parts if parts[k] != edited[k]} == {"mjcf"}
    code, out, err = run_cli(["verify", tmp_path / "out"])
    assert code == 1 and "URDF (or MJCF)" in out + err and "fingerprint differs" in out + err
    line = refused(["map", cf, "--out", tmp_path / "out", "--scheduler", "sync"], "differs: MJCF")
    assert str(xml.resolve()) in line


def test_check_and_record_draw_frames_and_flag_no_joint_speed(tmp_path):
    """ARM3 (3 hinges, armature 0.01): a trajectory whose joint speeds stay under the actuators'
    2 rad/s is feasible at every sample (no 0 rad/s joint limit from the URDF text); the recording
    of ``check`` and of ``record`` draw the frames and say why in one line."""
    (tmp_path / "arm3.xml").write_text(ARM3)
    (tmp_path / "i").mkdir()
    init_toml = tmp_path / "i" / "arm3.toml"
    argv = ["init", "--mjcf", tmp_path / "arm3.xml", "--frame", "tip", "--to", init_toml, "--max-speed", "2"]
    assert run_cli([*argv, "--samples", "20"])[0] == 0
    cf = _config_form(init_toml, tmp_path / "arm3.toml")
    t = np.linspace(0.0, 2.0, 21)
    traj = tmp_path / "move.csv"
    pl.DataFrame({"t": t, "q1": 0.5 * t, "q2": -0.4 * t, "q3": 0.3 * t}).write_csv(traj)
    code, out, err = run_cli(["check", cf, traj, "--out", tmp_path / "chk", "--no-figure"])
    assert code == 0 and "feasible" in out, (out, err)
    rows = pl.read_parquet(tmp_path / "chk" / "check" / "part-urdf-000000.parquet")
    assert rows["speed_ok"].all()
    frames = "the MJCF's visual geometry is not converted: the recording draws the kinematic frames"
    assert [ln for ln in err.splitlines() if ln.startswith("note: ")] == [
        f"note: {(tmp_path / 'arm3.xml').resolve()}: {frames} (link axes and lines joint to joint) instead"
    ]
    assert {"/robot/frames/j1__link", "/robot/frames/world/j1"} <= set(read_recording(tmp_path / "chk" / "check.rrd"))
    _map(cf, tmp_path / "out")
    code, _, err = run_cli(["record", tmp_path / "out"])
    assert code == 0 and frames in err and "/robot/frames/j3__link" in read_recording(tmp_path / "out" / "arm3.rrd")


BAD = {
    # name: (robot.mjcf value, file written there (None: none), text expected in the line)
    "missing": ("nope.xml", None, "MJCF file not found"),
    "a folder": ("folder.xml", "<dir>", "MJCF file not found"),
    "not a string": (3, None, "expected the path of the MJCF file"),
    "malformed": ("bad.xml", "<mujoco><worldbody>", "malformed XML"),
    "not mujoco": ("bad.xml", "<robot name='r'/>", "expected a <mujoco> root element"),
    "include": ("bad.xml", ARM3.replace("<worldbody>", '<include file="more.xml"/><worldbody>'), "<include>"),
    "pinocchio": ("bad.xml", ARM3.replace('mass="2"', 'mass="two"'), "Pinocchio cannot parse the MJCF"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_mjcf_is_one_line_naming_the_toml_and_key(case, tmp_path):
    value, content, expected = BAD[case]
    if content == "<dir>":
        (tmp_path / value).mkdir()
    elif content is not None:
        (tmp_path / value).write_text(content)
    robot = {"mjcf": value, "frame": "tip", "task": ["x", "y", "z"], "gear_ratios": [1.0, 1.0, 1.0]}
    acts = ", ".join('{name = "a", peak_torque = 10.0, max_speed = 2.0}' for _ in range(3))
    lines = [f"{k} = {json.dumps(v)}" for k, v in robot.items()]
    cfg = tmp_path / "arm.toml"
    cfg.write_text("[robot]\n" + "\n".join(lines) + f"\nactuators = [{acts}]\n[grid]\nkind = 'random'\ncount = 4\n")
    listing = sorted(p.name for p in tmp_path.iterdir())
    line = refused(["map", cfg, "--out", tmp_path / "out", "--scheduler", "sync"], expected)
    assert line.startswith(f"error: {cfg}: robot.mjcf: "), line
    assert sorted(p.name for p in tmp_path.iterdir()) == listing  # nothing written

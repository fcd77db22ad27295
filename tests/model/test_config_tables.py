"""Every table of a run config is parsed when the config is loaded (issue 33): a misspelt key, a
misspelt choice or a value of the wrong type in ANY table is one error naming the file, the dotted
key (table.key) and what the key accepts, before anything runs (``map`` writes nothing)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.errors import InputError
from pipeline.model.config import TABLES, load_config
from pipeline.model.robot import CONFIGS

#: A valid planar2 config, one entry per table (text of the table, TOML).
BASE = {
    "robot": f"""[robot]
name = "planar2"
urdf = "{(CONFIGS / "urdf" / "planar2.urdf").resolve()}"
frame = "tip"
task = ["x", "z"]
gear_ratios = [50.0, 50.0]
actuators = [
  {{ name = "m1", peak_torque = 1.2, max_speed = 300.0, rotor_inertia = 2.0e-5 }},
  {{ name = "m2", peak_torque = 0.6, max_speed = 300.0, rotor_inertia = 1.0e-5 }},
]
""",
    "grid": '[grid]\nkind = "sets"\nunit = "deg"\nvalues = [[0, 30], [45]]\n',
    "actuator_sets": '[[actuator_sets]]\nname = "original"\n',
    "levels": "[[levels]]\nvel_lin = 0.5\n",
    "points": '[[points]]\nname = "p1"\nacc_lin = 2.0\n',
    "run": "[run]\nchunk = 2\n",
    "payload_capacity": "[payload_capacity]\nbound = 5.0\n",
    "stats": '[stats]\nsection = ["acc_lin", "force"]\nrays = 5\n',
    "selection": '[selection]\nq = [0, 45]\nunit = "deg"\nmode = "average"\n',
    "retime": "[retime]\nacc_limit = [10.0, 10.0]\n",
    "place": "[place]\nx = [0, 0.1]\ny = [0, 0]\nstep = 0.05\n",
    "scene": '[scene]\nmargin = 0.01\nmeshes = "convex"\n',
}

#: case -> (table, its replacement text, the key named, words the message must hold: the
#: accepted keys or values). Each table has a misspelt key and a bad value.
CASES = {
    "robot key": ("robot", BASE["robot"] + "framee = 'tip'\n", "robot.framee", ["frame", "task", "urdf"]),
    "robot choice": ("robot", BASE["robot"] + "redundancy = 'exactt'\n", "robot.redundancy", ["exact", "dce"]),
    "robot.payload key": (
        "robot",
        BASE["robot"] + "payload = { mass = 1.0, comm = [0, 0, 0] }\n",
        "robot.payload.comm",
        ["mass", "com", "inertia"],
    ),
    "robot.actuators key": (
        "robot",
        BASE["robot"].replace("rotor_inertia = 2.0e-5", "rotor_inertia = 2.0e-5, masss = 1.0"),
        "robot.actuators[0].masss",
        ["peak_torque", "max_speed", "mass"],
    ),
    "robot.actuators choice": (
        "robot",
        BASE["robot"].replace("rotor_inertia = 2.0e-5", "rotor_inertia = 2.0e-5, speed_torque = 'linearr'"),
        "robot.actuators[0].speed_torque",
        ["linear", "flat"],
    ),
    "grid key": ("grid", BASE["grid"] + "seed = 3\n", "grid.seed", ["kind", "unit", "values"]),
    "grid choice": ("grid", BASE["grid"].replace('"sets"', '"setz"'), "grid.kind", ["sets", "ranges", "random"]),
    "grid unit": ("grid", BASE["grid"].replace('"deg"', '"degree"'), "grid.unit", ["deg", "rad"]),
    "actuator_sets key": (
        "actuator_sets",
        BASE["actuator_sets"] + "scale_peak_torqe = [1, 1]\n",
        "actuator_sets[0].scale_peak_torqe",
        ["name", "actuators", "scale_peak_torque"],
    ),
    "actuator_sets type": (
        "actuator_sets",
        BASE["actuator_sets"] + 'scale_peak_torque = "double"\n',
        "actuator_sets[0].scale_peak_torque",
        ["2 positive factors"],
    ),
    "levels key": ("levels", "[[levels]]\nvel_lni = 0.5\n", "levels[0].vel_lni", ["vel_lin", "vel_ang", "force"]),
    "levels type": ("levels", "[[levels]]\nvel_lin = 'fast'\n", "levels[0].vel_lin", ["finite number"]),
    "points key": ("points", BASE["points"] + "acc_lni = 1.0\n", "points[0].acc_lni", ["acc_lin", "payload"]),
    "points type": ("points", '[[points]]\nname = "p1"\nacc_lin = "2"\n', "points[0].acc_lin", ["finite number"]),
    "run key": ("run", "[run]\nchunks = 2\n", "run.chunks", ["chunk"]),
    "run type": ("run", "[run]\nchunk = 2.5\n", "run.chunk", ["integer in [1, "]),
    "payload_capacity key": (
        "payload_capacity",
        "[payload_capacity]\nbund = 5.0\n",
        "payload_capacity.bund",
        ["com", "bound", "tolerance"],
    ),
    "payload_capacity type": (
        "payload_capacity",
        "[payload_capacity]\nbound = 'heavy'\n",
        "payload_capacity.bound",
        ["finite number"],
    ),
    "stats key": ("stats", BASE["stats"] + "bogus_key = 1\n", "stats.bogus_key", ["section", "rays", "weights"]),
    "stats choice": (
        "stats",
        '[stats]\nsection = ["acc_lin", "forse"]\n',
        "stats.section",
        ["acc_lin", "force", "vel_lin"],
    ),
    "stats type": ("stats", '[stats]\nrays = "many"\n', "stats.rays", ["integer in [3, 100000]"]),
    "selection key": ("selection", BASE["selection"] + "moed = 'all'\n", "selection.moed", ["mode", "weights"]),
    "selection choice": (
        "selection",
        BASE["selection"].replace('"average"', '"averagee"'),
        "selection.mode",
        ["'average'", "'all'"],
    ),
    "selection unit": ("selection", BASE["selection"].replace('"deg"', '"degs"'), "selection.unit", ["'rad'", "'deg'"]),
    "selection type": ("selection", BASE["selection"].replace("[0, 45]", "'0, 45'"), "selection.q", ["2 numbers"]),
    "retime key": ("retime", "[retime]\nacc_limt = [10.0, 10.0]\n", "retime.acc_limt", ["acc_limit"]),
    "retime type": ("retime", "[retime]\nacc_limit = [10.0, -1.0]\n", "retime.acc_limit", ["2 positive"]),
    "place key": ("place", BASE["place"] + "stpe = 0.1\n", "place.stpe", ["x", "y", "step", "yaw"]),
    "place type": ("place", BASE["place"].replace("step = 0.05", "step = -1"), "place.step", ["step"]),
    "scene key": ("scene", BASE["scene"] + "margn = 0.01\n", "scene.margn", ["margin", "floor", "meshes"]),
    "scene choice": ("scene", BASE["scene"].replace('"convex"', '"hull"'), "scene.meshes", ["convex", "exact"]),
}


def _write(tmp: Path, table: str | None = None, text: str = "") -> Path:
    tables = dict(BASE) | ({table: text} if table else {})
    p = tmp / "arm.toml"
    p.write_text("\n".join(tables.values()))
    return p


def test_the_base_config_loads_with_every_table_parsed(tmp_path):
    cfg = load_config(str(_write(tmp_path)))
    assert set(BASE) == set(TABLES)  # the cases below cover every table a config may hold
    assert cfg.stats.section == ("acc_lin", "force") and cfg.stats.rays == 5
    assert cfg.selection.mode == "average" and cfg.selection.q is not None
    assert cfg.selection.q[1] == pytest.approx(0.25 * 3.141592653589793)  # 45 deg in rad
    assert not hasattr(cfg, "raw")


def test_every_table_has_a_misspelt_key_and_a_bad_value_case():
    tables = {t for t, *_ in CASES.values()}
    assert tables == set(TABLES)
    for t in TABLES:
        kinds = [name.split(" ", 1)[1] for name, (tt, *_) in CASES.items() if tt == t]
        assert "key" in kinds and any(k != "key" for k in kinds), (t, kinds)


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_bad_table_is_one_error_naming_file_key_and_accepted_values(tmp_path, case):
    table, text, key, words = CASES[case]
    path = _write(tmp_path, table, text)
    with pytest.raises(InputError) as e:
        load_config(str(path))
    line = e.value.one_line()
    assert e.value.source == str(path) and e.value.key == key, line
    assert "\n" not in line
    for w in words:
        assert w in line, (w, line)


@pytest.mark.parametrize("case", ["stats key", "selection choice", "stats choice", "selection unit"])
def test_map_refuses_before_anything_runs(tmp_path, capsys, case):
    """The tables that used to be read only by ``stats`` / ``select`` stop ``map`` too."""
    table, text, key, _ = CASES[case]
    path = _write(tmp_path, table, text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as e:
        main(["map", str(path), "--out", str(out), "--scheduler", "sync", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1
    assert err[0].startswith(f"error: {path}: {key}: ")
    assert not out.exists()

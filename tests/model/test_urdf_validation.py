"""Model validation (issue "No data loss and no silent wrong answer"): a URDF that urdfdom cannot
read, or whose physics is impossible, is one ``error:`` line and exit 2, before anything is
written; actuators outside the physical ranges are refused the same way. Includes the hypothesis
fuzzing of URDF inertial and joint elements (beside tests/cli/test_fuzz_inputs.py)."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.errors import RobotSpecError
from pipeline.model.robot import load_robot
from pipeline.model.urdf_load import _compare_inertias, parse_urdf
from tests.helpers import run_cli

ROOT = Path(__file__).resolve().parents[2]
PUMA_URDF = (ROOT / "configs" / "urdf" / "puma560.urdf").read_text()
PLANAR_URDF = (ROOT / "configs" / "urdf" / "planar3.urdf").read_text()


def puma_with(tmp: Path, urdf: str, actuators: str | None = None) -> Path:
    """configs/puma560.toml pointing at a modified PUMA URDF (absolute paths), 24 configurations."""
    (tmp / "puma.urdf").write_text(urdf)
    text = (ROOT / "configs" / "puma560.toml").read_text()
    text = text.replace('urdf = "urdf/puma560.urdf"', f'urdf = "{tmp / "puma.urdf"}"')
    text = text.replace('catalog = "../catalogs/', f'catalog = "{ROOT / "catalogs"}/')
    if actuators is not None:
        text = re.sub(r"actuators = \[[^\]]*\]", f"actuators = {actuators}", text, count=1)
    cfg = tmp / "cfg.toml"
    cfg.write_text(text)
    return cfg


def _link2(attr: str, value: str) -> str:
    """The PUMA URDF with link2's inertial attribute ``attr`` (mass or an inertia entry) set."""
    start = PUMA_URDF.index('<link name="link2">')
    end = PUMA_URDF.index("</link>", start)
    block = PUMA_URDF[start:end]
    block = re.sub(rf'{attr}="[^"]*"', f'{attr}="{value}"', block, count=1)
    return PUMA_URDF[:start] + block + PUMA_URDF[end:]


def _joint3(pattern: str, repl: str) -> str:
    start = PUMA_URDF.index('<joint name="joint3"')
    end = PUMA_URDF.index("</joint>", start)
    return PUMA_URDF[:start] + re.sub(pattern, repl, PUMA_URDF[start:end], count=1) + PUMA_URDF[end:]


BAD = {
    "mass nan (urdfdom drops the inertial)": (_link2("value", "nan"), "link link2: inertial mass"),
    "mass text": (_link2("value", "heavy"), "link link2: inertial mass"),
    "negative mass": (_link2("value", "-17.4"), "link link2: inertial mass: expected a mass in [0, 100000] kg"),
    "huge mass": (_link2("value", "1e6"), "link link2: inertial mass"),
    "not positive semi-definite (ixy = 5)": (_link2("ixy", "5"), "link link2: inertia: expected a positive semi"),
    "negative principal moment": (_link2("ixx", "-0.13"), "link link2: inertia: expected a positive semi"),
    "triangle inequality": (_link2("izz", "0.9"), "link link2: inertia: expected principal moments with I1 + I2"),
    "inertia inf": (_link2("iyy", "inf"), "link link2: inertia iyy"),
    "zero axis": (_joint3(r'<axis xyz="[^"]*"/>', '<axis xyz="0 0 0"/>'), "joint joint3: axis: expected a nonzero"),
    "effort nan": (_joint3(r'effort="[^"]*"', 'effort="nan"'), "joint joint3: limit effort"),
    "velocity inf": (_joint3(r'velocity="[^"]*"', 'velocity="inf"'), "joint joint3: limit velocity"),
    "negative effort": (_joint3(r'effort="[^"]*"', 'effort="-3"'), "joint joint3: limit effort: expected a finite"),
    "lower > upper": (_joint3(r'lower="[^"]*"', 'lower="5"'), "joint joint3: limit: expected lower <= upper"),
    "origin nan": (_link2("xyz", "nan 0 0"), "link link2: inertial origin xyz"),
    "malformed XML": (PUMA_URDF.replace("</robot>", ""), "malformed XML"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_urdf_is_one_error_line_and_nothing_written(case, tmp_path, capsys):
    urdf, expected = BAD[case]
    cfg = puma_with(tmp_path, urdf)
    out = tmp_path / "out"
    code, _, err = run_cli(["map", "puma560", "--config", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {tmp_path / 'puma.urdf'}: "), err
    assert expected in lines[0], lines[0]
    assert not out.exists()


def test_an_inertial_urdfdom_dropped_is_caught_by_the_comparison():
    """The belt-and-braces check: a model whose link2 lost its inertial (as urdfdom leaves it for
    mass="nan") against the file's parsed values."""
    info = parse_urdf(PUMA_URDF, "puma.urdf")
    dropped = re.sub(r'(<link name="link2">\s*)<inertial>.*?</inertial>', r"\1", PUMA_URDF, flags=re.S)
    model = pin.buildModelFromXML(dropped)
    assert model.inertias[2].mass == 0.0
    with pytest.raises(
        RobotSpecError,
        match=r"puma.urdf: link link2: the URDF parser read a mass of 0 kg where the "
        r"file gives 17.4 kg",
    ):
        _compare_inertias(model, info)
    _compare_inertias(pin.buildModelFromXML(PUMA_URDF), info)  # the file itself agrees


def test_massless_link_and_slender_rod_accepted():
    """mass exactly 0 (the PUMA's link1 and wrist centre) and triangle equality (planar3's rods:
    Ixx = 0, Iyy = Izz) are physical."""
    parse_urdf(PUMA_URDF, "puma.urdf")
    info = parse_urdf(PLANAR_URDF, "planar3.urdf")
    assert info.inertials["link1"] is not None and info.inertials["link1"].inertia[0] == 0.0


def test_non_unit_axis_normalised_with_a_warning(tmp_path):
    cfg = puma_with(tmp_path, _joint3(r'<axis xyz="[^"]*"/>', '<axis xyz="0 0 2.5"/>'))
    rob = load_robot(cfg)
    assert len(rob.warnings) == 1 and "joint joint3: axis of norm 2.5 normalised to 0 0 1" in rob.warnings[0]
    ref = pin.buildModelFromXML(PUMA_URDF)  # the unit axis
    q = np.array([0.1, -0.7, 0.9, 0.3, 0.5, -0.2])
    data = ref.createData()
    from pipeline.dce import dynamics as dyn

    d = dyn.compute(rob, q[None], rotors=False)
    M = pin.crba(ref, data, q)
    np.testing.assert_allclose(d.mass_matrix[0], np.triu(M) + np.triu(M, 1).T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(d.gravity[0], pin.computeGeneralizedGravity(ref, data, q), rtol=1e-9, atol=1e-12)


def test_non_unit_axis_warning_reaches_map_stderr_and_manifest(tmp_path, capsys):
    cfg = puma_with(tmp_path, _joint3(r'<axis xyz="[^"]*"/>', '<axis xyz="0 0 2.5"/>'))
    text = cfg.read_text()
    text = text[: text.index("[grid]")] + '[grid]\nkind = "random"\ncount = 4\nseed = 1\n'
    cfg.write_text(text)
    out = tmp_path / "out"
    code, _, err = run_cli(["map", "puma560", "--config", cfg, "--out", out, "--scheduler", "sync", "-q"], capsys)
    assert code == 0, err
    assert [ln for ln in err.splitlines() if "normalised" in ln][0].startswith("warning: ")
    assert any("normalised" in w for w in json.loads((out / "manifest.json").read_text())["warnings"])


@pytest.mark.parametrize(
    "field,value,expected",
    [
        ("peak_torque", 2e6, "peak_torque must be a finite number in (0, 1e+06] N*m"),
        ("max_speed", 2e5, "max_speed must be a finite number in (0, 100000] rad/s"),
        ("rotor_inertia", 200.0, "rotor_inertia must be a finite number in [0, 100] kg*m^2"),
        ("mass", 2e5, "mass must be a finite number in [0, 100000] kg"),
        ("speed_torque", "cubic", "speed_torque must be one of linear, flat"),
    ],
)
def test_actuators_outside_the_physical_range_refused(field, value, expected, tmp_path, capsys):
    item = {"peak_torque": 1.0, "max_speed": 100.0, "rotor_inertia": 1e-4, field: value}
    inline = "{ " + ", ".join(f"{k} = {json.dumps(v)}" for k, v in item.items()) + " }"
    cfg = puma_with(tmp_path, PUMA_URDF, "[" + ", ".join([inline] * 6) + "]")
    code, _, err = run_cli(["inspect", cfg, "--q", "0,0,0,0,0,0"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert expected in err and "robot.actuators[0]" in err


def test_catalogue_range_and_speed_torque_column(tmp_path):
    from pipeline.errors import CatalogError
    from pipeline.model.actuators import load_catalog

    p = tmp_path / "cat.csv"
    p.write_text(
        "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2],speed_torque\na,1,10,0,flat\nb,2,10,0,\n"
    )
    cat = load_catalog(p)
    assert cat["a"].speed_torque == "flat" and cat["b"].speed_torque == "linear"
    p.write_text("name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2]\na,1,10,1000\n")
    with pytest.raises(
        CatalogError, match=r"line 2.rotor_inertia: rotor_inertia must be a finite number in \[0, 100\]"
    ):
        load_catalog(p)


# --- hypothesis: URDF inertial and joint elements --------------------------------------------

FUZZ = settings(
    max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
VALUES = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "-1", "0", "-0", "1e308", "5e-324", "", " ", "x", "1 2", "0x10", "1e5"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
TARGETS = [
    ("link2", r'<mass value="[^"]*"', '<mass value="{}"'),
    ("link2", r'ixx="[^"]*"', 'ixx="{}"'),
    ("link2", r'ixy="[^"]*"', 'ixy="{}"'),
    ("link2", r'izz="[^"]*"', 'izz="{}"'),
    ("link2", r'<origin xyz="[^"]*"', '<origin xyz="{}"'),
    ("link2", r'rpy="[^"]*"', 'rpy="{}"'),
    ("joint2", r'<axis xyz="[^"]*"', '<axis xyz="{}"'),
    ("joint2", r'effort="[^"]*"', 'effort="{}"'),
    ("joint2", r'velocity="[^"]*"', 'velocity="{}"'),
    ("joint2", r'lower="[^"]*"', 'lower="{}"'),
    ("joint2", r'type="[^"]*"', 'type="{}"'),
]


def _mutate(element: str, pattern: str, repl: str, value: str) -> str:
    tag = "link" if element.startswith("link") else "joint"
    start = PLANAR_URDF.index(f'<{tag} name="{element}"')
    end = PLANAR_URDF.index(f"</{tag}>", start)
    block = re.sub(pattern, repl.format(value.replace('"', "&quot;")), PLANAR_URDF[start:end], count=1)
    return PLANAR_URDF[:start] + block + PLANAR_URDF[end:]


@FUZZ
@given(target=st.sampled_from(TARGETS), value=VALUES, axis=st.sampled_from(["0 1 0", "0 0 0", "0 3 0", "1 1 0"]))
def test_fuzzed_urdf_elements(target, value, axis, capsys):
    element, pattern, repl = target
    urdf = _mutate(element, pattern, repl, value)
    urdf = _mutate("joint3", r'<axis xyz="[^"]*"', '<axis xyz="{}"', axis)
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        (td / "arm.urdf").write_text(urdf)
        spec = td / "robot.toml"
        acts = ", ".join(["{ peak_torque = 1.0, max_speed = 300.0, rotor_inertia = 1e-5 }"] * 3)
        spec.write_text(
            f'[robot]\nname = "planar3"\nurdf = "arm.urdf"\nframe = "tip"\ntask = ["x", "z", "wy"]\n'
            f"gear_ratios = [50.0, 50.0, 50.0]\nactuators = [{acts}]\n"
        )
        code, out, err = run_cli(["inspect", spec, "--q", "0.1,0.2,0.3", "--json"], capsys)
        assert "Traceback" not in err
        if code != 0:
            lines = err.strip().splitlines()
            assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
            assert axis != "0 0 0" or "joint3" in err or "link2" in err or "joint2" in err, err
            return
        assert axis != "0 0 0", "a zero joint axis was accepted"
        doc = json.loads(out)
        vals = np.array(doc["mass_matrix"], dtype=float)
        assert np.all(np.isfinite(vals)) and np.linalg.eigvalsh(vals).min() > -1e-9
        info = parse_urdf(urdf, "arm.urdf")
        link2 = info.inertials["link2"]
        assert link2 is not None and 0 <= link2.mass <= 1e5 and np.linalg.eigvalsh(link2.matrix()).min() >= -1e-6

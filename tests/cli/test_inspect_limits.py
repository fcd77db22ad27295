"""``inspect`` outside the joint limits and the set it used (issue 33): one ``warning:`` line on
stderr that names each joint out of range with its limits (read here from the URDF itself, not from
the Robot), the JSON fields ``within_limits`` and ``outside_limits``, and ``actuator_set`` named as
the config names it (the config's first set by default, ``--actuators`` otherwise)."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET

import pytest

from tests.helpers import ROOT


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, dict | None, str]:
    from pipeline.cli import main

    capsys.readouterr()
    code = 0
    try:
        main(list(argv))
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 1
    cap = capsys.readouterr()
    return code, (json.loads(cap.out) if cap.out.strip() else None), cap.err


def urdf_limits(path: str) -> dict[str, tuple[float, float]]:
    """The URDF's revolute and prismatic joints' (lower, upper), in file order."""
    root = ET.parse(path).getroot()
    out = {}
    for j in root.iter("joint"):
        lim = j.find("limit")
        if j.get("type") in ("revolute", "prismatic") and lim is not None:
            out[j.get("name", "")] = (float(lim.get("lower", "nan")), float(lim.get("upper", "nan")))
    return out


def test_q_outside_the_limits_warns_and_says_so_in_the_json(capsys: pytest.CaptureFixture[str]) -> None:
    lims = list(urdf_limits(str(ROOT / "configs" / "urdf" / "puma560.urdf")).values())
    assert len(lims) == 6
    q = [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]
    q[1] = lims[1][1] + 0.25  # joint 2 beyond its upper limit
    q[4] = lims[4][0] - 0.5  # joint 5 below its lower limit
    code, doc, err = run(capsys, "inspect", "puma560", "--q", ",".join(repr(x) for x in q), "--json")
    assert code == 0 and doc is not None
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: q is outside the URDF joint limits"), err
    assert "joint 2:" in lines[0] and "joint 5:" in lines[0] and "computed anyway" in lines[0]
    assert "check --q" in lines[0]  # what to do about it
    assert doc["within_limits"] is False
    got = {d["joint"]: d for d in doc["outside_limits"]}
    assert set(got) == {2, 5}
    for j in (2, 5):
        assert got[j]["q"] == q[j - 1]
        assert (got[j]["lower"], got[j]["upper"]) == pytest.approx(lims[j - 1], abs=1e-12)
    assert doc["acc_lin_max"] is not None and math.isfinite(doc["acc_lin_max"])  # computed anyway


def test_q_within_the_limits_is_quiet(capsys: pytest.CaptureFixture[str]) -> None:
    code, doc, err = run(capsys, "inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--json")
    assert code == 0 and doc is not None and err == ""
    assert doc["within_limits"] is True and doc["outside_limits"] == []


def test_the_set_is_named_as_the_config_names_it(capsys: pytest.CaptureFixture[str]) -> None:
    import tomllib

    sets = [t["name"] for t in tomllib.loads((ROOT / "configs" / "puma560.toml").read_text())["actuator_sets"]]
    _, doc, _ = run(capsys, "inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--json")
    assert doc is not None and doc["actuator_set"] == sets[0] == "original"
    _, doc2, _ = run(capsys, "inspect", "puma560", "--q", "0,0,0,0,0.5,0", "--actuators", sets[1], "--json")
    assert doc2 is not None and doc2["actuator_set"] == sets[1]
    # the redesign halves actuator 3's peak torque (its config's scale_peak_torque)
    assert doc2["actuators"]["peak_torque"][2] == pytest.approx(0.5 * doc["actuators"]["peak_torque"][2])

"""Every feature on every class of arm (issue 21): each cell works (exit 0, outputs verified, numbers
checked where an independent reference is cheap) or is refused up front (one ``error:`` line, exit
2) for the reason listed in REFUSED. No cell may end in a traceback.

Classes: spatial 6R (puma560, ur5), redundant 7R in "exact" and "dce" mode (panda, xarm7),
task-reduced (ur5 with x, y, z; planar3 with x, z), planar 2R, an arm with a locked joint (ur5,
wrist 3 locked, x, y, z) and an arm with a prismatic joint (tests/data/prr.urdf). Each class maps
4 configurations (chunk 2, sync scheduler) with velocity terms, a speed level and a force level,
two points (one carrying a payload) and [payload_capacity]; every command then runs on that map.

The reference numbers: force_max against scipy's linprog on the static constraints
|G⁻ᵀ (g + J_vᵀ F)| <= Υ_b, and payload_max_hold against RNEA on a model rebuilt with the payload,
both from Pinocchio directly.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import polars as pl
import pytest
from scipy.optimize import linprog

from tests.helpers import ROOT, run_cli

DATA = Path(__file__).resolve().parents[1] / "data"
#: A catalogue spanning every class's torques (motor side, 0.05 ... 2000 N·m), monotone for the optimiser.
CATALOG = DATA / "matrix_catalog.csv"


@dataclass(frozen=True)
class Arm:
    """One class of arm: the built-in config its [robot] comes from and the edits made to it."""

    config: str
    edits: tuple[tuple[str, str], ...] = ()
    robot: str | None = None  # TOML text of [robot] in place of the config's


PRR = f"""[robot]
name = "prr"
urdf = "{DATA / "prr.urdf"}"
frame = "tip"
task = ["x", "z", "wy"]
gear_ratios = [1.0, 1.0, 1.0]
actuators = [
  {{ name = "lift", peak_torque = 300.0, max_speed = 1.0, rotor_inertia = 0.0 }},
  {{ name = "shoulder", peak_torque = 40.0, max_speed = 3.0, rotor_inertia = 0.0 }},
  {{ name = "elbow", peak_torque = 15.0, max_speed = 3.0, rotor_inertia = 0.0 }},
]
"""

ARMS = {
    "puma560": Arm("puma560"),
    "ur5": Arm("ur5"),
    "panda-exact": Arm("panda"),
    "panda-dce": Arm("panda", (('redundancy = "exact"', 'redundancy = "dce"'),)),
    "xarm7-exact": Arm("xarm7"),
    "xarm7-dce": Arm("xarm7", (('redundancy = "exact"', 'redundancy = "dce"'),)),
    "ur5-xyz": Arm("ur5", (('task = ["x", "y", "z", "wx", "wy", "wz"]', 'task = ["x", "y", "z"]'),)),
    "planar3-xz": Arm("planar3", (('task = ["x", "z", "wy"]', 'task = ["x", "z"]'),)),
    "planar2": Arm("planar2"),
    "ur5-locked": Arm(
        "ur5",
        (
            (
                'task = ["x", "y", "z", "wx", "wy", "wz"]',
                'task = ["x", "y", "z"]\nlocked_joints = { wrist_3_joint = 0.0 }',
            ),
            ('  { name = "ur-size1", peak_torque = 28.0, max_speed = 3.2, rotor_inertia = 0.0 },\n]', "]"),
            ("gear_ratios = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]", "gear_ratios = [1.0, 1.0, 1.0, 1.0, 1.0]"),
        ),
    ),
    "prismatic": Arm("", robot=PRR),
}

#: The cells refused up front: (arm, feature) -> a phrase of the one-line error (exit 2).
REFUSED: dict[tuple[str, str], str] = {}

SLOW = {"select-optimize", "select-workspace", "record"}

MAP_TABLES = """
[grid]
kind = "random"
count = 4
seed = 3

[[actuator_sets]]
name = "original"

[[levels]]
vel_lin = 0.02                 # m/s

[[levels]]
force = 1.0                    # N

[[points]]
name = "p1"
acc_lin = 0.5                  # m/s^2

[[points]]
name = "carry"
acc_lin = 0.3                  # m/s^2
vel_lin = 0.01                 # m/s
payload = 0.2                  # kg

[payload_capacity]
bound = 2.0                    # kg
tolerance = 0.01               # kg

[run]
chunk = 2

[stats]
rays = 500
"""


def robot_section(arm: Arm) -> tuple[str, str]:
    """[robot] TOML text (absolute paths) and the rest of the config (catalogue, [selection])."""
    if arm.robot is not None:
        return arm.robot, ""
    src = (ROOT / "configs" / f"{arm.config}.toml").read_text()
    head = src.split("[grid]")[0]
    for a, b in arm.edits:
        assert a in head, (arm, a)
        head = head.replace(a, b)
    head = head.replace('urdf = "urdf/', f'urdf = "{ROOT / "configs" / "urdf"}/')
    head = head.replace('catalog = "../catalogs/', f'catalog = "{ROOT / "catalogs"}/')
    sel = ""
    if "[selection]" in src and not arm.edits:
        sel = "[selection]" + src.split("[selection]", 1)[1].split("\n[", 1)[0]
        sel = sel.replace('"../catalogs/', f'"{ROOT / "catalogs"}/')
    return head, sel


def cli(*argv) -> tuple[int, str, str]:
    """``python -m pipeline ARGV`` in-process (real parsing, real files): (exit code, stdout, stderr)."""
    code, out, err = run_cli(list(argv))
    return code, out, err


@dataclass
class Case:
    name: str
    config: Path
    out: Path
    map_result: tuple[int, str, str]


@pytest.fixture(scope="module", params=list(ARMS))
def case(request, tmp_path_factory):
    name = request.param
    tmp = tmp_path_factory.mktemp(name)
    head, sel = robot_section(ARMS[name])
    cfg = tmp / f"{name}.toml"
    cfg.write_text(head + MAP_TABLES + "\n" + sel + "\n")
    out = tmp / "out"
    res = cli("map", cfg, "--out", out, "--scheduler", "sync", "-q")
    return Case(name, cfg, out, res)


def check(case: Case, feature: str, res: tuple[int, str, str]) -> bool:
    """The cell's outcome: works (True) or refused as REFUSED says (False); anything else fails."""
    code, out, err = res
    assert "Traceback" not in err + out, (case.name, feature, err)
    why = REFUSED.get((case.name, feature))
    if why is not None:
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("usage:")]
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error:") and why in lines[0], (
            case.name,
            feature,
            code,
            err,
        )
        return False
    assert code == 0, (case.name, feature, code, err[-2000:])
    return True


def verified(case: Case) -> None:
    code, out, err = cli("verify", case.name, "--out", case.out)
    assert code == 0 and out.startswith("ok"), (case.name, out, err)


def capability(case: Case) -> pl.DataFrame:
    return pl.read_parquet(case.out / "capability" / "*.parquet").sort("config_id")


def test_map_and_verify(case):
    if check(case, "map", case.map_result):
        verified(case)
        cols = capability(case).columns
        assert "speed_infeasible_v0p02_w0_f0_m0" in cols and "payload_max_carry" in cols


def _robot(case: Case):
    from pipeline.model.config import load_config

    return load_config(case.name, case.config).robot


def test_force_max_and_hold_against_references(case):
    """force_max: linprog on the static constraints along the reported worst direction, and never
    above a random direction's LP; payload_max_hold: RNEA on the rebuilt model at m_max ± 2 tol."""
    if not check(case, "map", case.map_result):
        return
    robot = _robot(case)
    df = capability(case)
    peak = robot.actuators.peak_torque
    GinvT = np.linalg.inv(robot.transmission).T
    lin = [i for i, k in enumerate(robot.task_rows) if k < 3]
    rng = np.random.default_rng(0)
    for row in df.iter_rows(named=True):
        q = np.array([row[f"q{i + 1}"] for i in range(robot.n)])
        model = robot.model
        data = model.createData()
        J = pin.computeFrameJacobian(model, data, q, robot.frame_id, pin.LOCAL_WORLD_ALIGNED)
        Jv = J[[robot.task_rows[i] for i in lin]]
        g = GinvT @ pin.computeGeneralizedGravity(model, data, q)

        def lp(d, Jv=Jv, g=g):
            b = GinvT @ Jv.T @ d
            res = linprog([-1.0], A_ub=np.r_[b, -b][:, None], b_ub=np.r_[peak - g, peak + g], bounds=[(0, None)])
            return float(res.x[0]) if res.status == 0 else 0.0

        d = np.array([row[f"worst_force_{ax}"] for ax in "xyz"])[[robot.task_rows[i] for i in lin]]
        if row["force_max"] > 0:
            assert lp(d) == pytest.approx(row["force_max"], rel=1e-9), (case.name, row["config_id"])
        for u in rng.normal(size=(8, len(lin))):
            assert lp(u / np.linalg.norm(u)) >= row["force_max"] * (1 - 1e-9)
        m = row["payload_max_hold"]
        if m is not None and m < 2.0:
            for mass, ok in ((m - 0.02, True), (m + 0.02, False)):
                mod = model.copy()
                f = mod.frames[robot.frame_id]
                mod.inertias[f.parentJoint] = mod.inertias[f.parentJoint] + f.placement.act(
                    pin.Inertia(mass, np.zeros(3), np.zeros((3, 3)))
                )
                gm = GinvT @ pin.computeGeneralizedGravity(mod, mod.createData(), q)
                assert bool(np.all(np.abs(gm) <= peak)) is ok, (case.name, row["config_id"], mass)


def test_stats(case):
    if check(case, "map", case.map_result):
        check(case, "stats", cli("stats", case.name, "--out", case.out, "--scheduler", "sync", "-q"))
        verified(case)


@pytest.mark.slow
def test_record(case):
    if check(case, "map", case.map_result):
        rrd = case.out / "rec.rrd"
        if check(case, "record", cli("record", case.name, "--out", case.out, "--output", rrd, "-q")):
            assert rrd.stat().st_size > 0


def test_plot_and_config_id(case):
    if not check(case, "map", case.map_result):
        return
    check(case, "stats", cli("stats", case.name, "--out", case.out, "--scheduler", "sync", "-q"))
    if check(case, "plot", cli("plot", case.name, "--out", case.out, "-q")):
        assert list((case.out / "figures").glob("*.png"))
    if check(case, "plot --config-id", cli("plot", case.name, "--out", case.out, "--config-id", 1, "-q")):
        assert list((case.out / "figures").glob("arm_1.png"))


def test_show_config_id_without_display(case, monkeypatch):
    if not check(case, "map", case.map_result):
        return
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = cli("show", case.name, "--out", case.out, "--config-id", 2)
    if check(case, "show --config-id", res):
        assert "configuration 2" in res[1] and "alpha = " in res[1]


def _q_text(case: Case) -> str:
    df = capability(case)
    robot = _robot(case)
    return ",".join(repr(float(df[f"q{i + 1}"][0])) for i in range(robot.n))


def test_inspect_point_with_and_without_payload(case):
    if not check(case, "map", case.map_result):
        return
    q = _q_text(case)
    for feature, point in (("inspect --point", "0.5,0,0,0,0,0"), ("inspect --point payload", "0.5,0,0,0,0,0,0.3")):
        res = cli("inspect", case.config, "--q", q, "--point", point, "--json")
        if check(case, feature, res):
            doc = json.loads(res[1])
            assert doc["point"]["scale"] >= 0 and "payload_capacity" in doc
    # the payload-free point agrees with the map's point p1 (same q, same point)
    res = cli("inspect", case.config, "--q", q, "--point", "0.5,0,0,0,0,0", "--json")
    if res[0] == 0:
        p1 = capability(case)["point_p1_scale"][0]
        assert json.loads(res[1])["point"]["scale"] == pytest.approx(p1, rel=1e-9)


def _select(case: Case, *extra) -> tuple[int, str, str]:
    return cli(
        "select", case.config, "--config", case.config, "--catalog", CATALOG, "--out", case.out / "sel", "-q", *extra
    )


def test_select_heuristic(case):
    if check(case, "map", case.map_result):
        check(case, "select", _select(case, "--q", _q_text(case)))


@pytest.mark.slow
def test_select_optimize(case):
    if check(case, "map", case.map_result):
        check(case, "select-optimize", _select(case, "--q", _q_text(case), "--method", "optimize"))


@pytest.mark.slow
def test_select_workspace(case):
    if check(case, "map", case.map_result):
        check(case, "select-workspace", _select(case, "--workspace", "--scheduler", "sync"))


def test_query(case):
    if check(case, "map", case.map_result):
        res = cli("query", case.out, "SELECT COUNT(*) AS n, MIN(force_max) AS f FROM capability", "--format", "json")
        if check(case, "query", res):
            assert json.loads(res[1])[0]["n"] == 4


def test_python_api(case):
    """evaluate, evaluate_sets, hypersurface and select of the Python API on the class's config."""
    import pipeline as dc

    if not check(case, "map", case.map_result):
        return
    cfg = dc.load_config(case.name, case.config)
    df = capability(case)
    q = df.select([f"q{i + 1}" for i in range(cfg.robot.n)]).to_numpy()
    cap = dc.evaluate(cfg.robot, q, cfg.actuator_set("original"), levels=cfg.levels, points=cfg.points)
    np.testing.assert_allclose(cap.force_curve.x_intercept, df["force_max"].to_numpy(), rtol=1e-9)
    (both,) = dc.evaluate_sets(cfg.robot, q, [cfg.actuator_set("original")], levels=cfg.levels, points=cfg.points)
    np.testing.assert_allclose(both.acc.x_intercept, cap.acc.x_intercept, rtol=1e-12)
    stats = dc.hypersurface(dc.open_run(case.out))
    assert stats.height >= 500
    try:
        dc.select(cfg, method="heuristic", catalog=str(CATALOG), q=q[:1])
    except Exception as exc:  # refused up front: an InputError naming the reason
        from pipeline.errors import InputError

        why = REFUSED.get((case.name, "select"))
        assert isinstance(exc, InputError) and why is not None and why in str(exc), (case.name, exc)

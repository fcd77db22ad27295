"""Bad input, fuzzed (hypothesis), and numerically hostile configurations.

Every malformed input ends in one line on stderr and exit code 2: no traceback, nothing
written, existing outputs untouched. Hostile physics (singularities, gravity beyond the
actuators, tiny or huge torques) gives flagged rows, never an unflagged NaN.
The CLI runs in-process (``pipeline.cli.main``) for speed.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pipeline.cli import main
from tests.helpers import run_cli as cli

ROOT = Path(__file__).resolve().parents[2]
URDF3 = str(ROOT / "configs" / "urdf" / "planar3.urdf")
SETTINGS = settings(
    max_examples=25,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

# --- a small TOML writer (tomllib reads only) -------------------------------------------------


def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f'"{k}" = {_val(x)}' for k, x in v.items()) + "}"
    raise TypeError(v)


def dumps(doc: dict) -> str:
    lines = []
    for k, v in doc.items():
        if (
            not isinstance(v, (dict, list))
            or (isinstance(v, list) and not all(isinstance(x, dict) for x in v))
            or (isinstance(v, list) and not v)
        ):
            lines.append(f'"{k}" = {_val(v)}')
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f'["{k}"]')
            lines += [f'"{kk}" = {_val(vv)}' for kk, vv in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for t in v:
                lines.append(f'[["{k}"]]')
                lines += [f'"{kk}" = {_val(vv)}' for kk, vv in t.items()]
    return "\n".join(lines) + "\n"


def base_config() -> dict:
    return {
        "robot": {
            "name": "planar3",
            "urdf": URDF3,
            "frame": "tip",
            "task": ["x", "z", "wy"],
            "gear_ratios": [50.0, 50.0, 50.0],
            "actuators": [
                {"name": "m1", "peak_torque": 1.2, "max_speed": 300.0, "rotor_inertia": 2.0e-5},
                {"name": "m2", "peak_torque": 0.6, "max_speed": 300.0, "rotor_inertia": 1.0e-5},
                {"name": "m3", "peak_torque": 0.16, "max_speed": 400.0, "rotor_inertia": 2.0e-6},
            ],
        },
        "grid": {"kind": "random", "count": 3, "seed": 1},
        "actuator_sets": [{"name": "original"}, {"name": "half", "scale_peak_torque": [0.5, 0.5, 0.5]}],
        "levels": [{"vel_lin": 0.2}],
        "points": [{"name": "p1", "acc_lin": 2.0}],
        "run": {"chunk": 2},
    }


HOSTILE = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            -1.0,
            0.0,
            -0.0,
            1e308,
            -1e308,
            5e-324,
            0,
            -1,
            2**63 - 1,
            -(2**63),
            "",
            " ",
            "x",
            "../../etc/passwd",
            "tip",
            "nan",
            True,
            False,
            [],
            [1],
            [1.0, 2.0],
            [[1, 2], [3, 4]],
            {},
            {"a": 1},
            ["x", "y"],
            [math.nan, 1.0, 2.0],
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 1.0, 1.0],
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-10, max_value=10),
    st.text(max_size=8),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
)

PATHS = [
    ("robot", "name"),
    ("robot", "urdf"),
    ("robot", "frame"),
    ("robot", "task"),
    ("robot", "gear_ratios"),
    ("robot", "gear_ratios", 1),
    ("robot", "actuators"),
    ("robot", "actuators", 0),
    ("robot", "actuators", 1, "peak_torque"),
    ("robot", "actuators", 2, "max_speed"),
    ("robot", "actuators", 0, "rotor_inertia"),
    ("robot", "transmission"),
    ("robot", "payload"),
    ("robot", "catalog"),
    ("robot", "bogus"),
    ("grid",),
    ("grid", "kind"),
    ("grid", "count"),
    ("grid", "seed"),
    ("grid", "bogus"),
    ("actuator_sets",),
    ("actuator_sets", 0, "name"),
    ("actuator_sets", 1, "scale_peak_torque"),
    ("actuator_sets", 1, "scale_peak_torque", 2),
    ("actuator_sets", 1, "actuators"),
    ("levels",),
    ("levels", 0, "vel_lin"),
    ("levels", 0, "bogus"),
    ("points",),
    ("points", 0, "acc_lin"),
    ("points", 0, "name"),
    ("points", 0, "vel_ang"),
    ("run", "chunk"),
    ("run", "bogus"),
    ("bogus",),
]


def mutate(doc: dict, path: tuple, value) -> dict:
    doc = copy.deepcopy(doc)
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        if isinstance(node, dict):
            node.pop(path[-1], None)
        else:
            del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


DELETE = object()


def snapshot(d: Path) -> dict[str, str]:
    if not d.exists():
        return {}
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(d.rglob("*"))
    }


def assert_clean_refusal(code: int, e: str) -> None:
    assert code == 2, f"exit {code}: {e}"
    lines = e.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), e
    assert "Traceback" not in e


def assert_ok_or_refused(code: int, e: str) -> None:
    if code != 0:
        assert_clean_refusal(code, e)


@pytest.fixture(scope="module")
def existing(tmp_path_factory) -> Path:
    """A finished small output directory that bad commands must leave untouched."""
    d = tmp_path_factory.mktemp("existing")
    cfg = d / "cfg.toml"
    cfg.write_text(dumps(base_config()))
    out = d / "out"
    with pytest.MonkeyPatch.context():
        try:
            main(["map", "planar3", "--config", str(cfg), "--out", str(out), "--scheduler", "sync", "--quiet"])
        except SystemExit as exc:
            assert exc.code in (0, None)
    return out


# --- fuzzed configs, robot specs, grids, catalogues -------------------------------------------


@SETTINGS
@given(path=st.sampled_from(PATHS), value=st.one_of(HOSTILE, st.just(DELETE)))
def test_fuzzed_config_refused_cleanly(path, value, capsys, existing):
    before = snapshot(existing)
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        cfg = td / "cfg.toml"
        cfg.write_text(dumps(mutate(base_config(), path, value)))
        out = td / "out"
        code, o, e = cli(["map", "planar3", "--config", cfg, "--out", out, "--scheduler", "sync", "--quiet"], capsys)
        assert_ok_or_refused(code, e)
        if code == 2:
            assert not out.exists(), "a refused run wrote something"
        else:
            assert cli(["verify", "planar3", "--out", out], capsys)[0] == 0
    assert snapshot(existing) == before


@SETTINGS
@given(
    path=st.sampled_from([p for p in PATHS if p[0] == "robot"]),
    value=st.one_of(HOSTILE, st.just(DELETE)),
    q=st.sampled_from(["0.1,0.2,0.3", "0,0,0"]),
)
def test_fuzzed_robot_spec_inspect(path, value, q, capsys):
    with tempfile.TemporaryDirectory() as td:
        spec = Path(td) / "robot.toml"
        spec.write_text(dumps({"robot": mutate(base_config(), path, value)["robot"]}))
        code, o, e = cli(["inspect", spec, "--q", q], capsys)
        assert_ok_or_refused(code, e)
        assert sorted(p.name for p in Path(td).iterdir()) == ["robot.toml"]


@SETTINGS
@given(
    kind=st.sampled_from(["sets", "ranges", "random", "file"]),
    value=HOSTILE,
    where=st.integers(0, 5),
    unit=st.sampled_from(["deg", "rad", "grad", 3]),
    csv=st.sampled_from(
        [
            "q1,q2,q3\n0,0,0\n",
            "q1,q2\n0,0\n",
            "q1,q2,q3\nnan,0,0\n",
            "q1,q2,q3\ninf,1,2\n",
            "q1,q2,q3\na,b,c\n",
            "",
            "\x00\x01garbage",
            "q1,q2,q3\n",
            "q1,q2,q3\n1,2\n",
            "q3,q2,q1\n1e308,-1e308,0\n",
        ]
    ),
)
def test_fuzzed_grid(kind, value, where, unit, csv, capsys):
    grid: dict = {"kind": kind}
    if kind == "sets":
        vals = [[0.0, 10.0], [5.0], [1.0, 2.0]]
        vals[where % 3] = value
        grid.update(unit=unit, values=vals)
    elif kind == "ranges":
        rs = [[0.0, 1.0, 2], [0.0, 1.0, 1], [-1.0, 1.0, 2]]
        if where < 3:
            rs[where] = value
        else:
            rs[where % 3][where % 3] = value
        grid.update(unit=unit, ranges=rs)
    elif kind == "random":
        grid.update(count=value if where % 2 else 2, seed=value if not where % 2 else 0)
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        if kind == "file":
            (td / "q.csv").write_text(csv)
            grid["path"] = str(td / "q.csv") if where else value
        doc = base_config()
        doc["grid"] = grid
        (td / "cfg.toml").write_text(dumps(doc))
        out = td / "out"
        code, o, e = cli(
            ["map", "planar3", "--config", td / "cfg.toml", "--out", out, "--scheduler", "sync", "--quiet"], capsys
        )
        assert_ok_or_refused(code, e)
        if code == 2:
            assert not out.exists()


CAT_HEADER = "name,peak_torque[N*m],max_speed[rad/s],rotor_inertia[kg*m^2]"


@SETTINGS
@given(
    field=st.integers(0, 3),
    row=st.integers(0, 2),
    value=st.one_of(
        st.sampled_from(["", "nan", "inf", "-inf", "-1", "0", "1e400", "abc", "a,b", '"', "m1", "1e-300"]),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.text(max_size=6),
    ),
    header=st.sampled_from(
        [
            CAT_HEADER,
            CAT_HEADER + ",mass[kg]",
            "name,peak_torque,max_speed,rotor_inertia",
            "name,peak_torque[N*m],max_speed[rad/s]",
            CAT_HEADER + ",name",
            "",
        ]
    ),
)
def test_fuzzed_catalogue(field, row, value, header, capsys):
    rows = [["m1", "1.2", "300", "2e-5"], ["m2", "0.6", "300", "1e-5"], ["m3", "0.16", "400", "2e-6"]]
    rows[row][field] = value
    ncol = len(header.split(",")) if header else 0
    text = header + "\n" + "\n".join(",".join((r + ["1.0"] * 2)[: max(ncol, 1)]) for r in rows) + "\n"
    with tempfile.TemporaryDirectory() as td:
        td = Path(td)
        (td / "cat.csv").write_text(text)
        rob = base_config()["robot"]
        rob["catalog"] = str(td / "cat.csv")
        rob["actuators"] = ["m1", "m2", "m3"]
        (td / "robot.toml").write_text(dumps({"robot": rob}))
        code, o, e = cli(["inspect", td / "robot.toml", "--q", "0.1,0.2,0.3"], capsys)
        assert_ok_or_refused(code, e)


NUM = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "-0", "", "x", "1,,2", "0x10", "1_0", " ", "--1"]),
)


@SETTINGS
@given(
    q=st.one_of(st.lists(NUM, min_size=0, max_size=5).map(",".join), st.text(max_size=12)),
    point=st.one_of(st.none(), st.lists(NUM, min_size=0, max_size=7).map(",".join), st.text(max_size=12)),
)
def test_fuzzed_inspect_q_and_point(q, point, capsys):
    argv = ["inspect", "planar3", f"--q={q}"] + ([f"--point={point}"] if point is not None else [])
    code, o, e = cli(argv, capsys)
    assert_ok_or_refused(code, e)


SQL_BAD = [
    "",
    " ",
    ";",
    "SELECT",
    "SELECT * FROM",
    "SELECT * FROM nope",
    "SELECT nope FROM capability",
    "SELECT * FROM capability WHERE",
    "DROP TABLE capability",
    "DELETE FROM capability",
    "INSERT INTO capability VALUES (1)",
    "SELECT 1/0",
    "SELECT * FROM capability JOIN dcc",
    "SELECT config_id FROM capability GROUP BY nope",
    "SELECT * FROM read_parquet('/etc/passwd')",
    "COPY capability TO '/tmp/x.parquet'",
    "CREATE TABLE t AS SELECT 1",
    "SELECT count(*) FROM capability; SELECT 1",
    "SELECT '\x00'",
    "SELECT * FROM capability LIMIT -1",
    "SELECT CAST(actuator_set AS INT) FROM capability",
    "SELECT * FROM capability ORDER BY 99",
]


@SETTINGS
@given(
    sql=st.one_of(
        st.sampled_from(SQL_BAD),
        st.text(max_size=30),
        st.tuples(
            st.sampled_from(["SELECT ", "SELECT * FROM capability WHERE ", "SELECT count(*) FROM dcc "]),
            st.text(max_size=15),
        ).map("".join),
    ),
    fmt=st.sampled_from(["table", "csv", "json", "xml"]),
)
def test_fuzzed_sql(sql, fmt, existing, capsys):
    before = snapshot(existing)
    code, o, e = cli(["query", "--out", existing, "--format", fmt, "--", sql], capsys)
    assert_ok_or_refused(code, e)
    assert snapshot(existing) == before


def test_query_missing_output(tmp_path, capsys):
    code, o, e = cli(["query", "SELECT 1", "--out", tmp_path / "none"], capsys)
    assert_clean_refusal(code, e)
    assert not (tmp_path / "none").exists()


# --- numerically hostile configurations --------------------------------------------------------

PUMA = ROOT / "configs" / "puma560.toml"


def _float_cols_nan_free(out: Path) -> pl.DataFrame:
    cap = pl.read_parquet(sorted((out / "capability").glob("part-*.parquet")))
    floats = [c for c, t in cap.schema.items() if t == pl.Float64]
    nan = {c: int(cap[c].is_nan().sum()) for c in floats}
    assert not any(nan.values()), {c: n for c, n in nan.items() if n}
    dcc = pl.read_parquet(sorted((out / "dcc").glob("part-*.parquet")))
    nan = {c: int(dcc[c].is_nan().sum()) for c, t in dcc.schema.items() if t == pl.Float64}
    assert not any(nan.values()), {c: n for c, n in nan.items() if n}
    return cap


def _run(tmp_path, doc: dict, capsys) -> pl.DataFrame:
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(dumps(doc))
    out = tmp_path / "out"
    code, o, e = cli(["map", "x", "--config", cfg, "--out", out, "--scheduler", "sync", "--quiet"], capsys)
    assert code == 0, e
    code, o, e = cli(["verify", "x", "--out", out], capsys)  # includes the NaN check of float columns
    assert code == 0, e
    return _float_cols_nan_free(out)


def _puma_doc() -> dict:
    import tomllib

    doc = tomllib.loads(PUMA.read_text())
    doc["robot"]["urdf"] = str((PUMA.parent / doc["robot"]["urdf"]).resolve())
    doc["robot"]["catalog"] = str((PUMA.parent / doc["robot"]["catalog"]).resolve())
    doc["run"] = {"chunk": 7}
    return doc


def test_puma_wrist_singularity_flagged_not_nan(tmp_path, capsys):
    doc = _puma_doc()
    doc["grid"] = {
        "kind": "sets",
        "unit": "deg",
        "values": [[0], [0, -90], [0, 90], [0, 90], [0.0, 1e-9, -1e-7, 1e-3, 45], [0]],
    }
    cap = _run(tmp_path, doc, capsys)
    q5 = cap["q5"].to_numpy()
    assert cap.filter(pl.col("q5") == 0)["singular"].all()
    assert cap.height == 2 * 2 * 2 * 2 * 5
    sing = cap.filter(pl.col("singular"))
    assert (sing["acc_lin_max"].fill_null(0) == 0).all()  # documented: acceleration quantities are 0
    assert np.isfinite(cap["cond_j"].to_numpy()).all() and q5.size


def test_planar_stretched_singularity_and_gravity_beyond_actuators(tmp_path, capsys):
    doc = base_config()
    doc["grid"] = {"kind": "sets", "unit": "rad", "values": [[0.0, 1e-12, 0.5], [0.0, -1e-9], [0.0, 1e-6]]}
    doc["actuator_sets"] = [
        {"name": "original"},
        {
            "name": "tiny",
            "actuators": [
                {"name": f"t{i}", "peak_torque": 1e-9, "max_speed": 300.0, "rotor_inertia": 1e-9} for i in range(3)
            ],
        },
        {
            "name": "huge",
            "actuators": [
                # the top of the physical range (pipeline.model.actuators.RANGES); beyond is refused
                {"name": f"h{i}", "peak_torque": 1e6, "max_speed": 1e5, "rotor_inertia": 0.0}
                for i in range(3)
            ],
        },
        {"name": "scaled", "scale_peak_torque": [1e-12, 1e5, 1.0]},
    ]
    cap = _run(tmp_path, doc, capsys)
    zeros = cap.filter((pl.col("q1") == 0) & (pl.col("q2") == 0) & (pl.col("q3") == 0))
    assert zeros.height == 4 and zeros["singular"].all()
    tiny = cap.filter(pl.col("actuator_set") == "tiny")
    assert (~tiny["gravity_feasible"]).all()
    assert (tiny.filter(~pl.col("singular"))["acc_lin_max"] == 0).all()


@pytest.mark.parametrize(
    "bad",
    [
        ("grid", {"kind": "sets", "unit": "rad", "values": [[math.nan], [0.0], [0.0]]}),
        ("grid", {"kind": "sets", "unit": "rad", "values": [[math.inf], [0.0], [0.0]]}),
        ("grid", {"kind": "ranges", "unit": "rad", "ranges": [[0, math.inf, 2], [0, 1, 1], [0, 1, 1]]}),
        (
            "actuator_sets",
            [
                {
                    "name": "z",
                    "actuators": [{"name": "z", "peak_torque": 0.0, "max_speed": 1.0, "rotor_inertia": 0.0}] * 3,
                }
            ],
        ),
        (
            "actuator_sets",
            [
                {
                    "name": "n",
                    "actuators": [{"name": "n", "peak_torque": math.nan, "max_speed": 1.0, "rotor_inertia": 0.0}] * 3,
                }
            ],
        ),
        (
            "actuator_sets",
            [
                {
                    "name": "i",
                    "actuators": [{"name": "i", "peak_torque": math.inf, "max_speed": 1.0, "rotor_inertia": 0.0}] * 3,
                }
            ],
        ),
        ("actuator_sets", [{"name": "s", "scale_peak_torque": [0.0, 1.0, 1.0]}]),
        ("actuator_sets", [{"name": "s", "scale_peak_torque": [1.0, 1e12, 1.0]}]),
        (
            "actuator_sets",
            [
                {
                    "name": "h",
                    "actuators": [{"name": "h", "peak_torque": 1e12, "max_speed": 1e6, "rotor_inertia": 0.0}] * 3,
                }
            ],
        ),
        ("actuator_sets", [{"name": "s", "scale_peak_torque": [math.nan, 1.0, 1.0]}]),
        ("levels", [{"vel_lin": math.inf}]),
        ("points", [{"name": "p", "acc_lin": math.nan}]),
        ("points", [{"name": "p", "acc_lin": 0.0}]),
    ],
)
def test_non_finite_or_zero_inputs_refused(tmp_path, capsys, bad):
    doc = base_config()
    doc[bad[0]] = bad[1]
    (tmp_path / "cfg.toml").write_text(dumps(doc))
    out = tmp_path / "out"
    code, o, e = cli(
        ["map", "x", "--config", tmp_path / "cfg.toml", "--out", out, "--scheduler", "sync", "--quiet"], capsys
    )
    assert_clean_refusal(code, e)
    assert not out.exists()


@pytest.mark.parametrize("q", ["nan,0,0", "inf,0,0", "0,0", "0,0,0,0", "a,b,c", ""])
def test_inspect_bad_q_refused(q, capsys):
    assert_clean_refusal(*cli(["inspect", "planar3", "--q", q], capsys)[::2])


def test_inspect_singular_configuration_is_flagged(capsys):
    import json

    for robot, q in (("planar3", "0,0,0"), ("puma560", "0,0.5,0.5,0,0,0")):
        code, o, e = cli(["inspect", robot, "--q", q, "--point", "1,0,0,0,0,0"], capsys)
        assert code == 0, e
        d = json.loads(o)
        assert d["singular"] is True
        assert "NaN" not in o

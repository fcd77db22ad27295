"""The column spec (pipeline.datasets.schema.CAPABILITY, DCC, CHECK, TASKSPACE, VOXELS, PAYLOAD_STATS, RETIME) is the
one place a column is defined: every specified column is built, every builder is specified, and the README's tables
are the spec's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline import api
from pipeline.datasets import schema
from pipeline.datasets.query import schema_markdown
from pipeline.datasets.retime_io import RETIME_BUILDERS
from pipeline.datasets.tables import CAPABILITY_BUILDERS, CHECK_BUILDERS, DCC_BUILDERS, capability_table, dcc_table
from pipeline.datasets.taskspace import TASKSPACE_BUILDERS, VOXEL_BUILDERS

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("spec", "builders"),
    [
        (schema.CAPABILITY, CAPABILITY_BUILDERS),
        (schema.DCC, DCC_BUILDERS),
        (schema.CHECK, CHECK_BUILDERS),
        (schema.TASKSPACE, TASKSPACE_BUILDERS),
        (schema.VOXELS, VOXEL_BUILDERS),
        (schema.RETIME, RETIME_BUILDERS),
    ],
    ids=["capability", "dcc", "check", "taskspace", "voxels", "retime"],
)
def test_every_specified_column_has_a_builder_and_every_builder_a_column(spec, builders):
    sources = [s.source for s in schema.specs(spec)]
    assert len(sources) == len(set(sources)), "two columns read the same source"
    assert set(sources) - set(builders) == set(), "specified but not built"
    assert set(builders) - set(sources) == set(), "built but not specified"


SPECS = (
    schema.CAPABILITY,
    schema.DCC,
    schema.CHECK,
    schema.TASKSPACE,
    schema.VOXELS,
    schema.PAYLOAD_STATS,
    schema.RETIME,
)
SPEC_IDS = ["capability", "dcc", "check", "taskspace", "voxels", "payload_stats", "retime"]


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_spec_fields_are_valid(spec):
    for s in schema.specs(spec):
        assert s.when in schema.WHEN, s.name
        assert s.over == "" or s.over in schema.OVER, s.name
        if s.over:
            assert schema.OVER[s.over] in s.name, f"{s.name}: a column over {s.over} names it"
    names = [s.name for s in schema.specs(spec)]
    assert len(names) == len(set(names)), "a column is specified twice"


ROTARY = ("rad", "N*m")


@pytest.mark.parametrize("spec", SPECS, ids=SPEC_IDS)
def test_every_per_joint_rotary_column_states_its_linear_unit(spec):
    """A column of one joint or motor in a rotary unit (rad, rad/s, N*m, ...) says its unit for a
    prismatic joint or a linear motor (Spec.prismatic_unit), whose own quantity is linear (m, N:
    a denominator may stay rotary, a task-space rad/s)."""
    for s in schema.specs(spec):
        if s.over == "joint" and any(u in s.unit for u in ROTARY):
            assert s.prismatic_unit, f"{s.name} ({s.unit}) has no unit for a prismatic joint or its motor"
        if s.prismatic_unit:
            assert not s.prismatic_unit.startswith(ROTARY), s.name


@pytest.mark.parametrize("robot", ["puma560", "planar2", "panda"])
@pytest.mark.parametrize("summary", [False, True])
def test_built_tables_hold_exactly_the_specified_columns(robot, summary):
    """Every condition the built-in configs reach (levels, points, payload, m < n, summary/full)."""
    cfg = api.load_config(robot)
    rob = cfg.robot
    q = np.random.default_rng(1).uniform(-1.0, 1.0, size=(4, rob.n))
    cap = api.evaluate(
        rob, q, velocity=True, levels=cfg.levels, points=cfg.points, payload_capacity=cfg.payload_capacity
    )
    t = capability_table(cap, np.arange(4), np.ones(4, bool), {}, summary=summary, payload=cap.payload)
    want = schema.capability_columns(
        rob.n, rob.n_linear, cfg.levels, cfg.points, cfg.payload_capacity is not None, m=rob.n_task
    )
    want = [c for c in want if c.summary or not summary]
    assert t.schema.names == [c.name for c in want]
    assert [f.type for f in t.schema] == [c.type for c in want]
    assert dcc_table(cap, np.arange(4), {}).schema.names == [c.name for c in schema.dcc_columns()]


def test_docs_column_tables_are_the_schema_command_output():
    """The dataset reference of the docs site (docs/datasets.md) includes the page the docs build
    generates, and that page holds what `python -m pipeline schema puma560` prints."""
    import importlib.util

    assert "```{include} _generated/schema.md" in (ROOT / "docs" / "datasets.md").read_text()
    spec = importlib.util.spec_from_file_location("dcmap_reference", ROOT / "docs" / "_ext" / "dcmap_reference.py")
    assert spec is not None and spec.loader is not None
    ref = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ref)
    assert schema_markdown("puma560") in ref.schema_markdown()


def test_one_quantity_names_table():
    md = schema.names_markdown()
    assert "| `Capability.acc.x_intercept` | `acc_lin_max` | `acc_lin_b` |" in md


def test_check_table_holds_exactly_the_specified_columns(puma):
    t = np.linspace(0.0, 1.0, 11)
    q = np.outer(t, np.full(puma.n, 0.3))
    res = api.check_trajectory(puma, t, q)
    tab = res.to_arrow()
    assert tab.schema.names == [c.name for c in schema.check_columns(puma.n)]
    assert tab.num_rows == 11 and tab.schema.field("torque1").metadata[b"unit"] == b"N*m"


def test_voxel_columns_aggregate_the_capability_columns():
    """Each voxels/ aggregate (min, mean) is of a capability column with the capability column's unit."""
    cfg = api.load_config("puma560")
    rob = cfg.robot
    payload = cfg.payload_capacity is not None
    cap = {c.name: c for c in schema.capability_columns(rob.n, rob.n_linear, (), cfg.points, payload, m=rob.n_task)}
    agg = [c for c in schema.voxel_columns(rob.n_angular, cfg.points, payload) if c.source == "best branch aggregate"]
    want = ["acc_lin_max", "acc_ang_max", "force_max", "alpha_pct", *(f"point_{p.name}_scale" for p in cfg.points)]
    want += [f"payload_max_{p.name}" for p in cfg.points] if payload else []
    assert [c.name for c in agg] == [f"{a}_{s}" for a in want for s in ("min", "mean")]
    for c in agg:
        name, stat = c.key
        assert c.name == f"{name}_{stat}" and c.unit == cap[name].unit

"""The API takes what the CLI takes (issue 33): every API function that reads a run accepts a
:class:`pipeline.api.Run`, a path and a URL (``file://``), with the same result."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline import api
from tests.helpers import task_config

ROBOT = "planar2"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("api_forms") / "run"
    api.run_map(ROBOT, out, scheduler="sync")
    api.compute_stats(out, scheduler="sync")
    return out


def three(run_dir: Path) -> dict[str, object]:
    """The three forms of one run: its Run object, its directory, its file:// URL."""
    return {"run": api.open_run(run_dir), "path": run_dir, "url": run_dir.as_uri()}


def _frame(df: pl.DataFrame) -> dict:
    return df.sort(df.columns[:2]).to_dict(as_series=False)


#: function -> (call with the run form, comparable result)
CALLS: dict[str, Callable[[object], object]] = {
    "open_run": lambda r: (api.open_run(r).manifest.fingerprint, api.open_run(r).capability.collect().height),
    "hypersurface": lambda r: _frame(api.hypersurface(r, scheduler="sync")),
    "compute_stats": lambda r: api.compute_stats(r, scheduler="sync").rows,
    "compare": lambda r: api.compare(r, r, write=False).summary["quantities"]["alpha_pct"]["ratio"],
    "write_comparison": lambda r: sorted(Path(str(f)).name for f in api.write_comparison(r, r, figures=False)[1]),
    "report": lambda r: Path(str(api.report(r))).name,
    "write_report": lambda r: api.write_report(r)[1],
    "record": lambda r: api.record(r, max_configs=3).configs,
    "plot": lambda r: sorted(Path(str(f)).name for f in api.plot(r)),
    "plot_configuration": lambda r: sorted(Path(str(f)).name for f in api.plot_configuration(r, 4)),
    "describe_configuration": lambda r: api.describe_configuration(r, 4),
    "find_recording": lambda r: Path(str(api.find_recording(r).path)).name,
    "verify": lambda r: (api.verify(r)[0], api.verify(r)[1]["rows"]),
    "query": lambda r: api.query(r, "SELECT COUNT(*) AS n, SUM(alpha_pct) AS s FROM capability", fmt="json"),
    "schema": lambda r: api.schema(r),
    "inspect": lambda r: api.inspect(r, np.array([0.2, -0.3])).doc["alpha_pct"],
    "resolve_target": lambda r: Path(str(api.resolve_target(r).out)).resolve(),
    "where": lambda r: Path(str(api.where(r))).resolve(),
}


@pytest.mark.parametrize("name", sorted(CALLS))
def test_run_path_and_url_give_the_same_result(run_dir, name):
    if name == "find_recording":
        api.record(run_dir, max_configs=3)  # the recording it finds
    results = {form: CALLS[name](r) for form, r in three(run_dir).items()}
    first = results["run"]
    assert first not in (None, "", [], {}), name
    for form, res in results.items():
        assert res == first, (name, form)


def test_check_file_takes_the_three_forms(run_dir, tmp_path):
    traj = tmp_path / "traj.csv"
    traj.write_text("t,q1,q2\n0,0,0\n0.5,0.2,0.1\n1,0.4,0.2\n1.5,0.5,0.3\n2,0.5,0.3\n")
    out = {
        form: api.dumps(api.check_file(r, traj, out=tmp_path / form, figure=False, recording=False).check.summary())
        for form, r in three(run_dir).items()
    }
    assert '"samples": 5' in out["run"] and out["run"] == out["path"] == out["url"]


@pytest.fixture(scope="module")
def task_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small task-space map of the PUMA 560 (8 voxels x 2 orientations) for ``voxel_figures``."""
    tmp = tmp_path_factory.mktemp("api_task")
    grid = (
        '[grid]\nkind = "task"\nbox = { x = [0.3, 0.4], y = [-0.05, 0.05], z = [0.0, 0.1], step = 0.1 }\n'
        'orientations = "any"\norientation_count = 2\nseeds = 8\n'
    )
    cfg = task_config(tmp, grid, name="task")
    out = tmp / "run"
    api.run_map(cfg, out, scheduler="sync")
    return out


def test_voxel_figures_take_the_three_forms(task_dir):
    names = {
        form: sorted(Path(str(f)).name for f in api.voxel_figures(r, aggregate="reachable_fraction"))
        for form, r in three(task_dir).items()
    }
    assert names["run"] and any(n.endswith(".rrd") for n in names["run"])
    assert names["run"] == names["path"] == names["url"]

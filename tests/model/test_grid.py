"""Configuration grids against itertools / numpy built independently, streamed in chunks."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import polars as pl
import pytest

from pipeline.errors import ConfigError
from pipeline.model.config import load_config
from pipeline.model.grid import grid_from_table

REPO = Path(__file__).resolve().parents[2]
LO, HI = -np.ones(3), np.ones(3)


def _all(grid, chunk):
    return np.concatenate([grid.chunk(s, e, k) for k, s, e in grid.chunks(chunk)])


def test_puma_table_1_grid_is_the_480_permutations():
    cfg = load_config("puma560")
    table1 = [[0], [45, 0, -45, -90, -135, -180], [-45, 0, 45, 90, 135], [0, 90, 180, 270], [90, 45, -45, -90], [0]]
    expected = np.deg2rad(np.array(list(itertools.product(*table1)), dtype=float))
    assert cfg.grid.size == 480
    assert np.allclose(_all(cfg.grid, 37), expected, atol=1e-15)  # joint 1 slowest, any chunking


def test_ranges_inclusive_in_degrees():
    g = grid_from_table(
        {"kind": "ranges", "unit": "deg", "ranges": [[0, 90, 3], [-10, 10, 2], [5, 5, 1]]}, 3, LO, HI, "t.toml", REPO
    )
    expected = np.deg2rad(np.array(list(itertools.product([0, 45, 90], [-10, 10], [5])), dtype=float))
    assert g.size == 6 and np.allclose(_all(g, 4), expected)


def test_random_within_limits_reproducible_per_chunk():
    t = {"kind": "random", "count": 1000, "seed": 7}
    g = grid_from_table(t, 3, np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 3.0]), "t.toml", REPO)
    q = _all(g, 250)
    assert q.shape == (1000, 3)
    assert np.all(q >= [-1, 0, 2]) and np.all(q <= [1, 0.5, 3])
    assert np.array_equal(q[250:500], g.chunk(250, 500, 1))  # a chunk regenerates on its own
    assert np.array_equal(
        q, _all(grid_from_table(t, 3, np.array([-1.0, 0.0, 2.0]), np.array([1.0, 0.5, 3.0]), "t.toml", REPO), 250)
    )


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_file_grid(tmp_path, suffix):
    q = np.random.default_rng(0).uniform(-1, 1, (17, 3))
    df = pl.DataFrame({f"q{i + 1}": q[:, i] for i in range(3)})
    path = tmp_path / f"grid{suffix}"
    df.write_csv(path) if suffix == ".csv" else df.write_parquet(path)
    g = grid_from_table({"kind": "file", "path": path.name}, 3, LO, HI, str(tmp_path / "c.toml"), tmp_path)
    assert g.size == 17 and np.allclose(_all(g, 5), q)


@pytest.mark.parametrize(
    "table,key",
    [
        ({"kind": "cubes"}, "grid.kind"),
        ({"kind": []}, "grid.kind"),  # unhashable: found by fuzzing
        ({"kind": "sets", "values": [[0], [0]]}, "grid.values"),
        ({"kind": "sets", "values": [[0], [], [1]]}, "grid.values[1]"),
        ({"kind": "ranges", "ranges": [[0, 1, 0], [0, 1, 2], [0, 1, 2]]}, "grid.ranges[0]"),
        ({"kind": "random", "count": 0}, "grid.count"),
        ({"kind": "random", "count": 5, "seed": -1}, "grid.seed"),
        ({"kind": "file", "path": "missing.csv"}, "grid.path"),
        ({"kind": "sets", "values": [[0], [0], [0]], "colour": 1}, "grid.colour"),
    ],
)
def test_bad_grids(tmp_path, table, key):
    with pytest.raises(ConfigError) as err:
        grid_from_table(table, 3, LO, HI, "t.toml", tmp_path)
    assert key in str(err.value) and "\n" not in str(err.value)

"""The ``[place]`` table as a typed record: axis values, degrees, candidate order, limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import ConfigError
from pipeline.model.place import MAX_CANDIDATES, place_from_table


def test_axes_degrees_and_candidate_order():
    s = place_from_table({"x": [-0.5, 0.5], "y": [0, 0.1], "step": 0.05, "z": [0.0, 0.2], "z_step": 0.1,
                          "yaw": [0, 345], "yaw_step": 15, "unit": "deg"}, "t.toml")  # fmt: skip
    x, y, z, yaw = s.axes()
    assert len(x) == 21 and x[0] == -0.5 and x[-1] == 0.5 and x[10] == 0.0
    assert len(y) == 3 and len(z) == 3 and len(yaw) == 24
    np.testing.assert_allclose(yaw, np.radians(np.arange(0, 360, 15)), rtol=0, atol=1e-12)
    c = s.candidates()
    assert c.shape == (21 * 3 * 3 * 24, 4) and s.size == len(c)
    # x slowest, yaw fastest
    assert np.all(c[:24, 0] == -0.5) and np.all(np.diff(c[:24, 3]) > 0)
    assert c[24, 2] == pytest.approx(0.1) and c[3 * 24, 1] == pytest.approx(0.05)
    assert s.yaw_step == pytest.approx(math.radians(15))


def test_fixed_values_need_no_step():
    s = place_from_table({"x": [0.2, 0.2], "y": [0, 0]}, "t.toml")
    assert s.size == 1 and s.candidates().tolist() == [[0.2, 0.0, 0.0, 0.0]]
    assert (s.seeds, s.seed) == (16, 0)


@pytest.mark.parametrize(
    ("table", "key"),
    [
        ({"y": [0, 0]}, "place.x"),
        ({"x": [0, "a"], "y": [0, 0]}, "place.x"),
        ({"x": [0, 1], "y": [0, 0], "step": -1}, "place.step"),
        ({"x": [0, 0], "y": [0, 0], "z": [0, 1]}, "place.z_step"),
        ({"x": [0, 0], "y": [0, 0], "seeds": 0}, "place.seeds"),
        ({"x": [0, 0], "y": [0, 0], "yaw": True}, "place.yaw"),
        ({"x": [0, 1000], "y": [0, 1000], "step": 0.5}, "place"),
    ],
)
def test_bad_values_name_the_key(table, key):
    with pytest.raises(ConfigError) as e:
        place_from_table(table, "t.toml")
    assert e.value.key == key, str(e.value)
    assert MAX_CANDIDATES == 10**6

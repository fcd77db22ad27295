"""The notebooks of the docs run from top to bottom (nbclient, the slow tier), and show what
they promise: the seed 000 redesign's 39.1 → 78.5 % configuration, the Panda payload map, an arm
from a URDF (UR3: init --urdf, map, stats, query)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOKS = ROOT / "docs" / "notebooks"


def execute(name: str):
    nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
    env_path = os.environ.get("PYTHONPATH", "")
    os.environ["PYTHONPATH"] = str(ROOT) + (os.pathsep + env_path if env_path else "")
    try:
        nbclient.NotebookClient(
            nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(NOTEBOOKS)}}
        ).execute()
    finally:
        os.environ["PYTHONPATH"] = env_path
    return nb


def outputs(nb) -> tuple[str, int]:
    """All text outputs joined, and the number of images."""
    text, images = [], 0
    for c in nb.cells:
        for o in c.get("outputs", []):
            if o.output_type == "stream":
                text.append(o.text)
            data = o.get("data", {})
            text.append(data.get("text/plain", ""))
            images += "image/png" in data
            assert o.output_type != "error", o
    return "\n".join(text), images


def test_the_committed_notebooks_are_the_generated_ones():
    """docs/notebooks/make_notebooks.py is the source; the .ipynb files are its output, unexecuted."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_notebooks", NOTEBOOKS / "make_notebooks.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    for name, cells in (("seed000_redesign", mod.SEED000), ("panda_payload", mod.PANDA), ("own_arm_urdf", mod.OWN_ARM)):
        nb = nbformat.read(NOTEBOOKS / f"{name}.ipynb", as_version=4)
        assert [c.source for c in nb.cells] == [c.source for c in cells], name
        assert not any(c.get("outputs") for c in nb.cells), f"{name}: commit it without outputs"


def test_seed000_redesign_notebook():
    text, images = outputs(execute("seed000_redesign"))
    assert "config 67: alpha 39.1 % -> 78.5 %" in text
    assert "median alpha ratio over 480 configurations: 2.006" in text
    assert images == 2  # the DCC and the hypersurface overlay


def test_panda_payload_notebook():
    text, images = outputs(execute("panda_payload"))
    assert "payload_max_lift" in text and "payload_limiting_lift" in text
    assert images == 1


def test_own_arm_urdf_notebook():
    text, images = outputs(execute("own_arm_urdf"))
    assert "wrote ur3.toml: 6 joints" in text and "500 configurations" in text
    assert "mapped 500 configurations" in text and "stats: " in text
    assert "acc_lin_median_m_s2" in text and "force_median_N" in text
    assert "shoulder_pan_joint" in text and "330.0" in text and "flat" in text  # the URDF's effort
    assert images == 0

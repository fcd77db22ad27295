"""The folders are layers: each imports only what its layer may (checked in a fresh interpreter)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

IO = ("pyarrow", "polars")
SCHED = ("dask", "distributed")
UI = ("rerun", "typer", "click", "matplotlib")

#: layer -> third-party top-level modules it must not load (directly or through the layers below).
FORBIDDEN = {
    "pipeline": IO + SCHED + UI + ("pinocchio", "scipy"),
    "pipeline.errors": IO + SCHED + UI + ("pinocchio", "numpy"),
    "pipeline.faults": IO + SCHED + UI + ("pinocchio", "numpy"),
    "pipeline.jsonio": IO + SCHED + UI + ("pinocchio",),
    "pipeline.api": IO + SCHED + UI,
    "pipeline.model": IO + SCHED + UI,
    "pipeline.dce": IO + SCHED + UI,
    "pipeline.surfaces": IO + SCHED + UI,
    "pipeline.selection": IO + SCHED + UI,
    "pipeline.datasets": SCHED + UI,
    "pipeline.jobs": UI,
    "pipeline.viz": SCHED + ("typer", "click"),
}
MODULES = {
    "pipeline.model": ["robot", "urdf", "puma560", "planar", "actuators", "grid", "levels", "config"],
    "pipeline.dce": [
        "linalg",
        "rigid",
        "dynamics",
        "matrices",
        "facets",
        "velocity",
        "curve",
        "efficiency",
        "points",
        "payload",
        "capability",
        "trajectory",
    ],
    "pipeline.surfaces": ["settings", "rays", "moments"],
    "pipeline.selection": ["problem", "gradients", "heuristic", "optimize", "result"],
    "pipeline.datasets": [
        "schema",
        "tables",
        "plan",
        "storage",
        "runs",
        "verify",
        "query",
        "inspect_json",
        "derived",
        "trajectory_io",
        "compare",
    ],
    "pipeline.jobs": ["mapping", "stats", "selection", "progress", "interrupt", "resume"],
    "pipeline.viz": ["arm", "sampling", "recording", "pose", "figures", "payload_map", "check", "compare", "report"],
}


def loaded_after_import(modules: list[str]) -> set[str]:
    code = (
        "import json, sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + "print(json.dumps(sorted({k.split('.')[0] for k in sys.modules})))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return set(json.loads(res.stdout))


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_layer_imports_nothing_above_it(layer):
    mods = [layer] + [f"{layer}.{m}" for m in MODULES.get(layer, [])]
    loaded = loaded_after_import(mods)
    bad = sorted(set(FORBIDDEN[layer]) & loaded)
    assert not bad, f"{layer} loads {bad}"


def test_every_module_is_assigned_to_a_layer():
    """A new module must be added to MODULES, so that the layering rule covers it."""
    from pathlib import Path

    import pipeline

    root = Path(pipeline.__file__).parent
    listed = {f"{layer}.{m}" for layer, ms in MODULES.items() for m in ms}
    found = {
        "pipeline." + p.relative_to(root).with_suffix("").as_posix().replace("/", ".")
        for p in root.rglob("*.py")
        if p.name != "__init__.py"
    }
    top = {
        "pipeline.errors",
        "pipeline.faults",
        "pipeline.jsonio",
        "pipeline.__main__",
        "pipeline.bench",
        "pipeline.api",
    }
    found = {m for m in found if m not in top and not m.startswith("pipeline.cli.")}
    assert found <= listed, sorted(found - listed)

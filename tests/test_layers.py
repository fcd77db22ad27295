"""The folders are layers: each imports only what its layer may (checked in a fresh interpreter)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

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
    "pipeline.model": [
        "robot",
        "mimic",
        "urdf",
        "urdf_load",
        "urdf_tree",
        "urdf_inertia",
        "mjcf",
        "mjcf_geoms",
        "description",
        "puma560",
        "planar",
        "actuators",
        "grid",
        "taskgrid",
        "levels",
        "config",
        "code",
        "scene",
        "collision_geometry",
        "fields",
        "stats_config",
        "selection_config",
        "place",
    ],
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
        "retime",
        "binding",
        "ik",
        "ik_continuum",
        "ik_pieper",
        "ik_ur",
        "ik_pose",
        "collision",
        "place",
    ],
    "pipeline.surfaces": ["settings", "rays", "moments"],
    "pipeline.selection": ["problem", "gradients", "heuristic", "optimize", "result"],
    "pipeline.datasets": [
        "schema",
        "tables",
        "plan",
        "storage.location",
        "storage.objects",
        "storage.atomic",
        "storage.lock",
        "storage.reading",
        "storage.errors",
        "manifest",
        "runs",
        "verify",
        "query",
        "inspect_json",
        "derived",
        "trajectory_io",
        "retime_io",
        "taskspace",
        "compare_options",
        "compare",
        "place_io",
        "counts",
        "target",
    ],
    "pipeline.jobs": [
        "mapping",
        "job",
        "runner",
        "protocol",
        "maprun",
        "report",
        "compare",
        "stats",
        "selection",
        "progress",
        "interrupt",
        "resume",
        "init_urdf",
        "init_doc",
        "init_mjcf",
        "init_xacro",
        "init_levels",
        "taskspace",
        "maps",
        "collision_notes",
        "retime",
        "place",
        "inspect",
        "starter",
    ],
    "pipeline.viz": [
        "arm",
        "sampling",
        "recording",
        "stream",
        "palette",
        "clouds",
        "arrows",
        "curves",
        "series",
        "hypersurfaces",
        "blueprints",
        "selection_recording",
        "pose",
        "figures",
        "payload_map",
        "check",
        "retime",
        "canvas",
        "taskspace",
        "compare",
        "report",
        "scene",
        "place",
    ],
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


# --- The code itself, read with ast: every import, lazy ones (inside functions) included. ---------

#: rank of each layer: a module imports only modules of a lower rank, or of its own package.
RANK = {
    "pipeline": 0,  # the package root: versions and the lazy API table (names, not imports)
    "errors": 0,
    "faults": 0,
    "jsonio": 0,
    "model": 1,
    "dce": 2,
    "surfaces": 3,
    "selection": 4,
    "datasets": 5,
    "jobs": 6,
    "viz": 7,
    "api": 8,
    "cli": 9,
    "__main__": 10,
    "bench": 10,
}

#: The third-party libraries each layer may import (anywhere in its code, lazily or not). The
#: import-time rule (FORBIDDEN above) is stricter where a library is imported lazily.
THIRD_PARTY = {
    "pipeline": set(),
    "errors": set(),
    "faults": set(),
    "jsonio": {"numpy"},  # plain(): numpy scalars and arrays to JSON
    "model": {
        "numpy",
        "pinocchio",  # the robot model (URDF -> pin.Model)
        "coal",  # lazily, in model/collision_geometry.py: convex hulls, mesh files of the scene
        "polars",  # lazily, in model/grid.py: reading a CSV/Parquet grid file
    },
    "dce": {
        "numpy",
        "pinocchio",  # dce/dynamics.py is the one Pinocchio layer of the maths
        "scipy",  # lazily, in dce/trajectory.py: the cubic spline of a trajectory's q
        "coal",  # lazily, in dce/collision.py: the narrow phase (distances of shape pairs)
    },
    "surfaces": {"numpy"},
    "selection": {"numpy", "scipy"},  # scipy.optimize (SLSQP, NNLS), lazily in selection/optimize.py
    "datasets": {"numpy", "polars", "pyarrow", "fsspec"},  # fsspec: the object stores (lazily)
    "jobs": {
        "numpy",
        "polars",
        "pyarrow",
        "dask",  # the schedulers: jobs/ is the one layer that distributes
        "distributed",  # dask.distributed's worker plugin (jobs/runner.py: the workers' log file)
        "pinocchio",  # lazily, in jobs/job.py: a worker rebuilds the robot from its URDF text
        "xacrodoc",  # lazily, in jobs/init_xacro.py: init expands .xacro files
        "tomlkit",  # jobs/init_doc.py: init writes its TOML through it (comments kept, keys quoted)
    },
    "viz": {"numpy", "polars", "pyarrow", "pinocchio", "matplotlib", "rerun"},  # pinocchio: poses of the arm
    "api": {"numpy", "polars", "pyarrow"},  # lazily: Run's frames, Capability.to_arrow/to_polars
    "cli": {"numpy", "typer"},
    "__main__": set(),
    "bench": {"numpy", "pinocchio", "polars", "dask", "psutil", "pycapacity", "toppra"},  # `make bench` only
}


def _modules() -> dict[str, Path]:
    import pipeline

    root = Path(pipeline.__file__).resolve().parent
    out = {}
    for p in sorted(root.rglob("*.py")):
        rel = p.relative_to(root.parent).with_suffix("").as_posix().replace("/", ".")
        out[rel.removesuffix(".__init__")] = p
    return out


def _imports(mod: str, path: Path, typing_only: bool = True) -> list[tuple[str, str | None, int]]:
    """(module imported, name imported from it or None, line) of every import statement of ``mod``;
    without those under ``if TYPE_CHECKING:`` (never run) when not ``typing_only``."""
    is_pkg = path.name == "__init__.py"
    pkg = mod if is_pkg else mod.rsplit(".", 1)[0]
    out: list[tuple[str, str | None, int]] = []
    tree = ast.parse(path.read_text(encoding="utf-8"))
    skip = {
        id(n)
        for node in ast.walk(tree)
        if not typing_only
        and isinstance(node, ast.If)
        and ast.unparse(node.test) in ("TYPE_CHECKING", "typing.TYPE_CHECKING")
        for stmt in node.body
        for n in ast.walk(stmt)
    }
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, None, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out += [(target, a.name, node.lineno) for a in node.names]
    return out


def _layer(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def test_every_module_has_a_rank_and_an_allow_list():
    layers = {_layer(m) for m in _modules()}
    assert layers <= set(RANK) and layers <= set(THIRD_PARTY), sorted(layers - set(RANK))


def test_ast_no_import_of_a_higher_layer_lazy_ones_included():
    bad = []
    for mod, path in _modules().items():
        for target, _name, line in _imports(mod, path):
            if target.split(".")[0] != "pipeline" or target == "pipeline":
                continue
            lm, lt = _layer(mod), _layer(target)
            if RANK[lt] > RANK[lm] or (RANK[lt] == RANK[lm] and lt != lm and RANK[lm] != 0):
                bad.append(f"{path.name}:{line}: {mod} imports {target} ({lm} -> {lt})")
    assert not bad, "\n".join(bad)


def test_ast_third_party_imports_are_on_the_layer_allow_list():
    std = set(sys.stdlib_module_names) | {"__future__"}
    bad = []
    for mod, path in _modules().items():
        for target, _name, line in _imports(mod, path):
            top = target.split(".")[0]
            if top in std or top == "pipeline":
                continue
            if top not in THIRD_PARTY[_layer(mod)]:
                bad.append(f"{mod}:{line}: {top} (not on the allow-list of {_layer(mod)})")
    assert not bad, "\n".join(bad)


def test_ast_no_private_names_imported_across_packages():
    bad = []
    for mod, path in _modules().items():
        for target, name, line in _imports(mod, path):
            if not target.startswith("pipeline.") or name is None or not name.startswith("_"):
                continue
            if name.startswith("__") or _layer(target) == _layer(mod):
                continue
            bad.append(f"{mod}:{line}: from {target} import {name}")
    assert not bad, bad


def test_ast_no_import_cycles_between_modules():
    """Tarjan's strongly connected components of the module import graph (lazy imports included;
    typing-only ones, under ``if TYPE_CHECKING:``, are not run, so they make no cycle)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for target, name, _line in _imports(mod, path, typing_only=False):
            t = f"{target}.{name}" if name and f"{target}.{name}" in mods else target
            if t in mods and t != mod and not mod.startswith(t + "."):  # a package's own __init__
                graph[mod].add(t)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, cycles


#: What the command line may import of the package: the API, the errors and its own helpers
#: (issue 31: the CLI only parses, calls a ``pipeline.api`` function and prints).
CLI_ALLOWED = ("pipeline.api", "pipeline.errors")


def test_ast_the_cli_imports_only_the_api_the_errors_and_its_own_helpers():
    """Every import of every module of ``pipeline.cli`` (lazy ones and typing-only ones included)
    is of :data:`CLI_ALLOWED` or of ``pipeline.cli``; ``from pipeline import api`` counts as the API."""
    bad = []
    for mod, path in _modules().items():
        if _layer(mod) != "cli":
            continue
        for target, name, line in _imports(mod, path):
            if target.split(".")[0] != "pipeline":
                continue
            full = f"{target}.{name}" if target == "pipeline" and name else target
            if full in CLI_ALLOWED or full == "pipeline.cli" or full.startswith("pipeline.cli."):
                continue
            bad.append(f"{path.name}:{line}: {mod} imports {full}")
    assert not bad, "\n".join(bad)

"""Every error dcmap raises on purpose is a DcmapError that says what to fix (one root, as qpsolvers)."""

from __future__ import annotations

import json

import numpy as np
import pytest

import pipeline
from pipeline.dce import facets as fc
from pipeline.dce.capability import evaluate as dce_evaluate
from pipeline.dce.curve import capability_curve
from pipeline.errors import DcmapError, InputError, OutputError, RobotSpecError, WorkerError


def test_facet_count_error_is_a_robot_spec_error():
    with pytest.raises(fc.FacetCountError) as e:
        fc.check_size(14, 6)
    assert isinstance(e.value, RobotSpecError) and isinstance(e.value, DcmapError)
    assert "fewer joints or more task rows" in str(e.value)
    with pytest.raises(RobotSpecError, match="1 <= m <= n"):
        fc.check_size(3, 4)


def test_curve_tolerance_below_zero_is_an_input_error_not_an_index_error():
    a = np.ones((2, 4))
    with pytest.raises(InputError, match="rtol: expected a tolerance >= 0"):
        capability_curve(a, a, a, rtol=-1.0)
    with pytest.raises(InputError, match="row norms"):
        capability_curve(-a, a, a)


@pytest.mark.parametrize("evaluate", [pipeline.evaluate, dce_evaluate], ids=["api", "dce"])
def test_bad_q_is_an_input_error_saying_what_to_fix(puma, evaluate):
    with pytest.raises(InputError) as e:
        evaluate(puma, np.zeros(5))
    assert e.value.key == "q" and "expected 6 joint values" in str(e.value) and "(1, 5)" in str(e.value)
    with pytest.raises(InputError, match="NaN or inf in 1 configuration"):
        evaluate(puma, np.array([[0.0, np.nan, 0, 0, 0, 0], [0.0] * 6]))
    with pytest.raises(InputError, match=r"rows 0\)"):
        evaluate(puma, np.array([0.0, 0, np.inf, 0, 0, 0]))
    with pytest.raises(InputError, match="expected numbers"):
        evaluate(puma, [["a"] * 6])
    assert evaluate(puma, np.zeros(6)).n == 6  # one configuration (n,) is one row


def test_run_without_parts_is_an_output_error(tmp_path):
    man = {"status": "running", "fingerprint": "x", "schema_version": pipeline.SCHEMA_VERSION, "options": {}}
    (tmp_path / "manifest.json").write_text(json.dumps(man))
    run = pipeline.open_run(tmp_path)
    with pytest.raises(OutputError, match="no capability parts"):
        _ = run.capability
    with pytest.raises(OutputError, match="no dcc parts"):
        _ = run.dcc


def test_worker_error_is_in_the_hierarchy():
    """Raised by run_chunk when a worker's compute code differs (tests/jobs/test_cluster.py runs it)."""
    assert issubclass(WorkerError, DcmapError) and issubclass(WorkerError, RuntimeError)
    assert issubclass(InputError, ValueError)  # code catching ValueError keeps working


def test_every_exception_raised_in_pipeline_is_a_dcmap_error():
    """An AST pass: a ``raise X(...)`` in pipeline/ names a DcmapError subclass, except the listed
    internal ones (caught where they are raised, never reaching a user)."""
    import ast
    from pathlib import Path

    import pipeline.errors as errors

    ours = {n for n, v in vars(errors).items() if isinstance(v, type) and issubclass(v, DcmapError)}
    ours |= {"FacetCountError"}
    allowed = {
        ("__init__.py", "AttributeError"),  # PEP 562 __getattr__: the protocol's own error
        ("bench.py", "SystemExit"),  # `make bench`, not the package API
        ("cli/app.py", "Exit"),  # typer's exit: the CLI's way to set the exit code
        ("faults.py", "InjectedFault"),  # test-only fault injection (DCMAP_FAULTS)
        ("jobs/interrupt.py", "Interrupted"),  # SIGINT/SIGTERM: exit 130/143, not an error of dcmap
        # storage/: OS errors of the object store (the CLI reports them as OutputError where a
        # user path is involved) and Parquet footer parsing, caught by their callers. Not routed
        # this round (issue 23 owns the storage).
        ("datasets/storage/atomic.py", "IsADirectoryError"),
        ("datasets/storage/atomic.py", "_fs_error"),
        ("datasets/storage/lock.py", "_fs_error"),
        ("datasets/storage/reading.py", "ValueError"),
        # model/urdf.py (an unknown visual kind: a programming error, the parser makes only known
        # kinds) and model/actuators.py (a value type the catalogue reader does not know, caught
        # and reported): issue 22 owns these files.
        ("model/urdf.py", "ValueError"),
        ("model/actuators.py", "TypeError"),
        # storage_error(exc, path) builds the OutputError for a failure of the storage (one line
        # with the advice that fits its cause): a DcmapError, raised through a function
        ("datasets/storage/reading.py", "storage_error"),
        ("datasets/storage/errors.py", "storage_error"),
        ("jobs/stats.py", "storage_error"),
        ("datasets/derived.py", "storage_error"),
        ("api.py", "storage_error"),
        ("jobs/starter.py", "storage_error"),
    }
    root = Path(pipeline.__file__).resolve().parent
    bad = []
    for f in sorted(root.rglob("*.py")):
        rel = f.relative_to(root).as_posix()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                fn = node.exc.func
                name = fn.attr if isinstance(fn, ast.Attribute) else getattr(fn, "id", "")
                if name and name not in ours and (rel, name) not in allowed:
                    bad.append(f"{rel}:{node.lineno}: raise {name}")
    assert not bad, bad

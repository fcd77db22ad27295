"""Every public symbol (``pipeline.__all__``, the exceptions of ``pipeline.errors``) has a
docstring of its own: the API reference of the docs is generated from them."""

from __future__ import annotations

import inspect

import pytest

import pipeline
import pipeline.errors

CONSTANTS = {"SCHEMA_VERSION", "__version__"}  # documented by their `#:` comments


def public() -> list[tuple[str, object]]:
    names = [(n, getattr(pipeline, n)) for n in pipeline.__all__ if n not in CONSTANTS]
    errs = [
        (f"errors.{n}", obj)
        for n, obj in vars(pipeline.errors).items()
        if inspect.isclass(obj) and obj.__module__ == "pipeline.errors" and not n.startswith("_")
    ]
    return names + errs


@pytest.mark.parametrize("name, obj", public(), ids=[n for n, _ in public()])
def test_public_symbol_has_a_docstring(name, obj):
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else obj.__doc__
    assert doc and doc.strip(), f"{name} has no docstring"
    # a dataclass without a docstring gets its signature as __doc__: not documentation
    assert not doc.startswith(f"{getattr(obj, '__name__', '')}("), f"{name}: only the generated signature"


def test_the_public_api_is_listed():
    assert {"compare", "report", "evaluate", "run_map", "InputError"} <= set(pipeline.__all__)

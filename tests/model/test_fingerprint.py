"""The run fingerprint covers what changes the numbers: the compute code as a token stream (not its
comments or docstrings), COMPUTE_VERSION and the inputs; the package version is recorded, not hashed."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import pipeline
from pipeline.cli import main
from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from pipeline.model import code
from pipeline.model.config import load_config

PKG = Path(pipeline.__file__).resolve().parent

SOURCE = '''"""Module docstring."""
X = 2.5  # a constant


def f(a):
    """Docstring of f."""
    return a * X + f"{a:g}"
'''


def test_comments_and_docstrings_do_not_count():
    edited = SOURCE.replace("Module docstring.", "Another text,\nover two lines.").replace("# a constant", "# kg")
    edited = edited.replace('"""Docstring of f."""', "'''Edited.'''\n    # a new comment\n")
    assert code.source_tokens(edited) == code.source_tokens(SOURCE)
    assert "2.5" in code.source_tokens(SOURCE) and 'f"{a:g}"' in code.source_tokens(SOURCE)


def test_a_changed_constant_or_operator_counts():
    base = code.source_tokens(SOURCE)
    assert code.source_tokens(SOURCE.replace("2.5", "2.6")) != base
    assert code.source_tokens(SOURCE.replace("a * X", "a / X")) != base
    assert code.source_tokens(SOURCE.replace("{a:g}", "{a:f}")) != base


def _copy_compute_tree(tmp_path: Path) -> Path:
    root = tmp_path / "pipeline"
    for f in code.compute_files(PKG):
        dst = root / f.relative_to(PKG)
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(f, dst)
    return root


def test_docstring_edit_in_dce_keeps_the_hash_and_a_formula_constant_changes_it(tmp_path):
    root = _copy_compute_tree(tmp_path)
    assert code.tokens_hash(root) == code.code_hash()
    f = root / "dce" / "efficiency.py"
    text = f.read_text()
    assert text.count('"""') >= 2 and "100.0 * v_useful" in text
    f.write_text(text.replace('"""', '"""Edited. ', 1).replace("\n", "\n# a comment\n", 1))
    assert code.tokens_hash(root) == code.code_hash()
    f.write_text(text.replace("100.0 * v_useful", "100.1 * v_useful", 1))
    assert code.tokens_hash(root) != code.code_hash()


def test_package_version_is_not_hashed_compute_version_is(monkeypatch):
    import pipeline.model.config as config

    parts = load_config("planar2").fingerprint_parts()
    assert "version" not in parts and parts["compute_version"] == str(pipeline.COMPUTE_VERSION)
    before = load_config("planar2").fingerprint()
    monkeypatch.setattr(pipeline, "__version__", "9.9.9")
    assert load_config("planar2").fingerprint() == before
    monkeypatch.setattr(config, "COMPUTE_VERSION", pipeline.COMPUTE_VERSION + 1)
    assert load_config("planar2").fingerprint() != before


def test_output_written_before_the_compute_fingerprint_is_refused_once(tmp_path, capsys):
    out = tmp_path / "o"
    run_map("planar2", out=out, options=MapOptions(scheduler="sync", progress=False))
    man = json.loads((out / "manifest.json").read_text())
    del man["fingerprint_parts"]["compute_version"]  # as dcmap 0.2.0 wrote it
    man["fingerprint_parts"]["version"] = "0.2.0"
    (out / "manifest.json").write_text(json.dumps(man))
    argv = ["map", "planar2", "--out", str(out), "--scheduler", "sync", "--quiet"]
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and err.count("\n") == 0
    assert "COMPUTE_VERSION" in err and "--overwrite" in err and "manifest.json" in err
    main([*argv, "--overwrite"])
    main(argv)  # rebuilt: the same run, resumed (nothing to do), no refusal
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"

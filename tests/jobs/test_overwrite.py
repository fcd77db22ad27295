"""`map --overwrite` removes only what dcmap wrote (issue 23), and manifests that are not dcmap's."""

from __future__ import annotations

import json
import shutil

import pytest

from tests.helpers import ok, one_line_refusal, small_config, small_run


def _user_tree(p):
    """The issue's reproduction: folders named like dcmap's, holding the user's files."""
    files = {
        "figures/fig1.png": b"\x89PNG user figure",
        "stats/survey.csv": b"a,b\n1,2\n",
        "selection/plan.json": b'{"plan": 1}',
        "notes/todo.txt": b"keep me",
        "demo.rrd": b"not a recording of dcmap's",
    }
    for rel, data in files.items():
        (p / rel).parent.mkdir(parents=True, exist_ok=True)
        (p / rel).write_bytes(data)
    return files


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ow")
    return small_run(tmp, "planar3", derived=("stats", "plot"))


def test_overwrite_refuses_a_folder_that_is_not_a_dcmap_output(cli, base, tmp_path):
    cfg, _ = base
    p = tmp_path / "P"
    files = _user_tree(p)
    line = one_line_refusal(cli("map", cfg, "--out", p, "--overwrite", "--scheduler", "sync"))
    assert "not a file dcmap wrote" in line and str(p) in line
    for rel, data in files.items():
        assert (p / rel).read_bytes() == data, rel
    assert not (p / "capability").exists() and not (p / "manifest.json").exists()


def test_a_manifest_json_that_is_not_dcmaps_is_the_users(cli, base, tmp_path):
    cfg, _ = base
    p = tmp_path / "P"
    p.mkdir()
    (p / "manifest.json").write_text('{"name": "my web app", "version": 3}')
    line = one_line_refusal(cli("map", cfg, "--out", p, "--overwrite", "--scheduler", "sync"))
    assert f"{p / 'manifest.json'}: not a file dcmap wrote" in line
    assert json.loads((p / "manifest.json").read_text())["name"] == "my web app"
    line = one_line_refusal(cli("map", cfg, "--out", p, "--scheduler", "sync"))
    assert "not a dcmap manifest" in line


@pytest.mark.parametrize("doc", ["[1, 2]", '"text"', "3"])
def test_a_manifest_that_is_valid_json_but_not_an_object_is_one_line(cli, base, tmp_path, doc):
    cfg, out = base
    p = tmp_path / "out"
    shutil.copytree(out, p)
    (p / "manifest.json").write_text(doc)
    for args in (("map", cfg, "--out", p, "--scheduler", "sync"), ("query", p, "SELECT 1"), ("verify", "planar3")):
        r = cli(*args, "--out", p) if args[0] == "verify" else cli(*args)
        if args[0] == "verify":
            assert r.returncode == 1 and "not a dcmap manifest: expected a JSON object" in r.stderr, r.stderr
            assert "Traceback" not in r.stderr
        else:
            assert "not a dcmap manifest: expected a JSON object" in one_line_refusal(r)


def test_overwrite_of_a_dcmap_output_removes_only_dcmaps_files(cli, base, tmp_path):
    cfg, out = base
    p = tmp_path / "out"
    shutil.copytree(out, p)
    mine = {"notes/todo.txt": b"keep", "figures/my_sketch.png": b"\x89PNG mine", "stats/survey.csv": b"x"}
    for rel, data in mine.items():
        (p / rel).parent.mkdir(parents=True, exist_ok=True)
        (p / rel).write_bytes(data)
    cfg2 = small_config(tmp_path, "planar3", grid={"seed": 2}, name="p3b.toml")
    ok(cli("map", cfg2, "--out", p, "--overwrite", "--scheduler", "sync"))
    for rel, data in mine.items():
        assert (p / rel).read_bytes() == data, rel
    assert not (p / "stats" / "provenance.json").exists() and not list((p / "stats").glob("*.parquet"))
    assert sorted(f.name for f in (p / "figures").iterdir()) == ["my_sketch.png"]
    assert json.loads((p / "manifest.json").read_text())["config"] == str(cfg2)
    ok(cli("verify", "planar3", "--out", p))


def test_overwrite_with_a_damaged_manifest_has_a_way_out(cli, base, tmp_path):
    cfg, out = base
    p = tmp_path / "out"
    shutil.copytree(out, p)
    (p / "manifest.json").write_bytes(b'{"status": "comp\x00\x00')  # cut short by a crash
    line = one_line_refusal(cli("map", cfg, "--out", p, "--scheduler", "sync"))
    assert "unreadable manifest" in line and "--overwrite" in line
    ok(cli("map", cfg, "--out", p, "--overwrite", "--scheduler", "sync"))
    ok(cli("verify", "planar3", "--out", p))


def test_a_foreign_part_file_where_the_map_writes_is_refused(cli, base, tmp_path):
    cfg, out = base
    p = tmp_path / "out"
    shutil.copytree(out, p)
    (p / "capability" / "part-mine-000000.parquet").write_bytes(b"my own bytes")
    line = one_line_refusal(cli("map", cfg, "--out", p, "--overwrite", "--scheduler", "sync"))
    assert "part-mine-000000.parquet: not a file dcmap wrote" in line
    assert (p / "capability" / "part-mine-000000.parquet").read_bytes() == b"my own bytes"

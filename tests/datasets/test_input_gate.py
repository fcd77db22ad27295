"""The one input gate: every path, URL and name the user gives goes through one parser
(`pipeline.datasets.storage.out_location`): schemes recognised or refused, nothing stripped
silently, and a scheme-like string is never a local folder name, on every command."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.datasets.storage import ObjectPath, out_location
from pipeline.errors import OutputError
from tests.helpers import run_cli

REFUSED = [" s3://b/p", "s3://b/p ", "s:bucket/p", "a:b/c", "s3:/caps/chk", "s3:bucket/p", "file:relative",
           "ftp://host/p", "http://host/p", "", "out\nput", "out\tput", "out\x00put"]  # fmt: skip


@pytest.mark.parametrize("text", REFUSED, ids=repr)
def test_a_scheme_like_or_padded_location_is_refused_not_a_local_folder(text):
    with pytest.raises(OutputError) as e:
        out_location(text, "--out")
    assert "\n" not in str(e.value) and e.value.key == "--out"


@pytest.mark.parametrize(
    "text, want",
    [
        ("outputs/x", Path("outputs/x")),
        ("/abs/p", Path("/abs/p")),
        ("file:///abs/p", Path("/abs/p")),
        ("./a:b", Path("./a:b")),
    ],  # fmt: skip
)
def test_paths_and_file_urls_are_local(text, want):
    assert out_location(text) == want


def test_an_object_store_url_is_an_object_path():
    pytest.importorskip("s3fs")
    loc = out_location("s3://bucket/prefix/run")
    assert isinstance(loc, ObjectPath) and str(loc) == "s3://bucket/prefix/run"


COMMANDS = [
    ["map", "planar2", "--out", "{bad}", "--scheduler", "sync"],
    ["stats", "planar2", "--out", "{bad}"],
    ["record", "planar2", "--out", "{bad}"],
    ["plot", "planar2", "--out", "{bad}"],
    ["verify", "planar2", "--out", "{bad}"],
    ["query", "{bad}", "SELECT 1"],
    ["report", "{bad}"],
    ["compare", "{bad}", "--sets", "a,b"],
    ["compare", "planar2", "{bad}"],
    ["voxels", "planar2", "--out", "{bad}"],
]


@pytest.mark.parametrize("bad", [" s3://b/p", "s:bucket/p", "a:b/c"])
@pytest.mark.parametrize("argv", COMMANDS, ids=lambda a: "-".join(a[:2]))
def test_every_command_refuses_it_and_creates_nothing(tmp_path, monkeypatch, capsys, argv, bad):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli([a.format(bad=bad) for a in argv], capsys)
    assert code == 2 and err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert list(tmp_path.iterdir()) == []  # no ./s3:/..., ./s:bucket/p, ./a:b/c


def test_record_output_never_replaces_a_runs_manifest_or_another_runs_files(tmp_path, capsys):
    from pipeline.jobs.mapping import MapOptions
    from pipeline.jobs.maps import run_map
    from tests.helpers import planar2_config

    runs = {}
    for k in ("a", "b"):
        runs[k] = tmp_path / k
        run_map(planar2_config(tmp_path), out=runs[k], options=MapOptions(scheduler="sync", progress=False))
    man = (runs["b"] / "manifest.json").read_bytes()
    for target, words in ((runs["b"] / "manifest.json", "ending in .rrd"), (runs["b"] / "x.rrd", "another map run")):
        code, _, err = run_cli(["record", "planar2", "--out", runs["a"], "--output", target], capsys)
        assert code == 2 and words in err and err.count("\n") == 1, err
    assert (runs["b"] / "manifest.json").read_bytes() == man and not (runs["b"] / "x.rrd").exists()
    code, _, err = run_cli(["record", "planar2", "--out", runs["a"], "--output", tmp_path / "elsewhere.rrd"], capsys)
    assert code == 0 and (tmp_path / "elsewhere.rrd").exists(), err

"""The typed map manifest (pipeline.datasets.manifest): what the current code writes loads, field by
field; load -> save rewrites the same JSON content (unknown keys and nulls kept); a manifest of an
older version without the optional keys loads with defaults; a key of the wrong type is one line."""

from __future__ import annotations

import dataclasses
import json

import pytest

from pipeline import SCHEMA_VERSION
from pipeline.datasets.manifest import GridInfo, Manifest
from pipeline.datasets.storage import MANIFEST_KEYS, write_json_atomic
from pipeline.errors import OutputError
from tests.helpers import small_run


@pytest.fixture(scope="module")
def puma_run(tmp_path_factory):
    """A complete map of the 24-configuration PUMA grid (2 actuator sets, chunks of 5)."""
    cfg, out = small_run(tmp_path_factory.mktemp("manifest"))
    return out, cfg


def test_the_manifest_the_map_writes_loads_field_by_field(puma_run):
    out, cfg = puma_run
    doc = json.loads((out / "manifest.json").read_text())
    man = Manifest.load(out)
    assert man is not None and man.extra == {}  # every key the map writes is a field
    assert man.to_dict() == doc
    assert man.status == doc["status"] == "complete" and man.complete
    assert man.schema_version == SCHEMA_VERSION
    assert man.robot == "puma560" and man.config == str(cfg.resolve())
    assert man.grid == GridInfo(kind="sets", size=24)
    assert man.options["chunk"] == 5 and man.actuator_sets == doc["options"]["actuator_sets"]
    n_sets = len(man.actuator_sets)
    assert man.parts == n_sets * 5 == len(man.checksums or {}) // 2  # a capability and a dcc part per task
    assert man.rows == {"capability": 24 * n_sets}
    assert man.parts_written_this_run == man.parts
    assert (
        man.seconds is not None and man.seconds > 0 and man.rate_cfg_per_s == pytest.approx(24 * n_sets / man.seconds)
    )
    assert man.failure is None and man.parts_complete is None and not man.is_task_map
    assert man.robot_config() == ("puma560", str(cfg.resolve()))


def test_load_then_save_rewrites_the_same_json(puma_run, tmp_path):
    out, _ = puma_run
    doc = json.loads((out / "manifest.json").read_text())
    # what a newer (or older) dcmap may have written: unknown keys, a known key as null, a grid key
    doc["a_future_key"] = {"nested": [1, 2.5, None, "inf"]}
    doc["rate_cfg_per_s"] = None
    doc["grid"]["a_future_grid_key"] = 7
    doc.pop("git_commit")
    write_json_atomic(doc, tmp_path / "manifest.json")
    before = (tmp_path / "manifest.json").read_bytes()
    man = Manifest.load(tmp_path)
    assert man is not None
    assert man.extra == {"a_future_key": {"nested": [1, 2.5, None, "inf"]}}
    assert man.grid is not None and man.grid.extra == {"a_future_grid_key": 7}
    assert man.rate_cfg_per_s is None and man.git_commit is None
    man.save(tmp_path)
    assert (tmp_path / "manifest.json").read_bytes() == before
    assert "git_commit" not in json.loads(before)  # absent stays absent, null stays null


def test_a_manifest_without_the_optional_keys_loads_with_defaults(tmp_path):
    doc = {"status": "running", "fingerprint": "f" * 64, "schema_version": 1, "options": {}}
    assert set(doc) == set(MANIFEST_KEYS)
    write_json_atomic(doc, tmp_path / "manifest.json")
    man = Manifest.load(tmp_path)
    assert man is not None
    optional = [f.name for f in dataclasses.fields(Manifest) if f.name not in (*MANIFEST_KEYS, "extra", "_loaded")]
    assert optional and all(getattr(man, k) is None for k in optional)
    assert man.actuator_sets == [] and man.config_tables == {} and not man.complete
    assert man.to_dict() == doc
    with pytest.raises(OutputError, match="names no robot or config"):
        man.robot_config()


def test_no_manifest_is_none_and_a_wrong_type_is_one_line(tmp_path):
    assert Manifest.load(tmp_path) is None
    doc = {"status": "complete", "fingerprint": "f" * 64, "schema_version": 2, "options": {}, "checksums": "x"}
    write_json_atomic(doc, tmp_path / "manifest.json")
    with pytest.raises(OutputError) as exc:
        Manifest.load(tmp_path)
    msg = str(exc.value)
    assert "\n" not in msg and "manifest.json" in msg and "'checksums': expected an object, got str" in msg
    write_json_atomic({**doc, "checksums": {}, "schema_version": "2"}, tmp_path / "manifest.json")
    with pytest.raises(OutputError, match="'schema_version': expected an integer, got str"):
        Manifest.load(tmp_path)
    (tmp_path / "manifest.json").write_text("[1, 2]")  # read_manifest's own checks still apply
    with pytest.raises(OutputError, match="not a dcmap manifest"):
        Manifest.load(tmp_path)


def test_setting_a_field_writes_it(tmp_path):
    man = Manifest(status="running", fingerprint="f" * 64, schema_version=SCHEMA_VERSION, options={"chunk": 5})
    man.save(tmp_path)
    assert json.loads((tmp_path / "manifest.json").read_text()) == {
        "status": "running",
        "fingerprint": "f" * 64,
        "schema_version": SCHEMA_VERSION,
        "options": {"chunk": 5},
    }
    man.status, man.failure = "failed", "every worker gone"
    man.save(tmp_path)
    again = Manifest.load(tmp_path)
    assert again is not None and again.status == "failed" and again.failure == "every worker gone"
    assert again == man

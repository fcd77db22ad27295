"""Resume and verify check a part's bytes, not only its footer (issue 23): a checksum of each part,
computed while it is written, in the manifest."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from pipeline.jobs.mapping import MapOptions
from pipeline.jobs.maps import run_map
from tests.helpers import copy_run, run_cli, small_run


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """The small PUMA run (24 configurations, 5 parts per set), built once; tests change copies."""
    return small_run(tmp_path_factory.mktemp("checksums"))


def _damage_data_pages(part) -> None:
    """Flip one byte inside the data pages so that the part still reads, with other values: same
    size, footer intact. Only the checksum can tell."""
    good = part.read_bytes()
    ref = pq.read_table(part)
    end = len(good) - 8 - int.from_bytes(good[-8:-4], "little")  # where the footer starts
    for i in range(end // 2, end):
        data = bytearray(good)
        data[i] ^= 0x01
        part.write_bytes(bytes(data))
        try:
            if not pq.read_table(part).equals(ref):
                return
        except Exception:
            pass
    raise AssertionError("no silent damage found")


def test_a_part_damaged_behind_its_footer_is_found_and_recomputed(base, tmp_path, capsys):
    cfg, out = copy_run(base, tmp_path / "run")
    man = json.loads((out / "manifest.json").read_text())
    assert len(man["checksums"]) == 2 * man["parts"] and all(len(v["crc32"]) == 8 for v in man["checksums"].values())
    part = sorted((out / "capability").glob("part-*.parquet"))[1]
    good = part.read_bytes()
    _damage_data_pages(part)
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 1 and f"{part}: bytes differ from those written (checksum mismatch)" in err, err
    s = run_map("puma560", str(cfg), out, options=MapOptions(scheduler="sync", progress=False))
    assert s.skipped == s.tasks - 1
    assert part.read_bytes() == good  # the same block computed again: bit-identical
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 0, err


def test_parts_with_no_recorded_checksum_are_computed_again(base, tmp_path):
    """A SIGKILLed run loses the checksums recorded since its last manifest checkpoint: those
    parts cannot be vouched for and are computed again."""
    cfg, out = copy_run(base, tmp_path / "run")
    man = json.loads((out / "manifest.json").read_text())
    names = sorted(man["checksums"])[:2]
    for n in names:
        del man["checksums"][n]
    man["status"] = "running"
    (out / "manifest.json").write_text(json.dumps(man))
    s = run_map("puma560", str(cfg), out, options=MapOptions(scheduler="sync", progress=False))
    assert s.tasks - s.skipped == len({n.split("/", 1)[1] for n in names})
    assert sorted(json.loads((out / "manifest.json").read_text())["checksums"]) == sorted(
        {**man["checksums"], **dict.fromkeys(names)}
    )


def test_bench_checksum_seconds_on_a_small_map(base):
    """The bench line's function (make bench runs it on the 10⁶ full map), on 24 configurations."""
    from pipeline.bench import checksum_seconds

    _, out = base
    assert 0 < checksum_seconds(str(out)) < 5

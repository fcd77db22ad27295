"""The payload summary of the stats job (``stats/payload-<set>.parquet``) against a direct Polars
/ numpy computation over the capability parts of a small map with a ``[payload_capacity]`` table."""

from __future__ import annotations

import numpy as np
import polars as pl
import pyarrow.parquet as pq

from pipeline.datasets.runs import read_stats
from pipeline.jobs.stats import run_stats
from tests.helpers import small_run


def test_payload_summary_matches_numpy(tmp_path):
    cfg, out = small_run(tmp_path)
    assert "[payload_capacity]" in cfg.read_text()
    run_stats(out, scheduler="sync")
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet"))
    cols = [c for c in cap.columns if c.startswith(("payload_max_", "payload_min_"))]
    assert "payload_max_hold" in cols and "payload_max_p1" in cols
    n_null_seen = 0
    for set_ in ("original", "redesign_j3_half"):
        path = out / "stats" / f"payload-{set_}.parquet"
        got = pl.read_parquet(path)
        assert got["column"].to_list() == cols and set(got["actuator_set"]) == {set_}
        schema = pq.read_schema(path)
        assert all(schema.field(k).metadata[b"unit"] == b"kg" for k in ("min", "mean", "max"))
        assert (
            schema.metadata[b"dcmap.fingerprint"]
            == pq.read_schema(out / "stats" / f"part-{set_}.parquet").metadata[b"dcmap.fingerprint"]
        )
        c = cap.filter(pl.col("actuator_set") == set_)
        for row in got.iter_rows(named=True):
            v = np.array([np.nan if x is None else x for x in c[row["column"]].to_list()], dtype=float)
            fin = v[np.isfinite(v)]
            assert row["n_configs"] == len(v) == c.height
            assert row["n_null"] == int(np.isnan(v).sum())
            n_null_seen += row["n_null"]
            if fin.size:
                assert np.isclose(row["min"], fin.min()) and np.isclose(row["max"], fin.max())
                assert np.isclose(row["mean"], fin.mean())
            else:
                assert row["min"] is None and row["mean"] is None and row["max"] is None
    assert n_null_seen > 0  # the small map has infeasible configurations: nulls are exercised
    st, _ = read_stats(out)  # the stats readers still see only part-*.parquet
    assert "column" not in st.columns

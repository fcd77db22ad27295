"""Map a small PUMA 560 grid, then query it lazily with Polars.

python examples/map_and_query.py OUT_DIR
"""

import sys
from pathlib import Path

import polars as pl

import pipeline as dc

out = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/example_puma560")
cfg = dc.load_config("puma560")
result = dc.run_map(cfg, out, scheduler="sync", actuator_sets=["original"], overwrite=True)
run = result.open()
print(f"{result.summary.configurations} configurations, complete: {run.complete}")
best = (
    run.capability.filter(~pl.col("singular"))
    .sort("acc_lin_max", descending=True)
    .select("config_id", "acc_lin_max", "alpha_pct")
    .head(3)
    .collect()
)
print(best)

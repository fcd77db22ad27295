"""Evaluate the DCE of the PUMA 560 at one configuration and print its capability row.

python examples/evaluate_one.py
"""

import numpy as np

import pipeline as dc

cfg = dc.load_config("puma560")
q = np.deg2rad([0.0, 0.0, 45.0, 0.0, 45.0, 0.0])  # rad (AKB joint angles)
cap = dc.evaluate(cfg.robot, q, cfg.actuator_set("original"), velocity=True, levels=cfg.levels, points=cfg.points)
row = cap.to_polars()
print(row.select("acc_lin_max", "acc_ang_max", "force_max", "moment_max", "alpha_pct", "limiting_lin"))
units = {f.name: f.metadata[b"unit"].decode() for f in cap.to_arrow().schema if f.metadata}
print("units:", {k: units[k] for k in ("acc_lin_max", "acc_ang_max", "force_max", "moment_max", "alpha_pct")})

"""The payload map figure: operational points coloured by the payload capacity m_max [kg].

One panel per case (hold, then each performance point) for each actuator set, the operational
point's world x and z [m] on the axes (the seed grid keeps joint 1 at 0, so y = const).
Configurations that share an operational point (other wrist orientations) are reduced to the
worst one, an empty interval counting as 0 kg: the colour is the payload guaranteed at that
point. Grey crosses: some configuration there meets the case with no payload in [0, bound]. Written by
``python -m pipeline plot``
when the map run has the payload columns (a ``[payload_capacity]`` table).
"""

from __future__ import annotations

import numpy as np

from pipeline.datasets.storage import Location, collect_columns, out_location, read_schema


def payload_columns(names: list[str]) -> list[str]:
    """The ``payload_max_*`` columns among ``names``, hold first."""
    cols = [c for c in names if c.startswith("payload_max_")]
    return sorted(cols, key=lambda c: (c != "payload_max_hold", c))


def plot_payload_map(out: str | Location, figdir: Location) -> list[Location]:
    """Write ``figdir/payload_map_<set>.png|svg`` (a directory or an object-store prefix); nothing
    when the run has no payload columns. Reads only the columns it draws."""
    import polars as pl

    from pipeline.viz.canvas import parts, save, style

    found = parts(out_location(out), "capability")
    cols = payload_columns(read_schema(found[0]).names) if found else []
    if not cols:
        return []
    cap = collect_columns(found, ["actuator_set", "op_x", "op_z", *cols])
    plt = style()
    written: list[Location] = []
    for s in sorted(cap["actuator_set"].unique().to_list()):
        c = (
            cap.filter(pl.col("actuator_set") == s)
            .with_columns(pl.col("op_x").round(6), pl.col("op_z").round(6))
            .group_by(["op_x", "op_z"])
            .agg([pl.col(k).fill_null(-1.0).min() for k in cols])
            .sort(["op_x", "op_z"])
        )
        x, z = c["op_x"].to_numpy(), c["op_z"].to_numpy()
        fig, axes = plt.subplots(1, len(cols), figsize=(3.3 * len(cols), 3.8), squeeze=False, sharey=True)
        vmax = max(float(np.max(np.r_[c[k].to_numpy(), 0.0])) for k in cols) or 1.0
        for ax, k in zip(axes[0], cols):
            m = c[k].to_numpy().astype(float)
            ok = m >= 0
            sc = ax.scatter(x[ok], z[ok], c=m[ok], s=18, cmap="viridis", vmin=0.0, vmax=vmax)
            ax.scatter(x[~ok], z[~ok], s=12, marker="x", color="0.6", linewidths=0.8)
            name = k.removeprefix("payload_max_")
            ax.set_title(f"{name}: {ok.mean():.0%} of points", fontsize=9)
            ax.set_xlabel("operational point x [m]")
            ax.grid(alpha=0.3)
        axes[0][0].set_ylabel("operational point z [m]")
        fig.colorbar(sc, ax=axes[0].tolist(), label="m_max, worst wrist orientation [kg]", shrink=0.9)
        fig.suptitle(f"Payload capacity (largest payload meeting each case), actuator set {s}", fontsize=10)
        written += save(fig, figdir / f"payload_map_{s}")
        plt.close(fig)
    return written

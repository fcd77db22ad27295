"""Figures: PNG + SVG of selected DCCs and hypersurface sections, with labelled axes and units."""

from __future__ import annotations

import polars as pl
import pytest

from pipeline.viz.figures import run_plot
from pipeline.jobs.stats import run_stats
from tests.test_stats import make_small_run


@pytest.fixture(scope="module")
def figs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig")
    out, _ = make_small_run(tmp)
    run_stats(out, scheduler="sync")
    return out, run_plot(out)


def test_files_written(figs):
    out, files = figs
    names = {p.name for p in files}
    for base in ("dcc_original_worst_alpha", "dcc_original_best_alpha", "dcc_redesign_j3_half_median_alpha", "dcc_worst_alpha",
                 "hypersurface_original_acc_lin_acc_ang", "hypersurface_redesign_j3_half_acc_ang_vel_lin"):
        assert {base + ".png", base + ".svg"} <= names
    assert all(p.parent == out / "figures" and p.stat().st_size > 1000 for p in files)
    assert len(files) == 2 * (3 * 2 + 3 + 3 * 2 + 2)  # + payload_map_<set> ([payload_capacity])
    assert {"payload_map_original.png", "payload_map_redesign_j3_half.svg"} <= names
    assert (out / "figures" / "dcc_original_worst_alpha.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_axes_and_units_in_svg(figs):
    out, _ = figs
    svg = (out / "figures" / "hypersurface_original_acc_lin_acc_ang.svg").read_text()
    assert "m/s^2" in svg and "rad/s^2" in svg and "mean + std" in svg
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).filter((pl.col("actuator_set") == "original") & ~pl.col("singular"))
    worst = cap.sort(["alpha_pct", "config_id"])["config_id"][0]
    svg = (out / "figures" / "dcc_original_worst_alpha.svg").read_text()
    assert f"config {worst}" in svg and "balanced linear acceleration" in svg and "[m/s^2]" in svg


def test_plot_cli(figs, capsys):
    from pipeline.cli import main

    out, _ = figs
    main(["plot", "puma560", "--out", str(out)])
    assert "wrote 34 figure files" in capsys.readouterr().out

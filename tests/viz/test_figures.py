"""Figures: PNG (200 dpi) + SVG of selected DCCs, hypersurface sections and one arm; legends and
mathtext labels checked on the figures themselves and in the SVG text."""

from __future__ import annotations

import struct
import zlib

import polars as pl
import pytest

from pipeline.jobs.stats import run_stats
from pipeline.viz.figures import DCC_X, DCC_Y, SEG_COLUMNS, dcc_figure, run_plot
from tests.helpers import run_cli, small_run


@pytest.fixture(scope="module")
def figs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fig")
    _, out = small_run(tmp)
    run_stats(out, scheduler="sync")
    return out, run_plot(out)


def png_dpi(path) -> float:
    """Dots per inch from the PNG's pHYs chunk (pixels per metre), parsed here."""
    data = path.read_bytes()
    i = data.index(b"pHYs")
    ppm_x, _, unit = struct.unpack(">IIB", data[i + 4 : i + 13])
    assert unit == 1 and zlib.crc32(data[i : i + 13]) == struct.unpack(">I", data[i + 13 : i + 17])[0]
    return ppm_x * 0.0254


def legends(fig) -> dict[str, list[str]]:
    ax = fig.axes[0]
    found = {id(c): c for c in ax.get_children() if type(c).__name__ == "Legend"}
    return {leg.get_title().get_text(): [t.get_text() for t in leg.get_texts()] for leg in found.values()}


def test_files_written(figs):
    out, files = figs
    names = {p.name for p in files}
    for base in (
        "dcc_original_worst_alpha",
        "dcc_original_best_alpha",
        "dcc_redesign_j3_half_median_alpha",
        "hypersurface_original_acc_lin_acc_ang",
        "hypersurface_redesign_j3_half_acc_ang_vel_lin",
    ):
        assert {base + ".png", base + ".svg"} <= names
    assert all(p.parent == out / "figures" and p.stat().st_size > 1000 for p in files)
    assert len(files) == 2 * (3 * 2 + 3 * 2 + 2) and len(names) == len(
        files
    )  # no duplicate all-sets DCC; + payload_map_<set>
    assert not list((out / "figures").glob("dcc_worst_alpha.*"))
    png = out / "figures" / "dcc_original_worst_alpha.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png_dpi(png) == pytest.approx(200, abs=0.5)
    assert {"payload_map_original.png", "payload_map_redesign_j3_half.svg"} <= names


def test_dcc_legends_colour_is_the_limiting_actuator_style_is_the_set(figs):
    out, _ = figs
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).filter(pl.col("config_id") == 5)
    dcc = pl.read_parquet(str(out / "dcc" / "part-*.parquet")).filter(
        (pl.col("level") == "rest") & (pl.col("config_id") == 5)
    )
    rows = {r["actuator_set"]: r for r in cap.iter_rows(named=True)}
    curves = {
        s: {c: dcc.filter(pl.col("actuator_set") == s).sort("segment")[c].to_list() for c in SEG_COLUMNS} for s in rows
    }
    fig = dcc_figure(curves, rows, "original", "t")
    leg = legends(fig)
    acts = sorted(set(dcc["actuator"].to_list()))
    assert leg["limiting actuator"] == [f"actuator {a}" for a in acts]
    assert leg["actuator set"] == ["original", "redesign_j3_half"]
    ax = fig.axes[0]
    assert ax.get_xlabel() == DCC_X and ax.get_ylabel() == DCC_Y and r"$\|\dot{v}\|_b$" in DCC_X
    # colour = actuator, style = set: one line per segment, its colour C(a-1), its style the set's
    lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2]
    want = [
        (f"C{(a - 1) % 10}", ls)
        for s, ls in (("original", "-"), ("redesign_j3_half", "--"))
        for a in curves[s]["actuator"]
    ]
    assert [(ln.get_color(), ln.get_linestyle()) for ln in lines] == want
    # the legends sit outside the axes: they cover no curve
    fig.canvas.draw()
    box = ax.get_window_extent()
    for c in ax.get_children():
        if type(c).__name__ == "Legend":
            assert c.get_window_extent().x0 >= box.x1


def test_labels_and_units_in_svg(figs):
    out, _ = figs
    svg = (out / "figures" / "hypersurface_original_acc_lin_acc_ang.svg").read_text()
    assert "m/s" in svg and "rad/s" in svg and "statistic over the configurations" in svg and "maximum" in svg
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet")).filter(
        (pl.col("actuator_set") == "original") & ~pl.col("singular")
    )
    worst = cap.sort(["alpha_pct", "config_id"])["config_id"][0]
    svg = (out / "figures" / "dcc_original_worst_alpha.svg").read_text()
    assert (
        f"config {worst}" in svg
        and "balanced linear acceleration" in svg
        and "limiting actuator" in svg
        and "actuator set" in svg
    )


def test_one_dimensional_case_is_drawn():
    rows = {
        "a": {"alpha_pct": 10.0, "acc_lin_max": 5.0, "limiting_lin": 2, "limiting_lin_bound": "upper"},
        "b": {"alpha_pct": 9.0, "acc_lin_max": 3.0, "limiting_lin": 1, "limiting_lin_bound": "lower"},
    }
    fig = dcc_figure({"a": {}, "b": {}}, rows, "a", "t", angular=False)
    ax = fig.axes[0]
    bars = [ln for ln in ax.get_lines() if len(ln.get_xdata()) == 2]
    assert [(list(ln.get_xdata()), ln.get_color(), ln.get_linestyle()) for ln in bars] == [
        ([0, 5.0], "C1", "-"),
        ([0, 3.0], "C0", "--"),
    ]
    assert legends(fig) == {"limiting actuator": ["actuator 1", "actuator 2"], "actuator set": ["a", "b"]}
    assert [t.get_text() for t in ax.get_yticklabels()] == ["a", "b"]


def test_plot_cli(figs, capsys):
    out, _ = figs
    code, text, _ = run_cli(["plot", "puma560", "--out", str(out)], capsys)
    assert code == 0 and "wrote 28 figure files" in text


def test_plot_and_show_one_configuration(figs, capsys):
    import numpy as np

    out, _ = figs
    code, text, _ = run_cli(["plot", "puma560", "--out", str(out), "--config-id", "5"], capsys)
    assert code == 0 and "arm_5.png" in text and "arm_5.svg" in text
    svg = (out / "figures" / "arm_5.svg").read_text()
    assert "operational point (wrist_center)" in svg and "configuration 5" in svg and "actuator" in svg
    code, text, _ = run_cli(["show", "puma560", "--out", str(out), "--config-id", "5"], capsys)
    row = (
        pl.read_parquet(str(out / "capability" / "part-*.parquet"))
        .filter((pl.col("config_id") == 5) & (pl.col("actuator_set") == "original"))
        .row(0, named=True)
    )
    assert code == 0 and "puma560, configuration 5" in text
    assert "[" + ", ".join(f"{row[f'op_{a}']:.4f}" for a in "xyz") + "] m (world)" in text
    assert "q = [" + ", ".join(f"{np.rad2deg(row[f'q{i}']):.2f}" for i in range(1, 7)) + "] deg" in text
    d = [row[f"worst_acc_lin_{a}"] for a in "xyz"]
    assert (
        f"[{d[0]:+.4f}, {d[1]:+.4f}, {d[2]:+.4f}] (world), limited by actuator {row['limiting_lin']} "
        f"({row['limiting_lin_bound']} bound)" in text
    )
    code, _, err = run_cli(["show", "puma560", "--out", str(out), "--config-id", "999"], capsys)
    assert code == 2 and "no configuration 999" in err and err.count("\n") == 1


def test_picked_configurations_are_those_of_a_sort_of_the_whole_table(figs):
    """plot's worst / median / best α configurations, found part by part (16 bytes per
    configuration), equal the picks of one sort of the whole table by (α, config_id)."""
    from pipeline.viz.figures import _pick_configurations

    out, _ = figs
    chosen, angular, sets, _ = _pick_configurations(out)
    cap = pl.read_parquet(str(out / "capability" / "part-*.parquet"))
    assert sets == sorted(cap["actuator_set"].unique().to_list()) and angular
    for s in sets:
        ids = cap.filter((pl.col("actuator_set") == s) & ~pl.col("singular")).sort(["alpha_pct", "config_id"])
        ids = ids["config_id"].to_list()
        assert chosen[s] == [("worst_alpha", ids[0]), ("median_alpha", ids[len(ids) // 2]), ("best_alpha", ids[-1])]

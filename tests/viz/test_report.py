"""``dcmap report`` (pipeline/viz/report.py): the HTML page parsed, its figures embedded and
counted, its numbers equal to the datasets (a direct Polars computation), nothing loaded from
the network, and the derived-output rules."""

from __future__ import annotations

import base64
import json
import shutil

import numpy as np
import polars as pl
import pytest

from tests.helpers import ok, run_cli
from tests.helpers.html import parse

A, B = "original", "redesign_j3_half"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """PUMA 560 mapped with both sets, stats and figures; then the report."""
    out = tmp_path_factory.mktemp("rep") / "puma560"
    for argv in (["map", "puma560", "--scheduler", "sync"], ["stats", "puma560"], ["plot", "puma560"]):
        ok(run_cli([*argv, "--out", out, "-q"]))
    ok(run_cli(["report", out, "-q"]))
    return out


def test_figures_are_embedded_and_counted(run):
    page = parse(run / "report.html")
    imgs = [a for t, a in page.tags if t == "img"]
    pngs = sorted((run / "figures").glob("*.png"))
    # figures/ (DCCs, hypersurfaces, payload maps) + the comparison: a ratio histogram and one
    # overlay per plane of the 3-axis section
    assert len(imgs) == len(pngs) + 1 + 3 == 18
    for a in imgs:
        assert a["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(a["src"].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    alts = {a["alt"] for a in imgs}
    assert {p.stem for p in pngs} <= alts and f"ratio_hist_{A}--{B}" in alts


def test_nothing_loads_from_the_network(run):
    page = parse(run / "report.html")
    tags = {t for t, _ in page.tags}
    assert "script" not in tags and "link" not in tags and "iframe" not in tags
    for _, a in page.tags:
        for k in ("src", "srcset", "data", "poster"):
            assert k not in a or a[k].startswith("data:"), a
        assert "href" not in a or not a["href"].startswith(("//", "javascript:")), a
    text = (run / "report.html").read_text()
    assert "@import" not in text and "url(" not in text


def test_headline_numbers_equal_the_capability_dataset(run):
    page = parse(run / "report.html")
    cap = pl.read_parquet(str(run / "capability" / "*.parquet"))
    for s in (A, B):
        f = cap.filter(pl.col("actuator_set") == s)
        assert page.numbers[f"{s}/n"] == f.height == 480
        assert page.numbers[f"{s}/singular"] == f["singular"].sum()
        assert page.numbers[f"{s}/gravity_infeasible"] == (~f["gravity_feasible"]).sum()
        for c in ("alpha_pct", "acc_lin_max", "acc_ang_max", "force_max", "moment_max"):
            v = f[c].drop_nulls().to_numpy()
            assert page.numbers[f"{s}/{c}/min"] == pytest.approx(v.min(), rel=1e-12)
            assert page.numbers[f"{s}/{c}/median"] == pytest.approx(np.median(v), rel=1e-12)
            assert page.numbers[f"{s}/{c}/max"] == pytest.approx(v.max(), rel=1e-12)
        for p in ("p1", "p2", "p3"):
            assert page.numbers[f"{s}/point/{p}/share"] == pytest.approx(f[f"point_{p}_satisfied"].mean())
    # the comparison of the sets: the seed 000 redesign's median α ratio
    x = cap.filter(pl.col("actuator_set") == A).sort("config_id")["alpha_pct"].to_numpy()
    y = cap.filter(pl.col("actuator_set") == B).sort("config_id")["alpha_pct"].to_numpy()
    got = page.numbers[f"{A}--{B}/alpha_pct/ratio/median"]
    assert got == pytest.approx(np.median(y / x), rel=1e-12) and got == pytest.approx(2.01, abs=0.005)


def test_worst_configurations_and_their_limiting_actuators(run):
    page = parse(run / "report.html")
    cap = pl.read_parquet(str(run / "capability" / "*.parquet"))
    for s in (A, B):
        f = cap.filter(pl.col("actuator_set") == s)
        f = f.filter(pl.col("gravity_feasible") & ~pl.col("singular")).sort(["alpha_pct", "config_id"]).head(5)
        for r in f.iter_rows(named=True):
            k = r["config_id"]
            assert page.numbers[f"worst/{s}/{k}/alpha_pct"] == pytest.approx(r["alpha_pct"], rel=1e-12)
            assert page.numbers[f"worst/{s}/{k}/limiting_lin"] == r["limiting_lin"]
            assert page.numbers[f"worst/{s}/{k}/q2"] == pytest.approx(np.degrees(r["q2"]))
        shown = {key.split("/")[2] for key in page.numbers if key.startswith(f"worst/{s}/")}
        assert shown == {str(k) for k in f["config_id"]}


def test_run_section_and_recording_hint(run):
    text = " ".join(parse(run / "report.html").text)
    man = json.loads((run / "manifest.json").read_text())
    for words in (
        man["fingerprint"],
        "480 configurations",
        "p1: acc_lin = 9.8",
        "vel_lin = 0.1",
    ):
        assert words in text, words
    assert f"python -m pipeline record puma560 --out {run}" in text  # no recording yet


def test_report_is_a_derived_output(run, tmp_path, capsys):
    out = tmp_path / "p"
    shutil.copytree(run, out)
    man = json.loads((out / "manifest.json").read_text())
    prov = json.loads((out / "report.html.provenance.json").read_text())
    assert prov["map_fingerprint"] == man["fingerprint"] and prov["command"] == "report"
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 0, err
    # figures of another map run: refused, one line naming them and the command that rebuilds them
    fig = out / "figures" / "provenance.json"
    doc = json.loads(fig.read_text())
    fig.write_text(json.dumps(doc | {"map_fingerprint": "f" * 64}))
    code, _, err = run_cli(["report", out], capsys)
    assert code == 2 and err.startswith("error: ") and "figures: stale" in err and "pipeline plot puma560" in err, err
    fig.write_text(json.dumps(doc))
    rp = out / "report.html.provenance.json"
    rp.write_text(json.dumps(prov | {"map_fingerprint": "f" * 64}))
    code, _, err = run_cli(["verify", "puma560", "--out", out], capsys)
    assert code == 1 and f"{out / 'report.html'}: stale derived output" in err and "pipeline report" in err, err
    code, _, err = run_cli(["map", "puma560", "--out", out, "--overwrite", "--scheduler", "sync", "-q"], capsys)
    assert code == 0 and (out / "report.html").exists() and rp.exists(), err  # an unchanged run: nothing deleted


def test_no_map_here_is_one_error_line(tmp_path, capsys):
    code, _, err = run_cli(["report", tmp_path / "nothing"], capsys)
    assert code == 2 and err.startswith("error: ") and err.count("\n") <= 2, err


def test_make_map_writes_the_report():
    """`make map ROBOT=...` ends with `report` (after plot, whose figures it embeds)."""
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    recipe = text.split("\nmap: ", 1)[1].split("\n\n", 1)[0].splitlines()
    cmds = [ln.split("-m pipeline ", 1)[1].split()[0] for ln in recipe if "-m pipeline " in ln]
    assert cmds == ["map", "stats", "record", "plot", "report"]

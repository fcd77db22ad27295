"""report.html as a reader sees it (issue 33): counts as integers, the docs path that exists, the
actuator sets as a table of their resolved actuators (checked against the catalogue CSV and the
config's scale factors), "–" where a value is missing, the worst configurations among the rows
where capability is defined (with the count of the others, against a direct Polars filter), and
one set order, the config's, in every section (a config whose order is not alphabetical)."""

from __future__ import annotations

import csv
import re
from html.parser import HTMLParser
from pathlib import Path

import polars as pl
import pytest

from tests.helpers import ROOT, small_config

#: Config order on purpose not alphabetical; ``weak_j2`` cannot hold the arm up in some
#: configurations (joint 2's peak torque at 15 %).
SETS = ("weak_j2", "original")
WEAK = [1, 0.15, 1, 1, 1, 1]


def cli(*argv: object) -> None:
    from pipeline.cli import main

    try:
        main([str(a) for a in argv])
    except SystemExit as e:
        assert e.code in (0, None), (argv, e.code)


class Page(HTMLParser):
    """The text, the number cells (data-key -> shown text), the headings and img alts in order,
    and each table as rows of cell texts."""

    def __init__(self) -> None:
        super().__init__()
        self.text: list[str] = []
        self.cells: dict[str, str] = {}
        self.values: dict[str, str] = {}
        self.order: list[tuple[str, str]] = []  # (tag, text or alt) of h2/h3/th/img, in order
        self._tag: list[str] = []
        self._key: str | None = None
        self.tables: list[list[list[str]]] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        a = dict(attrs)
        self._tag.append(tag)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self.tables[-1][-1].append("")
            self._key = a.get("data-key")
            if self._key:
                self.values[self._key] = a["data-value"]
        elif tag == "img":
            self.order.append(("img", a["alt"]))

    def handle_endtag(self, tag: str) -> None:
        if self._tag:
            self._tag.pop()
        if tag in ("td", "th"):
            self._key = None

    def handle_data(self, data: str) -> None:
        tag = self._tag[-1] if self._tag else ""
        if tag in ("style", "title"):
            return
        self.text.append(data)
        if tag in ("td", "th") and self.tables:
            self.tables[-1][-1][-1] += data
            if self._key:
                self.cells[self._key] = self.cells.get(self._key, "") + data
        if tag in ("h2", "h3", "th"):
            self.order.append((tag, data))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("report")
    cfg = small_config(tmp, actuator_sets=[{"name": SETS[0], "scale_peak_torque": WEAK}, {"name": SETS[1]}])
    out = tmp / "out"
    cli("map", "puma560", "--config", cfg, "--out", out, "--scheduler", "sync", "-q")
    cli("stats", "puma560", "--out", out, "--scheduler", "sync", "-q")
    cli("plot", "puma560", "--out", out, "-q")
    cli("report", out, "-q")
    return out


@pytest.fixture(scope="module")
def page(run: Path) -> Page:
    p = Page()
    p.feed((run / "report.html").read_text(encoding="utf-8"))
    return p


@pytest.fixture(scope="module")
def cap(run: Path) -> pl.DataFrame:
    return pl.read_parquet(str(run / "capability" / "*.parquet"))


def test_counts_are_integers(page: Page, cap: pl.DataFrame) -> None:
    for s in SETS:
        f = cap.filter(pl.col("actuator_set") == s)
        assert page.cells[f"{s}/n"] == str(f.height) == "24"
        assert page.cells[f"{s}/singular"] == str(int(f["singular"].sum()))
        assert page.cells[f"{s}/gravity_infeasible"] == str(int((~f["gravity_feasible"]).sum()))
    assert int(page.cells["weak_j2/gravity_infeasible"]) > 0  # the case the worst table must handle
    assert not any(re.search(r"\de[+-]\d", c) for k, c in page.cells.items() if k.endswith(("/n", "infeasible")))


def test_the_docs_path_is_the_one_make_docs_writes(page: Page) -> None:
    text = "".join(page.text)
    assert "docs/_build/html/index.html" in text and "site/index.html" not in text
    make = (ROOT / "Makefile").read_text()
    assert "docs/_build/html" in make.split("\ndocs:", 1)[1].split("\n\n", 1)[0]


def test_actuator_sets_are_a_table_of_their_actuators(page: Page) -> None:
    with open(ROOT / "catalogs" / "seed001_table2.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    names = ["puma-1.46", "puma-1.69", "puma-1.62", "puma-0.30", "puma-0.26", "puma-0.26"]
    by_name = {r[next(iter(r))]: r for r in rows}  # the first column names the actuator
    text = "".join(page.text)
    assert "{" not in text and "scale_peak_torque = [" not in text  # no Python dict or list repr
    for s, scale in zip(SETS, (WEAK, [1] * 6)):
        for j, (name, k) in enumerate(zip(names, scale), start=1):
            row = by_name[name]
            peak = next(float(v) for c, v in row.items() if "peak" in c.lower())
            assert float(page.values[f"sets/{s}/{j}/peak_torque"]) == pytest.approx(peak * k, rel=1e-12)
    table = next(t for t in page.tables if t[0][0] == "joint")
    assert [r[0] for r in table[1:]] == ["1", "2", "3", "4", "5", "6"]
    assert [r[1] for r in table[1:]] == names


def test_missing_values_print_a_dash(page: Page) -> None:
    text = "".join(page.text)
    assert "None" not in text and "nan" not in text.split()
    nulls = [k for k, v in page.values.items() if v == "null"]
    assert nulls and all(page.cells[k] == "–" for k in nulls)


def test_worst_configurations_are_among_the_defined_rows(page: Page, cap: pl.DataFrame) -> None:
    text = " ".join(page.text)
    for s in SETS:
        f = cap.filter(pl.col("actuator_set") == s)
        ok = f.filter(pl.col("gravity_feasible") & ~pl.col("singular") & pl.col("alpha_pct").is_not_null())
        expect = ok.sort(["alpha_pct", "config_id"]).head(5)
        shown = [k.split("/")[2] for k in page.cells if k.startswith(f"worst/{s}/") and k.endswith("/config_id")]
        assert shown == [str(k) for k in expect["config_id"]]
        for r in expect.iter_rows(named=True):
            got = float(page.values[f"worst/{s}/{r['config_id']}/alpha_pct"])
            assert got == pytest.approx(r["alpha_pct"], rel=1e-12) and got > 0
        assert f"{s}: {f.height - ok.height}" in text


def _sets_in(seq: list[str]) -> list[str]:
    """The set names in ``seq``, each at its first occurrence."""
    seen: list[str] = []
    for x in seq:
        for s in sorted(SETS, key=len, reverse=True):
            if re.search(rf"(^|[^a-z0-9]){s}($|[^a-z0-9])", x) and s not in seen:
                seen.append(s)
    return seen


def test_one_set_order_the_configs_everywhere(page: Page) -> None:
    assert sorted(SETS) != list(SETS)
    head = next(t for t in page.tables if t[1][0] == "configurations")[0]
    assert [h for h in head if h in SETS] == list(SETS)
    acts = next(t for t in page.tables if t[0][0] == "joint")[0]
    assert _sets_in(acts) == list(SETS)
    for kind in ("dcc_", "hypersurface_", "payload_map_"):
        alts = [x for tag, x in page.order if tag == "img" and x.startswith(kind)]
        assert _sets_in(alts) == list(SETS), alts
    worst = next(t for t in page.tables if t[0][0] == "set")
    assert _sets_in([r[0] for r in worst[1:]]) == list(SETS)
    assert any(tag == "h3" and x == f"{SETS[1]} compared with {SETS[0]}" for tag, x in page.order)


def test_a_seven_joint_arm_ranks_its_worst_by_acceleration(tmp_path: Path) -> None:
    """The Panda (alpha null for m < n): the worst configurations by ‖v̇‖_b among the defined rows,
    α shown as "–", and a joint weakened so that some rows cannot hold the arm (left out, counted)."""
    text = (ROOT / "configs" / "panda.toml").read_text().replace('"../catalogs/', f'"{ROOT}/catalogs/')
    head, _, rest = text.partition("\n[grid]\n")
    rest = rest[rest.index("\n[") :]
    grid = '\n[grid]\nkind = "random"\ncount = 24\nseed = 3\n'
    weak = '\n[[actuator_sets]]\nname = "weak_j2"\nscale_peak_torque = [1, 0.2, 1, 1, 1, 1, 1]\n'
    cfg = tmp_path / "panda.toml"
    cfg.write_text(head + grid + weak + rest)
    out = tmp_path / "out"
    cli("map", "panda", "--config", cfg, "--out", out, "--scheduler", "sync", "-q")
    cli("report", out, "-q")
    p = Page()
    p.feed((out / "report.html").read_text(encoding="utf-8"))
    cap = pl.read_parquet(str(out / "capability" / "*.parquet"))
    f = cap.filter(pl.col("actuator_set") == "weak_j2")
    ok = f.filter(pl.col("gravity_feasible") & ~pl.col("singular"))
    assert 0 < ok.height < f.height
    expect = ok.sort(["acc_lin_max", "config_id"]).head(5)
    shown = [k.split("/")[2] for k in p.cells if k.startswith("worst/weak_j2/") and k.endswith("/config_id")]
    assert shown == [str(k) for k in expect["config_id"]]
    for r in expect.iter_rows(named=True):
        k = r["config_id"]
        got = float(p.values[f"worst/weak_j2/{k}/acc_lin_max"])
        assert got == pytest.approx(r["acc_lin_max"], rel=1e-12) and got > 0
        assert p.cells[f"worst/weak_j2/{k}/alpha_pct"] == "–"
    assert f"weak_j2: {f.height - ok.height}" in " ".join(p.text)

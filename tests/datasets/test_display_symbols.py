"""Display symbols live in the column spec (issue 33): each headline quantity's plain, Unicode and
LaTeX symbol is on its spec entry, and no other module spells one out (an ast pass over the package:
no string constant outside schema.py equals a symbol). The CLI's compare lines, the report's
headline table and the ratio histogram's legend show what the spec says, in their notation."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import pipeline
from pipeline.datasets.schema import CAPABILITY, HEADLINE, NOTATIONS, Symbol, specs, symbol_of, unit_of

ROOT = Path(pipeline.__file__).resolve().parent


def symbols() -> dict[str, Symbol]:
    return {s.name: s.symbol for s in specs(CAPABILITY) if s.symbol is not None}


def test_every_headline_quantity_has_three_notations() -> None:
    from matplotlib.mathtext import MathTextParser

    got = symbols()
    parser = MathTextParser("agg")
    for c in HEADLINE:
        sym = got[c]
        assert sym.plain.isascii() and sym.plain and sym.unicode and sym.latex.startswith("$")
        assert not sym.unicode.isascii() or c == "alpha_pct" and sym.unicode == "α"
        parser.parse(sym.latex, dpi=72)  # valid mathtext: the figures can draw it
        assert [symbol_of(c, n) for n in NOTATIONS] == [sym.plain, sym.unicode, sym.latex]
    assert symbol_of("point_p7_scale") == "scale of point p7" and unit_of("point_p7_scale") == "-"
    assert symbol_of("payload_max_hold", "latex") == r"$m_{\max}$ (hold)"
    assert symbol_of("payload_max_p2") == "m_max (p2)" and unit_of("payload_max_p2") == "kg"
    assert symbol_of("q1") == "q1"  # no symbol: the column itself
    from pipeline.errors import InputError

    with pytest.raises(InputError):
        symbol_of("alpha_pct", "html")


def test_no_module_spells_a_symbol_but_the_spec() -> None:
    wanted = {v for sym in symbols().values() for v in (sym.plain, sym.unicode, sym.latex) if "{" not in v}
    wanted -= {"alpha"}  # also an ordinary word in messages
    found = []
    for path in sorted(ROOT.rglob("*.py")):
        if path.name == "schema.py" and path.parent.name == "datasets":
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(n.body[0].value)
            for n in ast.walk(tree)
            if isinstance(n, ast.Module | ast.FunctionDef | ast.ClassDef | ast.AsyncFunctionDef)
            and n.body
            and isinstance(n.body[0], ast.Expr)
            and isinstance(n.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                if node.value in wanted:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r}")
    assert not found, found


def test_the_cli_report_and_figures_read_the_spec(tmp_path: Path) -> None:
    from pipeline.api import compare
    from pipeline.cli.compare import summary_lines
    from pipeline.viz.compare import ratio_histogram
    from pipeline.viz.report import headline_section
    from tests.helpers import small_run

    out = small_run(tmp_path).out
    cmp = compare(out)
    lines = summary_lines(cmp.summary, [])
    for c in HEADLINE:
        assert cmp.summary["quantities"][c]["symbol"] == symbol_of(c)
        assert any(ln.startswith(f"  {symbol_of(c):<16} improved") for ln in lines), c
    assert list(cmp.summary["quantities"])[: len(HEADLINE)] == list(HEADLINE)
    fig = ratio_histogram(cmp)
    legend = [t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()]
    assert {t.split(" (median")[0] for t in legend} == {symbol_of(c, "latex") for c in HEADLINE}
    from pipeline.jobs.report import headline

    html = headline_section(headline(out))
    for c in HEADLINE:
        assert f"{symbol_of(c, 'unicode')} median [" in html
    assert "[m/s²]" in html and "[N·m]" in html

"""report.html and the docs site in a real browser (issue 33): Debian's headless Chromium, driven
over the DevTools protocol (tests/browser.py), opens each page from its files and must see no
console error and no request beyond them (nothing from the network), every figure loaded (natural
width and height > 0) and a screenshot of the whole page that is not blank.

``make test-browser`` runs these (marker ``browser``; ``make test`` leaves them out). A machine
without Chromium fails them: install it with ``apt-get install -y chromium`` (``.ci/run`` does).
The docs site is built once per session into a temporary folder (``sphinx -W``, as ``make docs``).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.browser import Browser, Rendered, chromium, png_size
from tests.helpers import ROOT, small_run

pytestmark = pytest.mark.browser


def cli(*argv: object) -> None:
    from pipeline.cli import main

    try:
        main([str(a) for a in argv])
    except SystemExit as e:
        assert e.code in (0, None), (argv, e.code)


@pytest.fixture(scope="session")
def browser() -> Iterator[Browser]:
    chromium()  # a missing Chromium is a failure here, never a skip
    with Browser() as b:
        yield b


@pytest.fixture(scope="session")
def report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """report.html of a 24-configuration PUMA 560 map with two sets, its stats and its figures."""
    out = small_run(tmp_path_factory.mktemp("browser-report")).out
    cli("stats", "puma560", "--out", out, "--scheduler", "sync", "-q")
    cli("plot", "puma560", "--out", out, "-q")
    cli("report", out, "-q")
    return out / "report.html"


@pytest.fixture(scope="session")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The docs site, built as ``make docs`` builds it (strict), into a temporary folder."""
    html = tmp_path_factory.mktemp("browser-docs") / "html"
    argv = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", "docs", str(html)]
    r = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    return html


def check_page(page: Rendered, where: str, shots: Path) -> None:
    """No console error, no request beyond the files, every image loaded, a non-blank screenshot
    (kept under ``shots`` for a human look)."""
    assert not page.errors, (where, page.errors)
    assert not page.network, (where, page.network)
    assert not page.failed, (where, page.failed)
    unloaded = [src for src, w, h in page.images if w <= 0 or h <= 0]
    assert not unloaded, (where, unloaded)
    w, h = png_size(page.screenshot)
    assert w >= 800 and h >= 400, (where, w, h)
    assert len(set(page.screenshot[100:4000])) > 16, where  # compressed pixels: not one flat colour
    shots.mkdir(parents=True, exist_ok=True)
    (shots / (where.replace("/", "_") + ".png")).write_bytes(page.screenshot)


def test_the_report_renders_with_its_figures(browser: Browser, report: Path, tmp_path: Path) -> None:
    page = browser.render(report.as_uri())
    check_page(page, "report", tmp_path)
    html = report.read_text(encoding="utf-8")
    assert len(page.images) == html.count("<img ") >= 18  # figures/ and the comparison's
    assert all(src.startswith("data:image/png") for src, _, _ in page.images)
    # the page itself, then only its own data: URIs
    assert [u for u in page.requests if not u.startswith("data:")] == [report.as_uri()]


def test_the_docs_site_renders_with_its_figures(browser: Browser, site: Path, tmp_path: Path) -> None:
    pages = sorted(p for p in site.rglob("*.html") if not p.relative_to(site).parts[0].startswith("_"))
    names = {str(p.relative_to(site)) for p in pages}
    assert {"index.html", "compare.html", "hypersurfaces.html", "search.html"} <= names, sorted(names)
    figures = 0
    for p in pages:
        page = browser.render(p.as_uri())
        check_page(page, str(p.relative_to(site)), tmp_path)
        figures += len(page.images)
    md_images = sum(t.count("![") for t in (f.read_text() for f in (ROOT / "docs").glob("*.md")))
    assert figures >= md_images > 0  # every Markdown figure (and the notebooks' plots) loaded


def test_a_missing_chromium_fails_it_does_not_skip(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("DCMAP_CHROMIUM", str(tmp_path / "no-chromium"))
    with pytest.raises(RuntimeError, match="apt-get install -y chromium"):
        chromium()

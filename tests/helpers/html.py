"""The HTML report read back: tags, number cells and text (the standard library's parser)."""

from __future__ import annotations

from html.parser import HTMLParser
from pathlib import Path


class Page(HTMLParser):
    """Every tag with its attributes, the number cells (data-key -> data-value), the text."""

    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.numbers: dict[str, float | None] = {}
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if "data-key" in a:
            assert a["data-key"] not in self.numbers, a["data-key"]
            self.numbers[a["data-key"]] = None if a["data-value"] == "null" else float(a["data-value"])

    def handle_data(self, data):
        self.text.append(data)


def parse(path: Path) -> Page:
    """The report page at ``path``, parsed."""
    p = Page()
    p.feed(path.read_text(encoding="utf-8"))
    return p

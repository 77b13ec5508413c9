"""Checks of a self-contained HTML report by the standard library's HTML parser (not the writer's code)."""

from __future__ import annotations

import base64
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

PNG = b"\x89PNG\r\n\x1a\n"
URL_ATTRS = {"src", "href", "srcset", "action", "data", "poster", "background"}


@dataclass
class _Parts:
    tables: int = 0
    images: list[bytes] = field(default_factory=list)
    external: list[str] = field(default_factory=list)
    headings: list[str] = field(default_factory=list)
    tags: set[str] = field(default_factory=set)


class _Parser(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.parts = _Parts()
        self._heading: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.parts.tags.add(tag)
        self.parts.tables += tag == "table"
        if tag in ("h1", "h2", "h3"):
            self._heading = []
        for name, value in attrs:
            if name not in URL_ATTRS or value is None:
                continue
            if tag == "img" and name == "src" and value.startswith("data:image/png;base64,"):
                self.parts.images.append(base64.b64decode(value.split(",", 1)[1], validate=True))
            elif not value.startswith("#"):
                self.parts.external.append(f"<{tag} {name}={value[:60]}>")

    def handle_data(self, data: str) -> None:
        if self._heading is not None:
            self._heading.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("h1", "h2", "h3") and self._heading is not None:
            self.parts.headings.append("".join(self._heading).strip())
            self._heading = None


def check_self_contained(html_path: Path, markdown_path: Path) -> _Parts:
    """``html_path`` holds every table and heading of the Markdown report, every image as an embedded PNG
    (as many as the Markdown references), no script, and references nothing outside itself."""
    parser = _Parser()
    parser.feed(html_path.read_text())
    parts = parser.parts
    md = markdown_path.read_text().splitlines()
    assert parts.external == [], parts.external
    assert "script" not in parts.tags and "link" not in parts.tags and "iframe" not in parts.tags
    assert parts.tables == sum(line.startswith("| ---") for line in md)
    assert len(parts.images) == sum(line.startswith("![") for line in md)
    assert all(img.startswith(PNG) and len(img) > 1000 for img in parts.images)
    assert parts.headings == [line.lstrip("#").strip() for line in md if line.startswith("#")]
    return parts

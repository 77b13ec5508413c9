"""Self-contained HTML reports: a Markdown report (``report.md``) rendered as one HTML file.

The Markdown is converted by Python-Markdown (``tables`` extension), so ``report.html`` holds exactly the
tables and text of ``report.md``. Every image the report references by a relative path is read from the
report's directory and embedded as a ``data:`` URI, and the style sheet is inline: the file opens
anywhere, offline, and fetches nothing from the network.
"""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

_IMG_SRC = re.compile(r'(<img\b[^>]*?\bsrc=")([^"]+)(")')
_MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; padding: 0 1em; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.6em; text-align: left; }
th { background: #eee; }
tr:nth-child(even) td { background: #f8f8f8; }
img { max-width: 100%; height: auto; display: block; margin: 1em 0; }
code { background: #f2f2f2; padding: 0 0.2em; }
"""


def _embed(match: re.Match[str], base_dir: Path) -> str:
    src = html.unescape(match.group(2))
    path = base_dir / src
    mime = _MIME.get(path.suffix.lower())
    if "://" in src or src.startswith(("data:", "//")) or mime is None or not path.is_file():
        return match.group(0)
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f"{match.group(1)}data:{mime};base64,{data}{match.group(3)}"


def markdown_to_html(text: str, base_dir: str | Path, *, title: str) -> str:
    """One HTML document from the Markdown ``text``: its images (paths relative to ``base_dir``) embedded
    as base64 ``data:`` URIs, an inline style sheet, nothing referenced outside the file."""
    import markdown  # here: only the commands that write a report load it

    body = markdown.markdown(text, extensions=["tables"], output_format="html")
    body = _IMG_SRC.sub(lambda m: _embed(m, Path(base_dir)), body)
    return (
        "<!DOCTYPE html>\n"
        f'<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_STYLE}</style></head>\n<body>\n{body}\n</body></html>\n"
    )


def write_html_report(markdown_path: str | Path, *, title: str) -> Path:
    """``report.html`` beside the Markdown report at ``markdown_path`` (:func:`markdown_to_html`)."""
    md = Path(markdown_path)
    out = md.with_suffix(".html")
    out.write_text(markdown_to_html(md.read_text(), md.parent, title=title))
    return out

"""HTML building blocks: escaped text, tables, embedded PNGs, sections and the page itself."""

from __future__ import annotations

import base64
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", sans-serif; margin: 0 auto;
       max-width: 1320px; padding: 16px 24px 48px; color: #1d232a; }
h1 { font-size: 22px; margin-bottom: 4px; }
h2 { font-size: 18px; border-bottom: 1px solid #d9dee3; padding-bottom: 4px; margin-top: 32px; }
.meta { color: #57606a; font-size: 13px; }
.note { color: #57606a; font-style: italic; }
.caption { color: #57606a; font-size: 13px; margin: 4px 0 10px; }
nav a { margin-right: 14px; font-size: 14px; }
table.metrics { border-collapse: collapse; font-size: 13px; }
table.metrics th, table.metrics td { border: 1px solid #d9dee3; padding: 4px 8px; }
table.metrics th { background: #f3f5f7; text-align: left; }
table.metrics td.num { text-align: right; font-variant-numeric: tabular-nums; }
img.figure { max-width: 100%; height: auto; }
.topk { display: grid; grid-template-columns: repeat(6, 132px); gap: 8px 10px;
        align-items: start; margin-bottom: 14px; }
.tile { font-size: 11px; text-align: center; line-height: 1.3; overflow-wrap: anywhere; }
.tile img { width: 120px; height: 120px; object-fit: contain; background: #f3f5f7;
            border: 4px solid #d9dee3; display: block; margin: 0 auto 2px; }
.tile.query img { border-color: #1f77b4; }
.tile.correct img { border-color: #2ca02c; }
.tile.correct { color: #1a7f1a; font-weight: 600; }
"""


def text(value: object) -> str:
    return escape(str(value))


def note(message: str) -> str:
    return f'<p class="note">{text(message)}</p>'


def caption(message: str) -> str:
    return f'<p class="caption">{text(message)}</p>'


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def image(png: bytes, alt: str, css: str = "figure") -> str:
    return f'<img class="{css}" alt="{text(alt)}" src="{data_uri(png)}">'


def table(headers: Sequence[str], rows: Sequence[Sequence[str]], numeric: Sequence[bool],
          css: str = "metrics") -> str:
    head = "".join(f"<th>{text(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f'<td class="num">{text(c)}</td>' if num else f"<td>{text(c)}</td>"
                         for c, num in zip(row, numeric, strict=True)) + "</tr>"
        for row in rows
    )
    return f'<table class="{css}"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'


@dataclass(frozen=True)
class Section:
    anchor: str
    title: str
    body: str  # HTML


def document(title: str, meta: Sequence[str], sections: Sequence[Section]) -> str:
    nav = "".join(f'<a href="#{s.anchor}">{text(s.title)}</a>' for s in sections)
    parts = "".join(f'<section id="{s.anchor}"><h2>{text(s.title)}</h2>{s.body}</section>'
                    for s in sections)
    lines = "<br>".join(text(m) for m in meta)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{text(title)}</title><style>{STYLE}</style></head><body>"
        f'<h1>{text(title)}</h1><p class="meta">{lines}</p><nav>{nav}</nav>{parts}'
        "</body></html>\n"
    )

"""A report as one structured document, rendered to Markdown and to self-contained HTML.

The comparison report (:mod:`mmctrl.reports.report`) and the sweep report
(:mod:`mmctrl.studies.sweep.report`) build a list of blocks once and render it twice, so
``report.md`` and ``report.html`` carry the same sections, tables, lists and figures.

Inline text is a string or a sequence of spans ``(style, text)`` with style ``""``
(plain), ``"code"``, ``"strong"`` or ``"fail"`` (strong, red in HTML).
"""

from __future__ import annotations

import base64
import dataclasses
import html
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "Banner",
    "Block",
    "Bullets",
    "Figure",
    "Heading",
    "Inline",
    "Link",
    "Paragraph",
    "Span",
    "Table",
    "plain_text",
    "render_html",
    "render_markdown",
]

Span = tuple[str, str]
Inline = str | Sequence[Span]


@dataclasses.dataclass(frozen=True)
class Heading:
    level: int  # 1 = the title
    text: str


@dataclasses.dataclass(frozen=True)
class Paragraph:
    text: Inline


@dataclasses.dataclass(frozen=True)
class Banner:
    """A warning shown before the content it qualifies (a quote in Markdown)."""

    text: Inline


@dataclasses.dataclass(frozen=True)
class Table:
    rows: Sequence[Sequence[str]]  # the first row is the header


@dataclasses.dataclass(frozen=True)
class Bullets:
    items: Sequence[Inline]


@dataclasses.dataclass(frozen=True)
class Figure:
    caption: str
    path: Path  # the PNG (embedded in the HTML)
    src: str  # its address relative to the Markdown file


@dataclasses.dataclass(frozen=True)
class Link:
    prefix: str
    text: str
    href: str


Block = Heading | Paragraph | Banner | Table | Bullets | Figure | Link


def _spans(text: Inline) -> list[Span]:
    return [("", text)] if isinstance(text, str) else [(s, t) for s, t in text]


def plain_text(text: Inline) -> str:
    """The text of an inline without its markup."""
    return "".join(t for _, t in _spans(text))


def _md_inline(text: Inline) -> str:
    out = []
    for style, t in _spans(text):
        if style == "code":
            out.append(f"`{t}`")
        elif style in ("strong", "fail"):
            out.append(f"**{t}**")
        else:
            out.append(t)
    return "".join(out)


def _md_cell(text: str) -> str:
    return text.replace("|", "\\|")


def render_markdown(blocks: Sequence[Block]) -> str:
    """The ``blocks`` as one Markdown document (figures as links relative to the report)."""
    lines: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            lines += ["#" * b.level + " " + b.text, ""]
        elif isinstance(b, Paragraph):
            lines += [_md_inline(b.text), ""]
        elif isinstance(b, Banner):
            lines += ["> **" + plain_text(b.text) + "**", ""]
        elif isinstance(b, Table):
            head, *body = b.rows
            lines.append("| " + " | ".join(map(_md_cell, head)) + " |")
            lines.append("|" + "---|" * len(head))
            lines += ["| " + " | ".join(map(_md_cell, r)) + " |" for r in body]
            lines.append("")
        elif isinstance(b, Bullets):
            lines += [f"- {_md_inline(item)}" for item in b.items] + [""]
        elif isinstance(b, Figure):
            lines += [f"![{b.caption}]({b.src})", "", f"*{b.caption}*", ""]
        elif isinstance(b, Link):
            lines += [f"{b.prefix}[{b.text}]({b.href})", ""]
    return "\n".join(lines).rstrip() + "\n"


def _html_inline(text: Inline) -> str:
    out = []
    for style, t in _spans(text):
        e = html.escape(t)
        if style == "code":
            out.append(f"<code>{e}</code>")
        elif style == "strong":
            out.append(f"<strong>{e}</strong>")
        elif style == "fail":
            out.append(f"<strong class='fail'>{e}</strong>")
        else:
            out.append(e)
    return "".join(out)


_STYLE = (
    "body{font-family:sans-serif;max-width:60em;margin:2em auto;padding:0 1em}"
    "table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #bbb;"
    "padding:.3em .6em;text-align:right}td:first-child,th:first-child{text-align:left}"
    "img{max-width:100%}.fail{color:#b00}"
    ".banner{border-left:.4em solid #d80;background:#fff4e0;padding:.5em 1em;font-weight:bold}"
)


def render_html(blocks: Sequence[Block]) -> str:
    """One HTML page, figures embedded as data URIs; the title is the first heading's.

    ``blocks``: the document (:data:`Block` items, in order).
    """
    title = next((b.text for b in blocks if isinstance(b, Heading)), "mmctrl report")
    h = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE}</style></head><body>",
    ]
    for b in blocks:
        if isinstance(b, Heading):
            level = min(max(b.level, 1), 6)
            h.append(f"<h{level}>{html.escape(b.text)}</h{level}>")
        elif isinstance(b, Paragraph):
            h.append(f"<p>{_html_inline(b.text)}</p>")
        elif isinstance(b, Banner):
            h.append(f"<p class='banner'>{html.escape(plain_text(b.text))}</p>")
        elif isinstance(b, Table):
            head, *body = b.rows
            rows = ["<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in head) + "</tr>"]
            rows += [
                "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>" for r in body
            ]
            h.append("<table>" + "".join(rows) + "</table>")
        elif isinstance(b, Bullets):
            h.append("<ul>" + "".join(f"<li>{_html_inline(i)}</li>" for i in b.items) + "</ul>")
        elif isinstance(b, Figure):
            data = base64.b64encode(Path(b.path).read_bytes()).decode("ascii")
            cap = html.escape(b.caption)
            h.append(
                f"<figure><img alt='{cap}' src='data:image/png;base64,{data}'>"
                f"<figcaption>{cap}</figcaption></figure>"
            )
        elif isinstance(b, Link):
            h.append(
                f"<p>{html.escape(b.prefix)}<a href='{html.escape(b.href)}'>"
                f"{html.escape(b.text)}</a></p>"
            )
    h.append("</body></html>")
    return "\n".join(h) + "\n"

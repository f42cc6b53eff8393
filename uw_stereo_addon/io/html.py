"""One self-contained HTML report: a title, sections of text, tables, highlighted warnings and
pictures embedded as base64 ``data:`` URIs.

Plain HTML with a little inline CSS: no external asset, no JavaScript, so the file can be mailed or
archived alone and opened in any browser. Every text is escaped (``html.escape``); the file is written
atomically and an existing one is replaced only with ``overwrite`` (:func:`files.atomic_write_text`).

A section is ``(heading, blocks)``; a block is one of :class:`Text`, :class:`Table`,
:class:`Warnings`, :class:`Picture`. :func:`markdown_blocks` turns the markdown the reports already
write (paragraphs, ``|`` tables, ``-`` lists, ``Warnings:`` lists and ``warning:`` lines) into blocks.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

from .files import atomic_write_text


@dataclass
class Text:
    """A paragraph."""

    text: str


@dataclass
class Table:
    """A table: ``header`` (the column names) and ``rows`` (lists of cells, turned into text)."""

    header: list
    rows: list = field(default_factory=list)


@dataclass
class Warnings:
    """Warnings, highlighted; nothing is drawn for none."""

    items: list


@dataclass
class Picture:
    """A PNG file, embedded as a data: URI (its bytes are read when the page is built)."""

    path: Path
    caption: str = ""


_CSS = """body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.5em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
th,td{border:1px solid #bbb;padding:2px 6px}th{background:#eee}td.n{text-align:right}
.warnings{background:#fff3cd;border:1px solid #e0a800;border-left:6px solid #e0a800;padding:.3em 1em;margin:.5em 0}
figure{margin:1em 0}img{max-width:100%;height:auto}figcaption{font-size:.9em;color:#555}"""


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace("+-", "").replace("/", "").split(",")[0].split()[0])
        return True
    except (ValueError, IndexError):
        return False


def _block(block) -> str:
    esc = html.escape
    if isinstance(block, Text):
        return f"<p>{esc(block.text)}</p>"
    if isinstance(block, Table):
        head = "".join(f"<th>{esc(str(c))}</th>" for c in block.header)
        rows = []
        for row in block.rows:
            cells = [str(c) for c in row]
            rows.append("<tr>" + "".join(f'<td class="n">{esc(c)}</td>' if _is_number(c) else f"<td>{esc(c)}</td>"
                                         for c in cells) + "</tr>")
        return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
    if isinstance(block, Warnings):
        if not block.items:
            return ""
        items = "".join(f"<li>{esc(str(w))}</li>" for w in block.items)
        return f'<div class="warnings"><strong>Warnings</strong><ul>{items}</ul></div>'
    if isinstance(block, Picture):
        data = base64.b64encode(Path(block.path).read_bytes()).decode("ascii")
        caption = block.caption or Path(block.path).name
        return (f'<figure><img src="data:image/png;base64,{data}" alt="{esc(caption)}">'
                f"<figcaption>{esc(caption)}</figcaption></figure>")
    raise TypeError(f"not an HTML report block: {type(block).__name__}")


def html_page(title: str, sections) -> str:
    """The whole page: ``title`` and ``sections``, a list of ``(heading, blocks)`` (heading "" for none)."""
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for heading, blocks in sections:
        parts.append("<section>")
        if heading:
            parts.append(f"<h2>{html.escape(heading)}</h2>")
        parts += [b for b in map(_block, blocks) if b]
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_html(path, title: str, sections, *, overwrite: bool = False) -> Path:
    """Write :func:`html_page` to ``path`` atomically (an existing file is an
    :class:`files.OutputExistsError` unless ``overwrite``); returns ``path``."""
    return atomic_write_text(path, html_page(title, sections), overwrite=overwrite)


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def markdown_blocks(text: str) -> list:
    """Blocks from markdown as the reports write it: ``|`` tables (the ``---`` rule dropped), ``-``
    lists (a list after a ``Warnings:`` line, and ``warning:`` lines, as :class:`Warnings`), other
    lines as paragraphs; ``#`` headings are dropped (the page has its own title)."""
    blocks: list = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        if not line or line.startswith("#"):
            i += 1
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                cells = _cells(lines[i])
                if not all(set(c) <= set("-: ") for c in cells):
                    rows.append(cells)
                i += 1
            blocks.append(Table(rows[0], rows[1:]))
        elif line.lower().startswith("warning:"):
            items = []
            while i < len(lines) and lines[i].strip().lower().startswith("warning:"):
                items.append(lines[i].strip()[len("warning:"):].strip())
                i += 1
            blocks.append(Warnings(items))
        elif line.startswith("- ") or line.rstrip(":").lower() == "warnings":
            warn = line.rstrip(":").lower() == "warnings"
            if warn:
                i += 1
                while i < len(lines) and not lines[i].strip():
                    i += 1
            items = []
            while i < len(lines) and lines[i].strip().startswith("- "):
                items.append(lines[i].strip()[2:])
                i += 1
            blocks.append(Warnings(items) if warn else Text("; ".join(items)))
        else:
            blocks.append(Text(line))
            i += 1
    return blocks

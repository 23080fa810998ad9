"""The section model of a report, and its renderers: one document, in plain text, Markdown or HTML.

A report is a title, a subtitle and a list of :class:`Section` s, each a heading with an id and a few
blocks: paragraphs (:class:`Para`), tables (:class:`Table`), item = value lists (:class:`Fields`) and
figures (:class:`Image`, a key into a mapping of PNG bytes). :func:`render_markdown` and :func:`render_html`
write every report graphcal makes in those formats (the calibration report of :mod:`graphcal.report.document`,
a result's Markdown report and its notebook view); :func:`render_text` writes the plain-text report of a
calibration (:mod:`graphcal.estimation.fit_report`): ``[[heading]] (note)`` lines, each block indented
under it, figures left out. The HTML page is one file: inline CSS, images as ``data:`` URIs, every text
escaped; :func:`render_html_body` is the same without the page around it (for a notebook cell).
"""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass
from typing import Mapping, Sequence, Union


@dataclass(frozen=True)
class Para:
    """A paragraph of plain text."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table: a header row and body rows of plain-text cells.

    In plain text the columns are padded to their widths, ``align`` giving each ``"l"`` or ``"r"`` (default
    right), ``gaps`` the spaces between neighbours (default 2); an empty header is left out.
    """

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""
    align: str = ""
    gaps: tuple[int, ...] = ()


@dataclass(frozen=True)
class Fields:
    """Items and their values: ``item = value`` lines in plain text, an (item, value) table elsewhere."""

    items: tuple[tuple[str, str], ...]


@dataclass(frozen=True)
class Image:
    """A figure: ``key`` names its PNG in the images mapping."""

    key: str
    alt: str
    caption: str


Block = Union[Para, Table, Fields, Image]


@dataclass(frozen=True)
class Section:
    """A heading and its blocks; ``note`` follows the heading in plain text, ``text_heading`` (default
    ``heading``) is its plain-text heading."""

    id: str
    heading: str
    blocks: tuple[Block, ...]
    note: str = ""
    text_heading: str = ""


def _as_table(block: Fields) -> Table:
    return Table(("item", "value"), tuple((str(k), str(v)) for k, v in block.items))


def table(header: Sequence[str], rows: Sequence[Sequence[str]], caption: str = "") -> Table:
    """A :class:`Table` of plain-text cells (each converted with ``str``)."""
    return Table(tuple(header), tuple(tuple(str(c) for c in r) for r in rows), caption)


# --------------------------------------------------------------------- HTML
_CSS = """
body { font-family: "DejaVu Sans", "Liberation Sans", Helvetica, Arial, sans-serif; color: #1b1f24;
       margin: 0; background: #ffffff; }
main { max-width: 1120px; margin: 0 auto; padding: 18px 28px 40px; }
h1 { font-size: 1.55em; margin: 0.2em 0; color: #0b3d6e; }
h2 { font-size: 1.2em; margin: 1.4em 0 0.5em; padding: 4px 8px; background: #e8f0f8;
     border-left: 5px solid #2c6fb7; color: #0b3d6e; }
p.sub { color: #555; margin: 0 0 0.8em; font-size: 0.92em; }
nav { font-size: 0.9em; margin: 0.6em 0 0.4em; }
nav a { margin-right: 1em; color: #2c6fb7; text-decoration: none; }
table { border-collapse: collapse; margin: 0.5em 0 0.9em; font-size: 0.84em; }
caption { caption-side: top; text-align: left; font-style: italic; color: #444; padding: 2px 0; }
th, td { border: 1px solid #c8d0d8; padding: 2px 8px; text-align: left; vertical-align: top; }
th { background: #f0f3f6; }
tr:nth-child(even) td { background: #fafbfc; }
td.num { font-family: "DejaVu Sans Mono", "Liberation Mono", monospace; text-align: right; white-space: nowrap; }
figure { margin: 0.6em 0 1em; }
figure img { max-width: 100%; height: auto; border: 1px solid #dde3e8; }
figcaption { font-size: 0.85em; color: #444; }
"""


_NUMBER_CELL = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?( (um|mrad|mm|m|rad))?( \(fixed\))?$")


def _is_number_cell(text: str) -> bool:
    """A cell holding one number (optionally with its unit), or a Table 3.1/5.2 mark: right-aligned."""
    return bool(_NUMBER_CELL.match(text)) or text in ("f", "-", "n", "0", "e", "a")


def _html_block(block: Block, images: Mapping[str, bytes]) -> str:
    esc = html.escape
    if isinstance(block, Fields):
        block = _as_table(block)
    if isinstance(block, Para):
        return f"<p>{esc(block.text)}</p>"
    if isinstance(block, Image):
        data = base64.b64encode(images[block.key]).decode("ascii")
        return (f'<figure id="fig-{esc(block.key)}"><img src="data:image/png;base64,{data}" alt="{esc(block.alt)}">'
                f"<figcaption>{esc(block.caption)}</figcaption></figure>")
    caption = f"<caption>{esc(block.caption)}</caption>" if block.caption else ""
    head = "".join(f"<th>{esc(c)}</th>" for c in block.header)
    body = "".join(
        "<tr>" + "".join(f'<td class="num">{esc(c)}</td>' if _is_number_cell(c) else f"<td>{esc(c)}</td>"
                         for c in row) + "</tr>"
        for row in block.rows
    )
    return f"<table>{caption}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def render_html_body(sections: Sequence[Section], images: Mapping[str, bytes]) -> str:
    """The sections as HTML (navigation and one ``<section>`` each), without the page around them."""
    esc = html.escape
    nav = "".join(f'<a href="#{esc(s.id)}">{esc(s.heading)}</a>' for s in sections)
    body = "\n".join(
        f'<section id="{esc(s.id)}"><h2>{esc(s.heading)}</h2>\n'
        + "\n".join(_html_block(b, images) for b in s.blocks) + "\n</section>"
        for s in sections
    )
    return f"<nav>{nav}</nav>\n{body}"


def render_html(title: str, subtitle: str, sections: Sequence[Section], images: Mapping[str, bytes]) -> str:
    """One self-contained HTML page of ``sections`` with ``images`` (key -> PNG) embedded."""
    esc = html.escape
    return (
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
        f"<title>{esc(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n<main>\n"
        f"<h1>{esc(title)}</h1>\n<p class=\"sub\">{esc(subtitle)}</p>\n"
        f"{render_html_body(sections, images)}\n</main>\n</body>\n</html>\n"
    )


# ----------------------------------------------------------------- Markdown
def _md_cell(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _md_text(text: str) -> str:
    """Plain text safe in Markdown: escape the characters that would start markup."""
    out = text.replace("\\", "\\\\")
    for ch in "*_`[]<>#|":
        out = out.replace(ch, "\\" + ch)
    return out


def _md_block(block: Block, links: Mapping[str, str]) -> list[str]:
    if isinstance(block, Fields):
        block = _as_table(block)
    if isinstance(block, Para):
        return [_md_text(block.text), ""]
    if isinstance(block, Image):
        return [f"![{_md_text(block.alt)}]({links[block.key]})", "", f"*{_md_text(block.caption)}*", ""]
    lines = [f"*{_md_text(block.caption)}*", ""] if block.caption else []
    lines.append("| " + " | ".join(_md_cell(c) for c in block.header) + " |")
    lines.append("|" + " --- |" * len(block.header))
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
    return lines + [""]


def render_markdown(title: str, subtitle: str, sections: Sequence[Section], links: Mapping[str, str]) -> str:
    """Markdown of ``sections``; ``links`` maps each image key to its URL (relative path or data URI)."""
    lines = [f"# {_md_text(title)}", "", _md_text(subtitle), ""]
    lines += [f"- [{_md_text(s.heading)}](#{s.id})" for s in sections] + [""]
    for s in sections:
        lines += [f'<a id="{s.id}"></a>', "", f"## {_md_text(s.heading)}", ""]
        for block in s.blocks:
            lines += _md_block(block, links)
    return "\n".join(lines).rstrip("\n") + "\n"




# --------------------------------------------------------------- plain text
#: Indent of every block under its heading in plain text.
TEXT_INDENT = "    "


def _text_table(block: Table) -> list[str]:
    rows = ([block.header] if block.header else []) + list(block.rows)
    if not rows:
        return []
    n = max(len(r) for r in rows)
    rows = [tuple(r) + ("",) * (n - len(r)) for r in rows]
    widths = [max(len(r[c]) for r in rows) for c in range(n)]
    align = block.align or "r" * n
    gaps = block.gaps or (2,) * (n - 1)
    out = []
    for r in rows:
        cells = [cell.ljust(w) if a == "l" else cell.rjust(w) for cell, w, a in zip(r, widths, align, strict=True)]
        line = cells[0] + "".join(" " * g + c for g, c in zip(gaps, cells[1:], strict=True))
        out.append((TEXT_INDENT + line).rstrip())
    return out


def _text_block(block: Block) -> list[str]:
    if isinstance(block, Para):
        return [TEXT_INDENT + block.text]
    if isinstance(block, Fields):
        width = max((len(k) for k, _ in block.items), default=0)
        return [f"{TEXT_INDENT}{k:<{width}} = {v}" for k, v in block.items]
    if isinstance(block, Table):
        return _text_table(block)
    return []  # a figure has no text


def render_text(sections: Sequence[Section]) -> str:
    """Plain text of ``sections``: per section ``[[heading]] (note)``, then its blocks indented (figures left
    out)."""
    lines = []
    for s in sections:
        lines.append(f"[[{s.text_heading or s.heading}]]" + (f" ({s.note})" if s.note else ""))
        for block in s.blocks:
            lines += _text_block(block)
    return "\n".join(lines) + "\n"

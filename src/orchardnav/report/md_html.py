"""The Markdown of :mod:`orchardnav.report.markdown` as HTML, by GitHub's rules for the
constructs those reports use (so ``report.html`` and ``report.md`` show the same tables):

- ATX headings ``#`` .. ``######``, lowered by ``shift`` levels (a run's section inside a
  benchmark page);
- tables: a row of cells followed by a delimiter row (``| --- | --- |``); the other rows
  get the header's number of cells (missing ones empty, extra ones dropped, as GitHub
  does). A line that starts with ``|`` without a delimiter row under it is text (the
  caption "|e_y| [m] against ...");
- paragraphs: consecutive text lines; bullet lists: lines starting with ``- ``;
- inline: ``**strong**``, ```code```, backslash escapes (``\\|``).

Everything else is text, HTML-escaped.
"""

from __future__ import annotations

import html
import re

_DELIMITER = re.compile(r"^\|?\s*:?-+:?\s*(\|\s*:?-+:?\s*)*\|?\s*$")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_CELL_SPLIT = re.compile(r"(?<!\\)\|")
_ESCAPE = re.compile(r"\\([!-/:-@\[-`{-~])")
_STRONG = re.compile(r"\*\*(?=\S)(.+?)(?<=\S)\*\*")


def inline(text: str) -> str:
    """HTML of one line's inline Markdown: code spans, ``**strong**``, escapes."""
    parts = re.split(r"(`[^`]*`)", text)
    out = []
    for i, part in enumerate(parts):
        if i % 2:  # a code span: its text as it is
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        s = html.escape(_ESCAPE.sub(r"\1", part), quote=False)
        out.append(_STRONG.sub(r"<strong>\1</strong>", s))
    return "".join(out)


def split_cells(line: str) -> list[str]:
    """The cells of a table row (outer pipes optional, ``\\|`` a pipe inside a cell)."""
    s = line.strip()
    s = s[1:] if s.startswith("|") else s
    s = s[:-1] if s.endswith("|") and not s.endswith("\\|") else s
    return [c.strip().replace("\\|", "|") for c in _CELL_SPLIT.split(s)]


def table_html(header: list[str], rows: list[list[str]]) -> str:
    """An HTML table: the header row in ``<th>``, every row cut or padded to its width."""
    k = len(header)
    head = "".join(f"<th>{inline(c)}</th>" for c in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{inline(c)}</td>" for c in (r + [""] * k)[:k]) + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _is_table_start(lines: list[str], i: int) -> bool:
    return (
        lines[i].lstrip().startswith("|")
        and i + 1 < len(lines)
        and bool(_DELIMITER.match(lines[i + 1]))
        and len(split_cells(lines[i])) == len(split_cells(lines[i + 1]))
    )


def _block_end(line: str) -> bool:
    return not line.strip() or bool(_HEADING.match(line)) or line.startswith("- ")


def to_html(text: str, shift: int = 0) -> str:
    """HTML of the Markdown ``text``; headings lowered by ``shift`` levels (at most h6)."""
    lines = text.splitlines()
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        heading = _HEADING.match(line)
        if not line.strip():
            i += 1
        elif heading:
            level = min(len(heading.group(1)) + shift, 6)
            out.append(f"<h{level}>{inline(heading.group(2))}</h{level}>")
            i += 1
        elif _is_table_start(lines, i):
            header, rows = split_cells(line), []
            i += 2
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                rows.append(split_cells(lines[i]))
                i += 1
            out.append(table_html(header, rows))
        elif line.startswith("- "):
            items = []
            while i < len(lines) and lines[i].startswith("- "):
                items.append(f"<li>{inline(lines[i][2:].strip())}</li>")
                i += 1
            out.append(f"<ul>{''.join(items)}</ul>")
        else:
            para = [line.strip()]
            i += 1
            while i < len(lines) and not _block_end(lines[i]) and not _is_table_start(lines, i):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{inline(' '.join(para))}</p>")
    return "\n".join(out)


def split_title(text: str) -> tuple[str | None, str]:
    """The text of the Markdown's first line if it is a level-1 heading, and the rest."""
    first, _, rest = text.partition("\n")
    m = _HEADING.match(first)
    if m and len(m.group(1)) == 1:
        return m.group(2), rest
    return None, text


__all__ = ["inline", "split_cells", "split_title", "table_html", "to_html"]

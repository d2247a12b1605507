"""User text in Markdown: names, descriptions and file paths shown as they are, never as markup.

A case called ``a | b`` must not split a table row, ``<img src=x onerror=...>`` in a description must
not reach a browser as HTML, ``*`` and ``[x](y)`` must not turn into emphasis or links. Three kinds of
text enter a report:

* `text`: plain user text (case, joint, body and load names, descriptions, figures as the source prints
  them, generated reasons that quote them). Every character that Markdown or HTML would read is escaped
  so that it renders literally (CommonMark backslash escapes, a ``]`` that would close a link; ``<``,
  ``>``, ``&`` as entities); line breaks become spaces. ``start=True`` also escapes what would open a block at the start of a line (a
  heading ``#``, a list ``-`` / ``+`` / ``1.``, a rule, an indented code block).
* `code`: a path or a command in a code span, whose fence is longer than any run of backticks inside.
* `notes`: the Markdown that report notes are written in (their format says so), kept as Markdown but
  without raw HTML (a ``<`` that could open a tag becomes ``&lt;``); ``cell=True`` for a table cell
  (``|`` escaped, one line).
"""

from __future__ import annotations

import re

__all__ = ["text", "code", "notes", "cell_pipes"]

_INLINE = re.compile(r"([\\`*|~#])")
_LINK = re.compile(r"\](?=[(\[])")  # "[x](y)", "[x][y]" need these after "]" ("[x]: y" a "[" at line start)
_TAG = re.compile(r"<(?=[A-Za-z/!?])")  # where raw HTML (a tag, comment, declaration) could begin
_UNDERSCORE = re.compile(r"(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])")  # intraword _ is never emphasis (GFM)
_BLOCK_START = re.compile(r"^(\s*)([-+=]|\d+[.)])")
_LINE_BREAKS = re.compile(r"[\r\n\u2028\u2029\x0b\x0c]+")


def _one_line(s: str) -> str:
    return _LINE_BREAKS.sub(" ", s)


def text(s, *, start: bool = False) -> str:
    """Plain text, escaped to render literally in Markdown (inline, or at the start of a line)."""
    s = _one_line(str(s))
    s = s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    s = _INLINE.sub(r"\\\1", s)
    s = _LINK.sub(r"\\]", s)
    s = _UNDERSCORE.sub(r"\\_", s)
    if start:
        s = s.lstrip()  # four spaces would make a code block
        if s.startswith("["):
            s = "\\" + s
        s = _BLOCK_START.sub(lambda m: m.group(1) + "\\" + m.group(2) if not m.group(2)[0].isdigit()
                             else m.group(1) + m.group(2)[:-1] + "\\" + m.group(2)[-1], s)
    return s


def code(s) -> str:
    """A code span of ``s`` (one line): a fence of one backtick more than the longest run inside."""
    s = _one_line(str(s))
    run = max((len(m) for m in re.findall(r"`+", s)), default=0)
    fence = "`" * (run + 1)
    pad = " " if s.startswith("`") or s.endswith("`") or not s.strip() else ""
    return f"{fence}{pad}{s}{pad}{fence}"


def cell_pipes(s: str) -> str:
    """``|`` escaped (as GitHub tables need it, even inside code spans), unless already escaped."""
    return re.sub(r"(?<!\\)\|", r"\\|", s)


def notes(s, *, cell: bool = False) -> str:
    """Report-notes Markdown without raw HTML; ``cell``: fit for one table cell."""
    s = _TAG.sub("&lt;", str(s))
    if cell:
        s = cell_pipes(_one_line(s))
    return s

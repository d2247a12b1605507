"""The XML files of an MJCF model: the file itself and those it ``<include>``s, parsed.

MuJoCo resolves an ``<include file>`` against the directory of the main model file first and
then against that of the including file, and refuses cycles itself; readers here that look at the text of the
model (an attribute MuJoCo does not report, such as where a NaN is or whether ``<option
timestep>`` was written) must look at every included file too. `model_trees` yields them in
the order they are met, each once, at most `MAX_FILES`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

__all__ = ["MAX_FILES", "model_trees"]

MAX_FILES = 100  # files read at most (the main file and its includes)


def model_trees(path: str | Path) -> Iterator[tuple[Path, ET.Element]]:
    """(file, root element) of the MJCF file ``path`` and of each file it includes, transitively, each once;
    a file that cannot be read or parsed is skipped (MuJoCo reports those itself)."""
    main = Path(path)
    todo, seen = [main], set()
    while todo and len(seen) < MAX_FILES:
        file = todo.pop(0)
        key = file.resolve() if file.exists() else file
        if key in seen:
            continue
        seen.add(key)
        try:
            root = ET.parse(file).getroot()
        except (ET.ParseError, OSError):
            continue
        yield file, root
        for el in root.iter("include"):
            name = el.get("file")
            if name:
                first = main.parent / name
                todo.append(first if first.exists() or not (file.parent / name).exists() else file.parent / name)

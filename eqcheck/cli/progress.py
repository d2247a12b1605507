"""Progress of long work, on a terminal only: a tqdm bar on stderr when stderr is a terminal.

Nothing is shown when stderr is a pipe or a file (and so never in tests): the output a
script reads stays exactly the command's.
"""

from __future__ import annotations

import sys

__all__ = ["on_terminal", "Steps"]


def on_terminal() -> bool:
    """True when stderr is a terminal (a person is watching)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


class Steps:
    """One bar over the steps of a piece of work (``total`` may grow: `grow`); a no-op off a terminal.

    ``step(what)`` counts one step done and shows ``what`` (what comes next, or what was done); ``part(size)`` is a ``(done, total)``
    callback for a part of the work that counts its own progress (the check's preparation).
    """

    def __init__(self, total: int, desc: str, *, unit: str = "step", min_total: int = 1, unit_scale: bool = False):
        """No bar off a terminal, nor for fewer than ``min_total`` steps (quick work needs none)."""
        self.bar = None
        if total >= min_total and on_terminal():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, unit_scale=unit_scale, file=sys.stderr, leave=False,
                            dynamic_ncols=True)

    def grow(self, n: int) -> None:
        if self.bar is not None and n:
            self.bar.total += n
            self.bar.refresh()

    def step(self, what: str = "", n: int = 1) -> None:
        """``n`` steps done (0: none yet); ``what``: what is shown beside the bar from now on."""
        if self.bar is not None:
            if what:
                self.bar.set_postfix_str(what, refresh=True)  # few steps: every one is shown
            self.bar.update(n)

    def part(self, size: int):
        """A ``(done, total)`` callback for a part of ``size`` steps that counts its own progress."""
        start = self.bar.n if self.bar is not None else 0

        def update(done, total):
            if self.bar is not None:
                self.bar.n = start + min(size, round(size * done / max(total, 1)))
                self.bar.refresh()

        return update

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> "Steps":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

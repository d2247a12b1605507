"""One error type for bad input files: it names the file, the field and the value."""

from __future__ import annotations


class EqcheckError(Exception):
    """The root of eqcheck's own errors (catch this to catch any of them)."""


class InputError(EqcheckError, ValueError):
    """Bad input: ``str(err)`` is one line ``FILE: FIELD: what is wrong``.

    The CLI prints that line and exits with status 2, without a traceback.
    """

    def __init__(self, file: str, field: str, message: str):
        self.file = str(file)
        self.field = field
        self.message = message
        where = f"{self.file}: " if self.file else ""
        where += f"{field}: " if field else ""
        super().__init__(f"{where}{message}")


def fmt(value) -> str:
    """A short, readable rendering of an offending value for messages."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."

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


class OutputError(EqcheckError, OSError):
    """An output that cannot be written: ``str(err)`` is one line ``PATH: what went wrong``.

    An `OSError` (``errno`` kept when the system gave one), so callers catching OS errors
    catch it too; the CLI prints the line and exits with status 2, as for bad input.
    """

    def __init__(self, path, message: str, errno: int | None = None):
        super().__init__(errno, message, str(path))
        self.path = str(path)
        self.message = message

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def not_a_file(path, *, file: str | None = None, field: str = "", what: str = "file") -> InputError | None:
    """None when ``path`` is a regular file; else the InputError that says what it is instead.

    "not found", "is a directory, not a file", or "is not a regular file" (a device, a
    socket...). ``file`` / ``field``: where the path was named (default: the path itself).
    """
    import os
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        problem = "not found"
    except NotADirectoryError:
        problem = "not found (a part of the path is a file)"
    except OSError as e:
        problem = f"cannot be read: {e.strerror or e}"
    else:
        if stat.S_ISREG(st.st_mode):
            return None
        problem = "is a directory, not a file" if stat.S_ISDIR(st.st_mode) else "is not a regular file"
    if file is None:
        return InputError(str(path), field, f"{what} {problem}" if what != "file" else
                          ("file not found" if problem == "not found" else problem))
    return InputError(file, field, f"{what} {path} {problem}")


def fmt(value) -> str:
    """A short, readable rendering of an offending value for messages."""
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def fmt_bytes(n: float) -> str:
    """A byte count for messages, in binary units: 1536 -> '1.5 KiB', 2.1e14 -> '189 TiB'."""
    if n >= 1e300:
        return "more than 1e300 B"
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024:
            return f"{n:.3g} {unit}"
        n /= 1024
    return f"{n:.3g} EiB"


def fmt_count(n: int) -> str:
    """A count for messages: exact with thousands separators up to 1e12, else 3 digits ('1.8e+11' ...)."""
    if n < 10**12:
        return f"{n:,}"
    return f"{float(n):.3g}" if n < 10**300 else "more than 1e300"

"""Atomic output: a file appears under its final name only when it is complete.

Every writer of eqcheck goes through this module (the MJCF builder, the Simscape
importer, the MCAP log, the sweep's .npz and figures, the report), so it lives in
the lowest layer, ``models``, where all of them can import it. It does file
handling only, never formats.

* `atomic_output(path)`: a context manager giving a file object open on a hidden
  temporary file, created exclusively (``O_EXCL``, a random name) in the target's
  own directory; on success it is flushed, fsynced and renamed over ``path``
  (``os.replace``); with ``exclusive=True`` it never replaces anything: it takes
  ``path`` or, when taken, ``stem-2.suffix``, ``stem-3.suffix``, ... by a hard link
  (``os.link`` fails if the name exists), so two writers that pick the same name at
  the same moment both keep their file. On any exception (a full disk, a signal
  turned into `KeyboardInterrupt`, a bug) the temporary file is removed, the
  cleanup itself never raises, and the original exception propagates; an
  `OSError` of the write itself becomes an `OutputError` naming the output.
* `staged_tree(out_dir)`: several files (a report and its images) written into a
  hidden staging directory inside ``out_dir`` and moved into place only when all
  are written, the ``last`` ones (the document) after the others; on failure the
  staging directory goes and nothing the user had in ``out_dir`` is touched.
* `check_output_file`, `check_output_dir`: refuse a bad output path before any work
  is done (a directory named as a file, a missing or read-only directory, a path
  under a file), with one line naming it.
"""

from __future__ import annotations

import contextlib
import errno as _errno
import os
import secrets
import shutil
import tempfile
from pathlib import Path

from eqcheck.models.errors import EqcheckError, OutputError

__all__ = ["OutputError", "atomic_output", "write_atomic", "staged_tree", "check_output_file",
           "check_output_dir", "make_output_dir", "reason", "PARTIAL_SUFFIX"]

PARTIAL_SUFFIX = ".partial"
MAX_NAMES = 10_000  # stem-2 ... stem-10000 before giving up on a free name
_LINK_UNSUPPORTED = {_errno.EPERM, _errno.EXDEV, _errno.EMLINK, _errno.ENOTSUP, _errno.EOPNOTSUPP, _errno.ENOSYS}


def reason(e: BaseException) -> str:
    """The human part of an OS error (``No space left on device``), without errno or path."""
    if isinstance(e, OutputError):
        return e.message
    if isinstance(e, OSError) and e.strerror:
        return e.strerror
    return " ".join(str(e).split()) or type(e).__name__


def _first_existing(p: Path) -> Path:
    """The nearest ancestor of ``p`` (or ``p``) that exists (as anything)."""
    q = p
    while not os.path.lexists(q):
        if q.parent == q:
            break
        q = q.parent
    return q


def _check_dir_usable(d: Path, target: Path, *, create: bool) -> None:
    if d.is_dir():
        if not os.access(d, os.W_OK | os.X_OK):
            raise OutputError(target, f"directory {d} is not writable", _errno.EACCES)
        return
    if os.path.lexists(d):
        raise OutputError(target, f"{d} is not a directory", _errno.ENOTDIR)
    base = _first_existing(d)
    if not base.is_dir():  # a path under a file
        raise OutputError(target, f"{base} is not a directory", _errno.ENOTDIR)
    if not create:
        raise OutputError(target, f"directory {d} does not exist", _errno.ENOENT)
    if not os.access(base, os.W_OK | os.X_OK):
        raise OutputError(target, f"cannot create {d}: directory {base} is not writable", _errno.EACCES)


def check_output_file(path) -> Path:
    """Refuse an output file path that cannot be written; return it as a Path.

    The file's directory must exist and be writable; the path must not name a
    directory. (A read-only file system or /proc can still fail at the write: the
    writers turn that into `OutputError` too.)
    """
    p = Path(path)
    if p.is_dir():
        raise OutputError(p, "is a directory; give a file name", _errno.EISDIR)
    _check_dir_usable(p.parent, p, create=False)
    return p


def check_output_dir(path) -> Path:
    """Refuse an output directory that is not one and cannot be made (nothing is created)."""
    p = Path(path)
    _check_dir_usable(p, p, create=True)
    return p


def make_output_dir(path) -> Path:
    """Create ``path`` (and its parents) if needed; an OS failure is an `OutputError`."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise OutputError(p, "exists and is not a directory", _errno.ENOTDIR) from None
    except OSError as e:
        raise OutputError(p, f"cannot create the directory: {reason(e)}", e.errno) from None
    return p


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM held back during a cleanup (a second Ctrl-C must not cut it short); they are
    delivered when it ends. Only in the main thread (where Python runs signal handlers).

    The Python-level handlers are swapped for one that notes the signal: a mask on the main thread
    alone would not do, since the OS delivers a process signal to any thread that does not block it
    (the check's worker threads) and Python then runs the handler in the main thread all the same.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def note(signum, frame):
        pending.append(signum)

    old = {}
    for sig in {signal.SIGINT, getattr(signal, "SIGTERM", signal.SIGINT)}:
        handler = signal.getsignal(sig)
        if handler is None:  # installed outside Python: it could not be put back
            continue
        try:
            signal.signal(sig, note)
        except (OSError, ValueError):
            continue
        old[sig] = handler
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)  # delivered now, to the handler it was meant for


def _discard(file, tmp) -> None:
    """Close and remove a temporary file; never raises (the error being handled must stay the one seen),
    and a signal arriving meanwhile waits until the file is gone."""
    with _signals_deferred():
        if file is not None:
            try:
                file.close()  # may raise again (a full disk flushing its buffer); the descriptor is closed anyway
            except Exception:
                pass
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _is_own_write_error(e: BaseException, tmp: str | None) -> bool:
    """An OSError of writing the output itself (no file name, or the temporary file's)."""
    return (isinstance(e, OSError) and not isinstance(e, EqcheckError)
            and (e.filename is None or str(e.filename) == str(tmp)))


def _candidates(path: Path):
    yield path
    for k in range(2, MAX_NAMES + 1):
        yield path.with_name(f"{path.stem}-{k}{path.suffix}")


class atomic_output:
    """``with atomic_output(path, mode) as f:`` write ``f``; ``path`` appears only when the block succeeds.

    ``mode``: ``"wb"`` (default) or ``"w"`` (text, ``encoding`` UTF-8, ``newline``
    as for `open`). ``exclusive``: never replace an existing file; take the first
    free name of ``path``, ``stem-2.suffix``, ``stem-3.suffix``, ... After the block,
    ``.path`` is the name actually written. The temporary file is
    ``.STEM.<random>.SUFFIX.partial`` in the same directory, created with ``O_EXCL`` and
    the usual permissions (0666 less the umask).

    Raises `OutputError` (an OSError) when the directory is unusable, the disk is
    full, or the rename fails; any other exception passes through unchanged, and
    in every failure the temporary file is gone.
    """

    def __init__(self, path, mode: str = "wb", *, exclusive: bool = False, encoding: str = "utf-8",
                 newline: str | None = None):
        if mode not in ("wb", "w"):
            raise ValueError(f"mode must be 'wb' or 'w', got {mode!r}")
        self.target = Path(path)
        self.mode = mode
        self.exclusive = exclusive
        self.encoding = encoding
        self.newline = newline
        self.path: Path | None = None  # set once published
        self.tmp: str | None = None
        self._file = None

    def __enter__(self):
        target = check_output_file(self.target)
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
        for _ in range(100):
            tmp = str(target.parent / f".{target.stem}.{secrets.token_hex(4)}{target.suffix}{PARTIAL_SUFFIX}")
            try:
                fd = os.open(tmp, flags, 0o666)
                break
            except FileExistsError:
                continue
            except OSError as e:
                raise OutputError(target, f"cannot write: {reason(e)}", e.errno) from None
        else:  # pragma: no cover - 100 collisions of 32 random bits
            raise OutputError(target, "cannot find a free temporary name", _errno.EEXIST)
        self.tmp = tmp
        try:
            if self.mode == "wb":
                self._file = open(tmp, "wb", opener=lambda _p, _f: fd)
            else:
                self._file = open(tmp, "w", encoding=self.encoding, newline=self.newline, opener=lambda _p, _f: fd)
        except BaseException:  # (open owns fd from here: closed with the failed file object)
            _discard(None, tmp)
            raise
        return self._file

    def _publish(self) -> Path:
        if not self.exclusive:
            os.replace(self.tmp, self.target)
            return self.target
        for cand in _candidates(self.target):
            try:
                os.link(self.tmp, cand)  # fails if cand exists: no other writer's file is ever replaced
            except FileExistsError:
                continue
            except OSError as e:
                if e.errno not in _LINK_UNSUPPORTED:
                    raise
                try:  # no hard links here (some network / FAT file systems): reserve the name, then rename
                    os.close(os.open(cand, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
                except FileExistsError:
                    continue
                os.replace(self.tmp, cand)
                return cand
            os.unlink(self.tmp)
            return cand
        raise OutputError(self.target, f"no free name among {self.target.name} and {MAX_NAMES - 1} numbered ones",
                          _errno.EEXIST)

    def __exit__(self, et, ev, tb):
        if et is None:
            try:
                self._file.flush()
                os.fsync(self._file.fileno())
                self._file.close()
                self.path = self._publish()
            except BaseException as e:
                _discard(self._file, self.tmp)
                if isinstance(e, OSError) and not isinstance(e, EqcheckError):  # flush, fsync, rename: all ours
                    raise OutputError(self.target, f"cannot write: {reason(e)}", e.errno) from None
                raise
            _fsync_dir(self.target.parent)
            return False
        _discard(self._file, self.tmp)
        if _is_own_write_error(ev, self.tmp):
            raise OutputError(self.target, f"cannot write: {reason(ev)}", ev.errno) from None
        return False


def write_atomic(path, data: str | bytes, *, exclusive: bool = False) -> Path:
    """Write ``data`` (text as UTF-8 with ``\\n`` line ends, or bytes) to ``path`` atomically; return the name written."""
    out = atomic_output(path, "wb" if isinstance(data, bytes) else "w", exclusive=exclusive, newline="\n")
    with out as f:
        f.write(data)
    return out.path


class staged_tree:
    """``with staged_tree(out_dir, last=("report.md",)) as stage:`` write files under ``stage``.

    When the block succeeds every file under ``stage`` is fsynced and moved to the same
    relative path under ``out_dir`` (directories made as needed), the names in ``last``
    after all others, so the document appears only once its images are in place. When
    it fails, the staging directory (``out_dir/.LABEL.<random>.partial``) is removed,
    and so is ``out_dir`` itself if this call created it and it is empty: files the
    user already had are never deleted. OS errors become `OutputError`.
    """

    def __init__(self, out_dir, *, last=(), label: str = "staging"):
        self.out_dir = Path(out_dir)
        self.last = tuple(last)
        self.label = label
        self.stage: Path | None = None
        self.files: list[Path] = []  # the published files, in order
        self._created: list[Path] = []

    def __enter__(self) -> Path:
        check_output_dir(self.out_dir)
        missing = []
        d = self.out_dir
        while not os.path.lexists(d) and d.parent != d:
            missing.append(d)
            d = d.parent
        make_output_dir(self.out_dir)
        self._created = missing  # deepest first
        try:
            self.stage = Path(tempfile.mkdtemp(prefix=f".{self.label}.", suffix=PARTIAL_SUFFIX, dir=self.out_dir))
        except OSError as e:
            self._remove_created()
            raise OutputError(self.out_dir, f"cannot write: {reason(e)}", e.errno) from None
        return self.stage

    def _remove_created(self) -> None:
        for d in self._created:
            try:
                os.rmdir(d)  # only if empty
            except OSError:
                break

    def _publish(self) -> None:
        files = sorted(p for p in self.stage.rglob("*") if p.is_file() and not p.is_symlink())
        rel = [p.relative_to(self.stage).as_posix() for p in files]
        order = sorted(range(len(rel)), key=lambda i: (self.last.index(rel[i]) + 1 if rel[i] in self.last else 0,
                                                       rel[i]))
        for i in order:  # everything that can be checked, before anything moves
            dest = self.out_dir / rel[i]
            if dest.is_dir():
                raise OutputError(dest, "is a directory; cannot put a file there", _errno.EISDIR)
            fd = os.open(files[i], os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        for i in order:
            dest = self.out_dir / rel[i]
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(files[i], dest)
            self.files.append(dest)
        _fsync_dir(self.out_dir)

    def __exit__(self, et, ev, tb):
        ok = False
        try:
            if et is None:
                try:
                    self._publish()
                except OSError as e:
                    if isinstance(e, EqcheckError):
                        raise
                    raise OutputError(self.out_dir, f"cannot write: {reason(e)}", e.errno) from None
                ok = True
                return False
            if isinstance(ev, OSError) and not isinstance(ev, EqcheckError) and (
                    ev.filename is None or Path(str(ev.filename)).is_relative_to(self.stage)):
                raise OutputError(self.out_dir, f"cannot write: {reason(ev)}", ev.errno) from None
            return False
        finally:
            with _signals_deferred():
                shutil.rmtree(self.stage, ignore_errors=True)
                if not ok:
                    self._remove_created()  # rmdir: only what this call made and is still empty

"""Atomic output (eqcheck.models.outfile): faults injected midway never leave a partial file, never lose
what was there, never hide the original error; exclusive names never lose a concurrent writer's file."""

from __future__ import annotations

import errno
import multiprocessing
import os
import threading

import pytest

from eqcheck.models import outfile
from eqcheck.models.errors import OutputError
from eqcheck.models.outfile import (atomic_output, check_output_dir, check_output_file, staged_tree,
                                    write_atomic)


def _leftovers(d):
    return sorted(p.name for p in d.iterdir())


class _FailingFile:
    """A binary file that fails with ``err`` once ``limit`` bytes are written, and fails again on close
    (as a buffered file on a full disk does: close flushes the buffer), while still closing."""

    def __init__(self, real, limit, err):
        self.real, self.limit, self.err, self.n = real, limit, err, 0

    def write(self, b):
        if self.n + len(b) > self.limit:
            raise OSError(self.err, os.strerror(self.err))
        self.n += len(b)
        return self.real.write(b)

    def close(self):
        self.real.close()
        raise OSError(self.err, os.strerror(self.err))

    def __getattr__(self, name):
        return getattr(self.real, name)


@pytest.fixture
def failing_writes(monkeypatch):
    """Make the files that outfile opens fail after ``limit`` bytes with ``err`` (default ENOSPC)."""
    def install(limit=1000, err=errno.ENOSPC):
        real_open = open

        def fake_open(*a, **k):
            return _FailingFile(real_open(*a, **k), limit, err)

        monkeypatch.setattr(outfile, "open", fake_open, raising=False)

    return install


def test_success_writes_whole_file_with_usual_permissions(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_atomic(tmp_path / "a.txt", "héllo\n")
    finally:
        os.umask(old)
    assert p == tmp_path / "a.txt" and p.read_text(encoding="utf-8") == "héllo\n"
    assert _leftovers(tmp_path) == ["a.txt"]
    assert p.stat().st_mode & 0o777 == 0o644  # not mkstemp's 0600


def test_exception_midway_leaves_nothing_and_propagates_unchanged(tmp_path):
    seen = {}
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_output(tmp_path / "x.bin") as f:
            f.write(b"x" * 100_000)
            f.flush()
            seen["during"] = _leftovers(tmp_path)
            raise RuntimeError("boom")
    assert len(seen["during"]) == 1 and seen["during"][0].startswith(".x.") and seen["during"][0].endswith(
        ".bin.partial")
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("err", [errno.ENOSPC, errno.EACCES, errno.EIO])
def test_write_failing_midway_and_again_on_close(tmp_path, failing_writes, err):
    """The issue's full disk: the write fails, the cleanup's close fails again; the partial still goes,
    the error names the output, and a file that was already there keeps its content."""
    target = tmp_path / "log.mcap"
    target.write_bytes(b"the previous, complete file")
    failing_writes(limit=5000, err=err)
    with pytest.raises(OutputError) as ei:
        with atomic_output(target) as f:
            for _ in range(100):
                f.write(b"y" * 1000)
    assert ei.value.errno == err and str(ei.value).startswith(f"{target}: cannot write: ")
    assert os.strerror(err) in str(ei.value) and isinstance(ei.value, OSError)
    assert _leftovers(tmp_path) == ["log.mcap"]
    assert target.read_bytes() == b"the previous, complete file"


def test_failure_at_the_end_flush_fsync_or_rename(tmp_path, monkeypatch):
    target = tmp_path / "m.xml"

    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outfile.os, "fsync", no_space)
    with pytest.raises(OutputError, match="No space left on device"):
        write_atomic(target, "<mujoco/>")
    assert _leftovers(tmp_path) == []


def test_a_reading_error_inside_the_block_is_not_called_a_write_error(tmp_path):
    with pytest.raises(FileNotFoundError) as ei:
        with atomic_output(tmp_path / "out.mcap") as f:
            f.write(b"header")
            (tmp_path / "missing.toml").read_bytes()  # an attachment that vanished: its own error
    assert not isinstance(ei.value, OutputError)
    assert _leftovers(tmp_path) == []


def test_keyboard_interrupt_cleans_up_and_propagates(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(tmp_path / "x.bin") as f:
            f.write(b"z" * 10)
            raise KeyboardInterrupt
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("case", ["missing_dir", "is_dir", "under_file", "deeper_under_file"])
def test_bad_paths_are_one_line_errors_and_create_nothing(tmp_path, case):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    path = {"missing_dir": tmp_path / "nodir" / "x.xml", "is_dir": tmp_path / "adir",
            "under_file": tmp_path / "afile" / "x.xml", "deeper_under_file": tmp_path / "afile" / "a" / "x.xml"}[case]
    with pytest.raises(OutputError) as ei:
        write_atomic(path, "data")
    msg = str(ei.value)
    assert "\n" not in msg and str(path) in msg
    assert {"missing_dir": "does not exist", "is_dir": "is a directory", "under_file": "is not a directory",
            "deeper_under_file": "is not a directory"}[case] in msg
    assert _leftovers(tmp_path) == ["adir", "afile"] and _leftovers(tmp_path / "adir") == []


def test_output_dir_checks(tmp_path):
    (tmp_path / "afile").write_text("x")
    check_output_dir(tmp_path / "new" / "deeper")  # creatable: fine, and nothing created
    assert not (tmp_path / "new").exists()
    for bad, why in ((tmp_path / "afile", "is not a directory"), (tmp_path / "afile" / "sub", "is not a directory")):
        with pytest.raises(OutputError, match=why):
            check_output_dir(bad)
    with pytest.raises(OutputError, match="does not exist"):
        check_output_file(tmp_path / "nodir" / "f.png")


def test_read_only_directory(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        if os.access(ro, os.W_OK):  # root: permissions do not stop it; make the OS say EACCES
            real = os.open

            def deny(path, flags, *a, **k):
                if str(path).startswith(str(ro)) and flags & os.O_CREAT:
                    raise PermissionError(errno.EACCES, "Permission denied", str(path))
                return real(path, flags, *a, **k)

            monkeypatch.setattr(outfile.os, "access", lambda p, m: not str(p).startswith(str(ro)))
            monkeypatch.setattr(outfile.os, "open", deny)
        with pytest.raises(OutputError, match="not writable"):
            write_atomic(ro / "x.xml", "data")
        monkeypatch.setattr(outfile.os, "access", lambda p, m: True)  # the check passes; the OS refuses
        with pytest.raises(OutputError, match="Permission denied"):
            write_atomic(ro / "x.xml", "data")
        assert _leftovers(ro) == []
    finally:
        ro.chmod(0o755)


def test_exclusive_never_replaces(tmp_path):
    a = write_atomic(tmp_path / "log.mcap", b"first", exclusive=True)
    b = write_atomic(tmp_path / "log.mcap", b"second", exclusive=True)
    c = write_atomic(tmp_path / "log.mcap", b"third", exclusive=True)
    assert [a.name, b.name, c.name] == ["log.mcap", "log-2.mcap", "log-3.mcap"]
    assert [p.read_bytes() for p in (a, b, c)] == [b"first", b"second", b"third"]
    assert _leftovers(tmp_path) == ["log-2.mcap", "log-3.mcap", "log.mcap"]


def test_exclusive_without_hard_links(tmp_path, monkeypatch):
    def no_links(src, dst):
        raise OSError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(outfile.os, "link", no_links)
    a = write_atomic(tmp_path / "log.mcap", b"first", exclusive=True)
    b = write_atomic(tmp_path / "log.mcap", b"second", exclusive=True)
    assert (a.read_bytes(), b.read_bytes()) == (b"first", b"second") and a != b
    assert _leftovers(tmp_path) == ["log-2.mcap", "log.mcap"]


def _writer(args):
    directory, k, barrier = args
    barrier.wait()
    return str(write_atomic(os.path.join(directory, "same.mcap"), f"writer {k}\n".encode() * 2000,
                            exclusive=True))


def test_concurrent_processes_with_the_same_name_all_keep_their_file(tmp_path):
    n = 6
    ctx = multiprocessing.get_context("spawn")
    with ctx.Manager() as mgr:
        barrier = mgr.Barrier(n)
        with ctx.Pool(n) as pool:
            names = pool.map(_writer, [(str(tmp_path), k, barrier) for k in range(n)])
    assert len(set(names)) == n
    contents = sorted((tmp_path / os.path.basename(p)).read_bytes() for p in names)
    assert contents == sorted(f"writer {k}\n".encode() * 2000 for k in range(n))
    assert not [x for x in _leftovers(tmp_path) if x.endswith(".partial")]


def test_concurrent_threads_with_the_same_name(tmp_path):
    n = 16
    barrier = threading.Barrier(n)
    out = [None] * n

    def run(k):
        barrier.wait()
        out[k] = write_atomic(tmp_path / "same.mcap", f"{k}".encode() * 10_000, exclusive=True)

    threads = [threading.Thread(target=run, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(out)) == n
    assert sorted(p.read_bytes() for p in out) == sorted(f"{k}".encode() * 10_000 for k in range(n))


# -- staged_tree: several files that appear together ------------------------------------------------------------
def test_staged_tree_publishes_the_document_last(tmp_path, monkeypatch):
    order = []
    real = os.replace

    def spy(src, dst):
        order.append(os.path.relpath(dst, tmp_path))
        return real(src, dst)

    monkeypatch.setattr(outfile.os, "replace", spy)
    out = tmp_path / "rep"
    with staged_tree(out, last=("report.md",)) as stage:
        (stage / "img").mkdir()
        (stage / "report.md").write_text("# r")
        (stage / "img" / "b.png").write_bytes(b"b")
        (stage / "img" / "a.png").write_bytes(b"a")
    assert order == ["rep/img/a.png", "rep/img/b.png", "rep/report.md"]
    assert _leftovers(out) == ["img", "report.md"]


def test_staged_tree_failure_keeps_what_the_user_had(tmp_path):
    out = tmp_path / "rep"
    (out / "img").mkdir(parents=True)
    (out / "img" / "mine.png").write_bytes(b"user's")
    (out / "report.md").write_text("the old report")
    with pytest.raises(OSError):
        with staged_tree(out, last=("report.md",)) as stage:
            (stage / "img").mkdir()
            (stage / "img" / "new.png").write_bytes(b"new")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert _leftovers(out) == ["img", "report.md"] and _leftovers(out / "img") == ["mine.png"]
    assert (out / "report.md").read_text() == "the old report"


def test_staged_tree_failure_removes_the_directories_it_made(tmp_path):
    out = tmp_path / "a" / "b"
    with pytest.raises(RuntimeError):
        with staged_tree(out) as stage:
            (stage / "x").write_text("x")
            raise RuntimeError("fail")
    assert _leftovers(tmp_path) == []


@pytest.mark.skipif(not hasattr(__import__("signal"), "pthread_sigmask"), reason="signals cannot be held here")
def test_a_second_ctrl_c_during_the_cleanup_does_not_cut_it_short(tmp_path, monkeypatch):
    import signal

    real_unlink = os.unlink

    def interrupted_unlink(path):
        os.kill(os.getpid(), signal.SIGINT)  # the user presses Ctrl-C again, just as the cleanup runs
        for _ in range(1000):  # bytecodes, where Python would raise KeyboardInterrupt if the signal got through
            pass
        real_unlink(path)

    monkeypatch.setattr(outfile.os, "unlink", interrupted_unlink)
    with pytest.raises(KeyboardInterrupt):
        with atomic_output(tmp_path / "x.bin") as f:
            f.write(b"data")
            raise RuntimeError("the first failure")
    assert _leftovers(tmp_path) == [], "the cleanup finished; the signal came after it"

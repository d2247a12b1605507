"""Hostile environments for the CLI (issue 13): bad output paths, a full disk, SIGTERM and SIGINT, two runs
with the same log name. Each must give one line naming the problem, a non-zero exit status (2 for a bad
output), no traceback, no partial file, and lose nothing that was already written."""

from __future__ import annotations

import errno
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from eqcheck.cli.main import main
from eqcheck.models import outfile
from eqcheck.models.mjcf import model_format

REPO = Path(__file__).resolve().parent.parent
ARM = REPO / "models" / "seed_arm_rr.toml"
PENDULUM = REPO / "models" / "pendulum.toml"
SIMSCAPE = REPO / "tests" / "data" / "simscape" / "inverted_DataFile.m"


def _scenario(tmp_path: Path, cases: int = 1, name: str = "scen.toml") -> Path:
    text = f'model = "{PENDULUM.as_posix()}"\n[units]\nangle = "deg"\n'
    for k in range(cases):
        text += f'[[case]]\nname = "c{k}"\nq = [{30 + 10 * k}]\ngravity = true\ntau_claimed = [-2.6]\n'
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_line_error(err: str, *needles) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def _cli(argv, capsys):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _tree(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*"))


@pytest.fixture
def places(tmp_path):
    (tmp_path / "afile").write_text("I am a file")
    (tmp_path / "adir").mkdir()
    return tmp_path


# -- bad output paths ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("out,why", [("nodir/x.xml", "does not exist"), ("adir", "is a directory"),
                                     ("afile/x.xml", "is not a directory"), ("afile/a/x.xml", "is not a directory")])
def test_build_bad_output(places, capsys, out, why):
    before = _tree(places)
    rc, _, err = _cli(["build", ARM, "-o", places / out], capsys)
    assert rc == 2
    _one_line_error(err, "eqcheck build: error:", str(places / out), why)
    assert _tree(places) == before


@pytest.mark.parametrize("out", ["arm.urdf", "arm.toml", "arm.json", "arm"])
def test_build_refuses_a_name_of_another_format(places, capsys, out):
    """build writes MJCF: under a .urdf (or .toml, .json, no suffix) name it would be read back as another
    format or not at all, so the name is refused before anything is read or written (one line, exit 2)."""
    before = _tree(places)
    rc, _, err = _cli(["build", ARM, "-o", places / out], capsys)
    assert rc == 2
    _one_line_error(err, "eqcheck build: error:", f"{places / out}: --output:", "give a file name ending in .xml or .mjcf")
    assert _tree(places) == before
    # the negative control: the MJCF suffixes (any case) are written, and read back as MJCF
    for ok in ("arm.xml", "arm.MJCF"):
        rc, _, err = _cli(["build", ARM, "-o", places / ok], capsys)
        assert rc == 0 and (places / ok).is_file(), err
        assert model_format(places / ok) == "mjcf"
    with pytest.raises(SystemExit):
        main(["build", "--help"])
    assert "its name ends in .xml or .mjcf" in " ".join(capsys.readouterr().out.split())


def test_build_output_under_proc(capsys):
    if not Path("/proc/self").is_dir():
        pytest.skip("no /proc")
    rc, _, err = _cli(["build", ARM, "-o", "/proc/eqcheck-test.xml"], capsys)
    assert rc == 2
    _one_line_error(err, "/proc/eqcheck-test.xml")


@pytest.mark.parametrize("log_dir,why", [("afile", "is not a directory"), ("afile/sub", "is not a directory")])
def test_run_bad_log_dir_is_refused_before_the_simulation(places, capsys, monkeypatch, log_dir, why):
    import eqcheck.sim.check as check

    monkeypatch.setattr(check, "check_scenario", lambda *a, **k: pytest.fail("simulated before checking"))
    rc, _, err = _cli(["run", _scenario(places), "--log-dir", places / log_dir], capsys)
    assert rc == 2
    _one_line_error(err, "eqcheck run: error:", why)


def test_run_log_dir_the_os_refuses(places, capsys, monkeypatch):
    """A place the checks let through but the OS refuses (read-only file system, /proc): one line."""
    real = os.open
    target = places / "logs"

    def refuse(path, flags, *a, **k):
        if str(path).startswith(str(target)) and flags & os.O_CREAT:
            raise OSError(errno.EROFS, "Read-only file system", str(path))
        return real(path, flags, *a, **k)

    monkeypatch.setattr(outfile.os, "open", refuse)
    rc, _, err = _cli(["run", _scenario(places), "--log-dir", target, "--duration", "0.05"], capsys)
    assert rc == 2
    _one_line_error(err, "Read-only file system", str(target))
    assert _tree(target) == []


def test_plot_bad_output(places, capsys):
    rc, _, _ = _cli(["run", _scenario(places), "--log-dir", places / "logs", "--duration", "0.05"], capsys)
    assert rc in (0, 1)
    log = next((places / "logs").glob("*.mcap"))
    (places / "adir.png").mkdir()
    for out, why in (("nodir/x.png", "does not exist"), ("adir.png", "is a directory"),
                     ("afile/x.png", "is not a directory")):
        rc, _, err = _cli(["plot", log, "-o", places / out], capsys)
        assert rc == 2
        _one_line_error(err, "eqcheck plot: error:", why)
    assert not (places / "nodir").exists() and list((places / "adir.png").iterdir()) == []


def test_sweep_bad_output_and_unreachable_scheduler_create_nothing(places, capsys, monkeypatch):
    for out in ("afile", "afile/x"):
        rc, _, err = _cli(["sweep", ARM, "--samples", "50", "--verify", "0", "-o", places / out], capsys)
        assert rc == 2
        _one_line_error(err, "eqcheck sweep: error:", "is not a directory")
    distributed = pytest.importorskip("distributed")

    def unreachable(address, **k):
        raise OSError(f"Timed out trying to connect to {address} after 10 s")

    monkeypatch.setattr(distributed, "Client", unreachable)
    rc, _, err = _cli(["sweep", ARM, "--samples", "50", "--verify", "0", "-o", places / "new",
                       "--scheduler", "tcp://127.0.0.1:9"], capsys)
    assert rc == 2
    _one_line_error(err, "--scheduler")
    assert not (places / "new").exists(), "the output directory is made only once there is something to write"


def test_report_bad_output(places, capsys, monkeypatch):
    import eqcheck.sim.check as check

    monkeypatch.setattr(check, "check_scenario", lambda *a, **k: pytest.fail("ran before checking"))
    scen = _scenario(places)
    for argv, why in ((["-o", places / "afile"], "is not a directory"),
                      (["-o", places / "afile" / "r"], "is not a directory"),
                      (["-o", places / "r", "--json", places / "adir"], "is a directory"),
                      (["-o", places / "r", "--json", places / "nodir" / "x.json"], "does not exist")):
        rc, _, err = _cli(["report", scen, "--no-render", *argv], capsys)
        assert rc == 2
        _one_line_error(err, "eqcheck report: error:", why)
    assert not (places / "r").exists()


def test_import_simscape_bad_output(places, capsys):
    (places / "adir.toml").mkdir()
    (places / "b.scenario.toml").mkdir()
    for out, why in (("adir.toml", "is a directory"), ("afile/x.toml", "is not a directory"),
                     ("b.toml", "is a directory"), ("nodir/x.toml", "does not exist")):
        rc, _, err = _cli(["import-simscape", SIMSCAPE, "-o", places / out], capsys)
        assert rc == 2
        _one_line_error(err, "eqcheck import-simscape: error:", why)
    assert not (places / "b.toml").exists() and not (places / "nodir").exists()


def test_one_rule_for_output_paths(places, capsys, tmp_path):
    """-o FILE (build, import-simscape, plot, report --json): its folder must exist, none is created; an output
    folder (report -o, sweep -o, run --log-dir) is created with its parents (README, 'Output paths')."""
    for argv, name in ((["build", PENDULUM, "-o"], "x.xml"), (["import-simscape", SIMSCAPE, "-o"], "x.toml")):
        rc, _, err = _cli(argv + [places / "nodir" / name], capsys)
        _one_line_error(err, "does not exist", "nodir")
        assert rc == 2 and not (places / "nodir").exists()
        (places / "nodir").mkdir()
        rc, _, err = _cli(argv + [places / "nodir" / name], capsys)
        assert rc == 0 and (places / "nodir" / name).is_file(), err
        shutil.rmtree(places / "nodir")
    sc = _scenario(tmp_path)
    rc, _, err = _cli(["run", sc, "--duration", "0.05", "--log-dir", places / "new" / "logs"], capsys)
    assert rc in (0, 1) and len(list((places / "new" / "logs").iterdir())) == 1, err
    log = next((places / "new" / "logs").iterdir())
    rc, _, err = _cli(["plot", log, "-o", places / "nodir2" / "p.png"], capsys)
    assert rc == 2 and "does not exist" in err and not (places / "nodir2").exists()


# -- a full disk --------------------------------------------------------------------------------------------
class _FullDisk:
    """Files opened by eqcheck.models.outfile fail with ENOSPC past ``limit`` bytes, and again on close."""

    def __init__(self, real, limit):
        self.real, self.limit, self.n = real, limit, 0

    def write(self, b):
        if self.n + len(b) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.n += len(b)
        return self.real.write(b)

    def close(self):
        self.real.close()
        raise OSError(errno.ENOSPC, "No space left on device")

    def __getattr__(self, name):
        return getattr(self.real, name)


def _fill_disk(monkeypatch, limit=200 * 1024):
    real_open = open
    monkeypatch.setattr(outfile, "open", lambda *a, **k: _FullDisk(real_open(*a, **k), limit), raising=False)


def test_run_on_a_full_disk(tmp_path, capsys, monkeypatch):
    logs = tmp_path / "logs"
    logs.mkdir()
    (logs / "earlier.mcap").write_bytes(b"an earlier run's log")
    _fill_disk(monkeypatch)
    rc, _, err = _cli(["run", _scenario(tmp_path), "--log-dir", logs, "--log-every", "1", "--duration", "5"], capsys)
    assert rc == 2
    _one_line_error(err, "eqcheck run: error:", "No space left on device", str(logs))
    assert _tree(logs) == ["earlier.mcap"] and (logs / "earlier.mcap").read_bytes() == b"an earlier run's log"


def _tiny_fs(where: Path, size: str = "200k"):
    """A real tiny file system (tmpfs), where the machine allows it (root); None otherwise."""
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        return None
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)], capture_output=True)
    return where if r.returncode == 0 else None


def test_run_on_a_real_full_file_system(tmp_path):
    tiny = _tiny_fs(tmp_path / "tiny")
    if tiny is None:
        pytest.skip("no tmpfs mount here (needs root); the fault-injection test covers it")
    try:
        res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(_scenario(tmp_path)), "--log-dir",
                              str(tiny), "--log-every", "1", "--duration", "5"], capture_output=True, text=True,
                             cwd=tmp_path)
        assert res.returncode == 2, res.stderr
        _one_line_error(res.stderr, "No space left on device")
        assert _tree(tiny) == []
        assert _tree(tmp_path) == ["scen.toml", "tiny"], "nothing written into the working directory"
    finally:
        subprocess.run(["umount", str(tiny)], capture_output=True)


def test_build_on_a_full_disk_keeps_the_previous_file(tmp_path, capsys, monkeypatch):
    out = tmp_path / "arm.xml"
    assert _cli(["build", ARM, "-o", out], capsys)[0] == 0
    before = out.read_bytes()
    _fill_disk(monkeypatch, limit=100)
    rc, _, err = _cli(["build", ARM, "-o", out], capsys)
    assert rc == 2
    _one_line_error(err, "No space left on device", str(out))
    assert _tree(tmp_path) == ["arm.xml"] and out.read_bytes() == before


def test_report_on_a_full_disk_keeps_the_directory_as_it_was(tmp_path, capsys, monkeypatch):
    out = tmp_path / "rep"
    (out / "img").mkdir(parents=True)
    (out / "img" / "mine.png").write_bytes(b"the user's picture")
    (out / "report.md").write_text("an earlier report")
    _fill_disk(monkeypatch, limit=20_000)
    rc, _, err = _cli(["report", _scenario(tmp_path), "--no-render", "-o", out, "--duration", "0.1"], capsys)
    assert rc == 2
    _one_line_error(err, "No space left on device")
    assert _tree(out) == ["img", "img/mine.png", "report.md"]
    assert (out / "report.md").read_text() == "an earlier report"


def test_report_fails_before_its_markdown_leaves_no_images(tmp_path, capsys, monkeypatch):
    """The report used to leave img/ without its Markdown: now the images appear with it or not at all."""
    import eqcheck.report.write as rw

    def broken(*a, **k):
        raise OSError(errno.EIO, "Input/output error")

    monkeypatch.setattr(rw, "build_markdown", broken)
    rc, _, err = _cli(["report", _scenario(tmp_path), "--no-render", "-o", tmp_path / "rep", "--duration", "0.1"],
                      capsys)
    assert rc == 2
    _one_line_error(err, "Input/output error")
    assert not (tmp_path / "rep").exists()


def test_sweep_on_a_full_disk(tmp_path, capsys, monkeypatch):
    _fill_disk(monkeypatch, limit=1000)
    rc, _, err = _cli(["sweep", ARM, "--samples", "200", "--verify", "0", "-o", tmp_path / "sw"], capsys)
    assert rc == 2
    _one_line_error(err, "No space left on device")
    assert [p for p in _tree(tmp_path) if p.endswith(".partial")] == []


# -- signals ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sig,status,word", [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")])
def test_signal_while_writing_the_log(tmp_path, sig, status, word):
    scen = _scenario(tmp_path, cases=2)
    logs = tmp_path / "logs"
    proc = subprocess.Popen([sys.executable, "-P", "-m", "eqcheck", "run", str(scen), "--log-dir", str(logs),
                             "--log-every", "1", "--duration", "60"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        partial = None
        while time.monotonic() < deadline and proc.poll() is None:
            found = [p for p in logs.glob(".*.partial")] if logs.is_dir() else []
            if found:
                partial = found[0]
                break
            time.sleep(0.01)
        assert partial is not None, "the log was never being written"
        time.sleep(0.1)  # well into the write
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == status, err
    _one_line_error(err, word)
    assert _tree(logs) == [], "no partial file, no complete-looking log"
    assert _tree(tmp_path) == ["logs", "scen.toml"], "nothing written into the working directory"


def test_two_runs_with_the_same_stamp_both_keep_their_log(tmp_path):
    """The exists() check and the fixed .NAME.partial lost the second run's log; now both are kept."""
    code = ("import sys, time; import eqcheck.sim.mcap_log.write as w; from eqcheck.cli.main import main; "
            "w.log_name = lambda scenario, now=None: 'same.mcap'; start = float(sys.argv[1]); "
            "time.sleep(max(0.0, start - time.time())); sys.exit(main(sys.argv[2:]))")
    scen = _scenario(tmp_path)
    logs = tmp_path / "logs"
    start = time.time() + 3.0
    procs = [subprocess.Popen([sys.executable, "-P", "-c", code, repr(start), "run", str(scen), "--log-dir",
                               str(logs), "--log-every", "1", "--duration", "3", "--json"], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    outs = [p.communicate(timeout=180) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode in (0, 1), err
    assert _tree(logs) == ["same-2.mcap", "same.mcap"]
    from eqcheck.analysis.drift_log import load_log

    for name in ("same.mcap", "same-2.mcap"):
        assert load_log(logs / name).complete
    import json

    reported = sorted(Path(json.loads(out)["cases"][0]["log"]).name for out, _ in outs)
    assert reported == ["same-2.mcap", "same.mcap"], "each run names the log it wrote"


# -- smaller: a byte-order mark, a directory or a FIFO given as a file, numpy warnings -----------------------
def test_toml_with_a_byte_order_mark(tmp_path, capsys):
    (tmp_path / "bom").mkdir()
    bom = tmp_path / "bom" / PENDULUM.name
    bom.write_bytes(b"\xef\xbb\xbf" + PENDULUM.read_bytes())
    assert _cli(["build", bom, "-o", tmp_path / "a.xml"], capsys)[0] == 0
    assert _cli(["build", PENDULUM, "-o", tmp_path / "b.xml"], capsys)[0] == 0
    def body(p):  # all but the comment naming the source file
        return [ln for ln in p.read_text().splitlines() if "Built by eqcheck from" not in ln]

    assert body(tmp_path / "a.xml") == body(tmp_path / "b.xml")
    scen = _scenario(tmp_path)
    scen.write_bytes(b"\xef\xbb\xbf" + scen.read_bytes())
    rc, out, err = _cli(["run", scen, "--no-log", "--duration", "0.05"], capsys)
    assert rc in (0, 1) and err == ""


def test_a_directory_given_as_a_model_or_a_log(tmp_path, capsys):
    for d in ("m.toml", "m.xml", "m.urdf", "l.mcap"):
        (tmp_path / d).mkdir()
    for argv in (["build", tmp_path / "m.toml", "-o", tmp_path / "x.xml"],
                 ["build", tmp_path / "m.xml", "-o", tmp_path / "x.xml"],
                 ["build", tmp_path / "m.urdf", "-o", tmp_path / "x.xml"],
                 ["sweep", tmp_path / "m.xml", "-o", tmp_path / "sw"],
                 ["inspect", tmp_path / "l.mcap"], ["plot", tmp_path / "l.mcap", "-o", tmp_path / "p.png"]):
        rc, _, err = _cli(argv, capsys)
        assert rc == 2
        _one_line_error(err, "is a directory")
    scen = tmp_path / "s.toml"
    scen.write_text('model = "m.toml"\n[[case]]\nname = "a"\nq = [0]\n')
    rc, _, err = _cli(["run", scen, "--no-log"], capsys)
    assert rc == 2
    _one_line_error(err, "is a directory", "model")
    # as the model of a pose (--q), or given to run/torques without one: the directory, never "a model file"
    (tmp_path / "plain").mkdir()
    for name in ("plain", "m.urdf", "m.toml"):
        for argv in (["run", tmp_path / name, "--q", "1", "--no-log"], ["torques", tmp_path / name, "--q", "1"],
                     ["run", tmp_path / name, "--no-log"]):
            rc, out, err = _cli(argv, capsys)
            assert rc == 2 and out == "" and "model file, not a scenario" not in err and "not found" not in err
            _one_line_error(err, "is a directory")
    rc, _, err = _cli(["run", tmp_path / "missing.urdf", "--q", "1", "--no-log"], capsys)
    assert rc == 2 and "model file not found" in err, "negative control: a missing file is still 'not found'"


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_given_as_a_model_does_not_hang(tmp_path):
    for name in ("f.toml", "f.xml", "f.urdf"):
        os.mkfifo(tmp_path / name)
        res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "build", str(tmp_path / name), "-o",
                              str(tmp_path / "x.xml")], capture_output=True, text=True, timeout=60)
        assert res.returncode == 2
        _one_line_error(res.stderr, "is not a regular file")


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_diverging_run_inspected_plotted_and_reported_warns_nothing(tmp_path, capsys):
    """A 1e15 N load that the claim ignores: the claimed run diverges to float64's range; numpy used to warn
    (overflow in the residual fit and the discrete response) and the report's plot overflowed matplotlib."""
    scen = tmp_path / "far.toml"
    scen.write_text(f'model = "{ARM.as_posix()}"\n[units]\nangle = "deg"\nlength = "mm"\n[[case]]\nname = "far"\n'
                    'q = [30, 20]\ngravity = true\ntau_claimed = [1, 1]\n[[case.load]]\nbody = "link2"\n'
                    'point = [100, 0, 0]\nforce = [1e15, 0, 0]\n')
    rc, _, err = _cli(["run", scen, "--log-dir", tmp_path / "logs", "--duration", "0.5"], capsys)
    assert rc in (0, 1) and err == ""
    log = next((tmp_path / "logs").glob("*.mcap"))
    for argv in (["inspect", log], ["inspect", log, "--json"], ["plot", log, "-o", tmp_path / "p.png"],
                 ["report", scen, "--no-render", "-o", tmp_path / "rep", "--duration", "0.5"]):
        rc, _, err = _cli(argv, capsys)
        assert rc in (0, 1) and err == "", (argv, err)


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_linear_response_of_a_very_stiff_joint():
    import numpy as np

    from eqcheck.analysis.linear import continuous_response, linear_responses

    k, t = 1e160, np.array([0.0, 0.5, 1.0])  # mu t^2 = 1e160: its square overflowed in the unused series branch
    G = continuous_response(np.ones((1, 1)), np.full((1, 1), k), t)
    np.testing.assert_allclose(G[:, 0, 0], (1 - np.cos(np.sqrt(k) * t)) / k, rtol=1e-12, atol=0)
    # stepped like the simulator (Euler at h w = 5e79: unstable), without a warning, and said so
    (r,) = linear_responses(np.ones((1, 1, 1)), np.full((1, 1, 1), k), timestep=0.5, nstep=2)
    assert not r.fidelity.represented

"""The command line as a user meets it: pipes, one-pose queries, JSON summary, units and words in the text."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EQCHECK = [sys.executable, "-P", "-m", "eqcheck"]


def test_closed_pipe_exits_quietly_with_141(tmp_path):
    # the reader is gone before the first line is written (the deterministic form of `| head -1`)
    for argv in (["torques"], ["torques", "--json"], ["run", "--no-log"]):
        with open(tmp_path / "err", "w+b") as err:
            p = subprocess.Popen(EQCHECK + argv, stdout=subprocess.PIPE, stderr=err, cwd=tmp_path)
            p.stdout.close()
            rc = p.wait(timeout=120)
            err.seek(0)
            text = err.read().decode()
        assert rc == 141, (argv, rc, text)
        assert "Traceback" not in text and "BrokenPipe" not in text and "Exception ignored" not in text, text
    assert sorted(q.name for q in tmp_path.iterdir()) == ["err"]  # nothing written in the cwd


def test_head_one_through_a_shell_is_quiet(tmp_path):
    cmd = f"set -o pipefail; {' '.join(EQCHECK)} torques | head -1; echo rc=${{PIPESTATUS[0]}}"
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, cwd=tmp_path, timeout=120)
    first, rc = res.stdout.splitlines()
    assert "seed_report.toml" in first and rc in ("rc=0", "rc=141")  # 0 when all output fit the pipe first
    assert res.stderr == "", res.stderr


# -- one pose straight from a model file -------------------------------------------------------------------------

import json  # noqa: E402
import re  # noqa: E402
import shlex  # noqa: E402
import textwrap  # noqa: E402

import pytest  # noqa: E402

from arms import RR  # noqa: E402
from eqcheck import __version__  # noqa: E402
from eqcheck.cli.main import main  # noqa: E402
from eqcheck.cli.options import LOAD_CONVENTION, parse_load, parse_payload  # noqa: E402
from eqcheck.models import units  # noqa: E402

LECTURE = REPO / "models" / "lecture_planar_2r.toml"


def run_main(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def rr(tmp_path):
    (tmp_path / "rr.toml").write_text(textwrap.dedent(RR))
    return tmp_path / "rr.toml"


def test_documented_load_convention_example_gives_the_lecture_torques(capsys, monkeypatch):
    # the command printed in --help, run as printed (from the repository root, where its path points)
    monkeypatch.chdir(REPO)
    command = re.search(r"eqcheck (torques .*?)\n\s+gives", LOAD_CONVENTION.replace("\\\n", " "), re.S).group(1)
    code, out, _ = run_main(capsys, *shlex.split(command), "--json")
    assert code == 0
    tau = json.loads(out)["cases"][0]["tau_eq"]
    assert [round(t, 3) for t in tau] == [-0.115, -0.295]  # the lecture's tau = J^T f, f = (0, -1) N
    # the lecture's "the endpoint exerts f" typed without the sign flip gives the opposite torque
    code, out, _ = run_main(capsys, *shlex.split(command.replace("0:0,1,0", "0:0,-1,0")), "--json")
    assert [round(t, 3) for t in json.loads(out)["cases"][0]["tau_eq"]] == [0.115, 0.295]
    for cmd in ("run", "torques", "sweep"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        text = capsys.readouterr().out
        assert "ON the arm" in text and "world axes" in text and "--load link2:0.305,0,0:0,1,0" in text
        assert "(-0.115, -0.295) N*m" in text


def test_torques_of_a_pose_with_a_payload_in_the_model_units(capsys, rr):
    # rr.toml is in mm, g, deg: q in deg and the point in mm by default; the payload is its weight
    code, out, _ = run_main(capsys, "torques", rr, "--q", "30,-60", "--payload", "link2:300,0,0:0.7", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["version"] == __version__ and doc["scenario"] is None and doc["model"] == str(rr.resolve())
    assert doc["summary"] == {"cases": 1, "singular": 0}
    (case,) = doc["cases"]
    assert case["name"] == "rr-pose" and case["q"] == pytest.approx([0.5235987755982988, -1.0471975511965976])
    (load,) = case["loads"]
    assert load["kind"] == "payload" and load["mass"] == 0.7 and load["force"] == pytest.approx([0, -0.7 * 9.81, 0])
    # the same pose in SI units, with the weight typed as a force: the same torques
    code, out, _ = run_main(capsys, "torques", rr, "--q", "0.5235987755982988,-1.0471975511965976", "--angle-unit",
                            "rad", "--length-unit", "m", "--load", f"link2:0.3,0,0:0,{-0.7 * 9.81!r},0", "--json")
    assert json.loads(out)["cases"][0]["tau_eq"] == pytest.approx(case["tau_eq"], rel=1e-12)
    # gravity off: the payload weighs nothing
    code, out, _ = run_main(capsys, "torques", rr, "--q", "30,-60", "--payload", "link2:300,0,0:0.7", "--no-gravity",
                            "--json")
    assert json.loads(out)["cases"][0]["tau_eq"] == [0.0, 0.0]


def test_run_of_a_pose_writes_only_its_log(capsys, rr, tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, out, _ = run_main(capsys, "run", rr, "--q", "30,-60", "--load", "link1:400,0,0:1.2,-0.2,0:0,0,50",
                            "--payload", "link2:com:0.2", "--duration", "0.5", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["summary"] == {"cases": 1, "passed": 1, "failed": 0, "undecided": 0}
    assert [p.name for p in work.iterdir()] == ["logs"]
    (log,) = (work / "logs").iterdir()
    assert log.name.startswith("rr-pose-") and log.suffix == ".mcap" and doc["cases"][0]["log"] == str(Path("logs") / log.name)
    assert (tmp_path / "rr-pose").exists() is False


def test_negative_first_value_of_q_needs_no_equals_sign(capsys):
    code, out, _ = run_main(capsys, "torques", LECTURE, "--q", "-30,60", "--json")
    assert code == 0 and json.loads(out)["cases"][0]["q"] == pytest.approx([-0.5235987755982988, 1.0471975511965976])


@pytest.mark.parametrize("argv,message", [
    (["run", "{rr}"], "is a model file, not a scenario: give a scenario file, or a pose with --q"),
    (["torques", "{rr}"], "is a model file, not a scenario"),
    (["torques", "{rr}", "--q", "30"], "--q: has 1 values but the model rr.toml has 2 joints"),
    (["torques", "{rr}", "--q", "200,0"], "--q[0]: 200.0 deg is outside the limits of joint 'j1': [0, 180] deg"),
    (["torques", "{rr}", "--q", "30,x"], "--q: expected comma-separated finite numbers"),
    (["torques", "{rr}", "--q", "30,0", "--load", "link9:0,0,0:1,0,0"], "--load[0].body: unknown body or part"),
    (["torques", "{rr}", "--q", "30,0", "--load", "link2:0,0:1,0,0"], "malformed"),
    (["torques", "{rr}", "--q", "30,0", "--payload", "link2:0,0,0:-1"], "--payload: masses must be >= 0 kg, got -1"),
    (["torques", "{rr}", "--q", "30,0", "--payload", "link2:0:1:0.5"], "a mass range is for `eqcheck sweep`"),
    (["torques", "--load", "link2:com:1,0,0"], "--load: only with --q"),
    (["torques", "{rr}", "{rr}", "--q", "30,0"], "--q: give exactly one model file"),
])
def test_pose_input_errors_exit_2_with_one_line(capsys, rr, argv, message):
    code, out, err = run_main(capsys, *[a.format(rr=rr) for a in argv])
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and message in err, err


def test_json_summary_of_scenario_runs(capsys, rr, tmp_path):
    weak = tmp_path / "weak.toml"
    weak.write_text(rr.read_text().replace("rating = 1e5", "rating = 50"))
    sc = tmp_path / "sc.toml"
    sc.write_text('model = "weak.toml"\n[[case]]\nname = "saturated"\nq = [0.2, 0.2]\n'
                  '[[case]]\nname = "fine"\nq = [1.5707963267948966, 0]\ngravity = false\n')
    code, out, _ = run_main(capsys, "run", sc, "--no-log", "--json", "--duration", "0.2")
    doc = json.loads(out)
    assert code == 1 and doc["version"] == __version__ and doc["scenario"] == str(sc) and "model" not in doc
    assert doc["summary"] == {"cases": 2, "passed": 1, "failed": 1, "undecided": 0}
    code, out, _ = run_main(capsys, "torques", sc, sc, "--json")
    doc = json.loads(out)
    assert doc["scenario"] == [str(sc), str(sc)] and doc["summary"]["cases"] == 4


def test_load_and_payload_forms_parse_alike():
    assert parse_load("link2:0.3,0,0:0,1,0") == parse_load("link2:0,1,0@0.3,0,0") == (
        "link2", (0.3, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0))
    assert parse_load("link2:0.3,0,0:0,1,0:0,0,2") == parse_load("link2:0,1,0,0,0,2@0.3,0,0")
    assert parse_load("link2:com:0,1,0") == parse_load("link2:0,1,0") == ("link2", None, (0.0, 1.0, 0.0), (0.0,) * 3)
    assert parse_load("Assem1-1:Part:2:1,2,3:4,5,6").body == "Assem1-1:Part:2"  # ':' inside a name
    assert parse_payload("link2:0.3,0,0:0.5") == parse_payload("link2:0.5@0.3,0,0") == ("link2", (0.3, 0.0, 0.0), (0.5,))
    assert parse_payload("link2:0:1:0.5", ranges=True).masses == (0.0, 0.5, 1.0)
    assert parse_payload("link2:1,0,0:0:1:0.5", ranges=True) == parse_payload("link2:0:1:0.5@1,0,0", ranges=True)


def test_sweep_defaults_to_the_model_units_and_lists_exactly_the_accepted_units(capsys, tmp_path):
    seed = REPO / "models" / "seed_arm_rr.toml"  # mm and deg
    docs = []
    for extra in ([], ["--length-unit", "mm", "--angle-unit", "deg"], ["--length-unit", "m"]):
        code, out, err = run_main(capsys, "sweep", seed, "--grid", "joint1=0:90:45", "--payload", "link2:200,0,0:1",
                                  "--verify", "0", "--json", "-o", tmp_path / "out", *extra)
        docs.append((json.loads(out), err))
    (mine, err0), (explicit, _), (metres, err_m) = docs
    assert mine["payload"]["point"] == pytest.approx([0.2, 0, 0.0291]) and err0 == ""  # link2's frame sits at z 29.1 mm
    assert mine["units"]["length"] == "mm" and mine["worst"] == explicit["worst"]
    assert [a for a in mine["worst"][0]["q"]] == [0.0, 0.0] and mine["npose"] == 3  # 0, 45, 90 deg
    # 200 read as metres: a warning on stderr and in the JSON, the sweep still runs
    assert metres["payload"]["point"] == pytest.approx([200, 0, 0.0291])
    assert "far beyond the arm" in err_m and metres["warnings"] and "far beyond the arm" in metres["warnings"][0]
    # the units --help lists are the ones accepted: tests/test_plots.py::test_sweep_help_lists_the_units_it_accepts
    # (the UNIT line); the options' choices are the unit tables
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert f"{{{','.join(sorted(units.LENGTH))}}}" in text and f"{{{','.join(sorted(units.ANGLE))}}}" in text


# -- progress on a terminal only ----------------------------------------------------------------------------------

def run_with_stderr_on_a_terminal(argv, cwd):
    """Run eqcheck with stderr on a pseudo-terminal (stdout a pipe); return (exit status, stdout, terminal text)."""
    import os
    import pty

    master, slave = pty.openpty()
    import fcntl
    import struct
    import termios

    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # a terminal 100 columns wide
    try:
        p = subprocess.Popen(EQCHECK + [str(a) for a in argv], stdout=subprocess.PIPE, stderr=slave, cwd=cwd)
        os.close(slave)
        seen = b""
        while True:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            seen += chunk
        out = p.stdout.read().decode()
        return p.wait(timeout=120), out, seen.decode(errors="replace")
    finally:
        os.close(master)


def test_progress_on_a_terminal_and_never_in_a_pipe(rr, tmp_path):
    sc = tmp_path / "sc.toml"
    sc.write_text('model = "rr.toml"\n[check]\nduration = 0.2\n[[case]]\nname = "a"\nq = [0.3, 0.2]\n'
                  '[[case]]\nname = "b"\nq = [1.2, -0.4]\n')
    report = ["report", sc, "-o", tmp_path / "rep", "--no-render"]
    code, out, tty = run_with_stderr_on_a_terminal(report, tmp_path)
    assert code == 0 and "wrote" in out and "\r" not in out  # stdout stays clean
    assert "report" in tty and "drift plot" in tty and "%" in tty, tty
    res = subprocess.run(EQCHECK + [str(a) for a in report], capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0 and res.stderr == ""  # a pipe: nothing
    sweep = ["sweep", rr, "--grid", "j1=0:90:30", "--verify", "1", "--duration", "0.2", "-o", tmp_path / "sw"]
    code, out, tty = run_with_stderr_on_a_terminal(sweep, tmp_path)
    assert "sweep: writing" in tty and "sweep.png" in tty and "verifying the 1 worst poses in MuJoCo" in tty, tty
    res = subprocess.run(EQCHECK + [str(a) for a in sweep], capture_output=True, text=True, cwd=tmp_path)
    assert res.stderr == ""


def test_run_summary_counts_each_verdict():
    from eqcheck.cli.main import run_summary

    # with the per-case verdict field ("pass" | "fail" | "undecided") it is what counts; without it, "passed"
    cases = [{"passed": True, "verdict": "pass"}, {"passed": False, "verdict": "undecided"},
             {"passed": False, "verdict": "fail"}, {"passed": True}, {"passed": False}]
    assert run_summary(cases) == {"cases": 5, "passed": 2, "failed": 2, "undecided": 1}
    assert run_summary([]) == {"cases": 0, "passed": 0, "failed": 0, "undecided": 0}


def test_the_program_freezes_its_objects_before_it_exits_a_call_does_not(capsys, monkeypatch):
    """`main()` as the program (argv None: the console script) freezes the objects for the exit (`gc.freeze`);
    `main(argv)` called from Python (as here, and by users' scripts) leaves the collector as it was: the
    negative control. Both give the same output."""
    import gc

    from eqcheck.cli.main import main

    gc.unfreeze()
    try:
        argv = ["torques", str(LECTURE), "--q", "30,45", "--json"]
        assert main(argv) == 0 and gc.get_freeze_count() == 0
        called = capsys.readouterr().out
        monkeypatch.setattr(sys, "argv", ["eqcheck", *argv])
        assert main() == 0 and gc.get_freeze_count() > 0
        assert capsys.readouterr().out == called
    finally:
        gc.unfreeze()


def test_every_command_runs_openblas_on_one_thread_unless_the_user_chose(tmp_path):
    """Before numpy is imported, every command (the sweep too) asks OpenBLAS for one thread; a user's own
    setting is kept (negative control)."""
    code = ("import os; from eqcheck.cli.main import main; "
            "print(main(['sweep', 'missing.toml', '-o', 'out']), os.environ.get('OPENBLAS_NUM_THREADS'))")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    for given, want in ((None, "1"), ("2", "2")):
        res = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, cwd=tmp_path,
                             env=env if given is None else dict(env, OPENBLAS_NUM_THREADS=given))
        assert res.stdout.split() == ["2", want], res.stdout + res.stderr

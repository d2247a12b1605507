"""Terminal text: every figure with its unit, in the scenario's units; what the check switched off is said."""

from __future__ import annotations

import json
import re
import textwrap

import pytest

from arms import PR, RR
from eqcheck.cli.main import main
from eqcheck.models.scenario import load_scenario
from eqcheck.report.format import fg, fgvec, fquantity
from eqcheck.report.tables import case_table, torque_table
from eqcheck.sim.check import analytic_only, check_scenario

NUMBER = r"-?(?:\d+(?:\.\d+)?|\.\d+)(?:e[-+]?\d+)?"


@pytest.fixture
def arms(tmp_path):
    (tmp_path / "weak.toml").write_text(textwrap.dedent(RR).replace("rating = 1e5", "rating = 50"))
    (tmp_path / "pr.toml").write_text(textwrap.dedent(PR))
    (tmp_path / "sc.toml").write_text(textwrap.dedent("""
        model = "weak.toml"
        [units]
        length = "mm"
        angle = "deg"
        [[case]]
        name = "saturated"
        q = [10, 10]
        tau_claimed = [100, 50]
        [[case]]
        name = "pr"
        model = "pr.toml"
        q = [100, 30]
        tau_claimed = [0.1, 300]
        [[case.load]]
        body = "arm"
        point = [200, 0, 0]
        force = [0, -1, 0]
        moment = [0, 0, 20]
        [[case.payload]]
        body = "arm"
        point = [300, 0, 0]
        mass = 0.1
        """))
    return tmp_path


UNIT = r"(?:N\*[a-z]+|N|deg|rad|mm|cm|m|in|ft|s|kg|rel\.|1/s)(?=[\s;,)\]:]|$)"


def figures_without_unit(line: str) -> list[str]:
    """Numbers and [lists] in ``line`` that no unit follows ('[1, 2] N*mm', '[1 N, 2 N*mm]', '5 deg', '-50..50 N')."""
    bare = []
    for m in re.finditer(rf"\[[^\]]*\]|{NUMBER}\.\.{NUMBER}|{NUMBER}", line):
        token, before, after = m.group(0), line[:m.start()], line[m.end():]
        if token.startswith("["):
            inner = [x.strip() for x in token[1:-1].split(",")]
            if all(re.fullmatch(rf"{NUMBER} {UNIT}", x) for x in inner) or re.match(rf" {UNIT}", after):
                continue
        elif (before.count("[") > before.count("]")  # inside a list: checked as a whole
              or re.search(r"[A-Za-z_]$", before) or re.match(r"[A-Za-z_]", after)  # part of a name: ex1-p5, j1
              or re.match(rf" {UNIT}", after)):
            continue
        bare.append(token)
    return bare


def test_run_text_gives_every_figure_its_unit_in_the_scenario_units(arms):
    sc = load_scenario(arms / "sc.toml")
    text = case_table(sc, check_scenario(sc))
    sat = text.split("FAIL  saturated")[1].split("  pr   ")[0]
    # the drift in deg with the joint where it is, the tolerance in deg and as given (rad); torques N*mm
    assert re.search(rf"drift        max {NUMBER} deg \(j\d\) \(tolerance 5.73e-05 deg = 1e-06 rad\) over 2 s; "
                     rf"resolution \[{NUMBER}, {NUMBER}\] N\*mm", sat), sat
    # the saturation message in the table's N*mm (the motor rating 50 N*mm of the CAD file), not N*m
    assert "saturated: joint j1 needs 2059.4 N*mm (2059.4 N*mm at the motor), motor rating -50..50 N*mm" in sat
    assert "N*m " not in sat and "N*m," not in sat and "N*m)" not in sat
    assert re.search(rf"off by \[{NUMBER}, {NUMBER}\] N\*mm; max drift {NUMBER} deg \(j\d\)", sat), sat
    assert re.search(rf"reason       drift {NUMBER} deg \(j\d\) exceeds the tolerance 5.73e-05 deg = 1e-06 rad", sat)
    # a prismatic-revolute arm: each figure with its own unit
    pr = text.split("  pr   ")[1]
    assert "q = [100 mm, 30 deg]" in pr
    assert re.search(rf"tau_eq       \[{NUMBER} N, {NUMBER} N\*mm\]", pr), pr
    assert "(tolerance 5.73e-05 deg, 0.001 mm = 1e-06 rad, m)" in pr
    assert re.search(rf"resolution \[{NUMBER} N, {NUMBER} N\*mm\]", pr), pr
    assert re.search(rf"max drift {NUMBER} deg \(hinge\), {NUMBER} mm \(slide\)", pr), pr
    # the loads: a force with its couple, and the payload as a payload with its weight
    assert "load on arm at [200, 0, 0] mm (its frame): force [0, -1, 0] N, couple [0, 0, 20] N*mm" in pr
    assert "payload 0.1 kg on arm at [300, 0, 0] mm (its frame): weight [0, -0.981, 0] N" in pr
    for line in text.splitlines():
        if line.startswith(("  drift", "  claimed", "  reason", "  tau_eq", "  load", "  payload", "PASS", "FAIL")):
            assert figures_without_unit(line) == [], line


def test_the_markdown_report_gives_saturation_in_the_tables_units(arms):
    """The report's verdict cell renders the run's Saturation as the terminal table does (one function), in the
    N*mm of the scenario's torque columns; negative control: the SI message the verdict holds is not there."""
    from eqcheck.report.markdown import Entry, build_markdown

    sc = load_scenario(arms / "sc.toml")
    results = check_scenario(sc)
    doc = build_markdown([Entry(sc, results)])
    sat = "saturated: joint j1 needs 2059.4 N*mm (2059.4 N*mm at the motor), motor rating -50..50 N*mm"
    assert sat in case_table(sc, results) and sat.replace("*", "\\*") in doc  # (Markdown escapes *)
    si = results[0].analytic.saturated[0]
    assert "N*m " in si and si in results[0].analytic.verdict.reasons
    assert si.replace("*", "\\*") not in doc


def test_torques_text_gives_every_figure_its_unit(arms):
    sc = load_scenario(arms / "sc.toml")
    text = torque_table(sc, analytic_only(sc))
    assert "reaction at j1: force [" in text and re.search(r"moment \[[^\]]*\] N\*mm", text)
    for line in text.splitlines():
        if line.startswith(("  tau_eq", "  MuJoCo", "  claimed", "  reaction", "  load", "  payload")):
            assert figures_without_unit(line) == [], line


UPRIGHT_HELD = """
<mujoco model="held">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <geom name="floor" type="plane" size="1 1 0.1" pos="0 0 -0.5"/>
    <body name="r1">
      <joint name="q1" type="hinge" axis="0 1 0" damping="0.5" range="-90 90" limited="true"/>
      <inertial pos="0 0 0.05" mass="0.1" diaginertia="8.33333e-05 8.33333e-05 1e-07"/>
      <body name="r2" pos="0 0 0.1">
        <joint name="q2" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0.05" mass="0.1" diaginertia="8.33333e-05 8.33333e-05 1e-07"/>
      </body>
    </body>
  </worldbody>
  <actuator><position name="servo1" joint="q1" kp="50"/><motor name="m2" joint="q2"/></actuator>
</mujoco>
"""


def test_what_was_switched_off_is_in_the_text(tmp_path, capsys):
    (tmp_path / "held.xml").write_text(UPRIGHT_HELD)
    code = main(["torques", str(tmp_path / "held.xml"), "--q", "0.2,-0.1"])
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if "switched off for the check:" in ln)
    for what in ("joint limits", "joint damping", "contacts (1 geoms)", "position actuator servo1 (run as a torque motor)"):
        assert what in line, line
    assert code == 0
    main(["run", str(tmp_path / "held.xml"), "--q", "0.2,-0.1", "--duration", "0.2", "--no-log"])
    assert line in capsys.readouterr().out
    main(["torques", str(tmp_path / "held.xml"), "--q", "0.2,-0.1", "--json"])
    case = json.loads(capsys.readouterr().out)["cases"][0]
    assert case["switched_off"] == ["position actuator servo1 (run as a torque motor)", "joint limits",
                                    "joint damping", "contacts (1 geoms)"]
    # negative control: a CAD arm without limits has nothing switched off, and the text says nothing of it
    (tmp_path / "free.toml").write_text(textwrap.dedent(RR).replace("lower = 0\nupper = 180\n", "")
                                        .replace("lower = -90\nupper = 90\n", ""))
    main(["torques", str(tmp_path / "free.toml"), "--q", "10,10"])
    assert "switched off" not in capsys.readouterr().out


def test_inspect_gives_si_units_on_every_figure(arms, capsys):
    from eqcheck.analysis.drift_analysis import summarize
    from eqcheck.analysis.drift_log import load_log
    from eqcheck.cli.logs import format_inspect
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(arms / "sc.toml")
    log = load_log(write_log(check_scenario(sc), scenario=sc, log_dir=arms / "logs"))
    text = format_inspect(log, summarize(log))
    assert "tolerance 1e-06 rad" in text and "tolerance 1e-06 m, rad" in text
    assert re.search(rf"off by \[{NUMBER}, {NUMBER}\] N\*m: ", text)
    assert re.search(rf"drift {NUMBER} rad exceeds tolerance 1e-06 rad \(largest at j\d\)", text)
    assert "saturated: joint j1 needs 2.0594 N*m (2.0594 N*m at the motor), motor rating -0.05..0.05 N*m" in text


def test_the_one_formatter():
    assert fg(None) == "\u2013" and fg(None, missing="n/a") == "n/a"
    assert fg(float("nan")) == "n/a" and fg(float("inf")) == "inf" and fg(-float("inf")) == "-inf"
    assert fg(-0.0) == "0" and fg(-1e-20, 3) == "-1e-20" and fg(1234.5678, 6) == "1234.57"
    assert fgvec([1.0, None, -0.0]) == "[1, n/a, 0]"
    assert fquantity([1.0, 2.0], ["N*mm", "N*mm"]) == "[1, 2] N*mm"
    assert fquantity([1.0, 2.0], ["N", "N*mm"]) == "[1 N, 2 N*mm]"
    assert fquantity([0.0, -9.81, 0.0], "N", 4) == "[0, -9.81, 0] N"
    assert fquantity(2.5, "s") == "2.5 s"


def test_the_unit_check_sees_a_bare_figure():
    """Negative control of `figures_without_unit`: the old drift line (issue 14) has three bare figures."""
    old = "  drift        max 223 (tolerance 1e-06) over 2 s; resolution [4.7e-06, 3.8e-06]"
    assert figures_without_unit(old) == ["223", "1e-06", "[4.7e-06, 3.8e-06]"]
    assert figures_without_unit("  reason       saturated: joint j1 needs 2.3 (2.3 at the motor), motor rating "
                                "-0.05..0.05") == ["2.3", "2.3", "-0.05..0.05"]

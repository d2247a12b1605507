"""What the model's actuators can do to a verdict: a joint's actuator force range (``actuatorfrcrange``)
clamps the applied torque like a motor's rating, and is a saturation; actuators that are not torque
motors (servos, integrators, plugins) run as torque motors, and second actuators on a driven joint are
switched off with a true note. A hanging rod of 1 kg at 0.5 m: tau_eq = m g l sin q in closed form."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import load_scenario
from eqcheck.sim.check import controls_for, joint_effort, prepare_cases, run_prepared
from eqcheck.sim.model import prepare

Q = 0.5236
TAU = 1.0 * 9.81 * 0.5 * math.sin(Q)  # N m: the rod's tau_eq, closed form

ROD = """<mujoco model="rod">
  <option gravity="0 0 -9.81"/>
  {extension}
  <worldbody>
    <body name="rod">
      <joint name="j1" type="{kind}" axis="{axis}" {joint}/>
      <inertial pos="0 0 -0.5" mass="1" diaginertia="0.01 0.01 0.01"/>
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"""


def rod(tmp_path: Path, actuators: str, *, joint: str = "", extension: str = "", slide: bool = False) -> Path:
    """The rod's MJCF (a hinge about y, or with ``slide`` a slide along the tilted axis that gravity pulls
    with m g sin Q) and a scenario with one case at q = Q (0 for the slide); returns the scenario."""
    axis = f"{math.cos(Q):.17g} 0 {math.sin(Q):.17g}" if slide else "0 1 0"
    (tmp_path / "m.xml").write_text(ROD.format(kind="slide" if slide else "hinge", axis=axis, joint=joint,
                                               extension=extension, actuators=actuators))
    (tmp_path / "s.toml").write_text(f'model = "m.xml"\n[[case]]\nname = "c"\nq = [{0.0 if slide else Q}]\n')
    return tmp_path / "s.toml"


def check(scenario: Path, claimed=None):
    """The check's result for the scenario's case, with ``claimed`` torques (or none)."""
    sc = load_scenario(scenario)
    case = sc.cases[0]
    arm = sc.arm(case)
    cm = prepare(arm, path=case.model_path, timestep=case.timestep)
    if claimed is not None:
        case = dataclasses.replace(case, tau_claimed=tuple(map(float, claimed)))
    return run_prepared(prepare_cases([case], arm, cm))[0]


def reasons(run) -> list[str]:
    return [r for r in run.verdict.reasons if r.startswith("saturated")]


# -- a joint's actuatorfrcrange is a saturation (A2) ----------------------------------------------------


@pytest.mark.parametrize("gear, slide", [(1.0, False), (-2.5, False), (4.0, True)])
def test_joint_actuator_force_range_is_a_saturation(tmp_path, gear, slide):
    """The joint's range exactly tau_eq: MuJoCo clamps a 22 % larger claim to tau_eq and the rod does not
    move (the drift alone would pass it), the check fails it as saturated; tau_eq itself passes. The limit
    is at the joint, whatever the gear."""
    tau = 9.81 * math.sin(Q) if slide else TAU
    s = rod(tmp_path, f'<motor name="m1" joint="j1" gear="{gear}"/>', joint=f'actuatorfrcrange="{-tau!r} {tau!r}"',
            slide=slide)
    r = check(s, claimed=[1.22 * tau])
    assert r.passed and not reasons(r.analytic), r.analytic.verdict.reasons
    np.testing.assert_allclose(r.tau_eq, [tau], rtol=1e-12)
    assert r.claimed.verdict.max_drift <= r.case.tolerance, "MuJoCo clamps the claim: the drift cannot show it"
    assert not r.claimed.passed
    (sat,) = r.claimed.saturation
    assert sat.what == "joint force limit" and sat.limit == (-tau, tau) and sat.tau == pytest.approx(1.22 * tau)
    assert "actuatorfrcrange" in str(sat) and f"needs {1.22 * tau:.6g} " in str(sat)
    note = next(n for n in r.notes if "actuatorfrcrange" in n)
    assert "saturated" in note and "drift shows it" not in note
    # the negative control: the same claim without the joint's range moves the rod and fails by its drift
    s = rod(tmp_path, f'<motor name="m1" joint="j1" gear="{gear}"/>', slide=slide)
    r = check(s, claimed=[1.22 * tau])
    assert not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance and not r.claimed.saturation
    assert not [n for n in r.notes if "actuatorfrcrange" in n]


def test_analytic_torque_beyond_the_joint_range_fails_as_saturated(tmp_path):
    s = rod(tmp_path, '<motor name="m1" joint="j1"/>', joint='actuatorfrcrange="-1 1"')
    r = check(s)
    assert not r.passed
    assert reasons(r.analytic) == [f"saturated: joint j1 needs {TAU:.6g} N*m, the joint's actuator force limit "
                                   "(actuatorfrcrange) -1..1 N*m"]
    # within a wider range: no saturation (the control)
    r = check(rod(tmp_path, '<motor name="m1" joint="j1"/>', joint='actuatorfrcrange="-3 3"'))
    assert r.passed and not r.analytic.saturation


def test_joint_effort_equals_mujoco_with_the_joint_range(tmp_path):
    """The effort the check records is MuJoCo's qfrc_actuator: clamped by the joint's range, and also
    when the actuator's own forcerange clamps first."""
    for act, joint in (('<motor name="m1" joint="j1" gear="2"/>', 'actuatorfrcrange="-1 1.5"'),
                       ('<motor name="m1" joint="j1" gear="2" forcerange="-0.5 0.5"/>', 'actuatorfrcrange="-1 1.5"')):
        sc = load_scenario(rod(tmp_path, act, joint=joint))
        arm = sc.arm(sc.cases[0])
        cm = prepare(arm, path=sc.cases[0].model_path)
        for tau in (-3.0, -0.8, 0.3, 1.2, 2.0):
            ctrl, _ = controls_for(cm, np.array([tau]))
            d = mujoco.MjData(cm.model)
            d.ctrl[:] = ctrl
            mujoco.mj_forward(cm.model, d)
            np.testing.assert_allclose(joint_effort(cm, ctrl), d.qfrc_actuator, rtol=1e-14)


# -- actuators that are not torque motors run as motors: plugins (A5), activation state (C1) --------------

PID_INSTANCE = ('<extension><plugin plugin="mujoco.pid"><instance name="pid1"><config key="kp" value="500"/>'
                '</instance></plugin></extension>',
                '<plugin name="m1" joint="j1" plugin="mujoco.pid" instance="pid1"/>')
PID_INLINE = ('<extension><plugin plugin="mujoco.pid"/></extension>',
              '<plugin name="m1" joint="j1" plugin="mujoco.pid" actdim="1"><config key="kp" value="500"/>'
              '<config key="ki" value="40"/></plugin>')


def held(xml: Path, ctrl: float, seconds: float = 0.5) -> float:
    """The largest |q - Q| of the rod as the file says (nothing switched off) under constant ``ctrl``, rad."""
    m = mujoco.MjModel.from_xml_path(str(xml))
    d = mujoco.MjData(m)
    d.qpos[0] = Q
    d.ctrl[:] = ctrl
    drift = 0.0
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        drift = max(drift, abs(d.qpos[0] - Q))
    return drift


@pytest.mark.parametrize("extension, actuator", [PID_INSTANCE, PID_INLINE], ids=["instance", "inline"])
def test_plugin_actuator_runs_as_a_torque_motor(tmp_path, extension, actuator):
    """A PID plugin reads the control as a setpoint: as written, the exact torque as control moves the rod (the
    control); in the check the plugin is removed, tau_eq holds and a 1 % wrong claim fails by its drift."""
    s = rod(tmp_path, actuator, extension=extension)
    assert held(tmp_path / "m.xml", TAU) > 0.1, "control: the PID plugin does not apply the control as a torque"
    r = check(s, claimed=[1.01 * TAU])
    assert r.passed, r.analytic.verdict.reasons
    assert not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    label, note = r.switched_off[0]
    assert label == "plugin mujoco.pid actuator m1 (run as a torque motor)"
    assert "driven by plugin mujoco.pid" in note and "torque motor" in note
    cm = prepare(load_arm(tmp_path / "m.xml"), path=tmp_path / "m.xml")
    assert cm.model.nplugin == 0 and cm.model.na == 0 and list(cm.model.actuator_plugin) == [-1]


def test_disabled_actuator_groups_are_enabled_with_a_note(tmp_path):
    """actuatorgroupdisable: as written the motor of group 2 applies nothing (the rod falls: the control); in
    the check its group is enabled, tau_eq holds, a 1 % wrong claim fails, and the note says so."""
    s = rod(tmp_path, '<motor name="m1" joint="j1" group="2"/>', extension='<option actuatorgroupdisable="0 2"/>')
    assert held(tmp_path / "m.xml", TAU) > 0.1, "control: a disabled group applies no force"
    r = check(s, claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    assert "the model disables actuator groups [0, 2] (actuatorgroupdisable): enabled for the check" in " ".join(r.notes)
    assert not [n for n in check(rod(tmp_path, '<motor name="m1" joint="j1" group="2"/>')).notes if "group" in n]


def test_sleeping_is_switched_off(tmp_path):
    """MuJoCo's sleeping freezes a tree whose velocity stays below sleep_tolerance: the rod without a motor,
    100 % off, stops after a few mrad (the control); the check switches it off and says so, and a 1 % wrong
    claim fails by its drift."""
    option = '<option sleep_tolerance="100"><flag sleep="enable"/></option>'
    rod(tmp_path, "", extension=option)
    assert held(tmp_path / "m.xml", 0.0, seconds=2.0) < 0.01, "control: the sleeping rod stops drifting"
    r = check(rod(tmp_path, '<motor name="m1" joint="j1"/>', extension=option), claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    assert "sleeping" in [label for label, _ in r.switched_off]
    cm = prepare(load_arm(tmp_path / "m.xml"), path=tmp_path / "m.xml")
    assert not cm.model.opt.enableflags & int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    assert "sleeping" not in [label for label, _ in check(rod(tmp_path, '<motor name="m1" joint="j1"/>')).switched_off]


def test_a_plugin_the_check_cannot_remove_is_one_line(tmp_path, monkeypatch, capsys):
    """If MuJoCo cannot compile the model once the plugin is off, the check refuses it naming the actuator and
    the plugin (exit 2), never runs it as written."""
    import eqcheck.sim.model as sim_model
    from eqcheck.cli.main import main

    s = rod(tmp_path, PID_INSTANCE[1], extension=PID_INSTANCE[0])
    monkeypatch.setattr(sim_model, "_remove_plugins", lambda spec, plugged: None)
    assert main(["run", str(s), "--no-log"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "actuator m1 was driven by plugin mujoco.pid" in err, err


@pytest.mark.parametrize("actuators, label, joint", [
    ('<intvelocity name="m1" joint="j1" kp="300" actrange="-3 3"/>', "integrator actuator m1 (run as a torque motor)", ""),
    ('<general name="m1" joint="j1" dyntype="filter" dynprm="0.05" actlimited="true" actrange="-5 5" actearly="true"/>',
     "filtered actuator m1 (run as a torque motor)", ""),
    ('<motor name="m1" joint="j1"/><intvelocity name="m2" joint="j1" kp="300" actrange="-3 3"/>',
     "actuator m2 (second actuator on joint j1)", ""),
    # a position servo whose control range is its joint's (inheritrange): not a torque rating
    ('<position name="m1" joint="j1" kp="300" inheritrange="1"/>', "position actuator m1 (run as a torque motor)",
     'range="-60 60"'),  # degrees, the MJCF default
])
def test_actuators_with_activation_state_run_as_motors(tmp_path, capsys, actuators, label, joint):
    """An activation range (actrange) without dynamics fails MuJoCo's compile: converting an integrating or
    filtered actuator to a motor clears it (and a control range inherited from the joint's). tau_eq holds, a
    1 % wrong claim fails, and `torques` works."""
    from eqcheck.cli.main import main

    s = rod(tmp_path, actuators, joint=joint)
    r = check(s, claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    assert label in [lab for lab, _ in r.switched_off]
    assert prepare(load_arm(tmp_path / "m.xml"), path=tmp_path / "m.xml").model.na == 0
    assert main(["torques", str(s)]) == 0
    capsys.readouterr()


# -- a second actuator on a driven joint is named as such (B2) ------------------------------------------


@pytest.mark.parametrize("second", ['<position name="x" joint="j1" kp="500"/>', '<velocity name="x" joint="j1" kv="100"/>',
                                    '<damper name="x" joint="j1" kv="100" ctrlrange="0 1"/>',
                                    '<motor name="x" joint="j1" gear="2"/>', '<motor name="x" jointinparent="j1"/>'])
def test_second_actuator_on_a_driven_joint_is_named_so(tmp_path, second):
    r = check(rod(tmp_path, '<motor name="m1" joint="j1"/>' + second), claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    assert r.switched_off == (("actuator x (second actuator on joint j1)",
                               "actuator x is a second actuator on joint j1 (driven by m1): switched off for the check"),)
    assert not [n for n in r.notes if "drives no joint" in n or "not the driver" in n]


def test_a_jointinparent_motor_drives_its_joint(tmp_path):
    """For a hinge, MuJoCo's jointinparent transmission is the joint's: the motor drives it (no motor added,
    nothing switched off), tau_eq holds and a 1 % wrong claim fails."""
    r = check(rod(tmp_path, '<general name="m1" jointinparent="j1" gear="2"/>'), claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed and r.claimed.verdict.max_drift > r.case.tolerance
    assert r.switched_off == () and not [n for n in r.notes if "no actuator" in n], r.notes


def test_an_actuator_on_a_site_says_what_it_acts_on(tmp_path):
    xml = ROD.format(kind="hinge", axis="0 1 0", joint="", extension="", actuators=
                     '<motor name="m1" joint="j1"/><motor name="s1" site="tip" gear="0 0 0 0 1 0"/>')
    (tmp_path / "m.xml").write_text(xml.replace('<inertial', '<site name="tip" pos="0 0 -0.5"/><inertial'))
    (tmp_path / "s.toml").write_text(f'model = "m.xml"\n[[case]]\nname = "c"\nq = [{Q}]\n')
    r = check(tmp_path / "s.toml", claimed=[1.01 * TAU])
    assert r.passed and not r.claimed.passed
    assert r.switched_off == (("actuator s1 (drives no joint of the arm)",
                               "actuator s1 acts on site tip, not on a joint of the arm: switched off for the check"),)
    # the negative control: one actuator, nothing switched off
    assert check(rod(tmp_path, '<motor name="m1" joint="j1"/>')).switched_off == ()


# -- the model's own timestep is replaced with a note (B8) ----------------------------------------------


@pytest.mark.parametrize("option, override, noted", [
    ('<option timestep="0.005"/>', None, "the model's timestep 0.005 s (<option timestep>) is replaced by the "
                                         "check's 0.001 s (set it with the scenario's [check] timestep or --timestep)"),
    ('<option timestep="0.002"/>', None, "the model's timestep 0.002 s"),  # MuJoCo's default, but the file says it
    ('<option timestep="0.005"/>', 0.005, None),  # the check's timestep is the model's: nothing replaced
    ('', None, None),  # the file sets none (MuJoCo's default 0.002 s is not the model's choice)
])
def test_the_models_timestep_replaced_is_noted(tmp_path, option, override, noted):
    s = rod(tmp_path, '<motor name="m1" joint="j1"/>', extension=option)
    sc = load_scenario(s, overrides={"timestep": override} if override else None)
    case = sc.cases[0]
    cm = prepare(sc.arm(case), path=case.model_path, timestep=case.timestep)
    assert cm.model.opt.timestep == (override or 0.001)
    said = [n for n in cm.notes if "timestep" in n]
    assert (said[0].startswith(noted) and len(said) == 1) if noted else not said, said


@pytest.mark.parametrize("included, noted", [
    ('<option timestep="0.002"/>', True),  # MuJoCo's default value, written in an included file
    ('<size memory="1M"/>', False),  # negative control: the included file sets no timestep
])
def test_a_timestep_in_an_included_file_is_the_models_too(tmp_path, included, noted):
    (tmp_path / "options.xml").write_text(f"<mujoco>{included}</mujoco>")
    s = rod(tmp_path, '<motor name="m1" joint="j1"/>', extension='<include file="options.xml"/>')
    case = load_scenario(s).cases[0]
    cm = prepare(load_scenario(s).arm(case), path=case.model_path, timestep=case.timestep)
    said = [n for n in cm.notes if "timestep" in n]
    assert (len(said) == 1 and said[0].startswith("the model's timestep 0.002 s")) if noted else not said, said


# -- the arm's motor rating is what MuJoCo's clamps let the check's motor apply -------------------------


@pytest.mark.parametrize("actuator, joint, capacity", [
    ('<motor name="m1" joint="j1" gear="2" ctrlrange="-1.5 1.5"/>', "", 3.0),
    ('<general name="m1" joint="j1" gainprm="3" ctrlrange="-1 1"/>', "", 3.0),  # the gain counts
    ('<motor name="m1" joint="j1" gear="-2" ctrlrange="-5 5" forcerange="-0.7 0.7"/>', "", 1.4),
    ('<motor name="m1" joint="j1" gear="3" ctrlrange="-1 1"/>', 'actuatorfrcrange="-1.2 1.2"', 1.2),
    ('<motor name="m1" joint="j1" gear="3"/>', 'actuatorfrcrange="-2 1.5"', 1.5),
    ('<position name="m1" joint="j1" kp="100" ctrlrange="-1.57 1.57"/>', "", None),  # a setpoint, not a torque
    ('<position name="m1" joint="j1" kp="100" ctrlrange="-1.57 1.57" forcerange="-2 2"/>', "", 2.0),
    ('<motor name="m1" joint="j1"/>', "", None),
    # one-sided ranges: one sense gets nothing, so the symmetric capacity is 0 (not 'unrated')
    ('<motor name="m1" joint="j1" gear="5"/>', 'actuatorfrcrange="0 10"', 0.0),
    ('<motor name="m1" joint="j1" forcerange="-5 0"/>', "", 0.0),
])
def test_rating_is_what_the_check_model_applies(tmp_path, actuator, joint, capacity):
    """The sweep's capacity |rating x gear| of an MJCF motor equals the largest joint effort MuJoCo applies
    in the check's model in both senses (control +-1e9): control range x gain, force range and the joint's
    actuatorfrcrange all clamp it; a servo's control range is a setpoint (unrated, as the check runs it)."""
    from eqcheck.analysis.sweep import capacities

    rod(tmp_path, actuator, joint=joint)
    arm = load_arm(tmp_path / "m.xml")
    cm = prepare(arm, path=tmp_path / "m.xml")
    applied = []
    for sign in (1.0, -1.0):
        d = mujoco.MjData(cm.model)
        d.ctrl[cm.drive[0]] = sign * 1e9
        mujoco.mj_forward(cm.model, d)
        applied.append(abs(d.qfrc_actuator[0]))
    (cap,) = capacities(arm)
    if capacity is None:
        assert math.isnan(cap) and min(applied) > 1e8
    else:
        assert cap == pytest.approx(capacity, rel=1e-12) and cap == pytest.approx(min(applied), rel=1e-12)

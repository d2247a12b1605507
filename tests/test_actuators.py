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

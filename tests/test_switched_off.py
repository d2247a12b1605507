"""What the check switches off is named in the notes, and is really off: tendon springs, dampers,
limits and friction loss, and fluid forces (viscosity; density and wind). One model per item, a
hanging rod (stable pose) whose claimed torque is 1 % off: with the item left on, MuJoCo holds the
wrong torque within the tolerance (the model can fool a check); in the check it fails, the analytic
torque passes, and the notes say what was switched off."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import load_scenario
from eqcheck.sim.check import prepare_cases, run_prepared
from eqcheck.sim.model import prepare

ROD = """<mujoco model="hang">
  <option gravity="0 0 -9.81" {option}/>
  <worldbody>
    <body name="rod">
      <joint name="j" type="hinge" axis="0 1 0"/>
      <geom type="capsule" fromto="0 0 0 0 0 -1" size="0.02" mass="1" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor name="m" joint="j"/></actuator>
  {tendon}
</mujoco>"""


def tendon(name: str, attrs: str) -> str:
    return f'<tendon><fixed name="{name}" {attrs}><joint joint="j" coef="1"/></fixed></tendon>'


# item: (option attributes, tendon, torque error (relative), what the notes must say)
ITEMS = {
    "tendon stiffness": ("", tendon("t_spring", 'stiffness="1e6" springlength="0.3"'), -0.01,
                         "tendon springs (stiffness) of ['t_spring'] switched off"),
    "tendon damping": ("", tendon("t_damper", 'damping="200"'), -0.01, "tendon damping of ['t_damper'] switched off"),
    "tendon limit": ("", tendon("t_limit", 'limited="true" range="0.3 1"'), -0.01,
                     "tendon limits of ['t_limit'] switched off"),
    "tendon friction loss": ("", tendon("t_friction", 'frictionloss="1"'), -0.01,
                             "tendon friction loss of ['t_friction'] switched off"),
    "fluid viscosity": ('viscosity="200"', "", -0.01, "fluid forces switched off for the check (viscosity 200"),
}


def check(tmp_path: Path, option: str, tendon_xml: str, error: float, *, feature_on: bool = False):
    """Check the rod at q = 0.3 rad with tau_claimed = tau_eq (1 + error); ``feature_on``: the same
    run with the model exactly as the file says (nothing switched off): the control."""
    (tmp_path / "m.xml").write_text(ROD.format(option=option, tendon=tendon_xml))
    (tmp_path / "s.toml").write_text('model = "m.xml"\n[check]\ntolerance = 1e-3\n[[case]]\nname = "c"\nq = [0.3]\n')
    sc = load_scenario(tmp_path / "s.toml")
    case = sc.cases[0]
    arm = sc.arm(case)
    cm = prepare(arm, path=case.model_path, timestep=case.timestep)
    if feature_on:
        m = mujoco.MjModel.from_xml_path(str(tmp_path / "m.xml"))
        m.opt.timestep = case.timestep
        m.opt.disableflags = int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
        cm = dataclasses.replace(cm, model=m)
    tau = prepare_cases([case], arm, cm)[0].tau_eq
    case = dataclasses.replace(case, tau_claimed=tuple(float(x) for x in tau * (1 + error)))
    return run_prepared(prepare_cases([case], arm, cm))[0]


@pytest.mark.parametrize("item", list(ITEMS))
def test_switched_off_and_named(tmp_path, item):
    option, tendon_xml, error, note = ITEMS[item]
    on = check(tmp_path, option, tendon_xml, error, feature_on=True)
    assert on.claimed.passed, f"control: with the {item} on, the 1 % wrong torque should be held"
    r = check(tmp_path, option, tendon_xml, error)
    assert r.passed, r.analytic.verdict.reasons
    assert not r.claimed.passed and r.claimed.verdict.max_drift > 1e-3, "the wrong torque must fail"
    assert any(note in n for n in r.notes), r.notes


def test_negative_control_plain_rod(tmp_path):
    """Without any of the items the same wrong torque fails and nothing is noted: the notes above come
    from the items, the failures from the torque."""
    r = check(tmp_path, "", "", -0.01)
    assert r.passed and not r.claimed.passed
    assert not [n for n in r.notes if "tendon" in n or "fluid" in n]


def test_density_and_wind_are_zeroed_in_the_check_model(tmp_path):
    """MJCF files with density or wind are refused by the reader (forces at rest); a model that reaches
    `prepare` anyway runs without them: the analytic torque holds where the wind, left on, moves the rod."""
    (tmp_path / "calm.xml").write_text(ROD.format(option="", tendon=""))
    windy = tmp_path / "windy.xml"
    windy.write_text(ROD.format(option='density="1000" viscosity="3" wind="20 0 0"', tendon=""))
    arm = load_arm(tmp_path / "calm.xml")
    cm = prepare(arm, path=windy)
    assert cm.model.opt.density == 0 and cm.model.opt.viscosity == 0 and not np.any(cm.model.opt.wind)
    note = next(n for n in cm.notes if n.startswith("fluid forces switched off"))
    assert "density 1000" in note and "viscosity 3" in note and "wind [20.0, 0.0, 0.0]" in note
    # the control: MuJoCo with the wind on pushes the rod at rest
    m = mujoco.MjModel.from_xml_path(str(windy))
    d = mujoco.MjData(m)
    d.qpos[0] = 0.3
    mujoco.mj_forward(m, d)
    assert abs(d.qfrc_fluid[0]) > 1.0
    # in the check model: no fluid force at all, at rest or moving
    d = mujoco.MjData(cm.model)
    d.qpos[0], d.qvel[0] = 0.3, 2.0
    mujoco.mj_forward(cm.model, d)
    assert d.qfrc_fluid[0] == 0.0 and d.qfrc_passive[0] == 0.0


def test_mujoco_spring_and_damper_flags_skip_fluid_forces():
    """What this MuJoCo does (the module docstring relies on it only as a second line of defence)."""
    m = mujoco.MjModel.from_xml_string(ROD.format(option='viscosity="200"', tendon=""))
    d = mujoco.MjData(m)
    d.qvel[0] = 1.0
    mujoco.mj_forward(m, d)
    assert d.qfrc_fluid[0] != 0.0
    for bit in (mujoco.mjtDisableBit.mjDSBL_SPRING, mujoco.mjtDisableBit.mjDSBL_DAMPER):
        m.opt.disableflags |= int(bit)
    mujoco.mj_forward(m, d)
    assert d.qfrc_fluid[0] == 0.0

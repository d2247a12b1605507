"""The equilibrium check in MuJoCo: exact torques hold, wrong ones fail, nothing else holds the arm."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from arms import PR, RR
from eqcheck.models.scenario import load_scenario
from eqcheck.sim.check import check_scenario, prepare_case, run_prepared
from eqcheck.sim.model import prepare

REPO = Path(__file__).resolve().parent.parent



# an upright three-link chain of 0.1 m rods, 0.1 kg each (hinges about y, gravity -z)
UPRIGHT = """
<mujoco model="upright3">
  <option gravity="0 0 -9.81"/>
  <worldbody>
    <body name="r1">
      <joint name="q1" type="hinge" axis="0 1 0"/>
      <inertial pos="0 0 0.05" mass="0.1" diaginertia="8.33333e-05 8.33333e-05 1e-07"/>
      <body name="r2" pos="0 0 0.1">
        <joint name="q2" type="hinge" axis="0 1 0"/>
        <inertial pos="0 0 0.05" mass="0.1" diaginertia="8.33333e-05 8.33333e-05 1e-07"/>
        <body name="r3" pos="0 0 0.1">
          <joint name="q3" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 0.05" mass="0.1" diaginertia="8.33333e-05 8.33333e-05 1e-07"/>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture
def arms(tmp_path):
    write(tmp_path, "rr.toml", RR)
    write(tmp_path, "pr.toml", PR)
    write(tmp_path, "upright.xml", UPRIGHT)
    return tmp_path


def scenario(d: Path, body: str, name: str = "sc.toml") -> Path:
    return write(d, name, body)


BASIC = """
model = "rr.toml"
[units]
length = "mm"
angle = "deg"
[[case]]
name = "gravity+loads"
q = [30, -60]
tau_claimed = [1000, 200]
[[case.load]]
body = "link1"
point = [400, 0, 0]
force = [1.2, -0.2, 0]
[[case.load]]
body = "link2"
point = [300, 10, 0]
force = [-0.4, -0.2, 0]
moment = [0, 0, 50]
[[case]]
name = "at-limit"
q = [90, -90]
"""


def run_with(items, deltas):
    """Run prepared cases with tau_eq replaced by tau_eq + delta (per item)."""
    changed = []
    for it, d in zip(items, deltas):
        it2 = dataclasses.replace(it, tau_eq=it.tau_eq + np.asarray(d, float))
        changed.append(it2)
    return run_prepared(changed)


def prepared(path: Path):
    sc = load_scenario(path)
    out = []
    for case in sc.cases:
        arm = sc.arm(case)
        out.append(prepare_case(case, arm, prepare(arm, path=case.model_path, timestep=case.timestep)))
    return sc, out


def test_analytic_torques_hold_and_agree_with_mujoco(arms):
    sc = load_scenario(scenario(arms, BASIC))
    results = check_scenario(sc)
    for r in results:
        assert r.passed, (r.case.name, r.analytic.verdict)
        assert r.mujoco_difference < 1e-12
        np.testing.assert_allclose(r.tau_recursive, r.tau_eq, rtol=1e-10, atol=1e-14)
        assert r.analytic.verdict.max_drift <= r.case.tolerance
        assert all(np.isfinite(r.analytic.verdict.resolution))
    # the hand-made claimed torques are wrong and must not hold
    assert results[0].claimed is not None and not results[0].claimed.passed


def test_negative_controls_resolution_and_one_percent(arms):
    sc, items = prepared(scenario(arms, BASIC))
    base = run_prepared(items)
    for j in range(2):
        # a torque error of 3x the resolution on joint j fails
        deltas = [np.eye(2)[j] * 3 * np.asarray(r.analytic.verdict.resolution)[j] for r in base]
        for r in run_with(items, deltas):
            assert not r.passed, (r.case.name, j, r.analytic.verdict)
        # ... and half the resolution of every joint at once would not necessarily; the resolution is tight:
        # 0.3x the resolution on joint j stays within tolerance (the linear model is exact at this size)
        deltas = [np.eye(2)[j] * 0.3 * np.asarray(r.analytic.verdict.resolution)[j] for r in base]
        for r in run_with(items, deltas):
            assert r.passed, (r.case.name, j, r.analytic.verdict)
    # a 1 % error fails
    for r in run_with(items, [0.01 * it.tau_eq for it in items]):
        assert not r.passed


def test_joint_limit_cannot_hold_a_wrong_torque(arms):
    """At (90, -90) deg joint 2 sits on its lower limit; a wrong torque pushing into it must still fail."""
    sc, items = prepared(scenario(arms, BASIC))
    it = items[1]
    assert any("joint limit" in n for n in run_prepared([it])[0].notes)
    push_into_limit = np.array([0.0, -0.05 * abs(it.tau_eq[1]) - 1e-3])
    r = run_with([it], [push_into_limit])[0]
    assert not r.passed
    assert r.analytic.verdict.max_drift > 1e-3  # it really moved through the (disabled) limit


def test_off_centre_load_equals_force_plus_shifted_moment_at_com(arms):
    """The same load given at a point, or at the centre of mass with its moment shifted, gives the same run."""
    from eqcheck.models.cad import read_cad

    arm = read_cad(arms / "rr.toml")
    from eqcheck.analysis.kinematics import forward_kinematics

    q = np.radians([40.0, 25.0])
    kin = forward_kinematics(arm, q)
    b = arm.body_index("link2")
    point = np.array([0.35, 0.02, 0.0])
    p_world = kin.point(b, point)
    com_world = kin.coms[b]
    f = np.array([0.7, -1.1, 0.0])
    shifted = np.cross(p_world - com_world, f)
    text = f"""
    model = "rr.toml"
    [units]
    angle = "deg"
    [[case]]
    name = "at-point"
    q = [40, 25]
    [[case.load]]
    body = "link2"
    point = [0.35, 0.02, 0]
    force = [0.7, -1.1, 0]
    [[case]]
    name = "at-com"
    q = [40, 25]
    [[case.load]]
    body = "link2"
    force = [0.7, -1.1, 0]
    moment = [{float(shifted[0])!r}, {float(shifted[1])!r}, {float(shifted[2])!r}]
    """
    sc, items = prepared(scenario(arms, text))
    # the same wrench reaches MuJoCo: xfrc_applied equal to round-off
    np.testing.assert_allclose(items[0].xfrc, items[1].xfrc, rtol=1e-13, atol=1e-16)
    a, c = run_prepared(items)
    np.testing.assert_allclose(a.tau_eq, c.tau_eq, rtol=1e-13)
    # identical runs over the judged horizon (after it, round-off growth of an unstable pose takes over)
    n = int(round(min(a.analytic.verdict.horizon, c.analytic.verdict.horizon) / a.case.timestep))
    np.testing.assert_allclose(a.analytic.q[:n], c.analytic.q[:n], rtol=0, atol=1e-10)
    assert a.passed and c.passed


def test_rollout_equals_plain_step_loop(arms):
    sc = load_scenario(scenario(arms, BASIC))
    fast = check_scenario(sc, use_rollout=True)
    plain = check_scenario(sc, use_rollout=False)
    for a, b in zip(fast, plain):
        for run_a, run_b in ((a.analytic, b.analytic), (a.claimed, b.claimed)):
            if run_a is None:
                continue
            np.testing.assert_array_equal(run_a.q, run_b.q)
            np.testing.assert_array_equal(run_a.qdot, run_b.qdot)


PRISMATIC_CASE = """
model = "pr.toml"
[units]
length = "mm"
angle = "deg"
[[case]]
name = "pr"
q = [120, 45]
[[case.load]]
body = "arm"
point = [400, 0, 0]
force = [0.8, -0.5, 0]
"""


def test_the_check_model_of_a_cad_arm_drops_its_visuals_and_nothing_else(arms, monkeypatch):
    """A CAD arm's check model has no geoms and no sites (`build_spec(visuals=False)`: placing them was ~7 % of
    a step), and simulates bit for bit as the same check model built with them (RR and PR arms, off-centre
    loads, off equilibrium so that they move); the control: that model does have geoms and sites."""
    import eqcheck.sim.model as sim_model
    from eqcheck.models.mjcf import build_spec
    from eqcheck.sim.rollout import simulate_steps

    for body in (BASIC, PRISMATIC_CASE):
        sc = load_scenario(scenario(arms, body))
        case = sc.cases[0]
        arm = sc.arm(case)
        lean = prepare(arm, path=case.model_path, timestep=case.timestep)
        with monkeypatch.context() as m:
            m.setattr(sim_model, "build_spec", lambda arm, visuals=True: build_spec(arm, visuals=True))
            full = prepare(arm, path=case.model_path, timestep=case.timestep)
        assert lean.model.ngeom == 0 and lean.model.nsite == 0
        assert full.model.ngeom > 0 and full.model.nsite > 0
        assert (lean.drive, lean.scale, lean.notes) == (full.drive, full.scale, full.notes)
        for f in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "dof_armature"):
            np.testing.assert_array_equal(getattr(lean.model, f), getattr(full.model, f), err_msg=f)
        item = prepare_case(case, arm, lean)
        ctrl = np.zeros(lean.model.nu)
        ctrl[list(lean.drive)] = 1.01 * np.asarray(item.tau_eq) / np.asarray(lean.scale)
        qpos = lean.names.qpos(item.q_sim)
        a = simulate_steps(lean.model, qpos, ctrl, item.xfrc, 300)
        b = simulate_steps(full.model, qpos, ctrl, item.xfrc, 300)
        assert np.array_equal(a, b) and np.ptp(a[:, 1]) > 0


def test_prismatic_case_holds_and_wrong_force_fails(arms):
    sc, items = prepared(scenario(arms, PRISMATIC_CASE))
    r = run_prepared(items)[0]
    assert r.passed
    # the prismatic joint carries the horizontal force: tau_1 = -f_x
    assert r.tau_eq[0] == pytest.approx(-0.8, rel=1e-12)
    assert r.stability.kind in ("marginal", "unstable")
    bad = run_with(items, [[0.01, 0.0]])[0]
    assert not bad.passed
    # the JSON's residual sentence names the slider and says N (not N m); the exact run's is within the floor
    text = bad.to_json()["residual_text"]
    assert "N (joint " + r.arm.joint_names[0] + ")" in text and "above the round-off floor" in text, text
    assert "within the round-off floor" in r.to_json()["residual_text"]


def test_mjcf_input_case_and_unstable_chain_with_round_off(arms):
    """The issue's measurement: an upright 3-link chain of 0.1 m rods held at (0.3, -0.2, 0.25) rad.

    Torques off by round-off still fall over in 2 s, so the verdict bounds its horizon by the growth rate;
    the exact analytic torque passes, and the torque plus a few resolutions fails.
    """
    text = """
    model = "upright.xml"
    [[case]]
    name = "upright"
    q = [0.3, -0.2, 0.25]
    """
    sc, items = prepared(scenario(arms, text))
    r = run_prepared(items)[0]
    v = r.analytic.verdict
    assert r.stability.kind == "unstable" and r.stability.growth_rate > 10
    assert v.horizon < r.case.duration  # bounded horizon, and said so
    assert "judged over the first" in v.method
    assert r.passed, v
    # round-off size errors really do grow past the tolerance over the full 2 s
    tiny = run_with(items, [2e-16 * np.abs(items[0].tau_eq) + 1e-18])[0]
    assert tiny.analytic.verdict.max_drift_full > 1e-3
    # ... but a real error of 3x the resolution is caught within the judged horizon
    for j in range(3):
        d = np.eye(3)[j] * 3 * v.resolution[j]
        assert not run_with(items, [d])[0].passed


def test_saturation_is_reported_and_fails(arms):
    text = (arms / "rr.toml").read_text().replace("rating = 1e5", "rating = 50")
    write(arms, "weak.toml", text)
    sc = load_scenario(scenario(arms, 'model = "weak.toml"\n[units]\nangle = "deg"\n[[case]]\nname = "s"\nq = [10, 10]\n'))
    r = check_scenario(sc)[0]
    assert not r.passed
    assert any(reason.startswith("saturated") for reason in r.analytic.verdict.reasons)


def test_damping_friction_springs_in_mjcf_cannot_hold_a_wrong_torque(arms):
    held = UPRIGHT.replace('<joint name="q1" type="hinge" axis="0 1 0"/>',
                           '<joint name="q1" type="hinge" axis="0 1 0" damping="50" frictionloss="5" '
                           'stiffness="10" range="-60 60" limited="true"/>')
    held = held.replace("<worldbody>", '<worldbody><geom name="floor" type="plane" size="1 1 0.1" pos="0 0 0.05"/>')
    write(arms, "held.xml", held)
    sc, items = prepared(scenario(arms, 'model = "held.xml"\n[[case]]\nname = "h"\nq = [0.3, -0.2, 0.25]\n'
                                        '[check]\nduration = 0.5\n'))
    notes = " ".join(items[0].notes)
    for word in ("damping", "friction loss", "springs", "limits", "contacts"):
        assert word in notes
    r = run_with(items, [[0.01 * abs(items[0].tau_eq[0]) + 1e-3, 0, 0]])[0]
    assert not r.passed


# -- bad scenario files ----------------------------------------------------------------------

BAD_SCENARIOS = [
    ("unknown body", 'model = "rr.toml"\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.load]]\nbody = "link9"\n'
                     'force = [1, 0, 0]\n', "case[0].load[0].body", "unknown body or part 'link9'"),
    ("wrong q count", 'model = "rr.toml"\n[[case]]\nname = "a"\nq = [0.1]\n', "case[0].q", "has 1 values"),
    ("non-numeric", 'model = "rr.toml"\n[[case]]\nname = "a"\nq = [0.1, "x"]\n', "case[0].q[1]",
     "must be a number"),
    ("missing model", 'model = "nothere.toml"\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n', "model", "not found"),
    ("nan", 'model = "rr.toml"\n[[case]]\nname = "a"\nq = [0.1, nan]\n', "case[0].q[1]", "finite"),
    ("outside limits", 'model = "rr.toml"\n[units]\nangle = "deg"\n[[case]]\nname = "a"\nq = [200, 0]\n',
     "case[0].q[0]", "outside the limits of joint 'j1'"),
    ("nan force", 'model = "rr.toml"\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.load]]\nbody = "link1"\n'
                  'force = [nan, 0, 0]\n', "case[0].load[0].force[0]", "finite"),
    ("bad unit", 'model = "rr.toml"\n[units]\nlength = "yard"\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n',
     "units.length", "unknown length unit"),
    ("no cases", 'model = "rr.toml"\n', "case", "no cases"),
    ("negative tolerance", 'model = "rr.toml"\n[check]\ntolerance = -1\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n',
     "check.tolerance", "must be positive"),
]


@pytest.mark.parametrize("label,text,field,message", BAD_SCENARIOS, ids=[b[0] for b in BAD_SCENARIOS])
def test_bad_scenario_exit_2_with_its_own_message(arms, label, text, field, message):
    path = scenario(arms, text, "bad.toml")
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--no-log"], capture_output=True,
                         text=True, cwd=REPO)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr
    assert res.stderr.count("\n") == 1
    assert field in res.stderr and message in res.stderr, res.stderr


def test_cli_json_contract(arms):
    path = scenario(arms, BASIC)
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--json", "--no-log"],
                         capture_output=True, text=True, cwd=REPO)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    keys = {"name", "model", "joints", "q", "tau_eq", "tau_recursive", "tau_mujoco", "max_drift", "tolerance",
            "resolution", "passed", "reasons", "log", "claimed"}
    for case in out["cases"]:
        assert keys <= set(case)
    assert out["cases"][0]["claimed"]["passed"] is False
    assert set(out["cases"][0]["claimed"]) >= {"tau", "max_drift", "passed", "verdict", "residual"}
    for case in out["cases"]:  # issue 12's contract: verdict, passed exactly for pass, resolution_worst, residual
        assert case["verdict"] in ("pass", "fail", "undecided")
        assert case["passed"] is (case["verdict"] == "pass")
        assert isinstance(case["resolution_worst"], float) and len(case["residual"]) == len(case["joints"])
    assert out["cases"][0]["claimed"]["verdict"] == "fail" and len(out["cases"][0]["claimed"]["residual"]) == 2
    assert out["cases"][1]["claimed"] is None
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "torques", str(path), "--json"],
                         capture_output=True, text=True, cwd=REPO)
    t = json.loads(res.stdout)["cases"][0]
    assert "max_drift" not in t and {"tau_eq", "tau_recursive", "tau_mujoco", "singularities", "reactions"} <= set(t)


def test_cli_exit_1_when_a_case_fails(arms):
    # a 1 N m error cannot be expressed in a scenario; a saturating motor makes a failing analytic case
    text = (arms / "rr.toml").read_text().replace("rating = 1e5", "rating = 50")
    write(arms, "weak.toml", text)
    path = scenario(arms, 'model = "weak.toml"\n[[case]]\nname = "s"\nq = [0.2, 0.2]\n')
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--no-log"], capture_output=True,
                         text=True, cwd=REPO)
    assert res.returncode == 1 and "saturated" in res.stdout


def test_logged_effort_equals_mujoco_actuator_force_also_when_clamped(arms):
    import mujoco

    from eqcheck.sim.check import controls_for, joint_effort

    text = (arms / "rr.toml").read_text().replace("rating = 1e5", "rating = 50")
    write(arms, "weak.toml", text)
    sc, items = prepared(scenario(arms, 'model = "weak.toml"\n[[case]]\nname = "s"\nq = [0.2, 0.2]\n'))
    it = items[0]
    for tau in (it.tau_eq, 0.01 * it.tau_eq):  # saturated, then within the rating
        ctrl, _ = controls_for(it.cm, tau)
        d = mujoco.MjData(it.model)
        d.qpos[:] = it.case.q
        d.ctrl[:] = ctrl
        mujoco.mj_forward(it.model, d)
        np.testing.assert_allclose(joint_effort(it.cm, ctrl), d.qfrc_actuator, rtol=1e-14)


def test_seed_report_ex1_p1_at_its_joint_limit_cannot_hold_a_wrong_torque():
    """The report's exercise 1 problem 1 sits at q2 = -90 deg, joint 2's lower limit."""
    sc, items = prepared(REPO / "models" / "scenarios" / "seed_report.toml")
    it = next(i for i in items if i.case.name == "ex1-p1")
    assert it.case.q[1] == pytest.approx(-np.pi / 2) and it.arm.joints[1].range[0] == pytest.approx(-np.pi / 2)
    exact = run_prepared([it])[0]
    assert exact.passed and any("joint limit" in n for n in exact.notes)
    for delta in ([0, -0.01 * it.tau_eq[1]], [0, +0.01 * it.tau_eq[1]], [0.01 * it.tau_eq[0], 0]):
        assert not run_with([it], [delta])[0].passed, delta


def test_implied_torque_error_recovers_an_injected_error_with_off_centre_loads(arms):
    """The verdict's linear model (M, K of the loads as simulated) explains the simulated drift:
    the implied torque error of tau_eq + dtau is dtau, here where the two stiffnesses (loads following their
    points, loads as simulated) really differ."""
    sc, items = prepared(scenario(arms, BASIC))
    it = items[0]  # gravity plus two loads off their centres of mass
    assert np.max(np.abs(it.K - it.K_sim)) > 1e-3 * np.max(np.abs(it.K_sim))
    dtau = np.array([2e-4, -1e-4])  # N m, hundreds of resolutions
    r = run_with([it], [dtau])[0]
    assert not r.passed
    np.testing.assert_allclose(r.analytic.verdict.implied_error, dtau, rtol=0.05)

"""Payload masses: their weight follows the model's gravity, vanishes with gravity off, and is a load like any other."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest

from arms import RR
from eqcheck.models.errors import InputError
from eqcheck.models.scenario import load_scenario, pose_scenario
from eqcheck.sim.check import analytic_only, check_scenario

G = 9.81
L1, C1, C2, M1, M2 = 0.5, 0.25, 0.2, 0.3, 0.2  # the RR test arm (tests/arms.py): m, kg


def closed_form(q1, q2, mp, p):
    """tau (N m) holding the RR arm (gravity -y, joints about z) and a mass mp at p along link 2."""
    c1, c12 = math.cos(q1), math.cos(q1 + q2)
    tau2 = G * (M2 * C2 + mp * p) * c12
    tau1 = G * (M1 * C1 * c1 + (M2 + mp) * L1 * c1) + tau2
    return np.array([tau1, tau2])


@pytest.fixture
def rr(tmp_path):
    (tmp_path / "rr.toml").write_text(textwrap.dedent(RR))
    return tmp_path


def scenario(d, text):
    p = d / "sc.toml"
    p.write_text('model = "rr.toml"\n' + textwrap.dedent(text))
    return load_scenario(p)


CASES = """
[units]
length = "mm"
angle = "deg"
mass = "g"
[[case]]
name = "payload"
q = [30, -60]
[[case.payload]]
body = "link2"
point = [300, 0, 0]
mass = 700
[[case]]
name = "force"
q = [30, -60]
[[case.load]]
body = "link2"
point = [300, 0, 0]
force = [0, -6.867, 0]
[[case]]
name = "payload-no-gravity"
q = [30, -60]
gravity = false
[[case.payload]]
body = "link2"
point = [300, 0, 0]
mass = 700
[[case.load]]
body = "link1"
point = [400, 0, 0]
force = [0.5, -1, 0]
[[case]]
name = "no-payload-no-gravity"
q = [30, -60]
gravity = false
[[case.load]]
body = "link1"
point = [400, 0, 0]
force = [0.5, -1, 0]
"""


def test_payload_is_its_weight_and_vanishes_without_gravity(rr):
    sc = scenario(rr, CASES)
    pay, force, pay_off, none_off = check_scenario(sc)
    # the weight m g (0.7 kg x 9.81 = 6.867 N, -y) at the point: identical to typing the force
    assert pay.case.loads[0].kind == "payload" and pay.case.loads[0].mass == pytest.approx(0.7)
    assert pay.loads[0].force == pytest.approx((0.0, -0.7 * G, 0.0), abs=1e-15)
    for a, b in ((pay.tau_eq, force.tau_eq), (pay.tau_recursive, force.tau_recursive),
                 (pay.tau_mujoco, force.tau_mujoco)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(pay.K, force.K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pay.K_simulated, force.K_simulated, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pay.load_xfrc, force.load_xfrc, rtol=1e-12, atol=1e-15)
    # the closed form, and MuJoCo's inverse dynamics agree; the simulation holds
    np.testing.assert_allclose(pay.tau_eq, closed_form(math.radians(30), math.radians(-60), 0.7, 0.3), rtol=1e-12)
    assert pay.mujoco_difference < 1e-9 and pay.passed
    # gravity off: the payload has no weight at all (the other load is all there is)
    assert [s.kind for s in pay_off.case.loads] == ["force", "payload"]  # [[case.load]]s first, then payloads
    assert pay_off.loads[1].force == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(pay_off.tau_eq, none_off.tau_eq, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(pay_off.tau_mujoco, none_off.tau_mujoco, rtol=1e-12, atol=1e-15)
    assert pay_off.passed
    js = pay.to_json()["loads"][0]
    assert js["kind"] == "payload" and js["mass"] == pytest.approx(0.7) and force.to_json()["loads"][0]["kind"] == "force"


def test_payload_weight_follows_the_model_gravity_vector(rr):
    text = (rr / "rr.toml").read_text().replace("gravity = [0, -9.81, 0]", "gravity = [3, -4, 0]")
    (rr / "rr.toml").write_text(text)
    sc = scenario(rr, '[[case]]\nname = "a"\nq = [0.1, 0.2]\n[[case.payload]]\nbody = "link2"\nmass = 2\n')
    (r,) = analytic_only(sc)
    assert r.loads[0].force == pytest.approx((6.0, -8.0, 0.0))
    assert r.loads[0].point == pytest.approx(r.arm.bodies[r.loads[0].body].com)  # default: the centre of mass


def test_claimed_payload_torques_hold_exactly_and_fail_one_percent_off(rr):
    q1, q2, mp, p = math.radians(30), math.radians(-60), 0.7, 0.3
    exact = closed_form(q1, q2, mp, p)
    off = exact + 0.01 * (exact - closed_form(q1, q2, 0.0, p))  # the payload's share 1 % too large
    for tau, holds in ((exact, True), (off, False)):
        sc = scenario(rr, f"""
            [units]
            angle = "deg"
            [[case]]
            name = "c"
            q = [30, -60]
            tau_claimed = [{float(tau[0])!r}, {float(tau[1])!r}]
            [[case.payload]]
            body = "link2"
            point = [{p}, 0, 0]
            mass = {mp}
            """)
        (r,) = check_scenario(sc)
        assert r.passed
        assert r.claimed.passed is holds, (tau, r.claimed.verdict.reasons)


def test_payload_in_the_log_is_a_payload(rr, tmp_path):
    from mcap.reader import make_reader

    from eqcheck.analysis.drift_log import load_log
    from eqcheck.sim.mcap_log import write_log

    sc = scenario(rr, CASES)
    results = check_scenario(sc)
    path = write_log(results, scenario=sc, log_dir=tmp_path / "logs")
    meta = load_log(path)["payload"].meta["loads"][0]
    assert meta["kind"] == "payload" and meta["mass"] == pytest.approx(0.7)
    assert meta["force"] == pytest.approx([0.0, -0.7 * G, 0.0])
    with open(path, "rb") as f:
        msgs = {ch.topic: json.loads(m.data) for _, ch, m in make_reader(f).iter_messages(topics=["/force/wrenches",
                                                                                             "/payload/wrenches"])}
    assert msgs["/payload/wrenches"]["loads"][0]["kind"] == "payload"
    assert msgs["/force/wrenches"]["loads"][0]["kind"] == "force"
    assert msgs["/force/wrenches"]["loads"][0]["mass"] is None
    for part in ("force", "torque"):
        assert (msgs["/payload/wrenches"]["loads"][0]["xfrc_applied"][part]
                == pytest.approx(msgs["/force/wrenches"]["loads"][0]["xfrc_applied"][part], rel=1e-14, abs=1e-15))


@pytest.mark.parametrize("text,field,message", [
    ('[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.payload]]\nbody = "link2"\nmass = -1\n',
     "case[0].payload[0].mass", "must not be negative"),
    ('[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.payload]]\nbody = "link9"\nmass = 1\n',
     "case[0].payload[0].body", "unknown body or part 'link9'"),
    ('[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.payload]]\nbody = "link2"\nmass = 1\nforce = [0, 1, 0]\n',
     "case[0].payload[0].force", "unknown key"),
    ('[units]\nmass = "stone"\n[[case]]\nname = "a"\nq = [0.1, 0.1]\n', "units.mass", "unknown mass unit"),
])
def test_bad_payloads_name_the_field(rr, text, field, message):
    with pytest.raises(InputError) as e:
        scenario(rr, text)
    assert field in str(e.value) and message in str(e.value)


def test_pose_scenario_is_the_scenario_file_in_memory(rr):
    from_file = scenario(rr, """
        [units]
        length = "mm"
        angle = "deg"
        [[case]]
        name = "a"
        q = [30, -60]
        [[case.load]]
        body = "link1"
        point = [400, 0, 0]
        force = [1.2, -0.2, 0]
        moment = [0, 0, 50]
        [[case.payload]]
        body = "link2"
        point = [300, 0, 0]
        mass = 0.7
        """)
    mem = pose_scenario(rr / "rr.toml", q=[30, -60], loads=[("link1", (400, 0, 0), (1.2, -0.2, 0), (0, 0, 50))],
                        payloads=[("link2", (300, 0, 0), 0.7)])  # the CAD file's own units: mm, deg
    assert (mem.length_unit, mem.angle_unit) == ("mm", "deg")
    assert mem.cases[0].name == "rr-pose" and mem.path.name == "rr-pose" and not mem.path.exists()
    assert mem.cases[0].q == from_file.cases[0].q and mem.cases[0].loads == from_file.cases[0].loads
    a, b = analytic_only(mem)[0], analytic_only(from_file)[0]
    np.testing.assert_array_equal(a.tau_eq, b.tau_eq)
    # units given explicitly override the file's
    si = pose_scenario(rr / "rr.toml", q=[math.radians(30), math.radians(-60)], angle_unit="rad", length_unit="m")
    np.testing.assert_allclose(si.cases[0].q, mem.cases[0].q, rtol=1e-15)


@pytest.mark.parametrize("kwargs,field,message", [
    ({"q": [200, 0]}, "--q[0]", "outside the limits of joint 'j1'"),
    ({"q": [1]}, "--q", "has 1 values"),
    ({"q": [1, float("nan")]}, "--q[1]", "finite"),
    ({"q": [1, 1], "loads": [("link9", None, (1, 0, 0), (0, 0, 0))]}, "--load[0].body", "unknown body or part"),
    ({"q": [1, 1], "payloads": [("link2", None, -1)]}, "--payload[0].mass", "must not be negative"),
    ({"q": [1, 1], "angle_unit": "grad"}, "--angle-unit", "unknown angle unit"),
])
def test_pose_scenario_errors_name_the_option(rr, kwargs, field, message):
    with pytest.raises(InputError) as e:
        pose_scenario(rr / "rr.toml", **kwargs)
    assert str(e.value).startswith(str(rr / "rr.toml")) and field in str(e.value) and message in str(e.value)


def test_point_far_beyond_the_arm_is_a_warning_not_an_error(rr):
    # 200 given for a 1 m arm in m (a point meant in mm): a note on the case, the check still runs
    sc = pose_scenario(rr / "rr.toml", q=[30, -60], length_unit="m", payloads=[("link2", (200, 0, 0), 0.5)])
    (note,) = sc.cases[0].notes
    assert note.startswith("warning: --payload[0]:") and "far beyond the arm" in note and "200 m" in note
    (r,) = analytic_only(sc)
    assert note in r.notes
    near = pose_scenario(rr / "rr.toml", q=[30, -60], payloads=[("link2", (200, 0, 0), 0.5)])  # mm: on link 2
    assert near.cases[0].notes == ()
    f = scenario(rr, '[[case]]\nname = "a"\nq = [0.1, 0.1]\n[[case.load]]\nbody = "link2"\npoint = [300, 0, 0]\n'
                     'force = [0, 1, 0]\n')
    assert "case[0].load[0]" in f.cases[0].notes[0]


def test_report_shows_a_payload_as_a_payload(rr, tmp_path):
    from eqcheck.cli.main import main

    (rr / "sc.toml").write_text('model = "rr.toml"\n' + CASES)
    out = tmp_path / "report"
    assert main(["report", str(rr / "sc.toml"), "-o", str(out), "--no-render", "--no-plots"]) == 0
    text = (out / "report.md").read_text()
    assert "| payload1 | link2 (payload 0.7 kg: its weight) | (300, 0, 0) | (0, -6.867, 0) |" in text
    assert "| F1 | link2 | (300, 0, 0) | (0, -6.867, 0) |" in text  # the same force, typed: a plain force

"""The verdict in every direction (issue 12): each finding a test, each with its negative control.

1 upright and straight: exact torques pass (round-off floor from magnitudes before cancellation)
2 far from the origin: exact torques pass (the floor grows with absolute coordinates)
3 pass / fail / undecided, with reasons and what to change; exit status 1 for undecided
4 worst-direction resolution, against an optimiser and against MuJoCo
5 the discrete propagator of the actual integrator, against MuJoCo at large steps
6 the t = 0 residual of both runs, as simulated
7 huge q0 (reduced modulo 2 pi) and large tolerances
8 relative figures against the torque scale
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.optimize import minimize

from arms import RR, rated_rr
from eqcheck.analysis.linear import continuous_response, discrete_response
from eqcheck.analysis.resolution import reach_radius
from eqcheck.analysis.roundoff import EPS, relative_difference
from eqcheck.models.scenario import load_scenario
from eqcheck.sim.check import prepare_case, run_prepared
from eqcheck.sim.model import prepare

REPO = Path(__file__).resolve().parent.parent

FREE = RR.replace("lower = 0\nupper = 180\n", "").replace("lower = -90\nupper = 90\n", "")  # no joint limits
FAR = FREE.replace("mass = 500\ninertia = [1e5, 1e5, 1e5]", "mass = 1e7\ninertia = [1e12, 1e12, 1e12]").replace(
    'child = "link1"\n', 'child = "link1"\ntranslation = [1e6, 1e6, 0]\n')  # joint 1 at (1000, 1000) m, a 10 t base


def items_of(tmp_path: Path, body: str, *, arms=(("rr.toml", FREE),)):
    for name, text in arms:
        (tmp_path / name).write_text(text)
    path = tmp_path / "sc.toml"
    path.write_text(textwrap.dedent(body))
    sc = load_scenario(path)
    out = []
    for case in sc.cases:
        arm = sc.arm(case)
        out.append(prepare_case(case, arm, prepare(arm, path=case.model_path, timestep=case.timestep)))
    return out


def shifted(it, dtau):
    return dataclasses.replace(it, tau_eq=it.tau_eq + np.asarray(dtau, float))


def one(it, dtau=None):
    return run_prepared([it if dtau is None else shifted(it, dtau)])[0]


def assert_resolution_honest(it, r):
    """tau_eq + 3 resolutions fails, + 0.3 passes, on every joint (the resolution is what the run catches)."""
    for j in range(it.arm.nq):
        e = np.eye(it.arm.nq)[j] * r.analytic.verdict.resolution[j]
        assert one(it, 3 * e).analytic.verdict.verdict == "fail", j
        assert one(it, 0.3 * e).passed, j


# -- 1, 2: the round-off floor ------------------------------------------------------------------------------------------
UPRIGHT = """
model = "rr.toml"
[units]
angle = "deg"
[check]
duration = 5.0
[[case]]
name = "upright-straight"
q = [90, 0]
"""


def test_1_upright_and_straight_exact_torques_pass_with_the_floor_horizon(tmp_path):
    (it,) = items_of(tmp_path, UPRIGHT)
    assert np.max(np.abs(it.tau_eq)) < 1e-15  # the torques cancel to round-off ...
    assert np.all(it.tau_scale > 0.3)  # ... but the terms they sum do not
    r = one(it)
    v = r.analytic.verdict
    assert r.passed, v
    assert r.stability.kind == "unstable" and v.horizon < r.case.duration  # the horizon the floor gives
    assert v.max_drift_full > 1e-3  # round-off really does grow past the tolerance over the whole run
    assert_resolution_honest(it, r)
    # negative control: the old floor (elementwise |z x (p - a)| |F|, which cancels straight up) would judge the
    # whole run, and the run fails
    assert v.max_drift_full > r.case.tolerance and v.horizon < 0.5 * r.case.duration


def test_2_far_from_the_origin_exact_torques_pass(tmp_path):
    (it,) = items_of(tmp_path, UPRIGHT.replace("q = [90, 0]", "q = [30, -60]").replace('model = "rr.toml"',
                     'model = "far.toml"'), arms=(("far.toml", FAR),))
    r = one(it)
    v = r.analytic.verdict
    assert r.passed, v
    # MuJoCo's own round-off grows with the absolute coordinates: far above eps x the torque scale ...
    assert np.max(np.abs(v.residual)) > 100 * EPS * np.max(it.tau_scale)
    # ... and within the floor built from them
    assert np.all(np.abs(v.residual) <= np.asarray(v.residual_floor))
    assert_resolution_honest(it, r)


# -- 3: three verdicts --------------------------------------------------------------------------------------------------
STABLE = """
model = "rr.toml"
[units]
angle = "deg"
[check]
duration = 20.0
timestep = 0.5
[[case]]
name = "hanging"
q = [-80, -20]
"""


def test_3_undecided_when_the_integrator_cannot_represent_the_dynamics(tmp_path):
    (it,) = items_of(tmp_path, STABLE)
    r = one(it)
    v = r.analytic.verdict
    assert r.stability.kind == "stable"
    assert v.verdict == "undecided" and not r.passed, v
    assert any("integrator" in x for x in v.reasons) and any("timestep of at most" in a for a in v.advice)
    js = r.to_json()
    assert js["verdict"] == "undecided" and js["passed"] is False and js["advice"]
    # negative control: the same pose at a timestep the advice allows passes
    h = float(re.search(r"at most ([0-9.e-]+) s", v.advice[0]).group(1))
    (ok,) = items_of(tmp_path, STABLE.replace("timestep = 0.5", f"timestep = {h / 2}").replace("duration = 20.0",
                     "duration = 2.0"))
    assert one(ok).passed
    # a wrong torque found within the horizon is still a failure, not undecided
    assert one(it, [0.05, 0.0]).analytic.verdict.verdict == "fail"


def test_3_undecided_when_the_horizon_is_too_short_and_when_the_tolerance_is_too_large(tmp_path):
    tiny = FREE.replace("com = [250, 0, 0]", "com = [0.25, 0, 0]").replace("translation = [500, 0, 0]",
                                                                           "translation = [0.5, 0, 0]")
    tiny = tiny.replace("inertia = [1e4, 6e6, 6e6]", "inertia = [1e-2, 6, 6]").replace("com = [200, 0, 0]",
                                                                                      "com = [0.2, 0, 0]")
    tiny = tiny.replace("inertia = [1e4, 3e6, 3e6]", "inertia = [1e-2, 3, 3]")  # mm-sized links: growth ~ 200/s
    (it,) = items_of(tmp_path, UPRIGHT.replace("q = [90, 0]", "q = [90, 1]").replace("duration = 5.0",
                     "duration = 1.0\ntimestep = 0.02"), arms=(("rr.toml", tiny),))
    v = one(it).analytic.verdict
    assert v.verdict == "undecided" and any("horizon too short" in x for x in v.reasons), v
    assert v.advice
    # the tolerance: 0.5 rad takes the drift past the linear model (undecided), 0.05 rad gets a warning, 1e-6 none
    for tol, state, warned in ((0.5, "undecided", False), (0.05, "pass", True), (1e-6, "pass", False)):
        (it,) = items_of(tmp_path, UPRIGHT.replace("q = [90, 0]", "q = [30, -60]").replace(
            "duration = 5.0", f"duration = 1.0\ntolerance = {tol}"))
        v = one(it).analytic.verdict
        assert v.verdict == state, (tol, v)
        assert bool(v.warnings) is warned, (tol, v.warnings)
        if state == "undecided":
            assert any("tolerance of at most" in a for a in v.advice)


@pytest.mark.parametrize("nstep", [1, 3, 9])
def test_3_a_run_shorter_than_min_steps_is_undecided_even_for_a_wrong_claim(tmp_path, nstep):
    """A run of fewer than MIN_STEPS steps resolves nothing: undecided (analytic and a claim 1e-5 off), never a
    pass; it used to be exempt from the rule (``last < min(MIN_STEPS, nt - 1)``). Negative control: the same
    case over 2 s passes and the claim fails."""
    body = STABLE.replace("duration = 20.0", f"duration = {nstep * 0.001}").replace("timestep = 0.5",
                                                                                  "timestep = 0.001")
    (it,) = items_of(tmp_path, body)
    claim = dataclasses.replace(it.case, tau_claimed=tuple((1 + 1e-5) * it.tau_eq))  # drifts less than the tolerance
    r = run_prepared([dataclasses.replace(it, case=claim)])[0]
    assert r.claimed.verdict.max_drift <= it.case.tolerance
    for v in (r.analytic.verdict, r.claimed.verdict):
        assert v.verdict == "undecided", v
        assert any("horizon too short" in x and "fewer than 10" in x for x in v.reasons), v.reasons
        assert any("longer duration" in a for a in v.advice)
    (ok,) = items_of(tmp_path, body.replace(f"duration = {nstep * 0.001}", "duration = 2.0"))
    r = run_prepared([dataclasses.replace(ok, case=dataclasses.replace(ok.case, tau_claimed=tuple((1 + 1e-5) * ok.tau_eq)))])[0]
    assert r.passed and r.claimed.verdict.verdict == "fail"


def test_3_a_joint_whose_own_torque_the_horizon_cannot_resolve_makes_the_case_undecided(tmp_path):
    """Per joint: a horizon whose resolution on joint j exceeds a tenth of that joint's torque scale resolves
    nothing useful there, even when the worst-direction figure is small against the norm of all the scales.
    The same run judged with joint 2's scale at 5, 20 and 0 (nothing acts on it) resolutions: undecided naming
    joint2, pass, pass (negative controls)."""
    from eqcheck.sim.check import _responses
    from eqcheck.sim.verdict import judge

    (it,) = items_of(tmp_path, UPRIGHT.replace("q = [90, 0]", "q = [30, -60]").replace("duration = 5.0",
                                                                                     "duration = 1.0"))
    r = one(it)
    assert r.passed
    resp, hz = _responses([it])
    res = np.asarray(hz[0].resolution)

    def judged(scale2):
        return judge(time=r.analytic.time, drift=r.analytic.drift, response=resp[0], horizon=hz[0],
                     tolerance=it.case.tolerance, tau_scale=[1e6 * res[0], scale2], linear_size=it.case.tolerance,
                     residual=r.analytic.verdict.residual, residual_floor=it.tau_floor, joint_names=("joint1", "joint2"),
                     joint_units=["rad", "rad"])

    v = judged(5 * res[1])
    assert v.verdict == "undecided" and any("on joint2 only torque errors above" in x for x in v.reasons), v.reasons
    assert judged(20 * res[1]).verdict == "pass"
    assert judged(0.0).verdict == "pass"
    # the reason in a table's units (N*mm): the same figures x 1000, the other reasons untouched
    from types import SimpleNamespace

    from eqcheck.report.format import reasons_in_units

    u = v.unresolved
    assert u.joint == "joint2" and u.unit == "N m" and u.scale == 5 * res[1] and u.text() in v.reasons
    run = SimpleNamespace(saturated=(), saturation=(), verdict=v)
    shown = reasons_in_units(run, [*v.reasons, "other"], length=0.001, length_unit="mm")
    assert shown[-1] == "other" and u.text() not in shown
    mm = next(x for x in shown if "on joint2" in x)
    assert f"above {1000 * u.resolution:.3g} N*mm" in mm and f"torque scale {1000 * u.scale:.3g} N*mm" in mm, mm
    assert reasons_in_units(run, list(v.reasons), length=1.0, length_unit="m") == [
        u.text(unit="N*m") if x == u.text() else x for x in v.reasons]
    assert judged(20 * res[1]).unresolved is None, "a pass has nothing unresolved"
    # the terminal table's reason too (eqcheck run), not only the report's
    from eqcheck.report.tables import reason_text

    sc = SimpleNamespace(length=0.001, length_unit="mm")
    assert reason_text(sc, None, run, u.text(), it.case.tolerance) == mm
    assert reason_text(sc, None, run, "other", it.case.tolerance) == "other"


def test_3_text_shows_undecided_and_exit_status_is_1(tmp_path):
    (tmp_path / "rr.toml").write_text(FREE)
    path = tmp_path / "sc.toml"
    path.write_text(textwrap.dedent(STABLE))
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--no-log"], capture_output=True,
                         text=True, cwd=tmp_path)
    assert res.returncode == 1, res.stdout + res.stderr
    assert "UNDECIDED  hanging" in res.stdout and "to decide" in res.stdout
    # negative control: exit 0 when it passes
    path.write_text(textwrap.dedent(STABLE.replace("timestep = 0.5", "timestep = 0.01").replace("20.0", "1.0")))
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(path), "--no-log", "--json"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    case = json.loads(res.stdout)["cases"][0]
    assert case["verdict"] == "pass" and case["passed"] is True


# -- 4: worst-direction resolution --------------------------------------------------------------------------------------
POSES = """
model = "rr.toml"
[units]
angle = "deg"
[check]
duration = 2.0
[[case]]
name = "hanging-inverted"
q = [-80, 160]
[[case]]
name = "stable"
q = [-80, -20]
[[case]]
name = "seed-like"
q = [30, -60]
"""


def _least_drifting(G: np.ndarray) -> tuple[float, np.ndarray]:
    """An optimiser's search over unit directions d of min_d max_k |G[k] d|_inf (planar: one angle):
    a grid of 3600 angles, then Nelder-Mead from the 5 best."""
    rows = G.reshape(-1, G.shape[-1])

    def f(x):
        return np.max(np.abs(rows @ np.array([np.cos(x[0]), np.sin(x[0])])))

    grid = np.linspace(0, np.pi, 3600, endpoint=False)
    values = np.max(np.abs(rows @ np.stack([np.cos(grid), np.sin(grid)])), axis=0)
    best = None
    for x0 in grid[np.argsort(values)[:5]]:
        res = minimize(f, [x0], method="Nelder-Mead", options={"xatol": 1e-14, "fatol": 0, "maxiter": 2000})
        if best is None or res.fun < best.fun:
            best = res
    return float(best.fun), np.array([np.cos(best.x[0]), np.sin(best.x[0])])


def test_4_worst_direction_is_honest_against_an_optimiser_and_mujoco(tmp_path):
    items = items_of(tmp_path, POSES)
    results = run_prepared(items)
    for it, r in zip(items, results):
        v = r.analytic.verdict
        assert r.passed, (r.case.name, v)
        last = int(round(v.horizon / r.case.timestep))
        G = discrete_response(it.M, it.K_sim, r.case.timestep, len(r.analytic.time) - 1)[: last + 1]
        fmin, d = _least_drifting(G)
        found = r.case.tolerance / fmin  # the largest norm of a passing error the optimiser finds
        assert found < 1.05 * v.resolution_worst, (r.case.name, found, v.resolution_worst)
        assert found > 0.95 * v.resolution_worst, (r.case.name, found, v.resolution_worst)  # and it is tight
        # in MuJoCo: along the worst direction, 0.9 x passes and 1.1 x fails
        assert one(it, 0.9 * v.resolution_worst * d).passed, r.case.name
        assert one(it, 1.1 * v.resolution_worst * d).analytic.verdict.verdict == "fail", r.case.name
    # the example: along the stable modes an error passes at many times the per-joint resolution
    v = results[0].analytic.verdict
    assert v.resolution_worst > 1e5 * min(v.resolution)


def test_4_reach_radius_of_a_known_polygon():
    """conv{+-rows} of the square's corners (1, 1), (1, -1): inradius 1; of the octagon's: cos(22.5 deg)."""
    assert reach_radius(np.array([[1.0, 1.0], [1.0, -1.0]]))[0] == pytest.approx(1.0)
    ang = np.radians([0.0, 45.0, 90.0, 135.0])
    r, exact = reach_radius(np.stack([np.cos(ang), np.sin(ang)], 1))
    assert exact and r == pytest.approx(np.cos(np.radians(22.5)))
    # a 3-D box and a rank-deficient set
    assert reach_radius(np.eye(3) * [1.0, 2.0, 3.0])[0] == pytest.approx(1 / np.sqrt(1 + 1 / 4 + 1 / 9))
    assert reach_radius(np.array([[1.0, 0.0], [2.0, 0.0]]))[0] == 0.0


# -- 5: the discrete propagator of the actual integrator -------------------------------------------------------------------
@pytest.mark.parametrize("integrator", ["EULER", "IMPLICIT", "IMPLICITFAST", "RK4"])
def test_5_discrete_propagator_matches_mujoco_at_large_steps(tmp_path, integrator):
    from eqcheck.sim.rollout import simulate_steps

    (it,) = items_of(tmp_path, POSES.split("[[case]]")[0] + "[[case]]\nname = \"u\"\nq = [-80, 160]\n")
    lam = one(it).stability.growth_rate
    m = it.model
    m.opt.integrator = int(getattr(mujoco.mjtIntegrator, "mjINT_" + integrator))
    dtau = np.array([1e-9, -2e-9])
    for hl in (1.07, 1.78):
        h = hl / lam
        m.opt.timestep = h
        from eqcheck.sim.check import controls_for

        ctrl, _ = controls_for(it.cm, it.tau_eq + dtau)
        states = simulate_steps(m, it.cm.names.qpos(it.q_sim), ctrl, it.xfrc, 4)
        q = it.cm.names.joint_q(states[:, 1:1 + m.nq])
        drift = q - it.q_sim
        G = discrete_response(it.M, it.K_sim, h, 4, integrator)[1:]
        pred = G @ dtau
        np.testing.assert_allclose(drift, pred, rtol=1e-5, atol=1e-20)  # nonlinearity: 0.4 x 2e-6 rad
        # negative control: the continuous-time model is off by more than 1 % at these steps
        Gc = continuous_response(it.M, it.K_sim, h * np.arange(1, 5))
        assert np.max(np.abs(Gc @ dtau - drift)) > 0.01 * np.max(np.abs(drift))


def test_5_the_check_uses_the_integrators_propagator(tmp_path):
    """At h x growth rate 1.5 the stated resolution is what MuJoCo catches (3x fails, 0.3x passes)."""
    (it,) = items_of(tmp_path, POSES.split("[[case]]")[0].replace("duration = 2.0", "duration = 2.0\ntimestep = 0.2")
                     + "[[case]]\nname = \"u\"\nq = [-80, 160]\n")
    r = one(it)
    hl = r.case.timestep * r.stability.growth_rate  # step x growth rate: between 1 and 2
    assert hl > 1.0 and hl < 2.0, hl
    assert_resolution_honest(it, r)


# -- 6: the t = 0 residual -----------------------------------------------------------------------------------------------
def test_6_residual_of_both_runs_as_simulated(tmp_path):
    geared = rated_rr(gear1=3.0, rating1=1e5).replace("lower = 0\nupper = 180\n", "")
    items = items_of(tmp_path, textwrap.dedent("""
        model = "rr.toml"
        [units]
        angle = "deg"
        length = "mm"
        [check]
        duration = 1.0
        [[case]]
        name = "claimed"
        q = [30, -60]
        tau_claimed = [1830, 339]
        [[case.load]]
        body = "link2"
        point = [300, 0, 0]
        force = [0.5, -2, 0]
        """), arms=(("rr.toml", geared),))
    r = run_prepared(items)[0]
    v, c = r.analytic.verdict, r.claimed.verdict
    assert np.all(np.abs(v.residual) <= np.asarray(v.residual_floor)) and "round-off" in v.residual_text
    # the claimed run's residual is its torque error as MuJoCo sees it, to round-off
    err = np.asarray(r.claimed.tau) - np.asarray(r.tau_eq)
    np.testing.assert_allclose(c.residual, err, rtol=1e-9, atol=1e-12)
    assert "above the round-off floor" in c.residual_text
    js = r.to_json()
    assert len(js["residual"]) == 2 and len(js["claimed"]["residual"]) == 2 and js["claimed"]["verdict"] == "fail"
    # a torque error far below the drift's resolution shows in the residual: it is much sharper
    small = 1e-3 * v.resolution[0]
    r2 = one(items[0], [small, 0.0])
    assert r2.passed  # the drift cannot see it ...
    assert r2.analytic.verdict.residual[0] == pytest.approx(small, rel=1e-3)  # ... the residual does
    # clamping: a motor rated below the torque it must give delivers its rating, and the residual says so
    weak = rated_rr(rating1=50).replace("lower = 0\nupper = 180\n", "")
    (it,) = items_of(tmp_path, POSES.split("[[case]]")[0] + "[[case]]\nname = \"w\"\nq = [30, -60]\n",
                     arms=(("rr.toml", weak),))
    w = one(it).analytic.verdict
    assert w.verdict == "fail" and w.residual[0] == pytest.approx(0.05 - it.tau_eq[0], rel=1e-9)


# -- 7: poses and tolerances -------------------------------------------------------------------------------------------------
def test_7_huge_q0_is_reduced_modulo_2pi(tmp_path):
    turns = 1e5
    q1 = 30 + 360 * turns
    (it,) = items_of(tmp_path, UPRIGHT.replace("q = [90, 0]", f"q = [{q1!r}, -60]").replace("5.0", "1.0"))
    r = one(it)
    assert r.passed, r.analytic.verdict
    assert r.case.q[0] == pytest.approx(np.radians(q1)) and r.to_json()["q"][0] == r.case.q[0]  # the user's value
    assert abs(r.q_simulated[0] - np.radians(30)) < 1e-9 and any("modulo 2 pi" in n for n in r.notes)
    assert_resolution_honest(it, r)
    # negative control: at the unreduced angle the float spacing of q (1e-10 rad) swallows MuJoCo's steps
    from eqcheck.sim.check import controls_for
    from eqcheck.sim.rollout import simulate_steps

    ctrl, _ = controls_for(it.cm, it.tau_eq + 1e-9)
    raw = simulate_steps(it.model, it.cm.names.qpos(np.asarray(r.case.q)), ctrl, it.xfrc, 20)[:, 1]
    red = simulate_steps(it.model, it.cm.names.qpos(it.q_sim), ctrl, it.xfrc, 20)[:, 1]
    assert np.all(raw[:10] == r.case.q[0]) and np.all(np.diff(red[:10]) != 0)


# -- 8: relative figures -------------------------------------------------------------------------------------------------
def test_8_relative_figures_use_the_torque_scale(tmp_path):
    (it,) = items_of(tmp_path, UPRIGHT)
    r = one(it)
    assert r.mujoco_difference < 1e-12  # two torques of 1e-16 N m differ by nothing relative to 2 N m of terms
    assert relative_difference([1e-16, 0], [2e-16, 0], [2.0, 1.0]) == pytest.approx(5e-17)
    # negative control: a real 1e-3 N m disagreement is reported as such
    assert relative_difference([1.0, 0], [1.001, 0], [2.0, 1.0]) == pytest.approx(5e-4)
    assert r.to_json()["mujoco_difference"] < 1e-12
    # with the round-off floor: a joint nothing acts on (scale 0) differing by round-off agrees; beyond it, not
    assert relative_difference([1.0, 0], [1.0, 1e-16], [2.0, 0.0]) == pytest.approx(1e-16 / 2e-12)  # the old figure
    assert relative_difference([1.0, 0], [1.0, 1e-16], [2.0, 0.0], floor=[1e-15, 1e-13], agreement=1e-9) <= 1e-12
    assert relative_difference([1.0, 0], [1.0, 1e-12], [2.0, 0.0], floor=[1e-15, 1e-13], agreement=1e-9) > 1e-9
    assert relative_difference([1.0, 0], [1.0 + 1e-6, 0], [2.0, 0.0], floor=[1e-15, 1e-13]) == pytest.approx(5e-7)


def test_residual_text_names_the_joint_in_the_units_given():
    from eqcheck.sim.verdict import residual_text

    within = residual_text([1e-17, 2e-3], [1e-16, 1e-1], units=["N", "N*mm"], joint_names=["slide", "elbow"])
    # units differ: one joint's residual and floor (the one closest to its floor), never N beside N*mm
    assert within.startswith("residual 1.0e-17 N within the round-off floor 1.0e-16 N:"), within
    same = residual_text([1e-17, 2e-3], [1e-16, 1e-1], units=["N*mm", "N*mm"])
    assert same.startswith("residual 2.0e-03 N*mm within the round-off floor 1.0e-01 N*mm"), same
    above = residual_text([1e-3, 2e-3], [1e-16, 1e-1], units=["N", "N*mm"], joint_names=["slide", "elbow"])
    assert above.startswith("residual 0.001 N above the round-off floor 1.0e-16 N (joint slide)"), above
    assert "(joint #0)" in residual_text([1e-3, 0.0], [1e-16, 1.0])


# -- the same figures from a log ---------------------------------------------------------------------------------------
def test_inspect_shows_and_revalidates_the_verdict_figures_from_a_log(tmp_path):
    from eqcheck.analysis.drift_analysis import recompute_verdict_figures, residual_from_log, summarize_case
    from eqcheck.analysis.drift_log import load_log
    from eqcheck.cli.logs import format_inspect
    from eqcheck.sim.mcap_log import write_log

    (tmp_path / "rr.toml").write_text(FREE)
    path = tmp_path / "sc.toml"
    path.write_text(textwrap.dedent(POSES.replace("q = [30, -60]", "q = [30, -60]\ntau_claimed = [1.8, 0.3]")
                                    + "[[case]]" + STABLE.split("[[case]]")[1].replace("hanging", "coarse")
                                    .replace("q = [-80, -20]", "q = [-80, -20]\ntimestep = 0.5\nduration = 20.0")))
    sc = load_scenario(path)
    from eqcheck.sim.check import check_scenario

    results = check_scenario(sc)
    assert [r.analytic.verdict.verdict for r in results] == ["pass", "pass", "pass", "undecided"]
    log = load_log(write_log(results, scenario=sc, log_dir=tmp_path / "logs"))
    for r in results:
        case = log[r.case.name]
        s = summarize_case(case)
        v = r.analytic.verdict
        assert s["state"] == v.verdict and s["resolution_worst"] == v.resolution_worst
        assert s["residual"] == list(v.residual)
        assert s["recomputed"]["agrees"] is True, (r.case.name, s["recomputed"])
        for label, run in (("analytic", r.analytic), ("claimed", r.claimed)):
            if run is None:
                continue
            entry = s["runs"][label]
            assert entry["verdict"] == run.verdict.verdict
            assert entry["residual_from_log"]["agrees"] is True, (r.case.name, label, entry["residual_from_log"])
        if r.claimed is not None:  # the claimed run's residual, recovered from the log's first step, is its error
            np.testing.assert_allclose(residual_from_log(case, "claimed")["tau"],
                                       np.asarray(r.claimed.tau) - r.tau_eq, rtol=1e-6)
        # negative controls: a log whose stored figures were changed does not agree
        bad = dict(case.meta, verdict=dict(case.meta["verdict"], resolution_worst=2 * v.resolution_worst))
        assert recompute_verdict_figures(dataclasses.replace(case, meta=bad))["agrees"] is False
        runs = dict(case.meta["runs"])
        runs["analytic"] = dict(runs["analytic"], verdict=dict(runs["analytic"]["verdict"],
                                                               residual=[x + 1e-6 for x in v.residual]))
        an = dataclasses.replace(case.runs["analytic"], meta=runs["analytic"])
        assert residual_from_log(dataclasses.replace(case, runs=dict(case.runs, analytic=an)))["agrees"] is False
    from eqcheck.analysis.drift_analysis import summarize

    text = format_inspect(log, summarize(log))
    assert "case coarse: UNDECIDED" in text and "to decide" in text and "worst direction" in text
    assert "the logged first step gives the same" in text

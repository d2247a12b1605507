"""Segmented rollouts: the same trajectories bit for bit as one rollout and as the plain mj_step loop."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from eqcheck.sim import rollout as R

CHAIN = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 -9.81" integrator="{integrator}"/>
  <worldbody>
    <body name="a">
      <joint name="q1" type="hinge" axis="0 1 0" range="-0.3 0.3" limited="{limited}"/>
      <geom type="capsule" fromto="0 0 0 0 0 0.2" size="0.02"/>
      <body name="b" pos="0 0 0.2">
        <joint name="q2" type="hinge" axis="1 0 0"/>
        <geom type="capsule" fromto="0 0 0 0.15 0 0.1" size="0.02"/>
        <body name="c" pos="0.15 0 0.1">
          <joint name="q3" type="slide" axis="0 0 1"/>
          <geom type="box" size="0.03 0.03 0.03"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="q1"/><motor joint="q2"/><motor joint="q3"/>
  </actuator>
  <sensor><jointpos joint="q1"/><framepos objtype="body" objname="c"/></sensor>
</mujoco>
"""
FREE = (mujoco.mjtDisableBit.mjDSBL_CONTACT, mujoco.mjtDisableBit.mjDSBL_LIMIT, mujoco.mjtDisableBit.mjDSBL_EQUALITY,
        mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)


def _model(integrator: str, *, constraint_free: bool = True) -> mujoco.MjModel:
    m = mujoco.MjModel.from_xml_string(CHAIN.format(integrator=integrator, limited="true"))
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    if constraint_free:
        for bit in FREE:
            m.opt.disableflags |= int(bit)
    return m


def _inputs(m, n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    q0 = rng.uniform(-0.25, 0.25, (n, m.nq))
    ctrl = rng.uniform(-0.5, 0.5, (n, m.nu))
    xfrc = np.zeros((n, m.nbody, 6))
    xfrc[:, 3] = rng.uniform(-1, 1, (n, 6))  # a wrench on the last body
    return q0, ctrl, xfrc


@pytest.mark.parametrize("integrator", ["Euler", "RK4", "implicit", "implicitfast"])
def test_segments_change_nothing(integrator, monkeypatch):
    m = _model(integrator)
    n, nstep = 5, 157
    q0, ctrl, xfrc = _inputs(m, n)
    whole = R.simulate_batch([m] * n, q0, ctrl, xfrc, nstep, segment_bytes=1 << 40)
    calls = []
    real = mujoco.rollout.Rollout.rollout

    def counting(self, *a, **k):
        calls.append(k["nstep"])
        return real(self, *a, **k)

    monkeypatch.setattr(mujoco.rollout.Rollout, "rollout", counting)
    per_step = 8 * n * (mujoco.mj_stateSize(m, R.CONTROL_SPEC) + mujoco.mj_stateSize(m, R.STATE_SPEC) + m.nsensordata)
    cut = R.simulate_batch([m] * n, q0, ctrl, xfrc, nstep, segment_bytes=10 * per_step)
    assert calls[:2] == [10, 10] and sum(calls) == nstep and calls[-1] == 7, "segments of 10 steps, a short last one"
    assert np.array_equal(cut, whole)
    q, v, t = R.trajectories([m] * n, q0, ctrl, xfrc, nstep, qpos_adr=[2, 0], dof_adr=[2, 0], segment_bytes=per_step)
    assert np.array_equal(q[:, 1:], whole[:, :, [3, 1]]) and np.array_equal(q[:, 0], q0[:, [2, 0]])
    assert np.array_equal(v[:, 1:], whole[:, :, [3 + m.nq, 1 + m.nq]]) and not v[:, 0].any()
    assert np.array_equal(t, whole[:, :, 0])
    for i in (0, n - 1):
        plain = R.simulate_steps(m, q0[i], ctrl[i], xfrc[i], nstep)
        assert np.array_equal(plain, whole[i]), "rollout == the plain mj_step loop"
    assert not np.array_equal(whole[0], whole[1]), "the runs differ (inputs reach every run)"


def test_a_model_with_constraints_is_rolled_out_in_one_segment(monkeypatch):
    """Joint limits on: the solver's warm start matters, so no segment boundary is allowed."""
    m = _model("Euler", constraint_free=False)
    n, nstep = 3, 400
    q0, ctrl, xfrc = _inputs(m, n)
    ctrl[:, 0] = 5.0  # drive q1 into its limit: constraints active
    calls = []
    real = mujoco.rollout.Rollout.rollout
    monkeypatch.setattr(mujoco.rollout.Rollout, "rollout", lambda self, *a, **k: calls.append(k["nstep"]) or
                        real(self, *a, **k))
    got = R.simulate_batch([m] * n, q0, ctrl, xfrc, nstep, segment_bytes=1)
    assert calls == [nstep]
    free = R.simulate_batch([_model("Euler")] * n, q0, ctrl, xfrc, nstep)
    assert 0.29 < np.max(got[:, :, 1]) < 0.45 < np.max(free[:, :, 1]), "the limit (soft) held q1"
    for i in range(n):
        assert np.array_equal(got[i], R.simulate_steps(m, q0[i], ctrl[i], xfrc[i], nstep))


@pytest.mark.parametrize("integrator", ["Euler", "RK4", "implicitfast"])
def test_skipping_the_constraint_stage_changes_nothing_without_constraints(integrator):
    """The check model also sets mjDSBL_CONSTRAINT (`sim.model.DISABLED`): with contacts, limits, equalities and
    friction loss off there is no constraint, so the trajectories are the same bit for bit; with the limits on
    (negative control) skipping the stage lets q1 through its limit."""
    from eqcheck.sim.model import DISABLED

    assert mujoco.mjtDisableBit.mjDSBL_CONSTRAINT in DISABLED and all(b in DISABLED for b in FREE)
    skip = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    n, nstep = 4, 300
    for free in (True, False):
        m = _model(integrator, constraint_free=free)
        q0, ctrl, xfrc = _inputs(m, n)
        ctrl[:, 0] = 5.0  # drives q1 into its limit (when the limit is on)
        with_stage = R.simulate_batch([m] * n, q0, ctrl, xfrc, nstep)
        m.opt.disableflags |= skip
        without = R.simulate_batch([m] * n, q0, ctrl, xfrc, nstep)
        if free:
            assert np.array_equal(with_stage, without)
        else:
            assert np.max(with_stage[:, :, 1]) < 0.45 < np.max(without[:, :, 1]), "the limit held q1 only with it"


def _timed_loop(m, q0, ctrl, xfrc, nstep):
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:], d.xfrc_applied[:] = q0, ctrl, xfrc
    out = np.zeros((nstep, mujoco.mj_stateSize(m, R.STATE_SPEC)))
    for k in range(nstep):
        mujoco.mj_step(m, d)
        mujoco.mj_getState(m, d, out[k], R.STATE_SPEC)
    return out, d.timer[int(mujoco.mjtTimer.mjTIMER_STEP)]


def test_profiling_timers_off_change_no_bit_and_are_restored():
    """`timers_off` clears MuJoCo's ``mjcb_time`` while the check steps (half of a small arm's step is reading
    the clock): the same states bit for bit as a loop with the timers on, the stages still counted but not
    timed inside the block, timed again after it (nested blocks restore it once, at the outermost)."""
    assert R._TIMER is not None, "the bindings' mjcb_time was found (else timers_off is a no-op)"
    m = _model("Euler")
    q0, ctrl, xfrc = _inputs(m, 2)
    before = R._TIMER.value
    timed, t_on = _timed_loop(m, q0[0], ctrl[0], xfrc[0], 200)
    assert t_on.number == 200 and t_on.duration > 0, "negative control: outside the block the step is timed"
    with R.timers_off():
        with R.timers_off():
            assert R._TIMER.value is None
        assert R._TIMER.value is None, "an inner block does not restore the callback early"
        untimed, t_off = _timed_loop(m, q0[0], ctrl[0], xfrc[0], 200)
    assert t_off.number == 200 and t_off.duration == 0
    assert R._TIMER.value == before, "restored"
    assert np.array_equal(untimed, timed)
    assert np.array_equal(R.simulate_batch([m] * 2, q0, ctrl, xfrc, 200)[0], timed), "the rollout (timers off) too"
    assert R._TIMER.value == before


def test_a_timer_callback_installed_during_the_block_is_kept():
    """Someone installs a clock while a check steps (mjcb_time is global): leaving the block keeps theirs instead of
    putting the cleared one back; the control: left alone, the cleared callback is restored."""
    import ctypes

    before = R._TIMER.value
    theirs = ctypes.cast(ctypes.CDLL(None).drand48, ctypes.c_void_p).value  # any C function () -> double
    try:
        with R.timers_off():
            R._TIMER.value = theirs
        assert R._TIMER.value == theirs
    finally:
        R._TIMER.value = before
    with R.timers_off():
        pass
    assert R._TIMER.value == before

"""MuJoCo's warnings (issue 13, item 12): captured, reported once per case in the notes, never on stderr, never
into ./MUJOCO_LOG.TXT; and a run that MuJoCo stopped (it resets the state or skips the step after an unstable
value) can never pass, which it did: a claimed torque of 1e12 N m at the model's zero pose "held"."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from eqcheck.models.scenario import load_scenario
from eqcheck.sim import mujoco_warnings
from eqcheck.sim.check import check_scenario

REPO = Path(__file__).resolve().parent.parent
PENDULUM = REPO / "models" / "pendulum.toml"


def _scenario(tmp_path, cases: str, duration=0.2):
    p = tmp_path / "s.toml"
    p.write_text(f'model = "{PENDULUM.as_posix()}"\n[units]\nangle = "deg"\n[check]\nduration = {duration}\n'
                 + cases)
    return load_scenario(p)


ZERO_POSE_HUGE = '[[case]]\nname = "zero"\nq = [0]\ngravity = true\ntau_claimed = [1e12]\n'  # ctrl beyond 1e10
DIVERGES = '[[case]]\nname = "fling"\nq = [30]\ngravity = true\ntau_claimed = [1e9]\n'  # q runs off to 1e10


@pytest.mark.parametrize("use_rollout", [True, False])
def test_a_huge_claimed_torque_no_longer_holds(tmp_path, monkeypatch, capfd, use_rollout):
    monkeypatch.chdir(tmp_path)
    sc = _scenario(tmp_path, ZERO_POSE_HUGE)
    (r,) = check_scenario(sc, use_rollout=use_rollout)
    assert r.passed, "tau_eq = 0 holds the upright pendulum at q = 0"
    assert r.claimed.passed is False
    assert any("MuJoCo stopped simulating" in x and "CTRL" in x and "mjMAXVAL" in x for x in r.claimed.verdict.reasons)
    assert not np.isfinite(r.claimed.verdict.max_drift)
    notes = [n for n in r.notes if n.startswith("MuJoCo warned")]
    assert len(notes) == 1 and "claimed run" in notes[0] and "Nan, Inf or huge value in CTRL" in notes[0]
    out, err = capfd.readouterr()
    assert "WARNING" not in err + out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"], "no MUJOCO_LOG.TXT in the working directory"


def test_a_divergence_is_noted_once_per_case_and_attributed(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    sc = _scenario(tmp_path, DIVERGES + ZERO_POSE_HUGE + '[[case]]\nname = "calm"\nq = [150]\ngravity = true\n',
                   duration=3.0)
    fling, zero, calm = check_scenario(sc)
    f_notes = [n for n in fling.notes if n.startswith("MuJoCo")]
    assert len(f_notes) == 1 and "QPOS" in f_notes[0] and "claimed run" in f_notes[0]
    z_notes = [n for n in zero.notes if n.startswith("MuJoCo")]
    assert len(z_notes) == 1 and "CTRL" in z_notes[0], "each case gets its own run's warning, not the batch's"
    assert not [n for n in calm.notes if "MuJoCo warned" in n], "a calm case of the same batch is not blamed"
    assert calm.passed and fling.passed and not fling.claimed.passed
    t_break = float(f_notes[0].split("t = ")[1].split(" s")[0])
    rl = fling.claimed
    k = int(round(t_break / fling.case.timestep))
    assert np.isfinite(rl.q[: k + 1]).all() and np.isnan(rl.q[k + 1:]).all(), "nothing after the reset is kept"
    out, err = capfd.readouterr()
    assert "WARNING" not in err + out and sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_the_previous_handler_is_restored():
    seen = []
    mujoco.set_mju_user_warning(seen.append)
    try:
        with mujoco_warnings.captured() as msgs:
            m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><joint name='j'/><geom size='.1'/></body>"
                                               "</worldbody><actuator><motor joint='j'/></actuator></mujoco>")
            d = mujoco.MjData(m)
            d.ctrl[:] = 1e12
            mujoco.mj_step(m, d)
        assert msgs and not seen
        d = mujoco.MjData(m)  # (MuJoCo says it once per MjData)
        d.ctrl[:] = 1e12
        mujoco.mj_step(m, d)
        assert seen, "after the block, the user's handler gets the warnings again"
    finally:
        mujoco.set_mju_user_warning(None)


def test_integration_break():
    h = 0.001
    t = np.arange(1, 11) * h
    assert mujoco_warnings.integration_break(t[:, None], h) is None
    reset = t.copy()
    reset[6:] = np.arange(1, 5) * h  # reset to 0 after step 5, then on
    assert mujoco_warnings.integration_break(reset[:, None], h) == 6
    stuck = t.copy()
    stuck[3:] = stuck[2]
    assert mujoco_warnings.integration_break(stuck[:, None], h) == 3
    nan = t.copy()
    nan[4] = np.nan
    assert mujoco_warnings.integration_break(nan[:, None], h) == 4
    long = np.cumsum(np.full(10 ** 6, 1e-4))  # a million summed steps: round-off is no break
    assert mujoco_warnings.integration_break(long[:, None], 1e-4) is None


def test_warning_text_and_time():
    m = "Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable. Time = 2.6290."
    assert mujoco_warnings.warning_text(m) == "Nan, Inf or huge value in QACC at DOF 0"
    assert mujoco_warnings.warning_time(m) == pytest.approx(2.629)
    assert mujoco_warnings.warning_time("something else") is None
    assert mujoco_warnings.match_warnings([m, m], 2.629, 0.001) == ["Nan, Inf or huge value in QACC at DOF 0"]
    assert mujoco_warnings.match_warnings([m], 1.0, 0.001) == []


def test_cli_run_writes_nothing_into_the_working_directory(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(f'model = "{PENDULUM.as_posix()}"\n[units]\nangle = "deg"\n' + DIVERGES)
    res = subprocess.run([sys.executable, "-P", "-m", "eqcheck", "run", str(p), "--no-log", "--duration", "3"],
                         cwd=tmp_path, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert res.stderr == "", "no raw MuJoCo warnings (nor numpy RuntimeWarnings) on stderr"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["s.toml"]


def _pendulum_model():
    from eqcheck.models.mjcf import build_model, load_arm

    return build_model(load_arm(PENDULUM))


def test_unstable_value_names_what_mujoco_checks():
    """MuJoCo's own checks, in its order and words: qpos, qvel, then qacc after mj_forward; negative control: a calm
    state is fine (and so is a value just below mjMAXVAL)."""
    m = _pendulum_model()
    calm = (np.zeros(m.nq), np.zeros(m.nv), np.zeros(m.nu), np.zeros((m.nbody, 6)))
    assert mujoco_warnings.unstable_value(m, *calm) is None
    big = np.full(m.nq, 0.9 * mujoco.mjMAXVAL)
    assert mujoco_warnings.unstable_value(m, big, *calm[1:]) is None
    assert mujoco_warnings.unstable_value(m, np.full(m.nq, 2e10), *calm[1:]) == "Nan, Inf or huge value in QPOS at DOF 0"
    assert mujoco_warnings.unstable_value(m, calm[0], np.full(m.nv, np.nan), *calm[2:]) == \
        "Nan, Inf or huge value in QVEL at DOF 0"
    xfrc = np.zeros((m.nbody, 6))
    xfrc[1:, 3:] = 1e15  # a couple no inertia of this pendulum turns into an acceleration below 1e10
    assert mujoco_warnings.unstable_value(m, *calm[:3], xfrc) == "Nan, Inf or huge value in QACC at DOF 0"


def test_each_stop_gets_its_own_cause_not_its_batch_neighbours():
    """Two runs MuJoCo stopped at the same step for different reasons: matched by time, each got both warnings
    (negative control, without ``diagnose``); from each run's own state, each gets its own."""
    h = 0.001
    t = np.arange(1, 11) * h
    reset = t.copy()
    reset[5:] = np.arange(1, 6) * h  # both reset after step 4
    states = {"a": reset[:, None], "b": reset[:, None]}
    ctrls = {"a": np.zeros(1), "b": np.zeros(1)}
    said = ["Nan, Inf or huge value in QPOS at DOF 0. The simulation is unstable. Time = 0.0050.",
            "Nan, Inf or huge value in QVEL at DOF 0. The simulation is unstable. Time = 0.0050."]
    by_time, _ = mujoco_warnings.find_stops(states, ctrls, h, said)
    assert all("QPOS" in s.what and "QVEL" in s.what for s in by_time.values())
    own = {"a": "Nan, Inf or huge value in QPOS at DOF 0", "b": "Nan, Inf or huge value in QVEL at DOF 0"}
    stops, rest = mujoco_warnings.find_stops(states, ctrls, h, said, diagnose=lambda k, step: own[k])
    assert {k: s.what for k, s in stops.items()} == own and rest == []
    # a cause MuJoCo did not print (it warns once per MjData until a reset) is said to come from the state
    stops, _ = mujoco_warnings.find_stops({"a": reset[:, None]}, {"a": np.zeros(1)}, h, [],
                                          diagnose=lambda k, step: "Nan, Inf or huge value in QACC at DOF 0")
    assert stops["a"].what.startswith("Nan, Inf or huge value in QACC at DOF 0 (found in the run's state")


def test_the_runs_own_state_gives_what_mujoco_printed(tmp_path, monkeypatch):
    """Six pendulums flung into divergence in one batch (one worker): each stop's cause, found in its own state,
    is one MuJoCo printed, and the QPOS and QVEL stops are told apart."""
    monkeypatch.chdir(tmp_path)
    cases = "".join(f'[[case]]\nname = "f{i}"\nq = [{q}]\ntau_claimed = [{t}]\n'
                    for i, (q, t) in enumerate([(30, 1e9), (60, 3e9), (45, 2e9), (20, 1.5e9), (50, 2.5e9)]))
    results = check_scenario(_scenario(tmp_path, cases, duration=3.0), nthread=1)
    kinds = set()
    for r in results:
        (note,) = [n for n in r.notes if n.startswith("MuJoCo")]
        assert "found in the run's state" not in note and "the batch's" not in note, note
        kinds.add("QPOS" if "QPOS at DOF 0" in note else "QVEL" if "QVEL at DOF 0" in note else note)
    assert kinds == {"QPOS", "QVEL"}
    # and it is the run's state that decides: a cause the state would show instead is what the note says
    monkeypatch.setattr(mujoco_warnings, "unstable_value", lambda *a: "Nan, Inf or huge value in QACC at DOF 7")
    (r,) = check_scenario(_scenario(tmp_path, '[[case]]\nname = "f"\nq = [30]\ntau_claimed = [1e9]\n', duration=3.0))
    assert any("QACC at DOF 7 (found in the run's state" in n for n in r.notes), r.notes

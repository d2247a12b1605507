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

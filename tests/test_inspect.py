"""`eqcheck inspect` / `eqcheck plot` and the analyses behind them (residual torque from drift)."""

from __future__ import annotations

import dataclasses
import json
import struct
from pathlib import Path

import numpy as np
import pytest
from eqcheck.analysis.drift_analysis import residual_torque, stability

from eqcheck.analysis.drift_log import load_log
from eqcheck.models.scenario import load_scenario
from eqcheck.cli.main import main

FIXTURES = Path(__file__).parent / "fixtures_logs"
SCENARIO = FIXTURES / "scenario.toml"


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(SCENARIO)
    return write_log(check_scenario(sc), scenario=sc, log_dir=tmp_path_factory.mktemp("logs"))


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "PNG signature"
    assert data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


# -- residual torque from the drift --------------------------------------------------------------------------------
def _injected_case(tmp_path: Path, text: str, dtau_of, *, duration=None):
    """Run a real check with tau_claimed = tau_eq + dtau through the library, log it, read it back."""
    from eqcheck.sim.check import prepare_case, run_prepared
    from eqcheck.sim.mcap_log import write_log
    from eqcheck.sim.model import prepare

    (tmp_path / "arm_rr.toml").write_text((FIXTURES / "arm_rr.toml").read_text())
    (tmp_path / "arm_pr.toml").write_text((FIXTURES / "arm_pr.toml").read_text())
    sc_path = tmp_path / "inject.toml"
    sc_path.write_text(text)
    sc = load_scenario(sc_path)
    items = []
    for case in sc.cases:
        arm = sc.arm(case)
        cm = prepare(arm, path=case.model_path, timestep=case.timestep)
        it = prepare_case(case, arm, cm)
        dtau = dtau_of(it)
        it.case = dataclasses.replace(case, tau_claimed=tuple(float(x) for x in it.tau_eq + dtau))
        items.append((it, dtau))
    results = run_prepared([it for it, _ in items])
    path = write_log(results, scenario=sc, log_dir=tmp_path / "logs")
    return load_log(path), results, [d for _, d in items]


INJECT = """
model = "arm_rr.toml"
[check]
duration = 0.6
timestep = 0.001
tolerance = 1e-6
[[case]]
name = "unstable"
q = [0.5, -1.1]
[[case.load]]
body = "link2"
point = [0.3, 0, 0]
force = [0.5, -2, 0]
[[case]]
name = "stable"
q = [-1.4, 0.3]
[[case]]
name = "prismatic"
model = "arm_pr.toml"
q = [0.1, 0.7]
[[case.load]]
body = "arm"
force = [0, -1.5, 0]
moment = [0, 0, 0.05]
"""


def test_residual_torque_recovers_an_injected_error_within_5_percent(tmp_path):
    rng = np.random.default_rng(5)

    def dtau_of(it):
        # well above the resolution (1e-7..5e-7 N m here), small enough to stay linear for a while
        return rng.choice([-1.0, 1.0], size=len(it.tau_eq)) * rng.uniform(2e-4, 6e-4, size=len(it.tau_eq))

    log, results, dtaus = _injected_case(tmp_path, INJECT, dtau_of)
    for r, dtau in zip(results, dtaus):
        case = log[r.case.name]
        res = np.asarray(r.analytic.verdict.resolution)
        assert np.all(np.abs(dtau) > 100 * res), "the injected error is far above the resolution"
        assert not r.claimed.passed
        for method in ("linear", "early"):
            est = residual_torque(case, "claimed", method=method)
            assert est.samples >= 3
            np.testing.assert_allclose(est.tau, dtau, rtol=0.05, err_msg=f"{r.case.name} {method}")
        # the linear model with K is far better than 5 % on these runs
        est = residual_torque(case, "claimed")
        assert np.max(np.abs(est.tau - dtau) / np.abs(dtau)) < 0.005
        # and the exact torques give a residual below the resolution
        exact = residual_torque(case, "analytic")
        assert np.all(np.abs(exact.tau) <= res)
    assert {log[r.case.name].meta["stability"]["kind"] for r in results} == {"stable", "unstable"}


def test_residual_from_a_decimated_log(tmp_path):
    from eqcheck.sim.mcap_log import write_log

    log, results, dtaus = _injected_case(tmp_path, INJECT, lambda it: np.full(len(it.tau_eq), 3e-4))
    sc = load_scenario(tmp_path / "inject.toml")
    p = write_log(results, scenario=sc, log_dir=tmp_path / "dec", decimate=10)
    dec = load_log(p)
    for r, dtau in zip(results, dtaus):
        est = residual_torque(dec[r.case.name], "claimed")
        np.testing.assert_allclose(est.tau, dtau, rtol=0.05)


# -- inspect -------------------------------------------------------------------------------------------------------
def test_inspect_text(log_path, capsys):
    assert main(["inspect", str(log_path)]) == 0
    out = capsys.readouterr().out
    for name in ("hang", "reach", "slide lift"):
        assert f"case {name}:" in out
    for word in ("max drift", "final drift", "tau_eq", "tau claimed", "resolution", "horizon", "stability",
                 "growth rate", "residual", "even with exact torques", "does NOT hold", "agrees with the simulator"):
        assert word in out, word


def test_inspect_json(log_path, capsys):
    assert main(["inspect", str(log_path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["complete"] is True
    cases = {c["name"]: c for c in d["cases"]}
    assert set(cases) == {"hang", "reach", "slide lift"}
    reach = cases["reach"]
    assert reach["stability"]["kind"] == "unstable" and reach["stability"]["agrees_with_simulator"]
    assert reach["stability"]["stiffness"] == "K_simulated"
    with_k = reach["stability"]["loads_following_points"]  # the force acts off link2's centre of mass
    assert with_k["K_difference"] > 0 and with_k["growth_rate"] != reach["stability"]["growth_rate"]
    assert cases["hang"]["stability"]["loads_following_points"]["K_difference"] == 0
    assert reach["stability"]["growth_rate"] > 0
    assert cases["hang"]["stability"]["kind"] == "stable"
    cl = reach["runs"]["claimed"]
    np.testing.assert_allclose(cl["residual_torque"]["tau"], cl["known_error"], rtol=0.05)
    a = reach["runs"]["analytic"]
    for key in ("max_drift_per_joint", "max_drift_per_joint_full_run", "final_drift", "residual_torque"):
        assert key in a
    assert a["residual_below_resolution"] is True
    assert len(reach["tau_eq"]) == 2 and len(reach["resolution"]) == 2 and reach["horizon"] > 0


def test_inspect_one_case(log_path, capsys):
    assert main(["inspect", str(log_path), "--case", "reach", "--json"]) == 0
    assert [c["name"] for c in json.loads(capsys.readouterr().out)["cases"]] == ["reach"]
    assert main(["inspect", str(log_path), "--case", "nope"]) == 2
    assert "no case 'nope'" in capsys.readouterr().err


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "text", "missing"])
def test_inspect_damaged_log_exits_2_with_one_line(log_path, tmp_path, capsys, damage):
    data = log_path.read_bytes()
    p = tmp_path / "bad.mcap"
    if damage == "truncate":
        p.write_bytes(data[: len(data) // 3])
    elif damage == "flip":
        b = bytearray(data)
        b[len(b) // 2] ^= 0x55
        p.write_bytes(bytes(b))
    elif damage == "empty":
        p.write_bytes(b"")
    elif damage == "text":
        p.write_text("not a log\n")
    assert main(["inspect", str(p)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("eqcheck inspect: error: ")
    assert "Traceback" not in err
    assert main(["plot", str(p), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "x.png").exists()


def test_inspect_partial_reads_what_is_intact(log_path, tmp_path, capsys):
    p = tmp_path / "cut.mcap"
    p.write_bytes(log_path.read_bytes()[: len(log_path.read_bytes()) // 2])
    assert main(["inspect", str(p), "--partial"]) == 0
    cap = capsys.readouterr()
    assert "damaged log" in cap.err and "DAMAGED" in cap.out


# -- plot ----------------------------------------------------------------------------------------------------------
def test_plot_writes_a_png_of_the_requested_size(log_path, tmp_path, capsys):
    out = tmp_path / "drift.png"
    assert main(["plot", str(log_path), "-o", str(out), "--size", "900x700"]) == 0
    assert _png_size(out) == (900, 700)
    assert "wrote" in capsys.readouterr().out


def test_plot_default_size(log_path, tmp_path):
    from eqcheck.report.plots import default_size

    out = tmp_path / "d.png"
    assert main(["plot", str(log_path), "-o", str(out), "--case", "reach"]) == 0
    assert _png_size(out) == default_size(1)
    out3 = tmp_path / "d3.png"
    assert main(["plot", str(log_path), "-o", str(out3)]) == 0
    assert _png_size(out3) == default_size(3)


def test_plot_bad_options(log_path, tmp_path, capsys):
    assert main(["plot", str(log_path), "-o", str(tmp_path / "x.png"), "--size", "big"]) == 2
    assert "--size" in capsys.readouterr().err
    assert main(["plot", str(log_path), "-o", str(tmp_path / "x.txt")]) == 2
    assert main(["plot", str(log_path), "-o", str(tmp_path / "nodir" / "x.png")]) == 2


@pytest.mark.parametrize("command", ["inspect", "plot"])
def test_help(command, capsys):
    with pytest.raises(SystemExit) as e:
        main([command, "--help"])
    assert e.value.code == 0
    assert "log" in capsys.readouterr().out


def test_run_writes_a_log_that_inspect_reads(tmp_path, capsys):
    logs = tmp_path / "logs"
    assert main(["run", str(SCENARIO), "--log-dir", str(logs), "--log-every", "5", "--duration", "0.2"]) == 0
    capsys.readouterr()
    (p,) = list(logs.glob("*.mcap"))
    assert not list(logs.glob(".*"))
    assert main(["inspect", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["meta"]["decimate"] == 5
    assert all(c["runs"]["analytic"]["steps_logged"] == 41 for c in d["cases"])


def test_run_logs_the_auto_schedule_by_default(tmp_path, capsys):
    from eqcheck.sim.mcap_log import AUTO_FRAMES, log_steps

    logs = tmp_path / "logs"
    assert main(["run", str(SCENARIO), "--log-dir", str(logs), "--duration", "0.2"]) == 0
    capsys.readouterr()
    (p,) = list(logs.glob("*.mcap"))
    assert main(["inspect", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["meta"]["decimate"] == "auto" and d["meta"]["auto_frames"] == AUTO_FRAMES
    want = len(log_steps(201, "auto")[0])
    assert all(c["runs"]["analytic"]["steps_logged"] == want for c in d["cases"])
    assert main(["inspect", str(p)]) == 0
    assert f"about {AUTO_FRAMES} frames per run logged" in capsys.readouterr().out
    for bad in ("often", "0", "-3", "1.5"):
        assert main(["run", str(SCENARIO), "--log-dir", str(logs), "--log-every", bad]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "--log-every" in err


def test_stability_explanations():
    unstable = stability(np.eye(2), np.diag([-9.0, 1.0]))
    assert unstable.kind == "unstable" and unstable.growth_rate == pytest.approx(3.0)
    text = unstable.explain(2.0, 1e-9)
    assert "even with exact torques" in text and "exp(3 t)" in text and "round-off" in text
    assert "bounded" in stability(np.eye(1), np.eye(1)).explain()
    assert "t^2" in stability(np.eye(1), np.zeros((1, 1))).explain()


def test_reading_needs_neither_mujoco_nor_sim(log_path, tmp_path):
    """analysis/ must not import sim or mujoco: read, analyse and plot a log in a clean interpreter."""
    import subprocess
    import sys

    code = f"""
import sys
from eqcheck.analysis.drift_analysis import summarize, residual_torque
from eqcheck.analysis.drift_log import load_log
from eqcheck.report.plots import plot_drift
log = load_log({str(log_path)!r})
summarize(log)
residual_torque(log["reach"], "claimed")
plot_drift(log, {str(tmp_path / "p.png")!r})
bad = sorted(m for m in sys.modules if m == "mujoco" or m.startswith("mujoco.") or m == "eqcheck.sim" or m.startswith("eqcheck.sim."))
assert not bad, bad
"""
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run([sys.executable, "-P", "-c", code], cwd=root, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "p.png").exists()


def test_inspect_says_a_diverged_run_diverged(tmp_path, capsys):
    """A claimed run MuJoCo stopped at t = 0 (a control beyond mjMAXVAL) is 'diverged' in inspect, as in the run
    table (it printed the NaN-skipping running maximum, 0, 'over the whole run'); negative control: the analytic
    run of the same case shows its figures."""
    (tmp_path / "rod.xml").write_text(
        '<mujoco><option gravity="0 0 -9.81"/><worldbody><body name="rod"><joint name="j1" axis="0 1 0"/>'
        '<inertial pos="0 0 -0.5" mass="1" diaginertia="0.01 0.01 0.01"/></body></worldbody>'
        '<actuator><motor name="m1" joint="j1"/></actuator></mujoco>')
    sc = tmp_path / "div.toml"
    sc.write_text('model = "rod.xml"\n[check]\nduration = 0.05\n[[case]]\nname = "c"\nq = [0.5]\n'
                  'tau_claimed = [1e12]\n')
    logs = tmp_path / "logs"
    assert main(["run", str(sc), "--log-dir", str(logs)]) == 0  # the analytic case passes; the claim fails
    capsys.readouterr()
    (p,) = list(logs.glob("*.mcap"))
    assert main(["inspect", str(p)]) == 0
    out = capsys.readouterr().out
    claimed = out[out.index("claimed run"):]
    analytic = out[out.index("analytic run"):out.index("claimed run")]
    assert "max drift   diverged within the judged horizon" in claimed, claimed
    assert "diverged" not in analytic and "within the judged horizon" in analytic, analytic

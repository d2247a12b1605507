"""Work without bounds is bad input, refused before anything is allocated: absurd durations and
timesteps, grids and payload ranges too fine to hold, checks whose states would not fit; and a
model without joints has nothing to check. Each refusal is one line naming the option or field and
the figure, exit status 2, with nothing written."""

from __future__ import annotations

import math
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from arms import RR
from eqcheck.analysis.sweep import make_spec, sweep
from eqcheck.cli.main import main
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import MAX_STEPS, CaseSpec, load_scenario
from eqcheck.sim.check import _prepare_all, check_cost, require_budget, run_prepared
from eqcheck.sim.model import prepare
from eqcheck.sim.check import prepare_cases

NO_JOINTS = """
name = "nj"
[[part]]
name = "base"
mass = 1.0
inertia = [1, 1, 1]
[[part]]
name = "plate"
mass = 0.5
inertia = [0.1, 0.1, 0.1]
[[weld]]
parent = "base"
child = "plate"
"""

SCENARIO = """
model = "rr.toml"
[units]
angle = "deg"
[[case]]
name = "c1"
q = [30, -60]
tau_claimed = [1000, 0]
"""


def write(d: Path, name: str, text: str) -> Path:
    p = d / name
    p.write_text(textwrap.dedent(text))
    return p


@pytest.fixture
def rr(tmp_path):
    write(tmp_path, "rr.toml", RR)
    return write(tmp_path, "sc.toml", SCENARIO)


def one_line_exit_2(argv, capsys, *needles):
    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, err
    return err


def peak_mib(fn):
    """Run fn under tracemalloc (numpy reports its buffers to it); return (result or exception, peak MiB)."""
    tracemalloc.start()
    try:
        try:
            out = fn()
        except InputError as e:
            out = e
        return out, tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


# --------------------------------------------------------------------------------------
# durations and timesteps
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("opts,field,needle", [
    (["--duration", "1e9"], "--duration", "1e+12 steps per run"),
    (["--duration", "1e308"], "--duration", "more than 1e300 steps"),
    (["--timestep", "1e-300"], "--timestep", "below 1e-09 s"),
])
def test_cli_absurd_duration_or_timestep_is_one_line(rr, tmp_path, capsys, opts, field, needle):
    err = one_line_exit_2(["run", rr, "--log-dir", tmp_path / "logs", *opts], capsys, f"sc.toml: {field}: ", needle)
    assert "shorten --duration" in err or "raise it" in err
    assert not (tmp_path / "logs").exists() or not any((tmp_path / "logs").iterdir())


def test_scenario_fields_named(tmp_path):
    write(tmp_path, "rr.toml", RR)
    p = write(tmp_path, "big.toml", SCENARIO.replace("[[case]]", "[check]\nduration = 1e308\n[[case]]"))
    with pytest.raises(InputError, match=r"check\.duration: duration 1e\+308 s"):
        load_scenario(p)
    p = write(tmp_path, "tiny.toml", SCENARIO + "timestep = 1e-300\n")
    with pytest.raises(InputError, match=r"case\[0\]\.timestep: timestep 1e-300 s is below"):
        load_scenario(p)
    # the limit itself is allowed (a long check is the user's choice): 1e9 steps pass the reader
    p = write(tmp_path, "edge.toml", SCENARIO + f"duration = {MAX_STEPS * 1e-3}\n")
    assert load_scenario(p).cases[0].duration == pytest.approx(1e6)


def test_check_budget_refuses_before_simulating(rr):
    """2e8 steps of a 2-joint arm: the figure (GiB) and the options, not a 20 GiB allocation."""
    sc = load_scenario(rr, overrides={"duration": 2e5})
    items = _prepare_all(sc)
    out, peak = peak_mib(lambda: run_prepared(items))
    assert isinstance(out, InputError), out
    text = str(out)
    assert "case 'c1'" in text and "200,000,000 steps per run" in text and "GiB of memory" in text
    assert "--duration" in text and "--timestep" in text and "of simulation" in text
    assert peak < 50, peak


def test_check_cost_estimate_matches_the_measured_peak(rr):
    """The estimate is honest: within [1x, 2x] of the peak tracemalloc measures (negative control: a
    budget just below the estimate refuses, just above accepts)."""
    sc = load_scenario(rr, overrides={"duration": 20.0})
    items = _prepare_all(sc)
    cost = check_cost(items)
    assert cost.steps == 2 * 20_000
    out, peak = peak_mib(lambda: run_prepared(items))
    assert not isinstance(out, InputError)
    assert peak * 2**20 <= cost.bytes * 1.1 and cost.bytes <= 2 * peak * 2**20, (peak, cost)
    with pytest.raises(InputError, match="more than the"):
        require_budget(items, max_bytes=cost.bytes - 1)
    assert require_budget(items, max_bytes=cost.bytes).bytes == cost.bytes
    # the log is counted when one will be written, and grows with the logged steps
    assert check_cost(items, log_every=1).bytes > check_cost(items, log_every=100).bytes > cost.bytes


def test_case_spec_beyond_any_step_count_is_refused_not_overflowed(tmp_path):
    """A CaseSpec built in Python (the sweep's verification) never reaches int(round(inf))."""
    arm_path = write(tmp_path, "rr.toml", RR)
    arm = load_arm(arm_path)
    cm = prepare(arm, path=arm_path)
    case = CaseSpec(name="x", model_path=arm_path, q=(0.5, -0.5), gravity=True, loads=(), tau_claimed=None,
                    duration=1e308, timestep=1e-3, tolerance=1e-6)
    items = prepare_cases([case], arm, cm)
    with pytest.raises(InputError, match="more than 1e300 steps per run"):
        run_prepared(items)


# --------------------------------------------------------------------------------------
# sweeps
# --------------------------------------------------------------------------------------
def test_sweep_grid_refused_before_allocating(tmp_path):
    arm = load_arm(write(tmp_path, "rr.toml", RR))
    step = 1e-9 * math.pi / 180  # 'j1=0:180:1e-9deg': 1.8e11 values, 1.3 TiB as float64
    out, peak = peak_mib(lambda: make_spec(arm, {"j1": (0.0, math.pi, step)}))
    assert isinstance(out, InputError) and "TiB of memory" in str(out) and "180,000,000,001 poses" in str(out), out
    assert peak < 20, peak
    # a step so small that the count overflows a float
    with pytest.raises(InputError, match="more than 1e300 poses"):
        make_spec(arm, {"j1": (0.0, math.pi, 5e-324)})
    # negative control: the same grid coarser is accepted and swept
    spec = make_spec(arm, {"j1": (0.0, math.pi, math.pi / 90)})
    assert spec.npose == 91 and sweep(arm, spec).tau.shape == (91, 1, 2)
    # the byte budget alone refuses too (here: 91 poses of 2 joints need 8.2 kB)
    with pytest.raises(InputError, match="of memory"):
        make_spec(arm, {"j1": (0.0, math.pi, math.pi / 90)}, max_bytes=1000)


def test_sweep_cli_refusals_write_nothing(tmp_path, capsys):
    arm = write(tmp_path, "rr.toml", RR)
    out = tmp_path / "out"
    one_line_exit_2(["sweep", arm, "-o", out, "--grid", "j1=0:180:1e-9deg"], capsys, "--grid: ", "TiB")
    one_line_exit_2(["sweep", arm, "-o", out, "--payload", "link2:0:1e9:1e-9"], capsys, "--payload: ", "1e+18")
    one_line_exit_2(["sweep", arm, "-o", out, "--samples", "10", "--duration", "1e308"], capsys, "--duration: ")
    one_line_exit_2(["sweep", arm, "-o", out, "--samples", "10", "--timestep", "1e-300"], capsys, "--timestep: ")
    assert not out.exists()


# --------------------------------------------------------------------------------------
# a model without joints
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("command", ["run", "run --no-log", "torques", "report"])
def test_model_without_joints_is_bad_input(tmp_path, capsys, command):
    write(tmp_path, "nj.toml", NO_JOINTS)
    sc = write(tmp_path, "sc.toml", 'model = "nj.toml"\n[[case]]\nname = "a"\nq = []\n')
    argv = command.split() + [sc]
    if command.startswith("run"):
        argv += ["--log-dir", tmp_path / "logs"]
    if command == "report":
        argv += ["-o", tmp_path / "rep"]
    one_line_exit_2(argv, capsys, "sc.toml: model: ", "has no joints: nothing to check")
    assert not (tmp_path / "logs").exists() and not (tmp_path / "rep").exists()


def test_sweep_and_library_without_joints(tmp_path, capsys):
    p = write(tmp_path, "nj.toml", NO_JOINTS)
    one_line_exit_2(["sweep", p, "-o", tmp_path / "out"], capsys, "nj.toml: model: ", "nothing to sweep")
    arm = load_arm(p)
    with pytest.raises(InputError, match="nothing to sweep"):
        make_spec(arm, samples=10)
    case = CaseSpec(name="a", model_path=p, q=(), gravity=True, loads=(), tau_claimed=None, duration=1.0,
                    timestep=1e-3, tolerance=1e-6)
    with pytest.raises(InputError, match="nothing to check"):
        prepare_cases([case], arm, prepare(arm, path=p))
    assert np.isfinite(arm.total_mass)  # the model itself is fine: only checking it is meaningless

"""Workspace sweeps: the kernel against tau_eq_jacobian, worst cases against brute force, samples
within limits, payload linearity, MuJoCo verification (and a corrupted torque failing), Dask ==
local, the CLI's files, JSON and bad input."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive
from eqcheck.analysis.sweep import Payload, StaticKernel, make_spec, poses, sweep, tau_chunk
from eqcheck.analysis.wrench import Load
from arms import rated_rr
from clusters import local_cluster
from chains import make_case, random_q
from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.sim.sweep import verify

REPO = Path(__file__).resolve().parent.parent
SEED_ARM = REPO / "models" / "seed_arm_rr.toml"
DEG = np.pi / 180

RATED = rated_rr(gear1=2, rating1=750, rating2=5000, name="rated_rr")


@pytest.fixture(scope="module")
def seed_arm():
    return load_arm(SEED_ARM)


@pytest.fixture
def rated(tmp_path):
    p = tmp_path / "rated.toml"
    p.write_text(textwrap.dedent(RATED))
    return p


# --------------------------------------------------------------------------------------
# the kernel is tau_eq
# --------------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(40))
def test_kernel_equals_jacobian_method_on_random_trees(seed):
    case = make_case(seed)  # trees, prismatic and skew joints, welded bodies, two joints on a body
    rng = np.random.default_rng(seed + 1000)
    q = random_q(rng, case.arm, 37)
    cols = [(True, case.loads), (False, case.loads), (True, ())]
    got = StaticKernel(case.arm, cols)(q, block=16)  # several blocks, one partial
    for c, (grav, loads) in enumerate(cols):
        ref = tau_eq_jacobian(case.arm, q, loads, gravity=grav)
        scale = np.max(np.abs(ref)) + 1e-9
        assert np.max(np.abs(got[:, c] - ref)) <= 1e-12 * scale, (case, c)


def test_kernel_catches_a_wrong_model(seed_arm):
    """Negative control: the comparison above can fail (a heavier link changes tau)."""
    q = np.random.default_rng(0).uniform(0, 1, (20, 2))
    b = seed_arm.bodies[2]
    heavier = dataclasses.replace(seed_arm, bodies=seed_arm.bodies[:2] + (dataclasses.replace(b, mass=b.mass * 1.001),))
    got = StaticKernel(heavier, [(True, ())])(q)[:, 0]
    ref = tau_eq_jacobian(seed_arm, q)
    assert np.max(np.abs(got - ref)) > 1e-6


# --------------------------------------------------------------------------------------
# the sweep
# --------------------------------------------------------------------------------------
def test_grid_worst_case_equals_brute_force_loop(seed_arm):
    load = Load(2, (0.9, 0.0, 0.0), force=(0.3, -2.0, 0.0), moment=(0.0, 0.0, 0.05))
    spec = make_spec(seed_arm, {"joint1": (0, 180 * DEG, 7.5 * DEG), "joint2": (-90 * DEG, 90 * DEG, 10 * DEG)},
                     loads=(load,))
    assert spec.grid_shape == (25, 19)
    res = sweep(seed_arm, spec, chunk=100)
    best = [(-1.0, None, None)] * 2
    for a in spec.axes[0].values():
        for b in spec.axes[1].values():
            t = tau_eq_jacobian(seed_arm, np.array([a, b]), (load,))
            for j in range(2):
                if abs(t[j]) > best[j][0]:
                    best[j] = (abs(t[j]), (a, b), t[j])
    worst = res.worst()
    for j in range(2):
        assert worst[j]["abs_tau"] == pytest.approx(best[j][0], rel=1e-12)
        assert worst[j]["tau"] == pytest.approx(best[j][2], rel=1e-12)
        # the pose: the same one, or a tie to round-off
        t_at = tau_eq_jacobian(seed_arm, np.array(worst[j]["q"]), (load,))[j]
        assert abs(t_at) == pytest.approx(best[j][0], rel=1e-12)
    # grid poses: the last joint varies fastest, both ends included
    assert np.allclose(res.q[:3, 1], np.array([-90, -80, -70]) * DEG)
    assert res.q[-1, 0] == pytest.approx(np.pi) and res.q[-1, 1] == pytest.approx(np.pi / 2)


def test_random_samples_stay_within_limits_and_do_not_depend_on_chunking(seed_arm):
    spec = make_spec(seed_arm, samples=20_000, seed=7)
    res = sweep(seed_arm, spec, chunk=3_001)
    for j, joint in enumerate(seed_arm.joints):
        lo, hi = joint.range
        assert res.q[:, j].min() >= lo and res.q[:, j].max() <= hi
        assert res.q[:, j].max() - res.q[:, j].min() > 0.99 * (hi - lo)  # fills the range
    assert np.array_equal(res.q, sweep(seed_arm, spec, chunk=100_000).q)
    assert np.array_equal(poses(spec, 5_000, 5_010), res.q[5_000:5_010])
    assert not np.array_equal(res.q, sweep(seed_arm, make_spec(seed_arm, samples=20_000, seed=8)).q)
    # a restricted range and a fixed joint
    spec = make_spec(seed_arm, {"joint1": (10 * DEG, 20 * DEG, None), "joint2": (0.3, 0.3, None)}, samples=500)
    q = poses(spec, 0, 500)
    assert q[:, 0].min() >= 10 * DEG and q[:, 0].max() <= 20 * DEG and np.all(q[:, 1] == 0.3)


def test_payload_sweep_is_linear_in_the_payload(seed_arm):
    point = (1.0, 0.0, 0.0)
    masses = (0.0, 0.25, 0.5, 1.0, 2.0)
    spec = make_spec(seed_arm, {"joint1": (0, np.pi, 0.3), "joint2": (-1.5, 1.5, 0.5)},
                     payload=Payload(2, point, masses))
    res = sweep(seed_arm, spec)
    tau = res.tau  # npose x npayload x nq
    slope = tau[:, -1] - tau[:, 0]
    for k, m in enumerate(masses):
        assert np.allclose(tau[:, k], tau[:, 0] + (m / 2.0) * slope, rtol=0, atol=1e-12)
        g = np.asarray(seed_arm.gravity)
        direct = tau_eq_jacobian(seed_arm, res.q, (Load(2, point, force=m * g),))
        assert np.allclose(tau[:, k], direct, rtol=1e-12, atol=1e-12)
    # 1 kg at 2 m from joint 1 on a horizontal arm: 9.81 N m more at joint 1
    i0 = int(np.flatnonzero((res.q[:, 0] == 0) & (res.q[:, 1] == 0))[0])
    assert tau[i0, masses.index(1.0), 0] - tau[i0, 0, 0] == pytest.approx(9.81 * 2.0, rel=1e-12)


@pytest.mark.parametrize("method", ["kernel", "jacobian", "recursive"])
def test_a_payload_weighs_nothing_with_gravity_off(seed_arm, method):
    """tau_chunk's payload is a weight, mass x gravity: with gravity off every payload column is the torque of
    the fixed loads alone (it used to add m g all the same); negative control: with gravity on it adds m g."""
    q = random_q(np.random.default_rng(3), seed_arm, 40)
    fixed = (Load(2, (0.3, 0.0, 0.0), force=(0.0, 4.0, 0.0)),)
    pay = Payload(2, (0.5, 0.0, 0.0), (0.0, 1.0, 7.5))
    off = tau_chunk(seed_arm, q, fixed, pay, gravity=False, method=method)
    assert off.shape == (40, 3, seed_arm.nq)
    want = tau_eq_jacobian(seed_arm, q, fixed, gravity=False)
    for k in range(3):
        assert np.allclose(off[:, k], want, rtol=1e-12, atol=1e-12)
    on = tau_chunk(seed_arm, q, fixed, pay, gravity=True, method=method)
    g = np.asarray(seed_arm.gravity)
    weight = tau_eq_jacobian(seed_arm, q, fixed + (Load(2, (0.5, 0.0, 0.0), force=7.5 * g),))
    assert np.allclose(on[:, 2], weight, rtol=1e-12, atol=1e-12)
    assert np.abs(on[:, 2] - on[:, 0]).max() > 1.0, "with gravity the payload's weight is there"


def test_methods_agree(seed_arm):
    spec = make_spec(seed_arm, samples=3000, payload=Payload(2, (0.5, 0.0, 0.0), (0.0, 1.0)))
    ref = sweep(seed_arm, spec, method="jacobian").tau
    for method in ("kernel", "recursive"):
        assert np.allclose(sweep(seed_arm, spec, method=method).tau, ref, rtol=1e-12, atol=1e-12)
    q = poses(spec, 0, 50)
    assert np.allclose(tau_chunk(seed_arm, q, method="recursive")[:, 0], tau_eq_recursive(seed_arm, q).tau)


def test_headroom_against_motor_rating(rated):
    arm = load_arm(rated)
    res = sweep(arm, make_spec(arm, {"j1": (0, np.pi, 5 * DEG), "j2": (-np.pi / 2, np.pi / 2, 5 * DEG)}))
    # capacity = rating x gear: 750 N mm x 2 and 5000 N mm x 1
    assert np.allclose(res.capacity, [1.5, 5.0])
    assert np.allclose(res.headroom, res.capacity - np.abs(res.tau))
    w = res.worst()
    # joint 1, arm horizontal: (0.3 * 0.25 + 0.2 * 0.7) * 9.81 N m
    assert w[0]["abs_tau"] == pytest.approx(0.215 * 9.81, rel=1e-9)
    assert w[0]["headroom"] == pytest.approx(1.5 - 0.215 * 9.81, rel=1e-9) and w[0]["headroom"] < 0
    assert w[1]["headroom"] > 0


def test_bad_specs_raise_input_error(seed_arm):
    cases = [
        ({"nope": (0, 1, 0.1)}, None, "unknown joint"),
        ({"joint1": (0, 4.0, 0.1)}, None, "outside its limits"),
        ({"joint1": (0, 1.0, 0.0)}, None, "step must be > 0"),
        ({"joint1": (0, 1.0, -0.1)}, None, "step must be > 0"),
        ({"joint1": (1.0, 0.5, 0.1)}, None, "below start"),
        ({}, 0, "at least 1"),
        ({"joint1": (0, 1.0, None)}, None, "needs a step"),
        ({"joint1": (0, 3.0, 1e-7), "joint2": (-1.5, 1.5, 1e-7)}, None, "exceeds the limit"),
    ]
    for ranges, samples, message in cases:
        with pytest.raises(InputError, match=message):
            make_spec(seed_arm, ranges, samples=samples)


# --------------------------------------------------------------------------------------
# verification in MuJoCo
# --------------------------------------------------------------------------------------
def test_worst_poses_hold_in_mujoco_and_a_corrupted_torque_fails(seed_arm):
    spec = make_spec(seed_arm, {"joint1": (0, np.pi, 15 * DEG), "joint2": (-np.pi / 2, np.pi / 2, 15 * DEG)},
                     payload=Payload(2, (1.0, 0.0, 0.0), (0.0, 0.5)),
                     loads=(Load(1, (0.5, 0.0, 0.0), force=(0.0, 0.0, 0.0), moment=(0.0, 0.0, 0.1)),))
    res = sweep(seed_arm, spec)
    checks = verify(res, seed_arm, SEED_ARM, 4, duration=0.5)
    assert len(checks) == 4 and all(c.held for c in checks), [c.reasons for c in checks]
    picks = res.worst_cases(4)
    assert picks[0] in {(w["pose_index"], w["payload_index"]) for w in res.worst()}
    assert all(c.payload_mass == 0.5 for c in checks[:2])
    # the sweep's own numbers are what is simulated: spoil them by 0.1 % and the check fails
    spoiled = res.tau.copy()
    p, k = picks[0]
    spoiled[p, k] *= 1.001
    bad = verify(dataclasses.replace(res, tau=spoiled), seed_arm, SEED_ARM, picks=[picks[0], picks[1]],
                 duration=0.5)
    assert not bad[0].held and any("sweep torque" in r and "drift" in r for r in bad[0].reasons), bad[0].reasons
    assert bad[1].held


# --------------------------------------------------------------------------------------
# Dask: two workers on loopback give exactly the local result
# --------------------------------------------------------------------------------------
def test_dask_two_workers_equal_local(seed_arm):
    distributed = pytest.importorskip("distributed")
    spec = make_spec(seed_arm, samples=60_000, seed=11, payload=Payload(2, (1.0, 0.0, 0.0), (0.0, 0.5, 1.0)))
    local = sweep(seed_arm, spec, chunk=7_000)
    cluster = client = None
    try:
        cluster = local_cluster(n_workers=2, threads_per_worker=1, processes=True)
        client = distributed.Client(cluster)
        remote = sweep(seed_arm, spec, chunk=7_000, client=client)
        assert len(client.scheduler_info()["workers"]) == 2
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    assert np.array_equal(remote.q, local.q)
    assert np.array_equal(remote.tau, local.tau)
    assert remote.worst() == local.worst()


# --------------------------------------------------------------------------------------
# the CLI
# --------------------------------------------------------------------------------------
def cli(*args):
    return subprocess.run([sys.executable, "-P", "-m", "eqcheck", "sweep", *map(str, args)], capture_output=True,
                          text=True, cwd=REPO)


def test_cli_writes_npz_png_and_json(tmp_path):
    out = tmp_path / "out"
    res = cli(SEED_ARM, "--grid", "joint1=0:180:10deg", "--grid", "joint2=-90:90:10deg", "--payload",
              "link2:0:1:0.5@1000,0,0", "--length-unit", "mm", "--load", "link1:0,-1,0@500,0,0", "--verify", "2",
              "--duration", "0.5", "--json", "--save-poses", "-o", out)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["mode"] == "grid" and doc["npose"] == 19 * 19 and doc["npayload"] == 3
    assert [w["joint"] for w in doc["worst"]] == ["joint1", "joint2"]
    w1 = doc["worst"][0]
    # joint 1, horizontal, 1 kg at 2 m, 1 N at 0.5 m, plus the arm's own 2.2747 N m (seed report)
    assert w1["abs_tau"] == pytest.approx(9.81 * 2.0 + 0.5 + 2.274695, rel=1e-5)
    assert w1["q"] == [0.0, 0.0] and w1["payload_mass"] == 1.0
    assert len(doc["verification"]) == 2 and all(v["passed"] for v in doc["verification"]) and doc["passed"]
    data = np.load(out / "sweep.npz")
    assert data["tau"].shape == (361, 3, 2) and data["q"].shape == (361, 2) and data["tau"].dtype == np.float32
    assert list(data["joint_names"]) == ["joint1", "joint2"] and tuple(data["grid_shape"]) == (19, 19)
    assert np.allclose(data["axis_joint1"], np.arange(19) * 10 * DEG)
    assert np.all(np.isnan(data["headroom"]))  # the seed arm's motors are unrated
    # the map (worst payload per pose) is the per-pose torques' worst over the payloads, and the exact worst case
    assert data["abs_tau_map"].shape == (19, 19, 2)
    np.testing.assert_allclose(data["abs_tau_map"].reshape(361, 2), np.abs(data["tau"]).max(axis=1), rtol=1e-6)
    assert data["worst_tau"][0] == pytest.approx(w1["tau"], rel=0, abs=0) and data["worst_tau"].dtype == np.float64
    assert data["hist_counts"].sum(axis=1).tolist() == [361, 361]
    png = (out / "sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    assert matplotlib.image.imread(out / "sweep.png").shape[0] > 100


def test_cli_rated_arm_beyond_capacity_exits_1_and_histograms(rated, tmp_path):
    res = cli(rated, "--samples", "2000", "--verify", "1", "--duration", "0.2", "--json", "-o", tmp_path)
    assert res.returncode == 1, res.stderr
    doc = json.loads(res.stdout)
    assert doc["beyond_capacity"] == ["j1"] and not doc["passed"]
    v = doc["verification"][0]
    assert not v["passed"] and any("saturated" in r for r in v["reasons"])
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"


BAD_GRIDS = [
    (["--grid", "elbow=0:1:0.1"], "unknown joint 'elbow'"),
    (["--grid", "joint1=0:200:10deg"], "outside the limits of joint 'joint1': [0, 180] deg"),
    (["--grid", "joint1=0:90:0deg"], "step must be > 0"),
    (["--grid", "joint1=0:90:-5deg"], "step must be > 0"),
    (["--grid", "joint1=0..90"], "malformed"),
    (["--grid", "joint1=0:90deg"], "needs a step"),
    (["--grid", "joint1=0:90:10mm"], "does not fit"),
    (["--load", "link2:1,2"], "3 or 6"),
    (["--load", "nobody:0,0,1"], "unknown body or part"),
    (["--payload", "link2:0:1:0"], "step must be > 0"),
]


@pytest.mark.parametrize("args,message", BAD_GRIDS, ids=[" ".join(a) for a, _ in BAD_GRIDS])
def test_cli_bad_input_exit_2_with_one_line(tmp_path, args, message):
    res = cli(SEED_ARM, *args, "-o", tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and res.stderr.count("\n") == 1, res.stderr
    assert message in res.stderr, res.stderr

"""The fast paths of issue 15 against their definitions: the same figures, bit for bit where the arithmetic is
the same, and never a laxer verdict.

* `analysis.resolution.horizons` (entry by entry, in chunks of cases) against the definition written out plainly:
  the round-off bound max_i sum_j |G_ij[k]| floor_j over every step, the horizon before the first step beyond
  the share, the per-joint peaks up to it, the worst direction on the sampled steps; stable, unstable (short
  horizons) and overflowed responses;
* `analysis.linear.discrete_G` (written time last) against plain stepping of the integrator;
* the batched stability and fidelity against `classify` and `fidelity` case by case;
* `sim.verdict.implied_torque_error` against its definition (non-finite drift, large drift);
* `sim.verdict.judge_batch` (a batch's runs reduced at once) against `judge` run by run;
* the run table's largest drift per joint (`report.tables.horizon_peaks`, joint by joint) against the window;
* the arm's derived views and `locate`, kept per arm (`models.arm.ArmModel`), against their definitions; `_vec3`'s
  shortcut for three finite floats against the checked conversion; the preparation's batched inertia check
  (`analysis.singularity.first_singular_inertia`) against `singular_inertia` case by case;
* the check in pipelined batches (`sim.check.PIPELINE_CASES`, a short last one: `pipeline_sizes`) against one batch;
* the scenario reader's shortcuts (one parse per file's bytes, numbers checked inline) against the slow path.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from eqcheck.analysis import linear, resolution
from eqcheck.analysis.resolution import FLOOR_SHARE, reach_radius, sampled_steps


def random_cases(n, nq, seed, *, unstable=0.3):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, nq, nq))
    Ms = A @ np.swapaxes(A, 1, 2) + nq * np.eye(nq)
    B = rng.normal(size=(n, nq, nq))
    Ks = B @ np.swapaxes(B, 1, 2) * rng.uniform(1, 50, (n, 1, 1))
    flip = rng.uniform(size=n) < unstable
    Ks[flip] *= -rng.uniform(20, 400, (flip.sum(), 1, 1))  # unstable poses: short horizons, overflow at the end
    floors = 10.0 ** rng.uniform(-17, -13, (n, nq))
    tols = 10.0 ** rng.uniform(-8, -4, n)
    return Ms, Ks, floors, tols


def reference_horizon(G, time, tol, floor, phase):
    """The definition, one case at a time, with plain numpy (G: nt x nq x nq)."""
    nt, nq = G.shape[0], G.shape[-1]
    with np.errstate(invalid="ignore"):
        bound = np.array([np.max(np.abs(G[k]) @ floor) for k in range(nt)])
    bound = np.where(np.isnan(bound), np.inf, bound)
    last = nt - 1
    for k in range(nt):
        if not bound[k] <= FLOOR_SHARE * tol:
            last = max(k - 1, min(1, nt - 1))
            break
    peak = np.max(np.abs(G[: last + 1]), axis=(0, 1))
    with np.errstate(divide="ignore"):
        res = np.where(peak > 0, tol / np.where(peak > 0, peak, 1.0), np.inf)
    steps = sampled_steps(last, phase)
    rows = G[steps].reshape(-1, nq)
    r, exact = reach_radius(rows)
    worst = tol / r if r > 0 else math.inf
    return last, res, worst, exact and len(steps) == last + 1, float(np.max(bound[: last + 1]))


@pytest.mark.parametrize("nq, integrator", [(1, "EULER"), (2, "EULER"), (2, "RK4"), (3, "IMPLICITFAST")])
def test_horizons_equal_the_definition(nq, integrator, monkeypatch):
    n, nstep, h = 40, 700, 0.004
    Ms, Ks, floors, tols = random_cases(n, nq, seed=nq)
    rs, G = linear.response_stack(Ms, Ks, timestep=h, nstep=nstep, integrator=integrator)
    phases = [r.phase for r in rs]
    monkeypatch.setattr(resolution, "CHUNK", 7)  # several chunks, the last one short
    got = resolution.horizons(G, rs[0].time, tolerances=tols, floors=floors, phases=phases)
    short = 0
    for i, hz in enumerate(got):
        last, res, worst, exact, floor_drift = reference_horizon(np.asarray(G[i]), rs[0].time, tols[i], floors[i],
                                                                 phases[i])
        assert hz.last == last and hz.full == (last == nstep)
        short += not hz.full
        assert np.array_equal(hz.resolution, res)
        # the worst direction: the same figure (exact hulls agree to round-off, bounds equal)
        assert hz.resolution_worst == pytest.approx(worst, rel=1e-12) and hz.exact == exact
        assert hz.floor_drift == pytest.approx(floor_drift, rel=1e-15, abs=0)
    assert short >= 3, "unstable cases with a horizon shorter than the run"
    # chunking changes nothing
    monkeypatch.setattr(resolution, "CHUNK", 1000)
    whole = resolution.horizons(G, rs[0].time, tolerances=tols, floors=floors, phases=phases)
    for a, b in zip(got, whole):
        assert (a.last, a.floor_drift, a.resolution_worst, a.exact) == (b.last, b.floor_drift, b.resolution_worst,
                                                                        b.exact)
        assert np.array_equal(a.resolution, b.resolution)


def test_horizons_negative_control():
    """A response one step longer at the horizon's edge changes the horizon: the comparison can fail."""
    Ms, Ks, floors, tols = random_cases(6, 2, seed=9, unstable=1.0)
    rs, G = linear.response_stack(Ms, Ks, timestep=0.004, nstep=700)
    hz = resolution.horizons(G, rs[0].time, tolerances=tols, floors=floors, phases=[r.phase for r in rs])
    i = next(i for i, x in enumerate(hz) if not x.full)
    spoiled = np.array(G, copy=True)
    spoiled[i, hz[i].last] *= 1e6  # the last judged step's response far beyond the share
    again = resolution.horizons(spoiled, rs[0].time, tolerances=tols, floors=floors, phases=[r.phase for r in rs])
    assert again[i].last < hz[i].last


def test_discrete_G_is_plain_stepping_in_its_layout():
    Ms, Ks, _, _ = random_cases(5, 3, seed=4)
    for integrator in ("EULER", "RK4"):
        for nstep in (1, 2, 17, 100):
            G = linear.discrete_G(Ms, Ks, 0.003, nstep, integrator)
            assert G.shape == (5, nstep + 1, 3, 3)
            assert np.moveaxis(G, 1, -1).strides[-1] == G.itemsize  # each entry's series contiguous
            Phi, Gam = linear.step_matrices(Ms, Ks, 0.003, integrator)
            x = np.zeros_like(Gam)
            ref = [x[:, :3]]
            for _ in range(nstep):
                x = Phi @ x + Gam
                ref.append(x[:, :3])
            np.testing.assert_allclose(G, np.stack(ref, 1), rtol=1e-11, atol=1e-300)


def test_batched_stability_and_fidelity_equal_the_single_case_functions():
    rng = np.random.default_rng(5)
    n = 300
    Ms = np.broadcast_to(np.eye(2), (n, 2, 2)).copy()
    Ks = rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(-12, 6, (n, 1, 1))
    Ks[::7] = 0.0  # marginal
    Ks[::11, 0, 1] += 40.0  # non-symmetric: complex modes
    for nstep, h in ((0, 1e-3), (2000, 1e-3), (50, 0.2)):  # 0.2 s: some modes not represented
        rs = linear.linear_responses(Ms, Ks, timestep=h, nstep=nstep)
        mu = np.linalg.eigvals(np.linalg.solve(Ms, Ks))
        kinds = set()
        for r, m in zip(rs, mu):
            kind, growth = linear.classify(m)
            assert (r.stability.kind, r.stability.growth_rate) == (kind, growth)
            assert r.stability.eigenvalues == tuple(complex(x) for x in np.asarray(m, complex))
            assert r.fidelity == linear.fidelity(m, h, nstep)
            kinds.add(kind)
            kinds.add(r.fidelity.represented)
        assert {"stable", "unstable", "marginal"} <= kinds
        if nstep == 50:
            assert False in kinds  # some not represented: the bisection path


def reference_implied(G, drift):
    nq = drift.shape[1]
    if not np.all(np.isfinite(drift[:2])):
        return np.full(nq, np.nan)
    small = np.maximum.accumulate(np.max(np.abs(np.nan_to_num(drift, nan=np.inf)), axis=1)) <= 1e-3
    n = max(int(np.sum(small)), min(3, len(drift)))
    A, b = G[:n].reshape(-1, nq), drift[:n].reshape(-1)
    if not np.any(A) or not np.all(np.isfinite(A)):
        return np.zeros(nq) if not np.any(A) else np.full(nq, np.nan)
    return np.linalg.lstsq(A, b, rcond=None)[0]


def test_implied_torque_error_equals_its_definition():
    from eqcheck.sim.verdict import implied_torque_error

    Ms, Ks, _, _ = random_cases(4, 2, seed=2)
    G = linear.discrete_G(Ms, Ks, 0.002, 400)
    rng = np.random.default_rng(0)
    for i in range(4):
        dtau = rng.normal(size=2)
        drift = np.einsum("tij,j->ti", G[i], dtau) + rng.normal(size=(401, 2)) * 1e-12
        variants = [drift, drift * 1e4]  # a drift that leaves the linear range
        bad = drift.copy()
        bad[200:, 1] = np.nan
        variants.append(bad)
        bad = drift.copy()
        bad[150:, 0] = -np.inf
        variants.append(bad)
        bad = drift.copy()
        bad[1, 0] = np.nan
        variants.append(bad)
        for d in variants:
            got, want = implied_torque_error(G[i], d), reference_implied(np.asarray(G[i]), d)
            assert np.array_equal(got, want, equal_nan=True)
        assert np.allclose(implied_torque_error(G[i], drift), dtau, rtol=1e-6)


def test_check_in_batches_equals_one_batch(monkeypatch, tmp_path):
    """The pipelined check (batches simulated in the background, judged as they come) gives the same results
    as one batch: verdicts, figures, trajectories, notes."""
    import eqcheck.sim.check as check
    from eqcheck.models.scenario import load_scenario

    rng = np.random.default_rng(3)
    lines = ['model = "%s"' % (check.Path(check.__file__).parents[1] / "models" / "seed_arm_rr.toml"),
             "[units]", 'length = "mm"', 'angle = "deg"', "[check]", "duration = 0.3", "timestep = 0.001"]
    for k in range(11):
        lines += ["[[case]]", f'name = "c{k}"', f"q = [{rng.uniform(0, 180):.4f}, {rng.uniform(-90, 90):.4f}]"]
        if k % 3 == 0:
            lines += ["tau_claimed = [600, 200]"]
        if k % 4 == 1:
            lines += ["duration = 0.2"]
    p = tmp_path / "s.toml"
    p.write_text("\n".join(lines) + "\n")
    sc = load_scenario(p)
    one = check.check_scenario(sc)
    monkeypatch.setattr(check, "PIPELINE_CASES", 4)
    monkeypatch.setattr(check, "PIPELINE_TAIL", 1)  # groups of 8 and 3 cases: batches 4, 3, 1 and 2, 1
    assert check.pipeline_sizes(8) == [4, 3, 1] and check.pipeline_sizes(3) == [2, 1]
    many = check.check_scenario(sc)
    assert [r.to_json() for r in one] == [r.to_json() for r in many]
    for a, b in zip(one, many):
        for x, y in ((a.analytic, b.analytic), (a.claimed, b.claimed)):
            assert (x is None) == (y is None)
            if x is not None:
                assert np.array_equal(x.q, y.q) and np.array_equal(x.drift, y.drift) and x.verdict == y.verdict
    assert any(r.claimed is not None and not r.claimed.passed for r in many)


def test_toml_parsed_once_per_bytes(tmp_path):
    from eqcheck.models import tomlread

    p = tmp_path / "a.toml"
    p.write_text("x = 1\n")
    first = tomlread.load_toml(p)
    assert tomlread.load_toml(p) is first  # the same bytes: not parsed again
    p.write_text("x = 2\n")  # same size, and possibly the same modification time
    assert tomlread.load_toml(p) == {"x": 2}


@pytest.mark.parametrize("value, message", [(float("nan"), "must be finite"), (float("inf"), "must be finite"),
                                            (True, "must be a number"), ("1", "must be a number"),
                                            (10**400, "must be finite"), (2e9, "physically sensible bound")])
def test_vector_fast_path_refuses_what_the_slow_path_refuses(value, message):
    from eqcheck.models.errors import InputError
    from eqcheck.models.tomlread import check_vector

    assert check_vector("f.toml", "load.point", [1, 2.5, -3], 3, bound=("length", 1e-3)) == (1.0, 2.5, -3.0)
    with pytest.raises(InputError, match=message) as e:
        check_vector("f.toml", "load.point", [0.0, value, 1.0], 3, bound=("length", 1.0))
    assert "load.point[1]" in str(e.value)


def test_cross_is_numpys():
    from eqcheck.sim.wrenches import _cross

    rng = np.random.default_rng(1)
    for _ in range(2000):
        a = rng.normal(size=3) * 10.0 ** rng.uniform(-30, 30, 3)
        b = rng.normal(size=3) * 10.0 ** rng.uniform(-30, 30, 3)
        assert np.array_equal(_cross(a, tuple(b)), np.cross(a, b))


def _judge_inputs(n, nq, seed):
    """Runs of random cases (stable and unstable) on one time grid: their responses, horizons and drifts, with
    drift beyond the tolerance, non-finite states (from the start, within and after the horizon) and stops."""
    from eqcheck.analysis.linear import response_stack

    Ms, Ks, floors, tols = random_cases(n, nq, seed)
    rs, G = response_stack(Ms, Ks, timestep=0.002, nstep=300, integrator="EULER")
    hs = resolution.horizons(G, rs[0].time, tolerances=tols, floors=floors, phases=[r.phase for r in rs])
    rng = np.random.default_rng(seed)
    D = np.einsum("ntij,nj->nti", np.nan_to_num(G, posinf=0, neginf=0), rng.normal(size=(n, nq)) * 1e-9)
    D += rng.normal(size=D.shape) * 1e-13
    D[1::7] *= 1e6  # beyond the tolerance
    D[2::7, 150:, 0] = np.nan  # diverged mid-run
    D[3::7, 1:, -1] = np.inf  # diverged at once
    D[4::7, 0, 0] = np.nan
    D[5::7, 290:] = np.nan  # after most horizons
    D[6::7, 2:, 0] += 0.01  # large (beyond the linear range) from step 2: the fit keeps its 3 leading samples
    stopped = [(0.2, "MuJoCo stopped simulating the case at t = 0.2 s: the run diverged") if k % 5 == 0 else None
               for k in range(n)]
    kw = dict(responses=rs, horizons=hs, tolerances=list(tols), tau_scales=list(np.abs(rng.normal(size=(n, nq)))),
              linear_sizes=list(tols * rng.uniform(1, 1e5, n)), residuals=list(rng.normal(size=(n, nq)) * 1e-12),
              residual_floors=list(floors), extra_reasons=[["saturated: x"] if k % 6 == 1 else [] for k in range(n)],
              stopped=stopped, joint_names=[tuple(f"j{i}" for i in range(nq))] * n,
              joint_units=[["rad"] * nq] * n)
    return rs[0].time, D, kw


@pytest.mark.parametrize("nq", [1, 2, 3])
def test_judge_batch_equals_judge_run_by_run(nq):
    """`sim.verdict.judge_batch` (the drift's reductions over all runs at once) gives each run's `judge` Verdict,
    every figure and sentence (compared by repr: NaN included); negative control: changing one run's drift
    changes that run's verdict only, so runs are neither mixed up nor judged alike."""
    from eqcheck.sim.verdict import judge, judge_batch

    n = 42
    time, D, kw = _judge_inputs(n, nq, seed=nq)
    single = {"responses": "response", "horizons": "horizon", "tolerances": "tolerance", "tau_scales": "tau_scale",
              "linear_sizes": "linear_size", "residuals": "residual", "residual_floors": "residual_floor"}
    each = [judge(time=time, drift=D[i], **{single.get(k, k): v[i] for k, v in kw.items()}) for i in range(n)]
    got = judge_batch(time=time, drifts=D, **kw)
    assert [repr(v) for v in got] == [repr(v) for v in each]
    assert {v.verdict for v in got} >= {"pass", "fail"} and len({v.horizon for v in got}) > 3
    assert any(not v.implied_error or math.isnan(v.implied_error[0]) for v in got)
    k = next(i for i, v in enumerate(got) if v.verdict == "pass")
    D2 = D.copy()
    D2[k, 3:5, 0] = 10 * kw["tolerances"][k]
    again = judge_batch(time=time, drifts=D2, **kw)
    assert again[k].verdict == "fail" and again[k].max_drift == 10 * kw["tolerances"][k]
    assert [repr(v) for i, v in enumerate(again) if i != k] == [repr(v) for i, v in enumerate(got) if i != k]


def test_horizon_peaks_equal_the_window():
    """The run table's largest drift per joint up to the judged horizon, joint by joint, against the definition
    (the window of the states up to the horizon, each non-finite entry made inf, its column maxima): NaN and inf
    within and after the horizon, cut and full horizons, an empty window; negative control: the whole run's
    maxima differ where the drift grows after the horizon."""
    from types import SimpleNamespace

    from eqcheck.report.tables import horizon_peaks

    def definition(run, nq):
        time, drift = np.asarray(run.time), np.asarray(run.drift, float)
        window = np.abs(drift[time <= run.verdict.horizon + 1e-12]) if len(time) else np.zeros((0, nq))
        window = np.where(np.isfinite(window), window, np.inf)
        return window.max(axis=0) if window.size else np.zeros(nq)

    rng = np.random.default_rng(4)
    time = np.arange(501) * 0.002
    checked = 0
    for nq in (1, 2, 3):
        for k in range(30):
            drift = rng.normal(size=(501, nq)) * np.exp(time * rng.uniform(0, 8))[:, None] * 1e-9
            if k % 5 == 1:
                drift[rng.integers(0, 501), rng.integers(0, nq)] = np.nan
            if k % 5 == 2:
                drift[rng.integers(0, 501):, 0] = np.inf * rng.choice([-1, 1])
            horizon = time[rng.integers(0, 501)] if k % 3 else time[-1]
            run = SimpleNamespace(time=time, drift=drift, verdict=SimpleNamespace(horizon=float(horizon)))
            got, want = horizon_peaks(run, nq), definition(run, nq)
            assert np.array_equal(got, want)
            checked += not np.array_equal(np.abs(drift).max(axis=0), want)
        empty = SimpleNamespace(time=time, drift=np.ones((501, nq)), verdict=SimpleNamespace(horizon=-1.0))
        assert np.array_equal(horizon_peaks(empty, nq), definition(empty, nq))
    assert checked > 20, "the horizon mattered (the whole run's maxima differ)"


def test_arm_views_are_kept_per_arm():
    """ArmModel's derived views (joints, joint_bodies, nq, joint_names) are computed once per arm and kept: equal
    to their definitions from the bodies, the same object on every access; an arm made from it with other bodies
    (dataclasses.replace, negative control) has its own."""
    import dataclasses

    from eqcheck.models.scenario import load_scenario
    import eqcheck.sim.check as check

    sc = load_scenario(check.default_scenarios()[0])
    arm = sc.arm(sc.cases[0])
    assert arm.joints == tuple(j for b in arm.bodies for j in b.joints) and arm.joints is arm.joints
    assert arm.joint_bodies == tuple(i for i, b in enumerate(arm.bodies) for _ in b.joints)
    assert arm.nq == len(arm.joints) and arm.joint_names == tuple(j.name for j in arm.joints)
    short = dataclasses.replace(arm, bodies=arm.bodies[:-1])
    assert short.nq == sum(len(b.joints) for b in arm.bodies[:-1]) < arm.nq
    assert short.joint_names == arm.joint_names[: short.nq] and short == dataclasses.replace(arm, bodies=arm.bodies[:-1])


def test_vec3_shortcut_is_the_checked_conversion():
    """`analysis.wrench._vec3` returns a tuple of three finite floats as it is: what the checked conversion gives
    (bit for bit, -0.0 kept); anything else takes the checks (negative controls: NaN, inf, two components, ints,
    numpy scalars and arrays)."""
    from eqcheck.analysis.wrench import _vec3

    for v in [(0.0, -0.0, 1.5), (1e-308, -1e308, 3.0), (0.1, 0.2, 0.3)]:
        got = _vec3(v, "x")
        assert got is v and [math.copysign(1, a) for a in got] == [math.copysign(1, a) for a in map(float, np.array(v))]
    for bad in [(0.0, float("nan"), 1.0), (float("inf"), 0.0, 0.0), (1.0, 2.0)]:
        with pytest.raises(ValueError):
            _vec3(bad, "x")
    for other, want in [((1, 2, 3), (1.0, 2.0, 3.0)), (np.array([1.0, 2.0, 3.0]), (1.0, 2.0, 3.0)),
                        ((np.float64(0.5), 1.0, 2.0), (0.5, 1.0, 2.0)), ([0.0, 1.0, 2.0], (0.0, 1.0, 2.0))]:
        got = _vec3(other, "x")
        assert got == want and all(type(a) is float for a in got)


def test_locate_kept_per_arm():
    """ArmModel.locate keeps what it found per name: the same body index, position and rotation as a fresh arm's
    search, as copies (changing one does not change the next answer); an unknown name still raises."""
    from eqcheck.models.scenario import load_scenario
    import eqcheck.sim.check as check

    sc = load_scenario(check.default_scenarios()[0])
    arm = sc.arm(sc.cases[0])
    names = [b.name for b in arm.bodies] + [p.name for b in arm.bodies for p in b.parts]
    assert any(p.parts for p in arm.bodies), "the shipped arm has CAD parts"
    fresh = load_scenario(check.default_scenarios()[0]).arm(sc.cases[0])
    for name in names:
        first = arm.locate(name)
        first[1][:] = 99.0
        first[2][:] = 99.0
        again, other = arm.locate(name), type(fresh)(**{f: getattr(fresh, f) for f in fresh.__dataclass_fields__}).locate(name)
        assert again[0] == other[0] and np.array_equal(again[1], other[1]) and np.array_equal(again[2], other[2])
    with pytest.raises(ValueError, match="unknown body or part"):
        arm.locate("no-such-part")


def test_pipeline_sizes():
    """Every group is cut into batches of at most PIPELINE_CASES that add up to it, in order; a last batch of at
    least twice PIPELINE_TAIL is split so that the group ends with PIPELINE_TAIL cases, a smaller one is kept."""
    from eqcheck.sim.check import PIPELINE_CASES as P, PIPELINE_TAIL as T, pipeline_sizes

    for n in range(0, 3 * P + 5):
        sizes = pipeline_sizes(n)
        assert sum(sizes) == n and all(0 < x <= P for x in sizes)
        rest = n % P or (P if n else 0)
        if rest >= 2 * T:
            assert sizes[-1] == T and sizes[-2] == rest - T
        elif n:
            assert sizes[-1] == rest
    assert pipeline_sizes(4 * P) == [P, P, P, P - T, T]


def test_first_singular_inertia_is_the_first_case_singular_inertia_refuses():
    """The preparation checks every case's joint-space inertia in one eigen-decomposition of the stack
    (`analysis.singularity.first_singular_inertia`): the same eigenvalues bit for bit as one matrix at a time,
    and the first case that `singular_inertia` refuses, with its message; negative control: none refused
    in a regular stack, and a singular case found wherever it is (not only first)."""
    from eqcheck.analysis.singularity import first_singular_inertia, singular_inertia

    rng = np.random.default_rng(8)
    for nq in (1, 2, 3, 6):
        A = rng.normal(size=(40, nq, nq))
        Ms = A @ np.swapaxes(A, 1, 2) + 1e-3 * np.eye(nq)
        stacked = np.linalg.eigh(Ms)[0]
        assert all(np.array_equal(stacked[k], np.linalg.eigh(Ms[k])[0]) for k in range(40))
        names = [f"j{i}" for i in range(nq)]
        assert first_singular_inertia(Ms, names) is None
        assert all(singular_inertia(M, names) is None for M in Ms)
        for where in (0, 17, 39):
            bad = Ms.copy()
            v = rng.normal(size=(nq, 1))
            bad[where] = v @ v.T if nq > 1 else np.zeros((1, 1))  # rank one (or zero): a motion moving no mass
            bad[min(where + 5, 39)] = np.zeros((nq, nq))  # a later singular one is not the first
            got = first_singular_inertia(bad, names)
            want = next((k, t) for k in range(40) if (t := singular_inertia(bad[k], names)))
            assert got == want and got[0] == where

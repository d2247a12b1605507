"""The linear drift model as the integrator steps it: closed forms, MuJoCo at large steps, fidelity, stability."""

from __future__ import annotations

import numpy as np
import pytest

from eqcheck.analysis.linear import (continuous_response, discrete_G, discrete_response, fidelity, linear_response,
                                     linear_responses, step_matrices)


@pytest.mark.parametrize("k", [-4.0, 0.0, 9.0])
def test_continuous_scalar_closed_forms(k):
    """m ddx + k x = d from rest: x = d (1 - cos(w t)) / k, d (cosh(l t) - 1) / |k|, d t^2 / (2 m)."""
    m = 0.5
    t = np.linspace(0, 2, 401)
    G = continuous_response(np.array([[m]]), np.array([[k]]), t)[:, 0, 0]
    if k > 0:
        expected = (1 - np.cos(np.sqrt(k / m) * t)) / k
    elif k < 0:
        expected = (np.cosh(np.sqrt(-k / m) * t) - 1) / -k
    else:
        expected = t**2 / (2 * m)
    np.testing.assert_allclose(G, expected, rtol=1e-10, atol=1e-300)
    st = linear_response(np.array([[m]]), np.array([[k]]), timestep=1e-3, nstep=1).stability
    assert st.kind == {1: "stable", -1: "unstable", 0: "marginal"}[int(np.sign(k))]
    assert st.growth_rate == pytest.approx(np.sqrt(-k / m) if k < 0 else 0.0)


@pytest.mark.parametrize("mu", [-30.0, -1e-9, 0.0, 2.0, 900.0])
def test_euler_scalar_closed_form(mu):
    """Semi-implicit Euler on x'' = -mu x + 1 from rest: x_k = h^2 [U(k/2)^2 / 2 + sin(k th) / (2 sin th)],
    sin(th/2) = h sqrt(mu) / 2, U(k/2) = sin(k th / 2) / sin(th / 2) (k(k+1) h^2 / 2 at mu = 0)."""
    h, n = 0.01, 300
    G = discrete_response(np.array([[1.0]]), np.array([[mu]]), h, n)[:, 0, 0]
    k = np.arange(n + 1)
    if mu == 0:
        expected = h * h * k * (k + 1) / 2
    else:
        th = 2 * np.arcsin(np.emath.sqrt(mu) * h / 2)  # imaginary for mu < 0: sinh, cosh
        expected = np.real(h * h * ((np.sin(k * th / 2) / np.sin(th / 2)) ** 2 / 2
                                    + np.sin(k * th) / (2 * np.sin(th))))
    np.testing.assert_allclose(G, expected, rtol=1e-9, atol=1e-300)


def test_blocked_propagation_equals_plain_stepping_and_batch_equals_single():
    rng = np.random.default_rng(3)
    nq = 3
    A = rng.normal(size=(4, nq, nq))
    Ms = A @ A.transpose(0, 2, 1) + nq * np.eye(nq)
    Ks = rng.normal(size=(4, nq, nq))
    for integrator in ("EULER", "RK4"):
        for nstep in (1, 7, 250):
            G = discrete_G(Ms, Ks, 0.01, nstep, integrator)
            Phi, Gam = step_matrices(Ms, Ks, 0.01, integrator)
            x = np.zeros_like(Gam)
            ref = [x[:, :nq]]
            for _ in range(nstep):
                x = Phi @ x + Gam
                ref.append(x[:, :nq])
            np.testing.assert_allclose(G, np.stack(ref, 1), rtol=1e-11, atol=1e-300)
            single = discrete_response(Ms[2], Ks[2], 0.01, nstep, integrator)
            np.testing.assert_allclose(single, G[2], rtol=1e-13, atol=1e-300)


def test_discrete_converges_to_continuous_and_differs_at_large_steps():
    M, K = np.array([[2.0, 0.3], [0.3, 1.0]]), np.array([[-3.0, 0.5], [0.5, 4.0]])
    for h in (1e-3, 1e-4):
        n = int(round(1.0 / h))
        t = np.arange(n + 1) * h
        Gd = discrete_response(M, K, h, n)
        Gc = continuous_response(M, K, t)
        err = np.max(np.abs(Gd - Gc)) / np.max(np.abs(Gc))
        assert err < 3 * h, (h, err)  # first order in h
    # negative control: at h x growth rate ~ 1.5 the two differ by tens of percent
    lam = np.max(np.real(np.sqrt(-np.linalg.eigvals(np.linalg.solve(M, K)) + 0j)))
    h = 1.5 / lam
    t = np.arange(5) * h
    Gd, Gc = discrete_response(M, K, h, 4), continuous_response(M, K, t)
    assert np.max(np.abs(Gd[-1] - Gc[-1])) > 0.1 * np.max(np.abs(Gc[-1]))


def test_flutter_of_a_non_conservative_stiffness_is_unstable():
    """M = I, K = [[1, 2], [-2, 1]]: eigenvalues 1 +- 2i are complex; the modes grow like exp(Re sqrt(-mu) t)."""
    M, K = np.eye(2), np.array([[1.0, 2.0], [-2.0, 1.0]])
    r = linear_response(M, K, timestep=0.005, nstep=2000)
    lam = np.max(np.real(np.sqrt(-np.array([1 + 2j, 1 - 2j]))))
    assert r.stability.kind == "unstable" and r.stability.growth_rate == pytest.approx(lam)
    assert np.max(np.abs(r.G[-1])) > 100 * np.max(np.abs(r.G[500]))  # it really grows
    s = linear_response(M, np.diag([1.0, 1.0]), timestep=0.005, nstep=2000)
    assert s.stability.kind == "stable" and np.max(np.abs(s.G)) <= 2.0 + 1e-2


@pytest.mark.parametrize("integrator,limit", [("EULER", 2.0), ("IMPLICIT", 2.0), ("RK4", 2 * np.sqrt(2))])
def test_fidelity_knows_where_the_integrator_is_unstable(integrator, limit):
    """A stable mode of frequency w: Euler (and the implicit variants without damping) blow up for h w > 2,
    RK4 for h w > 2 sqrt(2); the physics does not."""
    w = 10.0
    mu = np.array([w * w])
    for hw, ok in ((0.9 * limit, True), (1.05 * limit, False)):
        h = hw / w
        f = fidelity(mu, h, 200, integrator)
        assert f.represented is ok, (hw, f)
        if not ok:
            assert f.max_timestep == pytest.approx(limit / w, rel=0.02) and "timestep" in f.text
    # an unstable mode grows more slowly under Euler than exp(lambda t): never 'not represented'
    assert fidelity(np.array([-w * w]), 1.7 / w, 50, integrator).represented


def test_batch_responses_equal_single_ones():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 2, 2))
    Ms = A @ A.transpose(0, 2, 1) + np.eye(2)
    Ks = rng.normal(size=(3, 2, 2))
    rs = linear_responses(Ms, Ks, timestep=0.002, nstep=400)
    for i in range(3):
        one = linear_response(Ms[i], Ks[i], timestep=0.002, nstep=400)
        np.testing.assert_allclose(rs[i].G, one.G, rtol=1e-13, atol=1e-300)
        assert rs[i].stability == one.stability

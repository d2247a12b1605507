"""The linear drift model: closed forms, a stepped reference, stability classes."""

from __future__ import annotations

import numpy as np
import pytest

from eqcheck.analysis.linear import _stepped, linear_response, linear_responses


@pytest.mark.parametrize("k", [-4.0, 0.0, 9.0])
def test_scalar_closed_forms(k):
    """m ddx + k x = d from rest: x = d (1 - cos(w t)) / k, d (cosh(l t) - 1) / |k|, d t^2 / (2 m)."""
    m = 0.5
    t = np.linspace(0, 2, 401)
    G = linear_response(np.array([[m]]), np.array([[k]]), t).G[:, 0, 0]
    if k > 0:
        expected = (1 - np.cos(np.sqrt(k / m) * t)) / k
        kind = "stable"
    elif k < 0:
        expected = (np.cosh(np.sqrt(-k / m) * t) - 1) / -k
        kind = "unstable"
    else:
        expected = t**2 / (2 * m)
        kind = "marginal"
    np.testing.assert_allclose(G, expected, rtol=1e-10, atol=1e-300)
    st = linear_response(np.array([[m]]), np.array([[k]]), t).stability
    assert st.kind == kind
    assert st.growth_rate == pytest.approx(np.sqrt(-k / m) if k < 0 else 0.0)


def test_matrix_response_matches_fine_stepping_and_batch_equals_single():
    rng = np.random.default_rng(3)
    nq = 4
    A = rng.normal(size=(3, nq, nq))
    Ms = A @ A.transpose(0, 2, 1) + nq * np.eye(nq)
    Ks = rng.normal(size=(3, nq, nq))
    Ks[0] = Ks[0] + Ks[0].T  # symmetric (conservative), then two non-symmetric ones
    t = np.arange(301) * 1e-3
    batch = linear_responses(Ms, Ks, t)
    for i in range(3):
        single = linear_response(Ms[i], Ks[i], t)
        np.testing.assert_allclose(batch[i].G, single.G, rtol=1e-12, atol=1e-18)
        fine = np.arange(3001) * 1e-4
        ref = _stepped(Ms[i], Ks[i], fine)[::10]
        np.testing.assert_allclose(single.G, ref, rtol=0, atol=2e-3 * np.max(np.abs(ref)))  # first-order stepping
    # a wrong stiffness changes the response (the comparison can fail)
    long = np.linspace(0, 5, 501)
    base, other = linear_response(Ms[0], Ks[0], long), linear_response(Ms[0], 1.1 * Ks[0], long)
    assert np.max(np.abs(other.G - base.G)) > 1e-2 * np.max(np.abs(base.G))


def test_flutter_of_a_non_conservative_stiffness_is_unstable():
    """M = I, K = [[1, 2], [-2, 1]]: eigenvalues 1 +- 2i are complex; the modes grow like exp(Re sqrt(-mu) t)."""
    M, K = np.eye(2), np.array([[1.0, 2.0], [-2.0, 1.0]])
    t = np.linspace(0, 10, 2001)
    r = linear_response(M, K, t)
    lam = np.max(np.real(np.sqrt(-np.array([1 + 2j, 1 - 2j]))))
    assert r.stability.kind == "unstable" and r.stability.growth_rate == pytest.approx(lam)
    assert np.max(np.abs(r.G[-1])) > 100 * np.max(np.abs(r.G[len(t) // 4]))  # it really grows
    # a symmetric positive definite stiffness with the same diagonal is stable and bounded
    s = linear_response(M, np.diag([1.0, 1.0]), t)
    assert s.stability.kind == "stable" and np.max(np.abs(s.G)) <= 2.0 + 1e-12

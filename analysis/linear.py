"""The linearised drift of an arm near a holding pose: pure numpy, no MuJoCo.

Near a holding pose q0 the arm obeys, to first order,

    M ddq + K dq = dtau,      K = d tau_eq / dq at q0,

where dtau is the error of the applied torque and M the joint-space inertia.
From rest, dq(t) = G(t) dtau with

    G(t) = sum_k v_k w_k^T g(mu_k, t),   g(mu, t) = (1 - cos(sqrt(mu) t)) / mu,

(mu_k, v_k) the eigenpairs of M^-1 K and w_k the rows of V^-1 M^-1; g is t^2/2
for mu = 0, grows like cosh(lambda t)/lambda^2 for mu = -lambda^2 < 0 (an
unstable pose) and stays bounded for mu > 0 (a stable one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Stability:
    """Linear stability of a holding pose: eigenvalues of M^-1 K (1/s^2)."""

    kind: str  # 'stable' | 'marginal' | 'unstable'
    growth_rate: float  # 1/s: largest lambda with a mode ~ exp(lambda t); 0 if none
    eigenvalues: tuple[complex, ...]

    def explain(self) -> str:
        if self.kind == "unstable":
            return (f"unstable equilibrium: the fastest mode grows like exp({self.growth_rate:.3g} t), so even a "
                    f"round-off torque error (1e-16 relative) is amplified by exp({self.growth_rate:.3g} t) over time; "
                    "drift grows even with exact torques, and the verdict bounds its horizon accordingly")
        if self.kind == "marginal":
            return "marginal equilibrium: a torque error makes the drift grow like t^2 (no restoring stiffness)"
        return "stable equilibrium: gravity (or the loads) pull the arm back; a torque error gives a bounded offset"


@dataclass(frozen=True)
class Response:
    """The linear drift response G(t) on the time grid: (nt x nq x nq)."""

    time: np.ndarray
    G: np.ndarray
    stability: Stability


def _g(mu: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(1 - cos(sqrt(mu) t)) / mu, exact t^2/2 at mu = 0. Shapes: mu (... x k), t (nt,) -> (... x nt x k).

    Real mu use real arithmetic (cos for mu > 0, cosh for mu < 0); complex mu the complex cosine.
    """
    mu = np.asarray(mu)
    t2 = (t**2)[:, None]
    x = mu[..., None, :] * t2
    small = np.abs(x) < 1e-3
    safe = np.where(small, 1.0, x)
    with np.errstate(all="ignore"):
        if np.iscomplexobj(x):
            big = 2 * (1 - np.cos(np.sqrt(safe))) / safe
        else:
            r = np.sqrt(np.abs(safe))
            big = np.where(safe > 0, 2 * (1 - np.cos(r)), 2 * (np.cosh(r) - 1)) / np.abs(safe)
    xs = np.where(small, x, 0.0)  # the series only where it is used: x * x of a large x would overflow
    f = np.where(small, 1 - xs / 12 + xs * xs / 360, big)
    return 0.5 * t2 * f


def linear_response(M: np.ndarray, K: np.ndarray, time: np.ndarray) -> Response:
    """G(t) for M ddq + K dq = dtau from rest. M, K: (nq x nq); time: (nt,) s."""
    return linear_responses(np.asarray(M, float)[None], np.asarray(K, float)[None], time)[0]


def linear_responses(Ms: np.ndarray, Ks: np.ndarray, time: np.ndarray) -> list[Response]:
    """`linear_response` for a stack of cases on one time grid. Ms, Ks: (n x nq x nq)."""
    Ms = np.asarray(Ms, float)
    Ks = np.asarray(Ks, float)
    time = np.asarray(time, float)
    n, nq = Ms.shape[0], Ms.shape[-1]
    if nq == 0:
        return [Response(time, np.zeros((len(time), 0, 0)), Stability("marginal", 0.0, ())) for _ in range(n)]
    A = np.linalg.solve(Ms, Ks)
    mu, V = np.linalg.eig(A)  # (n x nq), (n x nq x nq)
    good = np.linalg.cond(V) < 1e8
    out = []
    if np.any(good):
        Vg, mug = V[good], mu[good]
        W = np.linalg.solve(Vg, np.linalg.inv(Ms[good]).astype(Vg.dtype))
        if np.iscomplexobj(Vg) and np.all(np.abs(np.imag(mug)) == 0) and np.all(np.imag(Vg) == 0):
            Vg, W, mug = np.real(Vg), np.real(W), np.real(mug)
        gt = _g(mug, time)  # (ng x nt x nq)
        # G_ij(t) = sum_k g_k(t) V_ik W_kj: one matrix product per case over the whole time grid
        B = (np.swapaxes(Vg, 1, 2)[:, :, :, None] * W[:, :, None, :]).reshape(len(mug), nq, nq * nq)
        G_good = np.real(gt @ B).reshape(len(mug), len(time), nq, nq)
    k = 0
    for i in range(n):
        if good[i]:
            G = G_good[k]
            k += 1
        else:
            G = _stepped(Ms[i], Ks[i], time)
        out.append(Response(time, G, _classify(mu[i])))
    return out


def classify(mu) -> tuple[str, float]:
    """(kind, growth rate 1/s) from the eigenvalues mu of M^-1 K (1/s^2).

    A mode grows like exp(lambda t) with lambda = Re sqrt(-mu) (principal branch):
    a negative real mu, or a complex one (flutter of a non-conservative load).
    unstable: some lambda > sqrt(1e-9 scale); marginal: none grows but some mu is
    zero (relative 1e-9); stable otherwise.
    """
    mu = np.asarray(mu, complex)
    if mu.size == 0:
        return "marginal", 0.0
    scale = max(float(np.max(np.abs(mu))), 1e-300)
    grow = np.real(np.sqrt(-mu))
    unstable = grow > np.sqrt(1e-9 * scale)
    growth = float(np.max(grow[unstable])) if np.any(unstable) else 0.0
    if np.any(unstable):
        return "unstable", growth
    if np.any(np.abs(mu) <= 1e-9 * scale) or scale <= 1e-12:
        return "marginal", growth
    return "stable", growth


def _classify(mu: np.ndarray) -> Stability:
    """Stable / marginal / unstable from the eigenvalues of M^-1 K (1/s^2)."""
    kind, growth = classify(mu)
    return Stability(kind, growth, tuple(complex(m) for m in mu))


def _stepped(M, K, time) -> np.ndarray:
    """G(t) by exact-enough stepping (fallback for defective M^-1 K)."""
    nq = M.shape[0]
    Minv = np.linalg.inv(M)
    x = np.zeros((nq, nq))
    v = np.zeros((nq, nq))
    out = np.zeros((len(time), nq, nq))
    for k in range(1, len(time)):
        h = time[k] - time[k - 1]
        for _ in range(4):
            hs = h / 4
            v = v + hs * Minv @ (np.eye(nq) - K @ x)
            x = x + hs * v
        out[k] = x
    return out

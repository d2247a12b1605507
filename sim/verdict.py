"""Drift verdicts that are honest about unstable equilibria.

Near a holding pose q0 the arm obeys, to first order,

    M ddq + K dq = dtau,      K = d tau_eq / dq at q0,

where dtau is the error of the applied torque (tau_applied - tau_eq(q0)) and M
the joint-space inertia. From rest, dq(t) = G(t) dtau with

    G(t) = sum_k v_k w_k^T g(mu_k, t),   g(mu, t) = (1 - cos(sqrt(mu) t)) / mu,

(mu_k, v_k) the eigenpairs of M^-1 K and w_k the rows of V^-1 M^-1; g is t^2/2
for mu = 0, grows like cosh(lambda t)/lambda^2 for mu = -lambda^2 < 0 (an
unstable pose) and stays bounded for mu > 0 (a stable one).

* **Resolution** of joint j: the smallest torque error on joint j alone that
  this horizon and tolerance would catch, ``tol / max_t max_i |G_ij(t)|``.
* **Horizon**: an independently computed torque is never bitwise equal to the
  simulator's own, and an unstable pose amplifies that round-off like
  exp(lambda t). The verdict therefore judges the drift only up to the time at
  which a torque error of round-off size (``ROUNDOFF`` x eps x the torque scale of
  each joint) could have grown to a tenth of the tolerance; the result says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPS = np.finfo(float).eps
ROUNDOFF = 100.0  # round-off floor in units of eps x torque scale
FLOOR_SHARE = 0.1  # round-off may use at most this share of the tolerance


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
    """(1 - cos(sqrt(mu) t)) / mu, complex-safe, exact t^2/2 at mu = 0. Shapes: mu (k,), t (nt,) -> (nt x k)."""
    x = mu[None, :] * (t[:, None] ** 2)
    small = np.abs(x) < 1e-3
    s = np.sqrt(x.astype(complex))
    with np.errstate(all="ignore"):
        f = np.where(small, 1 - x / 12 + x * x / 360, 2 * (1 - np.cos(s)) / np.where(small, 1, x))
    return 0.5 * (t[:, None] ** 2) * f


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
        gt = np.stack([_g(m, time) for m in mug])  # (ng x nt x nq)
        if not np.iscomplexobj(Vg):
            gt = np.real(gt)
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


def _classify(mu: np.ndarray) -> Stability:
    """Stable / marginal / unstable from the eigenvalues of M^-1 K (1/s^2)."""
    scale = max(float(np.max(np.abs(mu))), 1e-300) if mu.size else 1.0
    re = np.real(mu)
    unstable = re < -1e-9 * scale
    growth = float(np.sqrt(np.max(-re[unstable]))) if np.any(unstable) else 0.0
    if np.any(unstable):
        kind = "unstable"
    elif np.any(np.abs(mu) <= 1e-9 * scale) or scale <= 1e-12:
        kind = "marginal"
    else:
        kind = "stable"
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


@dataclass(frozen=True)
class Verdict:
    """The judgement of one simulated drift.

    ``max_drift``: largest |q(t) - q0| over the judged horizon (rad or m);
    ``max_drift_full``: over the whole run; ``horizon``: seconds judged;
    ``resolution``: per joint, the smallest torque error (N m or N) this horizon
    and tolerance would catch; ``method``: how the horizon was chosen;
    ``implied_error``: the torque error (per joint) that best explains the
    observed drift under the linear model.
    """

    passed: bool
    max_drift: float
    max_drift_full: float
    final_drift: tuple[float, ...]
    horizon: float
    resolution: tuple[float, ...]
    method: str
    implied_error: tuple[float, ...]
    reasons: tuple[str, ...]


def torque_floor(tau_scale: np.ndarray) -> np.ndarray:
    """Round-off torque error per joint: ROUNDOFF * eps * scale (N m or N)."""
    return ROUNDOFF * EPS * np.maximum(np.asarray(tau_scale, float), 1e-300)


def judge(
    *,
    time: np.ndarray,
    drift: np.ndarray,
    response: Response,
    tolerance: float,
    tau_scale: np.ndarray,
    extra_reasons=(),
    joint_names=None,
) -> Verdict:
    """Judge a drift record.

    time (nt,) s; drift (nt x nq) = q(t) - q0; response from `linear_response` on
    the same time grid; tau_scale (nq,) the size of the torques summed in each
    joint's equilibrium (for the round-off floor).
    """
    absd = np.where(np.isfinite(drift), np.abs(drift), np.inf)  # a diverged state counts as infinite drift
    nt = len(time)
    G = response.G
    floor = torque_floor(tau_scale)
    floor_drift = np.max(np.abs(G) @ floor, axis=-1) if G.size else np.zeros(nt)
    bound = np.maximum.accumulate(floor_drift)
    ok = bound <= FLOOR_SHARE * tolerance
    last = nt - 1 if ok.all() else max(int(np.argmin(ok)) - 1, 1)
    horizon = float(time[last])
    if last == nt - 1:
        method = f"drift judged over the full {time[-1]:.4g} s"
    else:
        method = (f"drift judged over the first {horizon:.4g} s of {time[-1]:.4g} s: the pose is "
                  f"{response.stability.kind} (growth rate {response.stability.growth_rate:.3g} 1/s) and a round-off "
                  f"torque error would exceed {FLOOR_SHARE:g} x tolerance after that")
    window = absd[: last + 1]
    max_drift = float(window.max()) if window.size else 0.0
    peak = np.max(np.abs(G[: last + 1]), axis=(0, 1)) if G.size else np.zeros(0)
    with np.errstate(divide="ignore"):
        resolution = np.where(peak > 0, tolerance / np.where(peak > 0, peak, 1), np.inf)
    implied = implied_torque_error(G[: last + 1], drift[: last + 1])
    reasons = list(extra_reasons)
    if not np.all(np.isfinite(drift)):
        reasons.append("the simulation diverged (non-finite state)")
    if max_drift > tolerance:
        j = int(np.argmax(window.max(axis=0)))
        name = joint_names[j] if joint_names is not None else f"joint #{j}"
        reasons.append(f"drift {max_drift:.3g} exceeds tolerance {tolerance:.3g} (largest at {name})")
    if last < min(10, nt - 1):
        reasons.append(f"horizon too short to judge ({horizon:.3g} s): the pose amplifies round-off too fast; "
                       "use a smaller duration or a larger tolerance")
    return Verdict(
        passed=not reasons,
        max_drift=max_drift,
        max_drift_full=float(absd.max()) if absd.size else 0.0,
        final_drift=tuple(float(x) for x in drift[-1]),
        horizon=horizon,
        resolution=tuple(float(x) for x in resolution),
        method=method,
        implied_error=tuple(float(x) for x in implied),
        reasons=tuple(reasons),
    )


def implied_torque_error(G: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """Least-squares dtau with drift(t) ~ G(t) dtau. G (nt x nq x nq), drift (nt x nq) -> (nq,)."""
    nq = drift.shape[1] if drift.ndim == 2 else 0
    if nq == 0 or not np.all(np.isfinite(drift)):
        return np.full(nq, np.nan)
    A = G.reshape(-1, nq)
    b = drift.reshape(-1)
    if not np.any(A):
        return np.zeros(nq)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol

"""The linearised drift of an arm near a holding pose, as the simulator steps it: pure numpy, no MuJoCo.

Near a holding pose q0 the arm obeys, to first order,

    M ddq + K dq = dtau,      K = d tau_eq / dq at q0,

where dtau is the error of the applied torque and M the joint-space inertia.
The simulator does not solve this in continuous time: it steps it with its
integrator. With the state s = [dq; dqdot] one step is exactly linear,

    s(k+1) = Phi s(k) + Gamma dtau,        dq(k h) = G[k] dtau,

and `step_matrices` gives Phi and Gamma for each of MuJoCo's integrators as the
check runs them (damping, springs and friction switched off, motors without
velocity terms, from rest):

* ``EULER`` is semi-implicit: v' = v + h qacc(q), q' = q + h v';
* ``IMPLICIT`` and ``IMPLICITFAST`` differ from it only through the velocity
  derivative of the forces, d(qfrc)/d(qdot). Without damping it is the Coriolis
  term, which is quadratic in qdot and so vanishes at rest to first order: to the
  order of this model they step exactly as ``EULER``;
* ``RK4`` is the classical fourth-order Runge-Kutta on [q; qdot] with the control constant.

`discrete_responses` gives G on every step (what the verdict judges: the drift is
checked at every step). Semi-implicit Euler grows more slowly than exp(lambda t)
at large steps, and becomes unstable for a stable mode with h w > 2 (RK4: h w >
2.83): `Fidelity` says when the integrator does not represent the linearised
dynamics. `continuous_response` is the continuous-time reference
(``G(t) = sum_k v_k w_k^T (1 - cos(sqrt(mu_k) t)) / mu_k``) to which the discrete
one converges as h -> 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "INTEGRATORS", "Stability", "Fidelity", "Response", "classify", "integrator_key", "step_matrices",
    "discrete_G", "discrete_response", "linear_response", "linear_responses", "response_stack", "mode_growth", "mode_phase",
    "fidelity",
    "continuous_response",
]

INTEGRATORS = ("EULER", "IMPLICIT", "IMPLICITFAST", "RK4")
SPURIOUS_GAIN = 2.0  # a mode the integrator amplifies by more than this over the run beyond the physics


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
class Fidelity:
    """Whether the integrator at this timestep represents the linearised dynamics of a case.

    ``gain``: the largest factor by which the integrator amplifies a mode over the
    run beyond what the continuous dynamics do (1 when it never grows faster);
    ``represented``: gain <= `SPURIOUS_GAIN`; ``frequency``: sqrt|mu| (1/s) of that
    mode; ``max_timestep``: the largest timestep (s) at which it would be
    represented (None when it is); ``text``: one line for a reason.
    """

    represented: bool
    gain: float
    frequency: float
    max_timestep: float | None
    text: str


@dataclass(frozen=True)
class Response:
    """The drift response on the time grid, as the integrator steps it: ``G`` (nt x nq x nq).

    ``time`` (nt,) s = k h; ``dq(time[k]) = G[k] dtau`` from rest; ``stability`` of
    the continuous dynamics; ``fidelity`` of the integrator at this timestep.
    """

    time: np.ndarray
    G: np.ndarray
    stability: Stability
    integrator: str = "EULER"
    fidelity: Fidelity | None = None
    phase: float = 0.0  # rad: the largest phase advance per step of a stepped mode (`mode_phase`)


def integrator_key(name: str) -> str:
    """'EULER' | 'IMPLICIT' | 'IMPLICITFAST' | 'RK4' from any spelling ('Euler', 'mjINT_RK4', 'implicitfast')."""
    key = str(name).upper().removeprefix("MJINT_")
    if key not in INTEGRATORS:
        raise ValueError(f"integrator: expected one of {INTEGRATORS}, got {name!r}")
    return key


def step_matrices(Ms, Ks, h: float, integrator: str = "EULER"):
    """One step of the integrator on M ddq + K dq = dtau: s' = Phi s + Gamma dtau, s = [dq; dqdot].

    Ms, Ks: (n x nq x nq), real or complex (a scalar mode is M = 1, K = mu).
    Returns Phi (n x 2nq x 2nq), Gamma (n x 2nq x nq).
    """
    Ms = np.asarray(Ms)
    Ks = np.asarray(Ks)
    n, nq = Ms.shape[0], Ms.shape[-1]
    dtype = np.result_type(Ms, Ks, float)
    Minv = np.linalg.inv(Ms).astype(dtype)
    A = Minv @ Ks  # (n x nq x nq)
    eye = np.broadcast_to(np.eye(nq, dtype=dtype), (n, nq, nq))
    zero = np.zeros((n, nq, nq), dtype)
    if integrator_key(integrator) == "RK4":
        F = np.concatenate([np.concatenate([zero, eye], -1), np.concatenate([-A, zero], -1)], 1)  # (n x 2nq x 2nq)
        hF = h * F
        hF2 = hF @ hF
        hF3 = hF2 @ hF
        I2 = np.broadcast_to(np.eye(2 * nq, dtype=dtype), hF.shape)
        Phi = I2 + hF + hF2 / 2 + hF3 / 6 + hF3 @ hF / 24
        Bm = np.concatenate([zero, Minv], 1)  # (n x 2nq x nq)
        Gam = h * (I2 + hF / 2 + hF2 / 6 + hF3 / 24) @ Bm
        return Phi, Gam
    # semi-implicit Euler (and the implicit variants, identical to first order without damping)
    Phi = np.concatenate([np.concatenate([eye - h * h * A, h * eye], -1), np.concatenate([-h * A, eye], -1)], 1)
    Gam = np.concatenate([h * h * Minv, h * Minv], 1)
    return Phi, Gam


def _propagate(Phi: np.ndarray, Gam: np.ndarray, nstep: int, nout: int) -> np.ndarray:
    """First ``nout`` rows of S[k] = sum_{i<k} Phi^i Gam for k = 0..nstep, time last: (n x nout x m x nstep+1).

    Blocked: the first B = ceil(sqrt(nstep)) steps are stepped, then every later
    block of B steps is S[jB + i] = S[jB] + Phi^(jB) S[i], all blocks in one batched
    product, so the cost in Python calls is ~2 sqrt(nstep), not nstep. The product
    writes each entry's time series contiguously into the result (no copy): what
    `analysis.resolution.horizons` reads entry by entry.
    """
    n, s, m = Gam.shape
    dtype = np.result_type(Phi, Gam)
    if nstep == 0:
        return np.zeros((n, nout, m, 1), dtype)
    B = max(1, int(math.ceil(math.sqrt(nstep))))
    J = -(-nstep // B)  # blocks of B steps: block j holds steps jB + 1 .. jB + B
    with np.errstate(all="ignore"):  # an unstable run may overflow to inf far beyond any horizon
        head = np.empty((n, B, s, m), dtype)  # S[1..B]
        x = Gam
        head[:, 0] = x
        for i in range(1, B):
            x = Phi @ x + Gam
            head[:, i] = x
        powers = np.empty((n, nout, J, s), dtype)  # rows of Phi^(jB)
        bases = np.empty((n, nout, m, J), dtype)  # S[jB]
        PB = np.linalg.matrix_power(Phi, B) if n else Phi
        P = np.broadcast_to(np.eye(s, dtype=dtype), (n, s, s))
        base = np.zeros((n, s, m), dtype)
        last = head[:, B - 1]
        for j in range(J):
            powers[:, :, j] = P[:, :nout]
            bases[..., j] = base[:, :nout]
            base = base + P @ last
            P = PB @ P
        out = np.empty((n, nout, m, J * B + 1), dtype)
        out[..., 0] = 0
        blk = out[..., 1:]
        blk.shape = (n, nout, m, J, B)  # a view (raises rather than copy)
        # S[jB + i + 1][a, b] = sum_c Phi^(jB)[a, c] S[i + 1][c, b], for every a, b at once
        np.matmul(powers[:, :, None], np.swapaxes(head, 1, 3)[:, None], out=blk)
        blk += bases[..., None]
    return out[..., : nstep + 1]


def discrete_G(Ms, Ks, h: float, nstep: int, integrator: str = "EULER") -> np.ndarray:
    """G (n x nstep+1 x nq x nq) with dq(k h) = G[k] dtau, from rest, stepped like the simulator.

    Ms, Ks: (n x nq x nq). The array is a view of one laid out time last (n x nq x nq x
    nstep+1, each entry's series contiguous). An unstable run may overflow to inf (or nan) long after any horizon.
    """
    Ms = np.asarray(Ms, float)
    Ks = np.asarray(Ks, float)
    nq = Ms.shape[-1]
    if nq == 0:
        return np.zeros((Ms.shape[0], nstep + 1, 0, 0))
    Phi, Gam = step_matrices(Ms, Ks, h, integrator)
    return np.moveaxis(_propagate(Phi, Gam, nstep, nq), -1, 1)  # a view: each entry's series stays contiguous


def discrete_response(M, K, h: float, nstep: int, integrator: str = "EULER") -> np.ndarray:
    """G (nstep+1 x nq x nq) of one case (see `discrete_G`)."""
    return discrete_G(np.asarray(M, float)[None], np.asarray(K, float)[None], h, nstep, integrator)[0]


def _mode_steps(mu: np.ndarray, h: float, integrator: str) -> np.ndarray:
    """The two eigenvalues z (k x 2) of the 2 x 2 step matrix of each scalar mode mu (k,)."""
    with np.errstate(all="ignore"):  # a mode far beyond the integrator's reach: inf is the answer
        Phi, _ = step_matrices(np.ones((mu.size, 1, 1), complex), mu[:, None, None], h, integrator)
        tr = Phi[:, 0, 0] + Phi[:, 1, 1]
        det = Phi[:, 0, 0] * Phi[:, 1, 1] - Phi[:, 0, 1] * Phi[:, 1, 0]
        disc = np.sqrt(tr * tr / 4 - det)
        return np.stack([tr / 2 + disc, tr / 2 - disc], axis=-1)


def mode_growth(mu, h: float, integrator: str = "EULER") -> np.ndarray:
    """Per mode, log of the integrator's growth per step minus the physical one: (...,) >= -inf.

    mu: eigenvalues of M^-1 K (1/s^2), any shape. The physical mode grows like
    exp(lambda t), lambda = Re sqrt(-mu) >= 0; the stepped one like |z|^k with z
    the largest eigenvalue of its 2 x 2 step matrix. Positive: the integrator
    makes the mode grow faster than it does (e.g. Euler, h sqrt(mu) > 2).
    """
    mu = np.asarray(mu, complex)
    flat = mu.reshape(-1)
    if flat.size == 0:
        return np.zeros(mu.shape)
    with np.errstate(all="ignore"):
        z = np.max(np.abs(_mode_steps(flat, h, integrator)), axis=-1)
        lam = np.maximum(np.real(np.sqrt(-flat)), 0.0)
        out = np.where(np.isnan(z), np.inf, np.log(z) - h * lam)
    return out.reshape(mu.shape)


def mode_phase(mu, h: float, integrator: str = "EULER") -> np.ndarray:
    """Per case, the largest phase advance per step of any stepped mode (rad; 0 if none oscillates).

    mu (n x nq). The drift G[k] turns by at most this angle per step: what a
    sampling of the steps must resolve.
    """
    mu = np.asarray(mu, complex)
    if mu.size == 0:
        return np.zeros(mu.shape[:-1])
    z = _mode_steps(mu.reshape(-1), h, integrator)
    with np.errstate(all="ignore"):
        return np.nan_to_num(np.max(np.abs(np.angle(z)), axis=-1), nan=np.pi).reshape(mu.shape).max(axis=-1)


def fidelity(mu, h: float, nstep: int, integrator: str = "EULER", *, growth=None) -> Fidelity:
    """Does the integrator at timestep h represent the modes mu over nstep steps? See `Fidelity`.

    ``growth``: `mode_growth` of mu when already computed (batched over cases).
    """
    mu = np.asarray(mu, complex).reshape(-1)
    if mu.size == 0 or nstep <= 0:
        return Fidelity(True, 1.0, 0.0, None, "")
    growth = mode_growth(mu, h, integrator) if growth is None else np.asarray(growth).reshape(-1)
    excess = np.maximum(growth, 0.0) * nstep
    k = int(np.argmax(excess))
    gain = float(np.exp(min(excess[k], 700.0)))
    freq = float(np.sqrt(abs(mu[k])))
    if gain <= SPURIOUS_GAIN:
        return Fidelity(True, gain, freq, None, "")
    duration = nstep * h
    lo, hi = 0.0, h  # bisection on the timestep: the largest one at which every mode is represented
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        n_mid = max(1, int(round(duration / mid)))
        ok = np.max(np.maximum(mode_growth(mu, mid, integrator), 0.0)) * n_mid <= math.log(SPURIOUS_GAIN)
        lo, hi = (mid, hi) if ok else (lo, mid)
    name = integrator_key(integrator)
    text = (f"the {name} integrator at timestep {h:.3g} s does not represent the linearised dynamics: a mode of "
            f"frequency {freq:.3g} rad/s (h x w = {h * freq:.3g}) is amplified by a factor {gain:.3g} over the run "
            "that the physics does not have (numerical instability)")
    return Fidelity(False, gain, freq, lo, text)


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


def _stabilities(mu: np.ndarray) -> list[Stability]:
    """`classify` of every row of mu (n x nq, nq >= 1), as `Stability`: the same arithmetic, all cases at once."""
    mu = np.asarray(mu, complex)
    scale = np.maximum(np.max(np.abs(mu), axis=1), 1e-300)
    grow = np.real(np.sqrt(-mu))
    unstable = grow > np.sqrt(1e-9 * scale)[:, None]
    growth = np.max(np.where(unstable, grow, -np.inf), axis=1).tolist()
    zero = (np.any(np.abs(mu) <= (1e-9 * scale)[:, None], axis=1) | (scale <= 1e-12)).tolist()
    out = []
    for i, (u, z) in enumerate(zip(np.any(unstable, axis=1).tolist(), zero)):
        kind = "unstable" if u else "marginal" if z else "stable"
        out.append(Stability(kind, growth[i] if u else 0.0, tuple(mu[i].tolist())))
    return out


def _fidelities(mu: np.ndarray, h: float, nstep: int, integrator: str, growth: np.ndarray) -> list[Fidelity]:
    """`fidelity` of every row of mu (n x nq) with its `mode_growth` rows: the represented cases at once."""
    if nstep <= 0:
        return [Fidelity(True, 1.0, 0.0, None, "") for _ in range(len(mu))]
    excess = np.maximum(growth, 0.0) * nstep
    k = np.argmax(excess, axis=1)
    rows = np.arange(len(mu))
    gain = np.exp(np.minimum(excess[rows, k], 700.0)).tolist()
    mc = np.asarray(mu, complex)
    freq = [float(np.sqrt(abs(mc[i, j]))) for i, j in enumerate(k.tolist())]  # a scalar's abs, as `fidelity`'s
    return [Fidelity(True, g, f, None, "") if g <= SPURIOUS_GAIN
            else fidelity(mu[i], h, nstep, integrator, growth=growth[i]) for i, (g, f) in enumerate(zip(gain, freq))]


def linear_response(M, K, *, timestep: float, nstep: int, integrator: str = "EULER") -> Response:
    """The `Response` of one case: M, K (nq x nq); G on the grid k h, k = 0..nstep."""
    return linear_responses(np.asarray(M, float)[None], np.asarray(K, float)[None], timestep=timestep,
                            nstep=nstep, integrator=integrator)[0]


def linear_responses(Ms, Ks, *, timestep: float, nstep: int, integrator: str = "EULER") -> list[Response]:
    """`linear_response` for a stack of cases with one grid and integrator. Ms, Ks: (n x nq x nq)."""
    return response_stack(Ms, Ks, timestep=timestep, nstep=nstep, integrator=integrator)[0]


def response_stack(Ms, Ks, *, timestep: float, nstep: int, integrator: str = "EULER") -> tuple[list[Response],
                                                                                                 np.ndarray]:
    """`linear_responses` and their G stacked (n x nstep+1 x nq x nq, `discrete_G`): each response's G is
    one of its rows (a view), so the stack goes to `analysis.resolution.horizons` without a copy."""
    Ms = np.asarray(Ms, float)
    Ks = np.asarray(Ks, float)
    n, nq = Ms.shape[0], Ms.shape[-1]
    time = np.arange(nstep + 1) * timestep
    key = integrator_key(integrator)
    if nq == 0:
        G = np.zeros((n, nstep + 1, 0, 0))
        return [Response(time, G[i], Stability("marginal", 0.0, ()), key, Fidelity(True, 1.0, 0.0, None, ""))
                for i in range(n)], G
    mu = np.linalg.eigvals(np.linalg.solve(Ms, Ks))  # (n x nq)
    G = discrete_G(Ms, Ks, timestep, nstep, key)
    growth = mode_growth(mu, timestep, key)  # (n x nq), one call for every case
    phase = mode_phase(mu, timestep, key).tolist()
    return [Response(time, G[i], st, key, fid, ph) for i, (st, fid, ph) in
            enumerate(zip(_stabilities(mu), _fidelities(mu, timestep, nstep, key, growth), phase))], G


# --------------------------------------------------------------------------------------
# the continuous-time reference
# --------------------------------------------------------------------------------------
def _g(mu: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(1 - cos(sqrt(mu) t)) / mu, exact t^2/2 at mu = 0. Shapes: mu (k,), t (nt,) -> (nt x k)."""
    mu = np.asarray(mu)
    t2 = (t**2)[:, None]
    x = mu[None, :] * t2
    small = np.abs(x) < 1e-3
    safe = np.where(small, 1.0, x)
    with np.errstate(all="ignore"):
        if np.iscomplexobj(x):
            big = 2 * (1 - np.cos(np.sqrt(safe))) / safe
        else:
            r = np.sqrt(np.abs(safe))
            big = np.where(safe > 0, 2 * (1 - np.cos(r)), 2 * (np.cosh(r) - 1)) / np.abs(safe)
    xs = np.where(small, x, 0.0)  # the series only where it is used (x^2 of a huge x would overflow)
    f = np.where(small, 1 - xs / 12 + xs * xs / 360, big)
    return 0.5 * t2 * f


def continuous_response(M, K, time) -> np.ndarray:
    """G(t) (nt x nq x nq) of M ddq + K dq = dtau from rest in continuous time (diagonalisable M^-1 K).

    G(t) = sum_k v_k w_k^T g(mu_k, t) with (mu_k, v_k) the eigenpairs of M^-1 K and
    w_k the rows of V^-1 M^-1; g = t^2/2 for mu = 0, ~cosh(lambda t)/lambda^2 for mu < 0.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    time = np.asarray(time, float)
    mu, V = np.linalg.eig(np.linalg.solve(M, K))
    W = np.linalg.solve(V, np.linalg.inv(M).astype(V.dtype))
    gt = _g(mu, time)  # (nt x nq)
    return np.real(np.einsum("ik,tk,kj->tij", V, gt, W))

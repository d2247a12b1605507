"""Linear analyses of a drift log, read back without MuJoCo (`eqcheck.analysis.drift_log` reads it).

From the stored M, K_simulated, round-off floor, timestep and integrator of a case:
its stability, the integrator's discrete response at chosen steps, the torque error
that explains a logged drift, the drift round-off alone would cause, the t = 0
residual recovered from the logged velocity, the verdict's horizon and resolutions
recomputed; and the `eqcheck inspect` summary built from them. The public names are
also importable from `eqcheck.analysis.drift_log`, as they were before the split.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from eqcheck.analysis.drift_log import as_floats, jsonable
from eqcheck.analysis.linear import classify, integrator_key, linear_response, step_matrices
from eqcheck.analysis.resolution import NONLINEAR, horizons

if TYPE_CHECKING:
    from eqcheck.analysis.drift_log import CaseLog, Log, RunLog

__all__ = ["StabilityResult", "stability", "discrete_response_at", "ResidualEstimate", "residual_torque",
           "roundoff_drift", "summarize_case", "residual_from_log", "RECOMPUTE_LIMIT", "recompute_verdict_figures",
           "summarize"]


# --------------------------------------------------------------------------------------
# linear analysis from the stored M and K (independent of sim/verdict.py)
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StabilityResult:
    """Linear stability of q0 from M ddq + K dq = 0: eigenvalues mu of M^-1 K (1/s^2).

    ``growth_rate`` (1/s) is the largest real part of sqrt(-mu) (a mode growing
    like exp(growth_rate t)); 0 when no mode grows.
    """

    kind: str
    growth_rate: float
    eigenvalues: tuple[complex, ...]

    def explain(self, duration: float | None = None, roundoff_drift: float | None = None) -> str:
        if self.kind == "unstable":
            lam = self.growth_rate
            amp = ""
            if duration:
                x = lam * duration
                amp = (f" - a factor e^({lam:.3g} x {duration:.3g} s) = {math.exp(x):.3g} over the run" if x < 700
                       else " - beyond any floating-point range over the run")
            tail = ""
            if roundoff_drift is not None and np.isfinite(roundoff_drift):
                tail = f"; round-off alone predicts a drift of {roundoff_drift:.3g} by the end"
            return ("unstable equilibrium: moving away from q0, gravity and the loads push the arm further away "
                    f"(M^-1 K has a negative eigenvalue), so any deviation is amplified like exp({lam:.3g} t){amp}. The torque applied is "
                    "computed independently of MuJoCo's own arithmetic and so differs from the simulator's exact "
                    "equilibrium torque by round-off (~1e-16 relative); that tiny error, and the round-off of every "
                    "step, excites the growing mode, so the drift grows even with exact torques" + tail +
                    ". The verdict therefore judges only the horizon before round-off could reach 0.1 x tolerance.")
        if self.kind == "marginal":
            return ("marginal equilibrium: no restoring stiffness along some direction (M^-1 K has a zero "
                    "eigenvalue); a torque error makes the drift grow like t^2, round-off stays at round-off size")
        return ("stable equilibrium: gravity (or the loads) pull the arm back; a torque error gives a bounded "
                "oscillation about an offset pose, round-off stays at round-off size")


def stability(M, K) -> StabilityResult:
    """Classify the equilibrium from the joint inertia M and the stiffness K = d tau_eq / dq (nq x nq).

    unstable: a mode grows (some sqrt(-mu) has a positive real part, e.g. a
    negative eigenvalue of M^-1 K); marginal: none grows but an eigenvalue is
    zero (relative 1e-9); stable otherwise. The thresholds are those of the
    simulator-side verdict, so that both agree for real eigenvalues.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    nq = M.shape[0] if M.ndim == 2 else 0
    if nq == 0:
        return StabilityResult("marginal", 0.0, ())
    mu = np.linalg.eigvals(np.linalg.solve(M, K))
    kind, growth = classify(mu)  # the same criterion as the simulator-side verdict
    return StabilityResult(kind, growth, tuple(complex(m) for m in mu))


def _step_matrices(M, K, h: float, integrator: str):
    """One step of the integrator on the linear model (`analysis.linear.step_matrices` of one case)."""
    Phi, Gam = step_matrices(np.asarray(M, float)[None], np.asarray(K, float)[None], h, integrator_key(integrator))
    return Phi[0], Gam[0]


def discrete_response_at(M, K, h: float, steps, integrator: str = "Euler") -> np.ndarray:
    """`discrete_response` at the given steps only: G (len(steps) x nq x nq), steps sorted, >= 0.

    Between two requested steps the linear model is advanced by repeated squaring of
    the one-step map (s_{k+g} = Phi^g s_k + sum_{i<g} Phi^i Gamma), so the cost grows with
    the number of steps asked for and the log of their gaps, not with the step
    numbers (a run of 1e8 steps costs a few dozen matrix products). A gap of one step
    is the same arithmetic as `discrete_response`.
    """
    M = np.asarray(M, float)
    K = np.asarray(K, float)
    nq = M.shape[0]
    Phi, Gam = _step_matrices(M, K, h, integrator)
    out = np.zeros((len(steps), nq, nq))
    S = np.zeros((2 * nq, nq))
    at = 0
    with np.errstate(all="ignore"):  # an unstable mode may overflow over a long gap: inf, never an exception
        for i, k in enumerate(np.asarray(steps, dtype=np.int64).tolist()):
            if k < at:
                raise ValueError(f"steps: must be sorted, got {k} after {at}")
            P, B = _power(Phi, Gam, k - at)
            S = P @ S + B if k > at else S
            at = k
            out[i] = S[:nq]
    return out


def _power(Phi: np.ndarray, Gam: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(Phi^n, sum_{i<n} Phi^i Gam) by repeated squaring; (Phi, Gam) exactly for n = 1."""
    P, B = np.eye(len(Phi)), np.zeros_like(Gam)
    base_P, base_B = Phi, Gam
    first = True
    while n:
        if n & 1:
            if first:  # (I, 0) composed with the base is the base itself, exactly
                P, B, first = base_P, base_B, False
            else:
                P, B = P @ base_P, B + P @ base_B
        n >>= 1
        if n:
            base_P, base_B = base_P @ base_P, base_B + base_P @ base_B
    return P, B


@dataclass(frozen=True)
class ResidualEstimate:
    """The constant torque error (N m | N per joint) that best explains a logged drift."""

    tau: np.ndarray
    method: str  # 'linear' (discrete linear model with K) | 'early' (dq ~ M^-1 dtau t^2 / 2)
    samples: int  # logged samples used
    window: float  # s: the last time used
    fit_residual: float  # rms of drift - model over the window (rad|m)
    note: str = ""


def _window(run: RunLog, *, horizon: float | None, linear_limit: float, t_max: float | None) -> int:
    """Number of leading samples usable: drift within the linear range and t within the limits."""
    d = np.abs(run.drift)
    ok = np.all(np.isfinite(d), axis=1) & (np.max(d, axis=1, initial=0.0) <= linear_limit)
    if horizon is not None:
        ok &= run.time <= horizon + 1e-12
    if t_max is not None:
        ok &= run.time <= t_max + 1e-12
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else len(ok)


def residual_torque(case: CaseLog, run: str = "analytic", *, method: str = "linear",
                    linear_limit: float = 1e-3) -> ResidualEstimate:
    """Estimate the torque error dtau that produced the drift of one run of ``case``.

    ``linear``: least squares of drift(t_k) = G(k) dtau over the leading samples
    whose drift stays within ``linear_limit`` (rad|m) and, for the analytic run,
    within the judged horizon; G is the linear model of the stored M and
    `CaseLog.K_simulated`, stepped like the simulator's integrator
    (`discrete_response`). ``early``: only the
    beginning, where K does not matter yet: dq ~ M^-1 dtau t^2/2 (t (t + h)/2 for
    Euler's steps), up to t = 0.1 / sqrt(max |mu|). Both need no MuJoCo.
    """
    r = case.runs.get(run)
    if r is None:
        raise KeyError(f"case {case.name!r} has no {run!r} run in the log")
    M, K, h = case.M, case.K_simulated, case.timestep
    nq = case.nq
    horizon = case.horizon if run == "analytic" else None
    t_max = None
    if method == "early":
        mu = np.linalg.eigvals(np.linalg.solve(M, K)) if nq else np.zeros(0)
        w = float(np.sqrt(np.max(np.abs(mu)))) if mu.size else 0.0
        t_max = 0.1 / w if w > 0 else None
    elif method != "linear":
        raise ValueError(f"method: expected 'linear' or 'early', got {method!r}")
    n = _window(r, horizon=horizon, linear_limit=linear_limit, t_max=t_max)
    sel = np.arange(1, n)  # sample 0 is q0 itself
    if sel.size == 0 and len(r.step) > 1:
        sel = np.array([1])  # the first step is always within the linear range of a finite error
        note = "drift leaves the linear range within the first logged step: one sample used"
    else:
        note = ""
    if sel.size == 0 or nq == 0:
        return ResidualEstimate(np.full(nq, np.nan), method, 0, 0.0, float("nan"), "no usable samples")
    steps = r.step[sel]
    d = r.drift[sel]
    if method == "linear":
        G = discrete_response_at(M, K, h, steps, case.integrator)
    else:
        t = steps * h
        shape = t * (t + h) / 2 if case.integrator.upper() != "RK4" else t * t / 2
        G = shape[:, None, None] * np.linalg.inv(M)[None]
    A = G.reshape(-1, nq)
    b = d.reshape(-1)
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
        return ResidualEstimate(np.full(nq, np.nan), method, int(sel.size), float(r.time[sel[-1]]), float("nan"),
                                "the linear model or the drift is not finite over the window: no estimate")
    if not np.any(A):
        return ResidualEstimate(np.zeros(nq), method, int(sel.size), float(r.time[sel[-1]]), 0.0, note)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    with np.errstate(over="ignore"):  # a drift near float64's range: the fit's rms may be inf
        fit = float(np.sqrt(np.mean((A @ sol - b) ** 2)))
    return ResidualEstimate(sol, method, int(sel.size), float(r.time[sel[-1]]), fit, note)


def roundoff_drift(case: CaseLog) -> float:
    """The drift (rad|m) a round-off torque error (the stored floor, or ROUNDOFF x eps x torque scale) would
    cause by the end."""
    nstep = int(round(case.duration / case.timestep))
    if case.nq == 0 or nstep <= 0:
        return 0.0
    G = discrete_response_at(case.M, case.K_simulated, case.timestep, [nstep], case.integrator)[-1]
    floor = case.tau_floor
    with np.errstate(all="ignore"):
        out = float(np.max(np.abs(G) @ floor))
    return out if math.isfinite(out) else math.inf


# --------------------------------------------------------------------------------------
# the inspect summary (data; the CLI renders it)
# --------------------------------------------------------------------------------------
def summarize_case(case: CaseLog) -> dict:
    """Everything `eqcheck inspect` shows for one case (SI units), JSON-ready.

    The stability class is recomputed from the stored M and `CaseLog.K_simulated`
    (the stiffness of gravity and of the loads as MuJoCo applies them, which the
    drift obeys and the simulator judges with); with ``K`` (the loads following
    their points) it is given too, under ``loads_following_points``.
    """
    none = StabilityResult("marginal", 0.0, ())
    st = stability(case.M, case.K_simulated) if case.nq else none
    st_k = stability(case.M, case.K) if case.nq else none
    sim_st = case.meta.get("stability") or {}
    # logs written before the simulator judged with K_simulated say nothing of it: compare like with like
    same_basis = st if sim_st.get("K", "K") == "K_simulated" or "K_simulated" not in case.meta else st_k
    agrees = (sim_st.get("kind") == same_basis.kind
              and abs((sim_st.get("growth_rate") or 0.0) - same_basis.growth_rate)
              <= 1e-6 * max(1.0, same_basis.growth_rate))
    rd = roundoff_drift(case)
    k_diff = float(np.max(np.abs(case.K_simulated - case.K), initial=0.0)) if case.nq else 0.0
    out = {
        "name": case.name,
        "model": case.meta.get("model_file"),
        "model_sha256": case.meta.get("model_sha256"),
        "integrator": case.integrator,
        "timestep": case.timestep,
        "duration": case.duration,
        "tolerance": case.tolerance,
        "joints": case.joints,
        "joint_types": case.joint_types,
        "q0": case.q0,
        "passed": case.passed,
        "verdict": case.verdict,
        "state": case.verdict.get("verdict", {True: "pass", False: "fail"}.get(case.passed)),
        "horizon": case.horizon,
        "resolution": case.resolution,
        "resolution_worst": case.verdict.get("resolution_worst"),
        "residual": case.verdict.get("residual"),
        "residual_floor": case.verdict.get("residual_floor"),
        "residual_text": case.verdict.get("residual_text"),
        "recomputed": recompute_verdict_figures(case),
        "tau_eq": case.tau_eq,
        "tau_claimed": case.tau_claimed,
        "claimed_error": None if case.tau_claimed is None else case.tau_claimed - case.tau_eq,
        "stability": {
            "kind": st.kind, "growth_rate": st.growth_rate, "stiffness": "K_simulated",
            "eigenvalues": [[e.real, e.imag] for e in st.eigenvalues],
            "simulator": sim_st.get("kind"), "simulator_growth_rate": sim_st.get("growth_rate"),
            "agrees_with_simulator": agrees,
            "explanation": st.explain(case.duration, rd),
            "roundoff_drift_at_end": rd,
            "loads_following_points": {"kind": st_k.kind, "growth_rate": st_k.growth_rate,
                                       "K_difference": k_diff},
        },
        "runs": {},
    }
    for label, r in case.runs.items():
        rv = r.verdict
        last = len(r.step) - 1
        judged = r.time <= (rv.get("horizon") if rv.get("horizon") is not None else np.inf) + 1e-12
        kj = int(np.flatnonzero(judged)[-1]) if np.any(judged) else 0
        est = residual_torque(case, label)
        early = residual_torque(case, label, method="early")
        entry = {
            "verdict": rv.get("verdict", {True: "pass", False: "fail"}.get(rv.get("passed"))),
            "passed": rv.get("passed"),
            "residual": rv.get("residual"),
            "residual_text": rv.get("residual_text"),
            "residual_from_log": residual_from_log(case, label),
            "tau": r.tau,
            "steps_logged": len(r.step),
            "steps_simulated": r.meta.get("nt"),
            "decimate": case.meta.get("decimate"),
            "max_drift": rv.get("max_drift"),
            "max_drift_full_run": rv.get("max_drift_full"),
            "max_drift_per_joint": r.meta.get("max_drift_per_joint"),
            "max_drift_per_joint_full_run": r.max_abs[last] if last >= 0 else None,
            "max_drift_per_joint_logged_in_horizon": r.max_abs[kj] if last >= 0 else None,
            "final_drift": r.drift[last] if last >= 0 else None,
            "final_time": r.time[last] if last >= 0 else None,
            "horizon": rv.get("horizon"),
            "horizon_method": rv.get("method"),
            "reasons": rv.get("reasons", []),
            "residual_torque": {"tau": est.tau, "method": est.method, "samples": est.samples,
                                "window": est.window, "fit_residual": est.fit_residual, "note": est.note},
            "residual_torque_early": {"tau": early.tau, "samples": early.samples, "window": early.window},
        }
        if label == "claimed" and case.tau_claimed is not None:
            entry["known_error"] = case.tau_claimed - case.tau_eq
        res = case.resolution
        if label == "analytic" and res.size == est.tau.size:
            below = bool(np.all(np.abs(est.tau) <= np.where(np.isfinite(res), res, np.inf)))
            entry["residual_below_resolution"] = below
        out["runs"][label] = entry
    return jsonable(out)


def residual_from_log(case: CaseLog, run: str = "analytic") -> dict:
    """The t = 0 residual (N m | N per joint) recovered from the logged velocity of step 1, against the stored one.

    One step from rest the integrator's velocity is Gamma_v r0 (`analysis.linear.step_matrices`; h M^-1 r0 for
    Euler), r0 the generalised force imbalance MuJoCo saw: it is recovered by solving for it. ``agrees``: within
    1e-6 of the stored residual's size, or of the round-off floor (None when step 1 was not logged).
    """
    r = case.runs.get(run)
    stored = r.verdict.get("residual") if r is not None else None
    if r is None or case.nq == 0 or 1 not in r.step.tolist():
        return {"tau": None, "agrees": None, "note": "step 1 not logged"}
    v1 = r.qdot[r.step.tolist().index(1)]
    _, Gam = _step_matrices(case.M, case.K_simulated, case.timestep, case.integrator)
    r0 = np.linalg.solve(Gam[case.nq:], v1)
    agrees = None
    if stored is not None and len(stored) == case.nq and None not in stored:
        s = np.asarray(stored, float)
        agrees = bool(np.all(np.abs(r0 - s) <= 1e-6 * np.max(np.abs(s)) + 1e-3 * case.tau_floor))
    return {"tau": r0, "agrees": agrees, "note": ""}


RECOMPUTE_LIMIT = 4_000_000  # entries of G (steps x nq^2) a log reader recomputes the verdict's figures for


def recompute_verdict_figures(case: CaseLog) -> dict:
    """The horizon and the resolutions recomputed from the stored M, K_simulated, round-off floor, tolerance,
    timestep and integrator (`analysis.linear`, `analysis.resolution`: the same arithmetic as the check), and
    whether they agree with the stored verdict (relative 1e-6)."""
    nstep = int(round(case.duration / case.timestep))
    if case.nq == 0 or nstep <= 0 or not case.verdict:
        return {"agrees": None}
    if nstep * case.nq * case.nq > RECOMPUTE_LIMIT:
        return {"agrees": None, "note": f"not recomputed: {nstep} steps (G on every step would be too large)"}
    resp = linear_response(case.M, case.K_simulated, timestep=case.timestep, nstep=nstep,
                           integrator=integrator_key(case.integrator))
    (h,) = horizons(resp.G[None], resp.time, tolerances=[case.tolerance], floors=case.tau_floor[None],
                    phases=[resp.phase])
    grow = 1.0 + NONLINEAR * float(case.meta.get("linear_size", case.tolerance))
    res, worst = h.resolution * grow, h.resolution_worst * grow

    def close(a, b):
        a, b = np.asarray(a, float), np.asarray(as_floats(np.atleast_1d(b)), float)
        return bool(a.shape == b.shape and np.all((a == b) | (np.abs(a - b) <= 1e-6 * np.abs(b))))

    stored = case.verdict
    agrees = (abs(h.seconds - (stored.get("horizon") or 0.0)) <= 0.5 * case.timestep and close(res, stored.get("resolution", []))
              and ("resolution_worst" not in stored or close([worst], [stored["resolution_worst"]])))
    return {"horizon": h.seconds, "resolution": res, "resolution_worst": worst, "agrees": agrees,
            "integrator_represents_dynamics": resp.fidelity.represented}


def summarize(log: Log) -> dict:
    """The `eqcheck inspect --json` object."""
    return jsonable({
        "log": str(log.path),
        "complete": log.complete,
        "problems": list(log.problems),
        "meta": log.meta,
        "channels": log.channel_counts,
        "cases": [summarize_case(c) for c in log],
    })

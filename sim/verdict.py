"""Drift verdicts that are honest about unstable equilibria.

The linear drift model ``dq(t) = G(t) dtau`` of `analysis.linear` (from the
joint inertia M and the stiffness K = d tau_eq/dq at the pose) gives:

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

from eqcheck.analysis.linear import Response

EPS = np.finfo(float).eps
ROUNDOFF = 100.0  # round-off floor in units of eps x torque scale
FLOOR_SHARE = 0.1  # round-off may use at most this share of the tolerance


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
    joint_units=None,
    horizon=None,
) -> Verdict:
    """Judge a drift record.

    time (nt,) s; drift (nt x nq) = q(t) - q0; response from `linear_response` on
    the same time grid; tau_scale (nq,) the size of the torques summed in each
    joint's equilibrium (for the round-off floor); ``horizon``: the case's
    `horizon_and_resolution` when already computed for another run of it.
    """
    absd = np.where(np.isfinite(drift), np.abs(drift), np.inf)  # a diverged state counts as infinite drift
    nt = len(time)
    G = response.G
    if horizon is None:
        horizon = horizon_and_resolution(time=time, response=response, tolerance=tolerance, tau_scale=tau_scale)
    last, horizon, method, resolution = horizon
    window = absd[: last + 1]
    max_drift = float(window.max()) if window.size else 0.0
    implied = implied_torque_error(G[: last + 1], drift[: last + 1])
    reasons = list(extra_reasons)
    if not np.all(np.isfinite(drift)):
        reasons.append("the simulation diverged (non-finite state)")
    if max_drift > tolerance:
        j = int(np.argmax(window.max(axis=0)))
        name = joint_names[j] if joint_names is not None else f"joint #{j}"
        unit = f" {joint_units[j]}" if joint_units is not None else ""
        reasons.append(f"drift {max_drift:.3g}{unit} exceeds tolerance {tolerance:.3g}{unit} (largest at {name})")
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


def horizon_and_resolution(*, time, response: Response, tolerance: float, tau_scale):
    """(last judged index, horizon s, how it was chosen, resolution per joint) for one case.

    Depends only on the case (its linear response, tolerance and torque scale), not on
    the torque tried, so a case's analytic and claimed runs can share it (``judge(horizon=...)``).
    """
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
    peak = np.max(np.abs(G[: last + 1]), axis=(0, 1)) if G.size else np.zeros(0)
    with np.errstate(divide="ignore"):
        resolution = np.where(peak > 0, tolerance / np.where(peak > 0, peak, 1), np.inf)
    return last, horizon, method, resolution


LINEAR_DRIFT = 1e-3  # rad | m: the linear model is trusted while |drift| stays below this


def implied_torque_error(G: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """Least-squares dtau with drift(t) ~ G(t) dtau. G (nt x nq x nq), drift (nt x nq) -> (nq,).

    Only the leading samples where the drift is still small (``LINEAR_DRIFT``) are
    fitted: further out an unstable pose's drift is no longer linear in dtau.
    """
    nq = drift.shape[1] if drift.ndim == 2 else 0
    if nq == 0 or not np.all(np.isfinite(drift[:2])):
        return np.full(nq, np.nan)
    small = np.maximum.accumulate(np.max(np.abs(np.nan_to_num(drift, nan=np.inf)), axis=1)) <= LINEAR_DRIFT
    n = max(int(np.sum(small)), min(3, len(drift)))
    A = G[:n].reshape(-1, nq)
    b = drift[:n].reshape(-1)
    if not np.any(A):
        return np.zeros(nq)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol

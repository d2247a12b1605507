"""Drift verdicts: pass, fail or undecided, each with its reasons, honest about unstable equilibria.

The linear drift model ``dq[k] = G[k] dtau`` of `analysis.linear` (the joint
inertia M and the stiffness K = d tau_eq/dq at the pose, stepped like the
simulator's integrator) and `analysis.resolution` give the judged horizon, the
per-joint resolution and the worst-direction resolution. A verdict is

* **fail** when the drift within the judged horizon exceeds the tolerance, the
  run diverged, or a motor saturated: the torques do not hold the pose (a
  round-off error cannot have caused it: within the horizon its drift is at most
  a tenth of the tolerance);
* **undecided** when the drift stays within the tolerance but the run cannot show
  that it means anything: the integrator does not represent the linearised
  dynamics at this timestep, the horizon is too short to resolve a useful torque
  error, or the tolerance takes the drift past where the linear model holds. Each
  comes with what to change (timestep, duration, tolerance);
* **pass** otherwise, with what it could have missed: any error below the
  resolution (per joint) or ``resolution_worst`` (in its worst direction).

Beside the drift, every run carries its **t = 0 residual**: the generalised force
imbalance MuJoCo sees at the start (M qacc(0), with the check's control and
``xfrc_applied``), compared with the round-off floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from eqcheck.analysis.linear import Response
from eqcheck.analysis.resolution import FLOOR_SHARE, MIN_STEPS, NONLINEAR, Horizon

__all__ = ["PASS", "FAIL", "UNDECIDED", "Unresolved", "Verdict", "judge", "judge_batch", "horizon_method", "residual_text", "LINEAR_DRIFT",
           "NONLINEAR", "LINEAR_WARN", "LINEAR_LIMIT", "USEFUL_SHARE", "implied_torque_error"]

PASS, FAIL, UNDECIDED = "pass", "fail", "undecided"
SCALE_FLOOR = 1e-9  # a joint whose torque scale is below this share of the largest is one nothing acts on
USEFUL_SHARE = 0.1  # a horizon that cannot catch an error of this share of the torque scale resolves nothing useful
LINEAR_DRIFT = 1e-3  # rad | m: the implied error is fitted while |drift| stays below this
# NONLINEAR (`analysis.resolution`, measured): the linear model's error is NONLINEAR x the drift amplitude
LINEAR_WARN = 0.01  # warn when the resolution is uncertain by more than 1 % ...
LINEAR_LIMIT = 0.1  # ... and call the case undecided beyond 10 %: the linear model no longer holds


class Unresolved(NamedTuple):
    """A joint whose torque errors the judged horizon resolves only above a tenth of that joint's torque scale
    (an undecided verdict's reason): ``resolution`` and ``scale`` in ``unit`` (SI: 'N m' for a hinge, 'N' for a
    slider), over ``seconds`` of judged horizon. `text` is the reason; a table in other units rewrites it
    with the figures converted (`eqcheck.report.format.reasons_in_units`)."""

    joint: str
    resolution: float
    scale: float
    seconds: float
    unit: str

    def text(self, *, factor: float = 1.0, unit: str | None = None) -> str:
        """The reason, the figures divided by ``factor`` and given in ``unit`` (default: SI, as stored)."""
        shown = self.unit if unit is None else unit
        u = f" {shown}" if shown else ""
        return (f"the judged horizon ({self.seconds:.3g} s) resolves on {self.joint} only torque errors above "
                f"{self.resolution / factor:.3g}{u}, more than {USEFUL_SHARE:g} x its torque scale "
                f"{self.scale / factor:.3g}{u}")


@dataclass(frozen=True)
class Verdict:
    """The judgement of one simulated drift.

    ``verdict``: 'pass' | 'fail' | 'undecided' (``passed`` is verdict == 'pass');
    ``max_drift``: largest |q(t) - q0| over the judged horizon (rad or m);
    ``max_drift_full``: over the whole run; ``horizon``: seconds judged;
    ``resolution``: per joint, the smallest torque error on that joint alone (N m
    or N) this horizon and tolerance catch; ``resolution_worst``: the largest norm
    of a torque error vector (SI) that could still pass, in its worst direction;
    ``method``: how the horizon was chosen; ``implied_error``: the torque error
    (per joint) that best explains the observed drift under the linear model;
    ``reasons``: why it failed or is undecided; ``advice``: what to change;
    ``warnings``: what the reader should know of a pass; ``residual``: per joint,
    the generalised force imbalance at t = 0 as simulated (N m | N);
    ``residual_floor``: the round-off floor it is compared with.
    """

    verdict: str
    max_drift: float
    max_drift_full: float
    final_drift: tuple[float, ...]
    horizon: float
    resolution: tuple[float, ...]
    resolution_worst: float
    method: str
    implied_error: tuple[float, ...]
    reasons: tuple[str, ...]
    advice: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()
    residual: tuple[float, ...] = ()
    residual_floor: tuple[float, ...] = ()
    resolution_exact: bool = True
    unresolved: Unresolved | None = None  # the joint an undecided verdict could not resolve (its reason's figures)

    @property
    def passed(self) -> bool:
        return self.verdict == PASS

    @property
    def residual_text(self) -> str:
        return residual_text(self.residual, self.residual_floor)


def residual_text(residual, floor, *, units="N m", joint_names=None) -> str:
    """What the t = 0 residual says about the torques, in one sentence.

    residual, floor: (nq,) generalised forces, in ``units``: one unit for all joints (a string: the SI
    default 'N m', which the JSON's ``residual_text`` keeps) or one per joint (nq,) (a table's 'N*mm' | 'N').
    ``joint_names`` (nq,): the joint named when the residual is above the floor (else 'joint #j').
    """
    r = np.asarray(residual, float)
    f = np.asarray(floor, float)
    if r.size == 0:
        return "no joints"
    if not np.all(np.isfinite(r)):
        return "residual not finite"
    unit = (lambda j: units) if isinstance(units, str) else (lambda j: units[j])
    if np.all(np.abs(r) <= f):  # the largest residual and floor; of one joint (closest to its floor) if units differ
        if isinstance(units, str) or len(set(units)) == 1:
            a, b = int(np.argmax(np.abs(r))), int(np.argmax(f))
        else:
            a = b = int(np.argmax(np.abs(r) / np.maximum(f, 1e-300)))
        return (f"residual {abs(float(r[a])):.1e} {unit(a)} within the round-off floor {float(f[b]):.1e} "
                f"{unit(b)}: the torques match MuJoCo's equilibrium to round-off")
    j = int(np.argmax(np.abs(r) - f))  # the joint furthest above its floor: its residual and floor are quoted
    name = f"joint {joint_names[j]}" if joint_names is not None else f"joint #{j}"
    return (f"residual {abs(float(r[j])):.3g} {unit(j)} above the round-off floor {float(f[j]):.1e} {unit(j)} "
            f"({name}): the applied torques differ from MuJoCo's equilibrium torque by about the residual")


def horizon_method(h: Horizon, response: Response, *, duration: float, tolerance: float) -> str:
    """One sentence on how the horizon was chosen."""
    if h.full:
        return f"drift judged over the full {duration:.4g} s"
    st = response.stability
    return (f"drift judged over the first {h.seconds:.4g} s of {duration:.4g} s: the pose is {st.kind} (growth rate "
            f"{st.growth_rate:.3g} 1/s) and a round-off torque error would exceed {FLOOR_SHARE:g} x tolerance after that")


def judge(
    *,
    time: np.ndarray,
    drift: np.ndarray,
    response: Response,
    horizon: Horizon,
    tolerance: float,
    tau_scale=None,
    linear_size: float | None = None,
    residual=(),
    residual_floor=(),
    extra_reasons=(),
    stopped: tuple[float, str] | None = None,
    joint_names=None,
    joint_units=None,
) -> Verdict:
    """Judge a drift record: time (nt,) s; drift (nt x nq) = q(t) - q0; the case's `Response` and `Horizon`.

    ``tau_scale`` (nq,): the torque scale (what a useful resolution is measured
    against); ``linear_size``: the tolerance in units where the linear model's
    error grows like `NONLINEAR` x size (rad for a revolute joint, m over the
    arm's reach for a prismatic one; default: the tolerance); ``residual``,
    ``residual_floor`` (nq,): the t = 0 residual and its round-off floor;
    ``joint_names``, ``joint_units`` (nq,): for the reasons (SI units: 'rad' | 'm');
    ``extra_reasons``: failures found elsewhere (saturation); ``stopped``: (time s, text) when
    MuJoCo stopped simulating the run: a failure when it stopped within the judged horizon
    (after it, round-off of an unstable pose, or an integrator's own instability, can have
    grown that far; the run's notes say where it stopped).
    """
    drift = np.asarray(drift, float)
    worst = _row_max(drift)  # (nt,) max_j |drift_j|, inf where a state is not finite (a diverged run)
    nt = len(time)
    last = min(horizon.last, nt - 1)
    max_drift = float(worst[: last + 1].max()) if drift[: last + 1].size else 0.0
    window = np.where(np.isfinite(drift[: last + 1]), np.abs(drift[: last + 1]), np.inf)
    peak = window.max(axis=0) if window.size else np.zeros(drift.shape[1] if drift.ndim == 2 else 0)
    implied = _implied(response.G[: last + 1], drift[: last + 1], worst[: last + 1])
    return _decide(time=time, response=response, horizon=horizon, tolerance=tolerance, tau_scale=tau_scale,
                   linear_size=linear_size, residual=residual, residual_floor=residual_floor,
                   extra_reasons=extra_reasons, stopped=stopped, joint_names=joint_names, joint_units=joint_units,
                   last=last, max_drift=max_drift, max_drift_full=float(worst.max()) if drift.size else 0.0,
                   final_drift=drift[-1], peak=peak, implied=implied)


def judge_batch(*, time: np.ndarray, drifts: np.ndarray, responses, horizons, tolerances, tau_scales, linear_sizes,
                residuals, residual_floors, extra_reasons, stopped, joint_names, joint_units) -> list[Verdict]:
    """`judge` of n runs on one time grid, the drift's reductions made for all runs at once: the same Verdicts.

    time (nt,) s; drifts (n x nt x nq); every other argument a sequence of n, each
    element what `judge` takes under that name (``tolerances`` its ``tolerance``, ...).
    """
    D = np.asarray(drifts, float)
    n = len(D)
    per_run = [dict(response=responses[i], horizon=horizons[i], tolerance=tolerances[i], tau_scale=tau_scales[i],
                    linear_size=linear_sizes[i], residual=residuals[i], residual_floor=residual_floors[i],
                    extra_reasons=extra_reasons[i], stopped=stopped[i], joint_names=joint_names[i],
                    joint_units=joint_units[i]) for i in range(n)]
    if D.ndim != 3 or not n or not D.shape[1] or not D.shape[2] or D.shape[1] != len(time):
        return [judge(time=time, drift=D[i], **kw) for i, kw in enumerate(per_run)]
    nt, nq = D.shape[1], D.shape[2]
    A = np.abs(D)
    worst = A[:, :, 0].copy()  # `_row_max` of every run (n x nt)
    for j in range(1, nq):
        np.maximum(worst, A[:, :, j], out=worst)  # NaN propagates
    worst[~np.isfinite(worst)] = np.inf
    lasts = np.minimum(np.array([h.last for h in horizons], int), nt - 1)
    full = bool(np.all(lasts == nt - 1))
    within = None if full else np.arange(nt)[None, :] <= lasts[:, None]  # (n x nt): the judged steps
    max_drift = (worst if full else np.where(within, worst, -np.inf)).max(axis=1)
    max_full = worst.max(axis=1)
    peak = np.empty((n, nq))  # per joint over the horizon; a non-finite state makes it inf
    for j in range(nq):
        np.max(A[:, :, j] if full else np.where(within, A[:, :, j], -np.inf), axis=1, out=peak[:, j])
    peak[~np.isfinite(peak)] = np.inf
    # `_implied`'s fit: up to the first large (or non-finite) drift within the horizon, at least 3 samples
    large = ~(worst <= LINEAR_DRIFT)
    first = np.argmax(large, axis=1)
    stop = np.where(large[np.arange(n), first] & (first <= lasts), first, lasts + 1)
    nfit = np.maximum(stop, np.minimum(3, lasts + 1))
    lead = np.all(np.isfinite(D[:, 0]), axis=1)  # the fit needs finite leading samples (the first two)
    if nt > 1:
        lead &= np.all(np.isfinite(D[:, 1]), axis=1) | (lasts < 1)
    out = []
    for i, kw in enumerate(per_run):
        G = kw["response"].G
        implied = _fit(G, D[i], int(nfit[i])) if lead[i] else np.full(nq, np.nan)
        out.append(_decide(time=time, **kw, last=int(lasts[i]), max_drift=float(max_drift[i]),
                           max_drift_full=float(max_full[i]), final_drift=D[i, -1], peak=peak[i], implied=implied))
    return out


def _decide(*, time, response, horizon, tolerance, tau_scale, linear_size, residual, residual_floor, extra_reasons,
            stopped, joint_names, joint_units, last, max_drift, max_drift_full, final_drift, peak, implied) -> Verdict:
    """`judge` from the drift's figures: ``last`` judged step, ``max_drift`` over it, ``max_drift_full``,
    ``final_drift`` (nq,), ``peak`` (nq,) per joint over the horizon, ``implied`` (nq,)."""
    nt = len(time)
    fid = response.fidelity
    represented = fid is None or fid.represented
    fails = list(extra_reasons)
    if stopped is not None and stopped[0] <= horizon.seconds:  # later, round-off alone can have grown that far
        fails.append(stopped[1])
    diverged = max_drift == math.inf  # some state within the horizon is not finite
    if diverged and represented:
        fails.append("the simulation diverged (non-finite state)")
    undecided, advice, warnings = [], [], []
    unresolved = None
    if max_drift > tolerance:
        j = int(np.argmax(peak))
        name = joint_names[j] if joint_names is not None else f"joint #{j}"
        unit = f" {joint_units[j]}" if joint_units is not None else ""
        # also when the integrator does not represent the dynamics: the horizon comes from its own discrete
        # propagator, within which round-off cannot have drifted that far (the t = 0 residual shows the error)
        fails.append(f"drift {max_drift:.3g}{unit} exceeds tolerance {tolerance:.3g}{unit} (largest at {name})")
    if not represented:
        undecided.append(fid.text)
        advice.append(f"use a timestep of at most {0.5 * fid.max_timestep:.3g} s "
                      f"(the integrator represents every mode below {fid.max_timestep:.3g} s)")
    if last < MIN_STEPS:  # also a run shorter than MIN_STEPS steps: it cannot resolve anything
        short = "the run is" if last >= nt - 1 else "the pose amplifies round-off too fast"
        undecided.append(f"horizon too short to judge ({horizon.seconds:.3g} s, {last} steps, fewer than "
                         f"{MIN_STEPS}): {short}" + (" that short" if last >= nt - 1 else ""))
        advice.append("use a longer duration (at least a few hundred steps)" if last >= nt - 1
                      else _horizon_advice(response, tolerance))
    else:
        ts = np.asarray(tau_scale if tau_scale is not None else (), float)
        scale = float(np.linalg.norm(ts)) if ts.size else 0.0
        if scale > 0 and horizon.resolution_worst > USEFUL_SHARE * scale:
            undecided.append(f"the judged horizon ({horizon.seconds:.3g} s) resolves only torque errors above "
                             f"{horizon.resolution_worst:.3g} (worst direction; norms of SI torque vectors, N m | N), "
                             f"more than {USEFUL_SHARE:g} x the torque scale {scale:.3g}")
            advice.append(_horizon_advice(response, tolerance))
        elif scale > 0:  # per joint: a joint whose own torque terms are small must be resolved too
            res = np.asarray(horizon.resolution, float)
            acting = ts > SCALE_FLOOR * float(ts.max())  # a joint nothing acts on (scale 0) has no share to resolve
            blind = np.flatnonzero(acting & (res > USEFUL_SHARE * ts))
            if blind.size:
                j = int(blind[np.argmax(res[blind] / ts[blind])])
                name = joint_names[j] if joint_names is not None else f"joint #{j}"
                unit = {"rad": "N m", "m": "N"}.get(joint_units[j], "") if joint_units is not None else ""
                unresolved = Unresolved(name, float(res[j]), float(ts[j]), float(horizon.seconds), unit)
                undecided.append(unresolved.text())
                advice.append(_horizon_advice(response, tolerance))
    size = tolerance if linear_size is None else linear_size
    nonlinear = NONLINEAR * size  # relative uncertainty of the resolution from the model's nonlinearity
    fine = tolerance * LINEAR_WARN / max(nonlinear, 1e-300)
    if nonlinear > LINEAR_LIMIT:
        undecided.append(f"tolerance {tolerance:.3g} takes the drift past where the linear model holds (its error "
                         f"grows like {NONLINEAR:g} x drift: up to {nonlinear:.0%} here), so what the check could "
                         "miss is not known")
        advice.append(f"use a tolerance of at most {fine:.3g} for a resolution good to {LINEAR_WARN:.0%}")
    elif nonlinear > LINEAR_WARN:
        warnings.append(f"tolerance {tolerance:.3g} is large for the linear model: the resolution is enlarged by "
                        f"{nonlinear:.0%} for its error (use at most {fine:.3g} for {LINEAR_WARN:.0%})")
    grow = 1.0 + nonlinear
    if fails:
        state, reasons = FAIL, fails
    elif undecided:
        state, reasons = UNDECIDED, undecided
    else:
        state, reasons = PASS, []
    return Verdict(
        verdict=state,
        max_drift=max_drift,
        max_drift_full=max_drift_full,
        final_drift=tuple(float(x) for x in final_drift),
        horizon=horizon.seconds,
        resolution=tuple(float(x) * grow for x in horizon.resolution),
        resolution_worst=float(horizon.resolution_worst) * grow,
        method=horizon_method(horizon, response, duration=float(time[-1]), tolerance=tolerance),
        implied_error=tuple(float(x) for x in implied),
        reasons=tuple(reasons),
        advice=tuple(dict.fromkeys(advice)) if state == UNDECIDED else (),
        warnings=tuple(warnings),
        residual=tuple(float(x) for x in residual),
        residual_floor=tuple(float(x) for x in residual_floor),
        resolution_exact=horizon.exact,
        unresolved=unresolved if state == UNDECIDED else None,
    )


def _horizon_advice(response: Response, tolerance: float) -> str:
    lam = response.stability.growth_rate
    if lam > 0:
        return (f"the pose grows like exp({lam:.3g} t): each factor 10 of tolerance lengthens the horizon by "
                f"{math.log(10) / lam:.3g} s (a shorter duration or timestep does not help); a less unstable pose "
                "or a larger tolerance can be judged")
    return "use a longer duration or a larger tolerance"


def implied_torque_error(G: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """Least-squares dtau with drift(t) ~ G(t) dtau. G (nt x nq x nq), drift (nt x nq) -> (nq,).

    Only the leading samples where the drift is still small (``LINEAR_DRIFT``) are
    fitted: further out an unstable pose's drift is no longer linear in dtau.
    """
    drift = np.asarray(drift, float)
    return _implied(G, drift, _row_max(drift))


def _row_max(drift: np.ndarray) -> np.ndarray:
    """max_j |drift[k, j]| per step (nt,), inf where any entry is not finite; 0 without joints."""
    nt = drift.shape[0]
    nq = drift.shape[1] if drift.ndim == 2 else 0
    if nq == 0:
        return np.zeros(nt)
    out = np.abs(drift[:, 0])
    for j in range(1, nq):
        np.maximum(out, np.abs(drift[:, j]), out=out)  # NaN propagates
    out[~np.isfinite(out)] = np.inf
    return out


def _implied(G: np.ndarray, drift: np.ndarray, worst: np.ndarray) -> np.ndarray:
    """`implied_torque_error` with ``worst`` = `_row_max` of ``drift``."""
    nq = drift.shape[1] if drift.ndim == 2 else 0
    if nq == 0 or not np.all(np.isfinite(drift[:2])):
        return np.full(nq, np.nan)
    large = ~(worst <= LINEAR_DRIFT)  # the fit stops before the first large (or non-finite) drift
    first = int(np.argmax(large)) if len(large) else 0
    small = first if len(large) and large[first] else len(large)
    return _fit(G, drift, max(small, min(3, len(drift))))


def _fit(G: np.ndarray, drift: np.ndarray, n: int) -> np.ndarray:
    """The least-squares dtau of the first ``n`` samples: drift[:n] ~ G[:n] dtau (0 when G is; NaN when not finite)."""
    nq = drift.shape[1]
    A = G[:n].reshape(-1, nq)
    b = drift[:n].reshape(-1)
    if not np.any(A) or not np.all(np.isfinite(A)):
        return np.zeros(nq) if not np.any(A) else np.full(nq, np.nan)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return sol

"""What a drift check can resolve: the judged horizon, per-joint and worst-direction resolution. Pure numpy.

Under the linear model a torque error dtau (nq,) drifts dq[k] = G[k] dtau on every
step k, and the check passes it while max_k |G[k] dtau|_inf <= tolerance. So:

* **Horizon.** An independently computed torque differs from the simulator's own
  by round-off, at most ``floor`` per joint (`analysis.roundoff`). Its drift is at
  most ``max_i sum_j |G_ij[k]| floor_j`` (the bound holds for any error pattern of
  that size, constant or varying from step to step); the verdict judges the drift
  only while that bound stays below ``FLOOR_SHARE`` x tolerance. On an unstable
  pose this cuts the horizon; elsewhere the whole run is judged.
* **Resolution of joint j**: the smallest error on joint j alone that the judged
  horizon catches, ``tol / max_k max_i |G_ij[k]|``.
* **Worst-direction resolution**: the largest norm |dtau|_2 of an error that
  still passes, in the direction where the check is weakest. With the rows
  g_r of every G[k] up to the horizon, an error passes iff |g_r . dtau| <= tol for
  all r, i.e. dtau lies in the polytope P = {e : |g_r . e| <= tol}. Its largest
  norm is tol / r, where r is the distance from the origin to the nearest facet of
  Q = conv{+-g_r} (the polar of P): min over unit d of max_r |g_r . d| is the
  support function of Q, whose minimum over directions is its inradius about the
  origin. For nq <= 3 Q is built exactly (qhull); above, r is bounded below by
  max_w sqrt(lambda_min(sum_r w_r g_r g_r^T)) over weights w >= 0 summing to one
  (the largest of |g_r . d| is at least their weighted root mean square), so
  the stated figure is an upper bound: any error of larger norm is caught.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FLOOR_SHARE", "NONLINEAR", "MIN_STEPS", "Horizon", "horizons", "sampled_steps", "planar_radii", "reach_radius",
           "worst_resolution"]

FLOOR_SHARE = 0.1  # round-off may use at most this share of the tolerance
# The linear model's relative error grows with the drift amplitude d (rad, or m over the arm's reach): measured on
# the 2R arm (hanging/inverted, stable and seed-like poses; the error that just reaches the tolerance in MuJoCo
# against the linear resolution, per joint and sign) 0.0003 at d = 1e-3, 0.003 at 1e-2, 0.031 at 0.1, 0.11 at 0.3,
# 0.26 at 1 rad: at most 0.36 d. The verdict takes NONLINEAR = 0.4 d: its resolutions are enlarged by this share.
NONLINEAR = 0.4
MIN_STEPS = 10  # fewer judged steps than this cannot resolve anything


@dataclass(frozen=True)
class Horizon:
    """How much of a run a verdict judges and what it can resolve there.

    ``last``: the last judged step index; ``seconds``: its time; ``full``: the
    whole run is judged; ``floor_drift``: the largest drift round-off could cause
    within it (rad | m); ``resolution`` (nq,): per joint, N m | N;
    ``resolution_worst``: the worst-direction resolution, norm of the SI torque
    vector; ``exact``: whether it is exact (else an upper bound).
    """

    last: int
    seconds: float
    full: bool
    floor_drift: float
    resolution: np.ndarray
    resolution_worst: float
    exact: bool


SAMPLES_PER_TURN = 64  # the worst-direction figure samples the steps finely enough for this many per oscillation
MAX_SAMPLES = 64  # ... but at most this many evenly spaced steps (plus the last TAIL and doubling ones)
TAIL = 8
CHUNK = 32  # cases per pass of `horizons` (work arrays of 32 x nt)


def horizons(Gs: np.ndarray, time: np.ndarray, *, tolerances, floors, phases=None) -> list[Horizon]:
    """The `Horizon` of a stack of cases on one time grid.

    Gs (n x nt x nq x nq) from `analysis.linear.discrete_G`; time (nt,) s;
    tolerances (n,) rad | m; floors (n x nq) the round-off torque error per joint;
    phases (n,) rad: the largest phase advance per step of each case's modes
    (`analysis.linear.mode_phase`), which sets how finely the worst-direction
    figure samples the steps (None: every step).

    The round-off bound and the per-joint peaks are computed entry by entry over
    every step (each G_ij's series is contiguous in `discrete_G`'s layout), `CHUNK`
    cases at a time: the work arrays stay small and are reused (fresh memory is
    what costs most here). Each case's figures depend on that case alone.
    """
    Gs = np.asarray(Gs, float)
    n = Gs.shape[0]
    if n > CHUNK:
        tol, fl = np.asarray(tolerances, float).reshape(n), np.asarray(floors, float).reshape(n, -1)
        return [h for k in range(0, n, CHUNK) for h in
                horizons(Gs[k:k + CHUNK], time, tolerances=tol[k:k + CHUNK], floors=fl[k:k + CHUNK],
                         phases=None if phases is None else list(phases)[k:k + CHUNK])]
    nt = Gs.shape[1]
    nq = Gs.shape[-1]
    tol = np.asarray(tolerances, float).reshape(n)
    floors = np.asarray(floors, float).reshape(n, nq)
    series = np.moveaxis(Gs, 1, -1)  # (n x nq x nq x nt): G_ij(t) of every case
    bound = np.zeros((n, nt))  # max_i sum_j |G_ij[k]| floor_j
    peak_full = np.zeros((n, nq, nq))  # max_k |G_ij[k]| over the whole run
    a = np.empty((n, nt))
    row = np.empty((n, nt))
    with np.errstate(invalid="ignore"):  # inf x 0: an overflowed step, beyond any horizon
        for i in range(nq):
            for j in range(nq):
                np.abs(series[:, i, j], out=a)
                np.max(a, axis=1, out=peak_full[:, i, j])
                a *= floors[:, j, None]
                if j:
                    row += a
                else:
                    row, a = a, row
            np.maximum(bound, row, out=bound)  # NaN propagates
    bound[np.isnan(bound)] = np.inf
    # the horizon ends before the first step whose bound exceeds the share (bound has no NaN: cumulative max)
    beyond = ~(bound <= FLOOR_SHARE * tol[:, None])
    first = np.argmax(beyond, axis=1)
    lasts = np.where(beyond[np.arange(n), first], np.maximum(first - 1, min(1, nt - 1)), nt - 1)
    # per joint: the largest |G_ij| up to the horizon (the whole run's unless the horizon is shorter)
    peak = np.max(peak_full, axis=1, initial=0.0)  # (n x nq)
    floor_drift = np.max(bound, axis=1, initial=0.0)
    for c in np.flatnonzero(lasts < nt - 1):
        peak[c] = np.max(np.abs(series[c, :, :, : lasts[c] + 1]), axis=(0, 2), initial=0.0)
        floor_drift[c] = np.max(bound[c, : lasts[c] + 1], initial=0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        res = np.where(peak > 0, tol[:, None] / np.where(peak > 0, peak, 1.0), np.inf)
    steps = [_sampled(int(lasts[i]), None if phases is None else _stride(int(lasts[i]), float(phases[i])))
             for i in range(n)]
    if nq == 2 and n:  # every case at once (`planar_radii`), each on its own rows
        counts = np.array([len(st) for st in steps])
        width = int(counts.max())
        index = np.array([np.concatenate([st, np.full(width - len(st), st[-1])]) if len(st) < width else st
                          for st in steps])  # each padded with its last step (np.pad's "edge", without its cost)
        rows = Gs[np.arange(n)[:, None], index]  # (n x width x nq x nq)
        rows[np.arange(width)[None, :] >= counts[:, None]] = 0.0  # padding: zero rows, inside every hull
        r, exact = planar_radii(rows.reshape(n, width * nq, nq), counts=counts * nq)
        worst = [(tol[i] / r[i] if r[i] > 0 else math.inf, bool(exact[i])) for i in range(n)]
    else:
        worst = [worst_resolution(Gs[i, steps[i]], tol[i]) for i in range(n)]
    out = []
    for i in range(n):
        last = int(lasts[i])
        out.append(Horizon(last=last, seconds=float(time[last]), full=last == nt - 1,
                           floor_drift=float(floor_drift[i]), resolution=res[i],
                           resolution_worst=worst[i][0], exact=worst[i][1] and len(steps[i]) == last + 1))
    return out


DIRECTIONS = 48  # support directions of the planar figure


def planar_radii(rows: np.ndarray, directions: int = DIRECTIONS, *, counts=None) -> tuple[np.ndarray, np.ndarray]:
    """`reach_radius` of many planar cases at once: (radius (n,), exact (n,)). rows (n x N x 2).

    ``counts`` (n,): case i's rows are its first counts[i] (the rest zero rows of padding,
    which change neither its hull nor its figure); all N by default.

    In whitened coordinates (where the rows are round, so that evenly spaced directions
    sample the hull evenly) the support points of conv{+-rows} in ``directions``
    directions are vertices of the hull, in order: their polygon lies inside the hull
    and its smallest edge distance (in the original coordinates: a linear map keeps
    the polygon's edges) is a lower bound of the radius. It is the radius when that
    edge is a facet of the hull (no row beyond its line): checked for every case;
    a case where it is not gets the exact hull (`reach_radius`). Non-finite rows are
    dropped (zeroed).
    """
    R = np.where(np.isfinite(rows), rows, 0.0)
    n = R.shape[0]
    A = np.swapaxes(R, 1, 2) @ R
    w, U = np.linalg.eigh(0.5 * (A + np.swapaxes(A, 1, 2)))  # (n x 2), (n x 2 x 2)
    flat = (w[:, 1] <= 0) | (w[:, 0] <= w[:, 1] * 1e-28)
    white = U / np.sqrt(np.where(flat[:, None], 1.0, w))[:, None, :]  # (n x 2 x 2): x -> x @ white
    th = np.linspace(0.0, 2 * np.pi, directions, endpoint=False)
    u = np.stack([np.cos(th), np.sin(th)])  # (2 x D)
    S = u.T @ np.swapaxes(R @ white, 1, 2)  # (n x D x N): directions . whitened rows
    k = np.argmax(np.abs(S), axis=2)  # (n x D) the support row of each direction
    s = np.take_along_axis(S, k[..., None], axis=2)[..., 0]  # its signed support value
    P = np.sign(s)[..., None] * np.take_along_axis(R, k[..., None], axis=1)  # (n x D x 2) support points, original
    Pn = np.roll(P, -1, axis=1)
    length = np.linalg.norm(Pn - P, axis=-1)
    cross = P[..., 0] * Pn[..., 1] - P[..., 1] * Pn[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dist = np.where(length > 0, np.abs(cross) / np.where(length > 0, length, 1.0), np.inf)
    e = np.argmin(dist, axis=1)
    radius = np.where(flat, 0.0, dist[np.arange(n), e])
    # the edge's line n . x = 1 (n = perp(b - a) / cross): a facet of the hull iff every |row . n| <= 1
    a, b = P[np.arange(n), e], Pn[np.arange(n), e]
    c = cross[np.arange(n), e]
    with np.errstate(divide="ignore", invalid="ignore"):
        normal = np.stack([b[:, 1] - a[:, 1], a[:, 0] - b[:, 0]], axis=-1) / c[:, None]
        reach = np.max(np.abs(np.einsum("nrk,nk->nr", R, normal)), axis=1)
    exact = flat | (np.isfinite(reach) & (reach <= 1 + 1e-9))
    for i in np.flatnonzero(~exact):
        radius[i], exact[i] = reach_radius(R[i] if counts is None else R[i, : counts[i]])
    planar_radii.fallbacks = getattr(planar_radii, "fallbacks", 0) + int(np.sum(~exact))
    return radius, exact


def sampled_steps(last: int, phase: float | None) -> np.ndarray:
    """The steps 0..last on which the worst-direction figure is computed (sorted, unique).

    Every step when ``phase`` is None; else the last `TAIL` steps, steps at doubling
    distance back from the last (an unstable drift is decided at the end), and
    every s-th step with s set by ``phase`` (rad per step) for `SAMPLES_PER_TURN`
    samples per oscillation, at most `MAX_SAMPLES` of them. Fewer steps can only
    enlarge the set of passing errors: the figure stays an upper bound.
    """
    return _sampled(last, None if phase is None else _stride(last, phase))


def _stride(last: int, phase: float) -> int | None:
    """The stride of `sampled_steps` (None: every step)."""
    if last + 1 <= MAX_SAMPLES:
        return None
    stride = max(1, int(2 * math.pi / (SAMPLES_PER_TURN * phase))) if phase > 0 else 1
    return max(stride, -(-(last + 1) // MAX_SAMPLES))


@functools.lru_cache(maxsize=256)
def _sampled(last: int, stride: int | None) -> np.ndarray:
    """`sampled_steps` by stride (cases share them: one array per (last, stride), read-only)."""
    if stride is None:
        out = np.arange(last + 1)
    else:
        keep = np.zeros(last + 1, bool)
        keep[::stride] = True
        keep[max(0, last - TAIL):] = True
        keep[last - (2 ** np.arange(int(math.log2(last + 1)) + 1) - 1)] = True
        out = np.flatnonzero(keep)
    out.flags.writeable = False
    return out


def worst_resolution(G: np.ndarray, tolerance: float) -> tuple[float, bool]:
    """(largest |dtau|_2 passing max_k |G[k] dtau|_inf <= tolerance, exact?). G (nt x nq x nq): the judged steps.

    Dropping steps can only enlarge the set of passing errors, so a figure from a
    sample of the steps is still an upper bound (exact only on every step).
    """
    G = np.asarray(G, float)
    nq = G.shape[-1] if G.ndim == 3 else 0
    if nq == 0:
        return 0.0, True
    G = G[np.all(np.isfinite(G), axis=(1, 2))]
    if len(G) == 0:
        return math.inf, True
    r, exact = reach_radius(G.reshape(-1, nq))
    return (tolerance / r if r > 0 else math.inf), exact


def reach_radius(rows: np.ndarray) -> tuple[float, bool]:
    """(min over unit d of max_r |rows_r . d|, exact?): the inradius about 0 of conv{+-rows}. rows (N x nq).

    Exact for nq <= 3 (the hull of the rows that can be vertices: a hand-written
    monotone chain in 2-D, qhull in 3-D); for nq > 3 a lower bound (weighted root
    mean square, see the module docstring), exact = False.
    """
    R = np.asarray(rows, float)
    R = R[np.all(np.isfinite(R), axis=1)]
    nq = R.shape[1]
    if len(R) == 0:
        return 0.0, True
    if nq == 1:
        return float(np.max(np.abs(R))), True
    A = R.T @ R
    w, U = np.linalg.eigh(0.5 * (A + A.T))
    if w[-1] <= 0 or w[0] <= w[-1] * 1e-28:
        return 0.0, True  # some direction is (numerically) never seen: an error along it passes at any size
    lower = math.sqrt(max(float(w[0]), 0.0) / len(R))  # root mean square with equal weights
    norms = np.linalg.norm(R, axis=1)
    big = R[np.argsort(norms)[-2 * nq:]]  # and over the longest rows alone
    lower = max(lower, _rms_bound(big, np.full(len(big), 1.0 / len(big))))
    # a row shorter than the inradius lies inside the inscribed ball: it cannot be a vertex of the hull
    keep = R[norms >= lower * (1 - 1e-9)]
    white = U / np.sqrt(w)  # coordinates in which the rows are round: the hull's vertex sets are the same
    found = None
    if nq == 2:
        found = _polygon_radius(keep, keep @ white)
    elif nq == 3:
        found = _qhull_radius(keep, keep @ white)
    if found is not None:
        return found, True
    return _design_bound(keep, lower), False


def _rms_bound(R: np.ndarray, w: np.ndarray) -> float:
    """sqrt(lambda_min(sum_r w_r R_r R_r^T)) for weights w summing to one: <= max_r |R_r . d| for all unit d."""
    A = R.T @ (w[:, None] * R)
    return math.sqrt(max(float(np.linalg.eigvalsh(0.5 * (A + A.T))[0]), 0.0))


def _polygon_radius(R: np.ndarray, W: np.ndarray) -> float | None:
    """Inradius about 0 of conv{+-R} in 2-D: Andrew's monotone chain on the whitened points W, then
    each edge's distance |p x q| / |p - q| from the original points R.

    (Hand-written because the hull is small and scipy's import alone would cost a tenth of a whole check.)
    """
    P = np.vstack([R, -R])
    Q = np.vstack([W, -W])
    # drop the points inside the polygon of the extreme points in 16 directions (Akl-Toussaint)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    # the distinct extreme points, in index order (np.unique's result; bincount does not import numpy.ma)
    ext = np.flatnonzero(np.bincount(np.argmax(Q @ np.stack([np.cos(ang), np.sin(ang)]), axis=0)))
    if len(ext) >= 3:
        E = Q[ext]
        E = E[np.argsort(np.arctan2(E[:, 1], E[:, 0]))]
        F = np.roll(E, -1, axis=0)
        side = ((F - E)[None, :, 0] * (Q[:, None, 1] - E[None, :, 1])
                - (F - E)[None, :, 1] * (Q[:, None, 0] - E[None, :, 0]))
        inside = np.all(side > 0, axis=1)
        Q, P = Q[~inside], P[~inside]
    order = np.lexsort((Q[:, 1], Q[:, 0]))
    Q, P = Q[order], P[order]
    qx, qy = Q[:, 0].tolist(), Q[:, 1].tolist()

    def chain(indices):
        hull: list[int] = []
        for k in indices:
            while len(hull) >= 2:
                a, b = hull[-2], hull[-1]
                if (qx[b] - qx[a]) * (qy[k] - qy[a]) - (qy[b] - qy[a]) * (qx[k] - qx[a]) > 0:
                    break
                hull.pop()
            hull.append(k)
        return hull

    lower = chain(range(len(qx)))
    upper = chain(range(len(qx) - 1, -1, -1))
    ring = lower[:-1] + upper[:-1]
    if len(ring) < 3:
        return None
    a = P[ring]
    b = np.roll(a, -1, axis=0)
    length = np.linalg.norm(b - a, axis=1)
    cross = np.abs(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    good = length > 0
    return float(np.min(cross[good] / length[good])) if np.any(good) else None


def _qhull_radius(R: np.ndarray, W: np.ndarray) -> float | None:
    """Inradius about 0 of conv{+-R} in 3-D: qhull's facets on the whitened points W, each facet's plane
    n . x = 1 through its vertices in the original coordinates R (distance 1 / |n|)."""
    from scipy.spatial import ConvexHull, QhullError

    P = np.vstack([R, -R])
    try:
        hull = ConvexHull(np.vstack([W, -W]))
    except (QhullError, ValueError):
        return None
    V = P[hull.simplices]  # (nfacet x 3 x 3): the vertices of each facet
    try:
        normal = np.linalg.solve(V, np.ones((len(V), 3, 1)))[..., 0]
    except np.linalg.LinAlgError:
        return None
    dist = 1.0 / np.linalg.norm(normal, axis=1)
    dist = dist[np.isfinite(dist)]
    return float(np.min(dist)) if dist.size else None


def _design_bound(R: np.ndarray, start: float, iterations: int = 300) -> float:
    """max over weights of sqrt(lambda_min(sum_r w_r R_r R_r^T)), by exponentiated-gradient ascent.

    Every iterate is a valid lower bound of the inradius (the largest |R_r . d| is at
    least their weighted root mean square); lambda_min is concave in w, with
    supergradient (R_r . u)^2 at w, u the eigenvector of the smallest eigenvalue.
    """
    n = len(R)
    if n == 0:
        return start
    scale = float(np.max(np.linalg.norm(R, axis=1))) or 1.0
    Rn = R / scale
    w = np.full(n, 1.0 / n)
    best = start / scale
    for _ in range(iterations):
        A = Rn.T @ (w[:, None] * Rn)
        lam, U = np.linalg.eigh(0.5 * (A + A.T))
        best = max(best, math.sqrt(max(float(lam[0]), 0.0)))
        s = (Rn @ U[:, 0]) ** 2
        top = float(np.max(s))
        if top <= 0:
            break
        w = w * np.exp(2.0 * (s / top - 1.0))
        w /= w.sum()
    return best * scale

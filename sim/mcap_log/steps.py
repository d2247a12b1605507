"""Which simulation steps a log keeps (`log_steps`) and at which of them transforms are written (`tf_steps`)."""

from __future__ import annotations

import math

import numpy as np

AUTO = "auto"
AUTO_FRAMES = 25  # decimate="auto": about this many evenly spaced frames per run (see `log_steps`)
HEAD_RATIO = 2.0  # decimate="auto": the first steps at spacing doubling (1, 2, 4, 8, ...)
TF_PERIOD = 0.01  # s: transforms at most every 10 ms of simulated time (100 Hz; Foxglove interpolates them)
TF_STILL = 1e-6  # a run whose frames all stay this close to their q0 pose (x the reach; quaternion units) is still


# --------------------------------------------------------------------------------------
# which steps are logged
# --------------------------------------------------------------------------------------
def check_decimate(decimate):
    """``"auto"`` or an integer >= 1 (else ValueError)."""
    if decimate == AUTO:
        return AUTO
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise ValueError(f"decimate: must be 'auto' or an integer >= 1, got {decimate!r}")
    return int(decimate)


def log_steps(nt: int, decimate) -> tuple[np.ndarray, int]:
    """The logged steps of a run of ``nt`` states (steps 0 .. nt - 1) and their even spacing.

    An integer ``decimate`` N: every N-th step, the last always. ``"auto"``: every
    d-th step with d = round((nt - 1) / AUTO_FRAMES) (about 25 frames per run,
    whatever its duration and timestep), plus the steps before d at doubling
    spacing (1, 2, 4, 8, 16, ...): a torque error first shows
    as a drift growing like t^2 from rest, and these early samples are the ones the
    residual-torque estimate (`analysis.drift_log.residual_torque`) can fit before
    the drift leaves the linear range, at any size of the error.

    Why 25 frames: the drift from a holding pose is smooth on the time scale of the
    fastest linear mode, 1/w with w^2 the largest |eigenvalue| of M^-1 K (0.2 to
    0.5 s for the seed arms), so 25 frames of a 2 s run (3 to 6 per 1/w) draw it,
    and Foxglove interpolates the transforms between them; what needs every step
    is exact whatever is logged (the running max of |drift| in each drift message,
    the verdict figures in the metadata). It keeps writing the log at about a
    quarter of the check's time (``benchmarks/bench_logging.py``).
    """
    if nt <= 0:
        return np.zeros(0, np.int64), 1
    if decimate == AUTO:
        d = max(1, int(round((nt - 1) / AUTO_FRAMES)))
        head, k = set(), 0
        while (s := int(round(HEAD_RATIO ** k))) < min(d, nt):
            head.add(s)
            k += 1
    else:
        d, head = int(decimate), set()
    return _grid(nt, d, sorted(head)), d


def _grid(nt: int, stride: int, head=()) -> np.ndarray:
    """0, stride, 2 stride, ... and the last step nt - 1, with the steps ``head`` (all < stride) after 0."""
    grid = list(range(0, nt, stride))
    if grid[-1] != nt - 1:
        grid.append(nt - 1)
    return np.array(grid[:1] + list(head) + grid[1:], np.int64)


def tf_steps(nt: int, d: int, timestep: float) -> np.ndarray:
    """The steps with a transform message: every multiple of ``d`` at most TF_PERIOD apart, and the last."""
    return _grid(nt, d * max(1, math.ceil(TF_PERIOD / (d * timestep) - 1e-9)))

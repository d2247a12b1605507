"""MuJoCo's warnings, captured: nothing on stderr, no ``MUJOCO_LOG.TXT`` in the working directory.

MuJoCo reports an unstable step ("Nan, Inf or huge value in QACC at DOF 0 ...")
through its warning handler, whose default prints to stderr and appends
``MUJOCO_LOG.TXT`` in the current directory; then it resets the state (or skips the
step) and goes on. `captured` installs a handler that collects the texts instead
(the handler is global to the process and is called from `mujoco.rollout`'s threads
too), and restores the previous one. The texts name neither the run nor the model,
so the run is found from its own state: `integration_break` is the first step whose
time (``mjSTATE_TIME``, in every recorded state) is not ``(k + 1) * timestep``, and
its cause is what MuJoCo's checks find in the state that step started from
(`unstable_value`), not the warnings printed near that time (several runs can stop
together, and MuJoCo prints a warning once per MjData until it is reset).
A run that MuJoCo reset must never pass: its states from there on are not a
simulation of the case.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from eqcheck.models.mujoco_log import captured  # the one handler, also around reading MJCF files

__all__ = ["Stop", "captured", "find_stops", "integration_break", "refused_control", "unstable_value", "warning_text",
           "warning_time", "match_warnings"]

_TIME = re.compile(r"\s*(?:The simulation is unstable\.\s*)?Time\s*=\s*([-+]?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\.?\s*$")


def integration_break(states: np.ndarray, timestep: float) -> int | None:
    """The first step k (0-based) after which the state's time is not (k + 1) * timestep, or None.

    ``states`` (nstep x nstate) with the time first (`mujoco.mjtState.mjSTATE_TIME`, as in
    FULLPHYSICS). A reset or a skipped step shows as a time that falls back or stops.
    """
    t = np.asarray(states)[:, 0]
    expected = np.arange(1, len(t) + 1) * timestep
    bad = np.flatnonzero(~(np.abs(t - expected) <= 0.5 * timestep))
    return int(bad[0]) if bad.size else None


def warning_text(message: str) -> str:
    """The warning without MuJoCo's "The simulation is unstable. Time = ..." tail."""
    return _TIME.sub("", message).strip().rstrip(".")


def warning_time(message: str) -> float | None:
    """The simulated time MuJoCo printed in the warning (4 decimals), or None."""
    m = _TIME.search(message)
    try:
        return float(m.group(1)) if m else None
    except ValueError:
        return None


def match_warnings(messages, t_break: float, timestep: float) -> list[str]:
    """The distinct warning texts printed within a few steps of ``t_break`` (s)."""
    slack = 2 * timestep + 1e-4  # MuJoCo prints the time with 4 decimals
    out = []
    for m in messages:
        t = warning_time(m)
        if t is not None and abs(t - t_break) <= slack and warning_text(m) not in out:
            out.append(warning_text(m))
    return out


@dataclass(frozen=True)
class Stop:
    """Where MuJoCo stopped simulating a run as asked: ``step`` (0-based; time ``step * timestep`` s) and
    ``what`` it said (its warning texts, or why it refused the input)."""

    step: int
    what: str


def refused_control(ctrl, actuator_names=None) -> str | None:
    """Why MuJoCo refuses this constant control (nu,), or None.

    MuJoCo treats a control beyond ``mujoco.mjMAXVAL`` (1e10) or non-finite as an unstable
    value: it warns and zeroes the controls (`mj_step`) or stops the run (`rollout`), so such
    a torque is never simulated; the run must not be judged as if it had been.
    """
    c = np.asarray(ctrl, float)
    bad = np.flatnonzero(~(np.abs(c) <= mujoco.mjMAXVAL))
    if not bad.size:
        return None
    a = int(bad[0])
    name = actuator_names[a] if actuator_names is not None else f"#{a}"
    return (f"the control {c[a]:.6g} of actuator {name} is beyond MuJoCo's limit {mujoco.mjMAXVAL:g} (mjMAXVAL), "
            "which MuJoCo refuses")


def unstable_value(model: mujoco.MjModel, qpos, qvel, ctrl, xfrc) -> str | None:
    """What MuJoCo's step finds bad in this state, in its own warning's words, or None.

    ``mj_step`` checks qpos, then qvel, before it computes, and qacc after ``mj_forward``
    (``mj_checkPos``, ``mj_checkVel``, ``mj_checkAcc``): a NaN or a magnitude beyond
    ``mujoco.mjMAXVAL``, at the first such address. ``qpos`` (model.nq,), ``qvel``
    (model.nv,), ``ctrl`` (nu,), ``xfrc`` (nbody x 6). Given the last state a run reached
    before MuJoCo stopped it, this names that run's own cause: the warnings MuJoCo printed
    name no run, several runs of a batch can stop at the same time, and a warning already
    printed for an MjData is not printed again until it is reset.
    """
    def first_bad(x):
        bad = np.flatnonzero(~(np.abs(np.asarray(x, float)) <= mujoco.mjMAXVAL))
        return int(bad[0]) if bad.size else None

    for what, x in (("QPOS", qpos), ("QVEL", qvel)):
        i = first_bad(x)
        if i is not None:
            return f"Nan, Inf or huge value in {what} at DOF {i}"
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[:], data.xfrc_applied[:] = qpos, qvel, ctrl, xfrc
    with captured():
        mujoco.mj_forward(model, data)
    i = first_bad(data.qacc)
    return None if i is None else f"Nan, Inf or huge value in QACC at DOF {i}"


def find_stops(states: dict, ctrls: dict, timestep: float, messages, *, own: bool = False,
               actuator_names=None, diagnose=None) -> tuple[dict, list[str]]:
    """The runs of one simulated batch that MuJoCo did not simulate as asked, and the warnings left over.

    ``states``: {run key: (nstep x nstate) with the time first}; ``ctrls``: {run key: (nu,)};
    ``messages``: what `captured` collected while the batch ran; ``own``: the messages are
    this single run's (a plain `mj_step` loop), so all of them are its; ``diagnose(key,
    step)``: the run's own cause at the step where it stopped (`unstable_value` of its state
    there) or None, preferred to the warnings printed near that time. Returns ({run key:
    `Stop`}, distinct warning texts that no stop explains, to be noted on every case of the
    batch).
    """
    stops, explained = {}, set()
    texts = list(dict.fromkeys(warning_text(m) for m in messages))
    for k, st in states.items():
        refused = refused_control(ctrls[k], actuator_names)
        b = 0 if refused is not None else integration_break(st, timestep)
        if b is None:
            continue
        mine = diagnose(k, b) if diagnose is not None and refused is None else None
        if mine is not None:
            said = [mine if mine in texts else f"{mine} (found in the run's state; MuJoCo did not print it again)"]
            explained.add(mine)
        else:
            said = texts if own else match_warnings(messages, b * timestep, timestep)
            explained.update(said)
            if not said and refused is None and texts:  # MuJoCo warns once per MjData, and rollout reuses them
                said = [f"no warning of its own; the batch's: {', '.join(texts)}"]
        stops[k] = Stop(b, "; ".join(filter(None, [*said, refused])) or "no warning text")
    return stops, [t for t in texts if t not in explained]

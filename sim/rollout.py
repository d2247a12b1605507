"""Headless runs under constant input: `mujoco.rollout` on every core, and the plain ``mj_step`` loop.

A run starts at rest at ``qpos0`` and steps with constant ``ctrl`` and ``xfrc_applied``
(nbody x 6, [force; torque] in world axes at each body's centre of mass). `mujoco.rollout`
takes the input per step, so a constant input would be an (nbatch x nstep x ncontrol)
array; for 256 runs of 2000 steps that is 100 MB, and filling fresh memory of that size
costs more than simulating it on this kind of machine. `trajectories` therefore rolls out
in segments of a few thousand case-steps, each continuing from the full physics state the
previous one ended in, through one persistent thread pool, with one small input array
reused by every segment. A segment boundary changes nothing: MuJoCo's step is a function
of the full physics state (``mjSTATE_FULLPHYSICS``) and the input alone, except for the
constraint solver's warm start, which the check model never uses (contacts, limits,
equality constraints and friction loss are switched off: no constraint exists). A model
that could have constraints is rolled out in one segment. `tests/test_check.py` checks
that segmented runs equal one rollout and the plain loop (`simulate_steps`) bit for bit.

MuJoCo times each stage of every step through its ``mjcb_time`` callback (``mjData.timer``), and
the Python bindings install one that reads the clock: for a small arm that is about half of the
step (1.5 vs 0.77 us per step of the seed arm, measured). The check never reads the timers, so
`timers_off` clears the callback while it steps (MuJoCo then counts the stages without timing
them) and puts it back afterwards; the physics is the same bit for bit.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
import threading

import mujoco
import numpy as np

__all__ = ["CONTROL_SPEC", "STATE_SPEC", "SEGMENT_BYTES", "segment_steps", "simulate_steps", "simulate_batch",
           "timers_off", "trajectories"]

CONTROL_SPEC = int(mujoco.mjtState.mjSTATE_CTRL) | int(mujoco.mjtState.mjSTATE_XFRC_APPLIED)
STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
SEGMENT_BYTES = 4 << 20  # input and output buffers of one rollout segment
_NO_CONSTRAINTS = (int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | int(mujoco.mjtDisableBit.mjDSBL_LIMIT)
                   | int(mujoco.mjtDisableBit.mjDSBL_EQUALITY) | int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS))


def _timer_callback() -> ctypes.c_void_p | None:
    """MuJoCo's global ``mjcb_time`` (a C function pointer) in the library the bindings loaded, or None."""
    names = ("libmujoco*.so*", "libmujoco*.dylib", "mujoco*.dll")
    for lib in sorted(f for n in names for f in glob.glob(os.path.join(mujoco.__path__[0], n))):
        try:
            return ctypes.c_void_p.in_dll(ctypes.CDLL(lib), "mjcb_time")
        except (OSError, ValueError):
            continue
    return None


_TIMER = _timer_callback()
_timer_lock = threading.Lock()
_timer_users = [0, None]  # how many `timers_off` are active, and the callback they cleared


@contextlib.contextmanager
def timers_off():
    """MuJoCo's per-stage profiling timers off inside the block (``mjcb_time`` cleared, then restored); the
    physics does not change. ``mjcb_time`` is global to the process: while a block is active, MuJoCo work in
    other threads is not timed either. A callback someone installs during the block is kept (the one cleared
    is put back only if the pointer is still clear). A no-op where the library's callback cannot be found."""
    if _TIMER is None:
        yield
        return
    with _timer_lock:
        if _timer_users[0] == 0:
            _timer_users[1] = _TIMER.value
            _TIMER.value = None
        _timer_users[0] += 1
    try:
        yield
    finally:
        with _timer_lock:
            _timer_users[0] -= 1
            if _timer_users[0] == 0 and _TIMER.value is None:
                _TIMER.value = _timer_users[1]


def simulate_steps(model: mujoco.MjModel, qpos0, ctrl, xfrc, nstep: int) -> np.ndarray:
    """The plain loop: mj_step ``nstep`` times from rest at ``qpos0`` (model.nq,), MuJoCo's qpos (`NameMap.qpos`).

    Returns states (nstep x nstate), FULLPHYSICS.
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    data.ctrl[:] = ctrl
    data.xfrc_applied[:] = xfrc
    out = np.zeros((nstep, mujoco.mj_stateSize(model, STATE_SPEC)))
    with timers_off():
        for k in range(nstep):
            mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, out[k], STATE_SPEC)
    return out


def simulate_batch(models, q0s, ctrls, xfrcs, nstep: int, *, nthread: int | None = None,
                   segment_bytes: int = SEGMENT_BYTES) -> np.ndarray:
    """Many runs through `mujoco.rollout` on every core. Returns states (nbatch x nstep x nstate).

    ``models``: one MjModel per run (same size signature); q0s (nbatch x model.nq) MuJoCo qpos,
    ctrls (nbatch x nu), xfrcs (nbatch x nbody x 6). The control vector carries
    ``xfrc_applied`` too (``mjSTATE_XFRC_APPLIED``), or rollout would drop it.
    """
    models = list(models)
    out = np.empty((len(models), nstep, mujoco.mj_stateSize(models[0], STATE_SPEC)))

    def sink(k0, k1, state):
        out[:, k0:k1] = state

    _rollout(models, q0s, ctrls, xfrcs, nstep, sink, nthread=nthread, segment_bytes=segment_bytes)
    return out


def trajectories(models, qpos0s, ctrls, xfrcs, nstep: int, *, qpos_adr, dof_adr, nthread: int | None = None,
                 segment_bytes: int = SEGMENT_BYTES) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q and qdot (nbatch x nstep + 1 x nq each, the initial state first) of many runs, in the order of the
    MuJoCo qpos addresses ``qpos_adr`` and dof addresses ``dof_adr`` (nq,) (the arm's joints, `NameMap`),
    and the time of every state after a step (nbatch x nstep, s: where MuJoCo reset a run, it falls back).

    Inputs as `simulate_batch`; only these columns of the states are kept.
    """
    models = list(models)
    nbatch, m0 = len(models), models[0]
    qpos_adr, dof_adr = np.asarray(qpos_adr, np.intp), np.asarray(dof_adr, np.intp)
    t_off = mujoco.mj_stateSize(m0, int(mujoco.mjtState.mjSTATE_TIME))
    v_off = mujoco.mj_stateSize(m0, int(mujoco.mjtState.mjSTATE_TIME) | int(mujoco.mjtState.mjSTATE_QPOS))
    cols_q, cols_v = t_off + qpos_adr, v_off + dof_adr
    q = np.empty((nbatch, nstep + 1, len(qpos_adr)))
    v = np.empty((nbatch, nstep + 1, len(dof_adr)))
    q[:, 0] = np.asarray(qpos0s, float).reshape(nbatch, -1)[:, qpos_adr]
    v[:, 0] = 0.0
    t = np.empty((nbatch, nstep))

    def sink(k0, k1, state):
        q[:, k0 + 1:k1 + 1] = state[:, :, cols_q]
        v[:, k0 + 1:k1 + 1] = state[:, :, cols_v]
        t[:, k0:k1] = state[:, :, 0]

    _rollout(models, qpos0s, ctrls, xfrcs, nstep, sink, nthread=nthread, segment_bytes=segment_bytes)
    return q, v, t


def segment_steps(models, nbatch: int, nstep: int, *, segment_bytes: int = SEGMENT_BYTES) -> int:
    """Steps per rollout segment of ``nbatch`` runs of ``models`` (one MjModel or a list): as many as
    fit in ``segment_bytes`` of input, states and sensor data; all ``nstep`` for a model that could
    have constraints (see the module docstring)."""
    models = [models] if isinstance(models, mujoco.MjModel) else list(models)
    m0 = models[0]
    if not all(int(m.opt.disableflags) & _NO_CONSTRAINTS == _NO_CONSTRAINTS for m in models):
        return max(nstep, 1)
    per_step = 8 * nbatch * (mujoco.mj_stateSize(m0, CONTROL_SPEC) + mujoco.mj_stateSize(m0, STATE_SPEC)
                             + m0.nsensordata)
    return max(1, min(nstep, segment_bytes // per_step))


def _rollout(models, qpos0s, ctrls, xfrcs, nstep: int, sink, *, nthread, segment_bytes) -> None:
    """Roll out in segments; ``sink(k0, k1, states)`` takes the states after steps k0 + 1 .. k1
    (nbatch x (k1 - k0) x nstate; the buffer is reused by the next segment)."""
    from mujoco import rollout

    nbatch, m0 = len(models), models[0]
    nthread = max(1, min(nthread or os.cpu_count() or 1, nbatch))
    datas = [mujoco.MjData(m0) for _ in range(nthread)]
    nstate = mujoco.mj_stateSize(m0, STATE_SPEC)
    init = np.zeros((nbatch, nstate))
    d = datas[0]
    for i, (m, q0) in enumerate(zip(models, qpos0s)):
        mujoco.mj_resetData(m, d)
        d.qpos[:] = q0
        mujoco.mj_getState(m, d, init[i], STATE_SPEC)
    control = np.concatenate([np.asarray(ctrls, float).reshape(nbatch, -1),
                              np.asarray(xfrcs, float).reshape(nbatch, -1)], axis=1)
    ncontrol = control.shape[1]
    if ncontrol != mujoco.mj_stateSize(m0, CONTROL_SPEC):
        raise ValueError(f"control: {ncontrol} values per run, the model takes {mujoco.mj_stateSize(m0, CONTROL_SPEC)}")
    seg = segment_steps(models, nbatch, nstep, segment_bytes=segment_bytes)
    inputs = np.ascontiguousarray(np.broadcast_to(control[:, None, :], (nbatch, seg, ncontrol)))
    state = np.empty((nbatch, seg, nstate))
    sensordata = np.empty((nbatch, seg, m0.nsensordata))
    with timers_off(), rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        k0 = 0
        while k0 < nstep:
            n = min(seg, nstep - k0)
            if n < seg:  # the last, shorter segment
                inputs, state, sensordata = (np.ascontiguousarray(inputs[:, :n]), np.empty((nbatch, n, nstate)),
                                             np.empty((nbatch, n, m0.nsensordata)))
            pool.rollout(models, datas, init, inputs, control_spec=CONTROL_SPEC, skip_checks=True, nstep=n,
                         state=state, sensordata=sensordata)
            sink(k0, k0 + n, state)
            init = np.ascontiguousarray(state[:, -1])
            k0 += n

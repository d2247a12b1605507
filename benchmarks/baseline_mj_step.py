"""Baseline of `bench_cli.py`: the hand-written Python ``mj_step`` loop a user would write.

    python3 benchmarks/baseline_mj_step.py MODEL.xml CASES.npz

MODEL.xml: the arm's MJCF (``eqcheck build``); CASES.npz: per case ``q0`` (ncase x nq, rad|m), ``ctrl``
(ncase x nu), ``xfrc`` (ncase x nbody x 6, world axes at the bodies' centres of mass), ``nstep``,
``timestep`` (s), ``tolerance`` (rad|m). Each case starts at rest at q0 with constant ctrl and
xfrc_applied, steps ``nstep`` times recording qpos, and holds when max |q - q0| <= tolerance.
Prints the number of cases that held. Imports MuJoCo and numpy only: it is the least a check can do.
"""

import sys

import mujoco
import numpy as np


def main(model_path: str, cases_path: str) -> int:
    model = mujoco.MjModel.from_xml_path(model_path)
    d = np.load(cases_path)
    model.opt.timestep = float(d["timestep"])
    nstep, tol = int(d["nstep"]), float(d["tolerance"])
    data = mujoco.MjData(model)
    held = 0
    for q0, ctrl, xfrc in zip(d["q0"], d["ctrl"], d["xfrc"]):
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q0
        data.ctrl[:] = ctrl
        data.xfrc_applied[:] = xfrc
        qs = np.empty((nstep, model.nq))
        for k in range(nstep):
            mujoco.mj_step(model, data)
            qs[k] = data.qpos
        held += bool(np.max(np.abs(qs - q0)) <= tol)
    print(f"{held} of {len(d['q0'])} cases held")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:3]))

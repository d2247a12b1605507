"""Baseline of `bench_cli.py`: Pinocchio's ``computeGeneralizedGravity`` in a Python loop over poses.

    python3 benchmarks/baseline_pinocchio.py MODEL.xml POSES.npy

MODEL.xml: the arm's MJCF; POSES.npy: (npose x nq) rad|m, the poses `eqcheck sweep` draws. The
gravity vector is MuJoCo's (``<option gravity>``, default 0 0 -9.81). Prints the worst |tau| per
joint (N m or N) and the pose index where it occurs, the least a sweep reports. Needs ``pip install pin``.
"""

import sys

import numpy as np
import pinocchio as pin


def main(model_path: str, poses_path: str) -> int:
    model = pin.buildModelFromMJCF(model_path)
    data = model.createData()
    qs = np.load(poses_path)
    f = pin.computeGeneralizedGravity
    tau = np.empty_like(qs)
    for k in range(qs.shape[0]):
        tau[k] = f(model, data, qs[k])
    worst = np.argmax(np.abs(tau), axis=0)
    print(" ".join(f"{abs(tau[p, j]):.6g}@{p}" for j, p in enumerate(worst)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(*sys.argv[1:3]))

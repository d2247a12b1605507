"""Batch analytic tau_eq against Pinocchio called once per configuration in a Python loop.

    python3 benchmarks/bench_pinocchio.py [--nbatch 100000] [--repeat 3]

Needs ``pip install pin`` (the ``bench`` extra). For the 2-joint seed arm and a 7-joint spatial
chain, the Pinocchio model is built from the same MJCF (`models.mjcf.write_mjcf` ->
``pinocchio.buildModelFromMJCF``, gravity set from the arm); the torques are checked to agree
before anything is timed. Two loads:

* gravity only: ``pinocchio.computeGeneralizedGravity(model, data, q)`` per configuration;
* gravity + a world-fixed tip force: ``pinocchio.forwardKinematics`` (to express the force in
  the tip joint's frame) + ``pinocchio.computeStaticTorque(model, data, q, fext)`` per configuration.

Against: the sweep kernel (`analysis.sweep.StaticKernel`, one thread, and the sweep engine on
all cores), and `analysis.statics.tau_eq_jacobian` / `tau_eq_recursive` in batch. Prints
configurations per second and the ratios, all measured in this run (best of --repeat).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _arms import best_of, chain, machine, seed_arm  # noqa: E402

from eqcheck.analysis.statics import tau_eq_jacobian, tau_eq_recursive  # noqa: E402
from eqcheck.analysis.sweep import StaticKernel, make_spec, sweep  # noqa: E402
from eqcheck.analysis.wrench import Load  # noqa: E402
from eqcheck.models.mjcf import write_mjcf  # noqa: E402


def pinocchio_model(arm, tmp: Path):
    import pinocchio as pin

    path = write_mjcf(arm, tmp / f"{arm.name}.xml")
    model = pin.buildModelFromMJCF(str(path))
    model.gravity.linear = np.asarray(arm.gravity, float)
    return model, model.createData()


def pin_gravity_loop(model, data, qs):
    import pinocchio as pin

    f = pin.computeGeneralizedGravity
    out = np.empty_like(qs)
    for k in range(qs.shape[0]):
        out[k] = f(model, data, qs[k])
    return out


def pin_static_loop(model, data, qs, joint_id: int, point: np.ndarray, force: np.ndarray):
    """The tip force is world-fixed: Pinocchio wants it in the joint frame, so FK first."""
    import pinocchio as pin

    fext = pin.StdVec_Force()
    for _ in range(model.njoints):
        fext.append(pin.Force.Zero())
    fk, st = pin.forwardKinematics, pin.computeStaticTorque
    out = np.empty_like(qs)
    for k in range(qs.shape[0]):
        q = qs[k]
        fk(model, data, q)
        f_local = data.oMi[joint_id].rotation.T @ force
        fext[joint_id] = pin.Force(f_local, np.cross(point, f_local))
        out[k] = st(model, data, q, fext)
    return out


def bench(arm, nbatch: int, repeat: int, tmp: Path) -> list[tuple]:
    model, data = pinocchio_model(arm, tmp)
    rng = np.random.default_rng(0)
    lo = np.array([j.range[0] if j.range else -np.pi for j in arm.joints])
    hi = np.array([j.range[1] if j.range else np.pi for j in arm.joints])
    qs = lo + (hi - lo) * rng.random((nbatch, arm.nq))
    tip = len(arm.bodies) - 1
    point = np.array([0.05, 0.0, 0.02])
    force = np.array([3.0, -20.0, 5.0])
    load = (Load(tip, point, force=-force),)  # Pinocchio's fext acts ON the arm; tau = g - J^T fext
    jid = model.getJointId(arm.joints[-1].name)
    # agreement first
    n = 200
    for name, ours, theirs in (
        ("gravity", tau_eq_jacobian(arm, qs[:n]), pin_gravity_loop(model, data, qs[:n])),
        ("gravity + tip force", tau_eq_jacobian(arm, qs[:n], (Load(tip, point, force=force),)),
         pin_static_loop(model, data, qs[:n], jid, point, force)),
    ):
        err = np.max(np.abs(ours - theirs)) / np.max(np.abs(theirs))
        if not err < 1e-9:
            raise SystemExit(f"{arm.name}: {name}: project and Pinocchio disagree ({err:.3g} relative)")
    _ = load
    rows = []
    for label, loads, pin_fn in (
        ("gravity", (), lambda: pin_gravity_loop(model, data, qs)),
        ("gravity + tip force", (Load(tip, point, force=force),),
         lambda: pin_static_loop(model, data, qs, jid, point, force)),
    ):
        kern = StaticKernel(arm, [(True, loads)])
        got = kern(qs[:1000])[:, 0]
        assert np.allclose(got, tau_eq_jacobian(arm, qs[:1000], loads), rtol=1e-10, atol=1e-10)
        spec = make_spec(arm, samples=nbatch, loads=loads)
        t_pin = best_of(pin_fn, repeat)
        t_kernel = best_of(lambda: kern(qs), repeat)
        t_sweep = best_of(lambda: sweep(arm, spec, chunk=max(nbatch // (2 * (os.cpu_count() or 1)), 1),
                                        threads=os.cpu_count() or 1), repeat)
        t_jac = best_of(lambda: tau_eq_jacobian(arm, qs, loads), repeat)
        t_rec = best_of(lambda: tau_eq_recursive(arm, qs, loads), repeat)
        rows.append((arm.name, arm.nq, label, nbatch / t_pin, nbatch / t_kernel, nbatch / t_sweep,
                     nbatch / t_jac, nbatch / t_rec))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nbatch", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    import pinocchio

    print(f"{machine()}, pinocchio {pinocchio.__version__}, {time.strftime('%Y-%m-%d')}")
    print(f"configurations per second, nbatch = {args.nbatch}, best of {args.repeat}; ratios = ours / Pinocchio loop")
    hdr = (f"{'arm':12s} {'nq':>3s} {'load':20s} {'pin loop':>10s} {'kernel 1t':>10s} {'sweep all':>10s} "
           f"{'jacobian':>10s} {'recursive':>10s} | {'kernel/pin':>10s} {'sweep/pin':>9s} {'jac/pin':>8s} "
           f"{'rec/pin':>8s}")
    print(hdr)
    with tempfile.TemporaryDirectory() as d:
        for arm in (seed_arm(), chain(7)):
            for name, nq, label, p, k, s, j, r in bench(arm, args.nbatch, args.repeat, Path(d)):
                print(f"{name:12s} {nq:3d} {label:20s} {p:10.3g} {k:10.3g} {s:10.3g} {j:10.3g} {r:10.3g} | "
                      f"{k / p:10.1f} {s / p:9.1f} {j / p:8.2f} {r / p:8.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Real published arms from their URDFs (PyPI 'example-robot-data', test extra; read from the installed
package, never copied here): Universal Robots UR5 and UR10, Kinova Jaco 2 (continuous joints), UFactory
xArm 7, Unitree Z1, Franka Emika Panda (fingers locked: its mimic finger joint is refused as such), PAL
Talos' left arm and the SO-101 (point-mass links, zero inertia, on fixed joints).

At random poses within the limits, with a load at a point of the last link, tau_eq (both methods)
agrees with Pinocchio built from the same URDF (computeGeneralizedGravity minus J^T w with Pinocchio's
own frame Jacobian) to 1e-9 of the torque scale; the exact torques hold in MuJoCo and +1 % fails.
"""

from __future__ import annotations

import dataclasses
import math
import re
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from eqcheck.models.errors import InputError
from eqcheck.models.mjcf import load_arm
from eqcheck.models.scenario import CaseSpec, LoadSpec
from eqcheck.sim.check import prepare_cases, run_prepared
from eqcheck.sim.model import prepare
from test_urdf import pinocchio_torques

pin = pytest.importorskip("pinocchio", reason="Pinocchio (PyPI 'pin', in the test extra) is not installed")


def robots_dir() -> Path | None:
    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    d = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return d if d.is_dir() else None


ROBOTS = robots_dir()
pytestmark = pytest.mark.skipif(ROBOTS is None, reason="PyPI package 'example-robot-data' (test extra) is not "
                                                       "installed: the real-arm URDFs come from it")

ARMS = {  # maker: (file under robots/, the last link that carries the load)
    "ur5": ("ur_description/urdf/ur5_robot.urdf", "wrist_3_link"),
    "ur10": ("ur_description/urdf/ur10_robot.urdf", "wrist_3_link"),
    "kinova-jaco2": ("kinova_description/robots/kinova.urdf", "j2s6s200_link_6"),
    "xarm7": ("xarm_description/urdf/xarm7.urdf", "link7"),
    "unitree-z1": ("z1_description/urdf/z1.urdf", "link06"),
    "panda": ("panda_description/urdf/panda.urdf", "panda_link7"),
    # point masses (mass, zero inertia) on fixed joints, merged into moving links: PAL Talos' force-torque sensor,
    # the SO-101's gripper frame (1e-9 kg)
    "talos-left-arm": ("talos_data/robots/talos_left_arm.urdf", "wrist_left_ft_link"),
    "so101": ("so_arm_description/urdf/so101.urdf", "gripper_frame_link"),
}


def arm_file(name: str, tmp_path: Path) -> Path:
    path = ROBOTS / ARMS[name][0]
    if name != "panda":
        return path
    # the Panda's second finger mimics the first: lock both fingers (fixed joints), the arm is untouched
    text = path.read_text()
    text = re.sub(r'(<joint name="panda_finger_joint[12]" type=)"prismatic"', r'\1"fixed"', text)
    text = re.sub(r"<mimic[^>]*/>", "", text)
    out = tmp_path / "panda_fingers_locked.urdf"
    out.write_text(text)
    return out


def poses(arm, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([j.range[0] if j.range else -math.pi for j in arm.joints])
    hi = np.array([j.range[1] if j.range else math.pi for j in arm.joints])
    return lo + (hi - lo) * rng.uniform(0.05, 0.95, size=(n, arm.nq))


def test_panda_mimic_finger_is_refused_by_name():
    with pytest.raises(InputError, match="panda_finger_joint2.*mimics joint 'panda_finger_joint1'"):
        load_arm(ROBOTS / ARMS["panda"][0])


@pytest.mark.parametrize("name", list(ARMS))
def test_real_arm_agrees_with_pinocchio_holds_and_one_percent_fails(name, tmp_path):
    path = arm_file(name, tmp_path)
    arm = load_arm(path)
    link = ARMS[name][1]
    assert arm.nq >= 6
    rng = np.random.default_rng(7)
    point, force, moment = rng.uniform(-0.05, 0.05, 3), rng.uniform(-20, 20, 3), rng.uniform(-2, 2, 3)
    load = LoadSpec(link, tuple(point), tuple(force), tuple(moment))
    cm = prepare(arm, path=path)
    specs = [CaseSpec(name=f"p{k}", model_path=path, q=tuple(map(float, q)), gravity=True, loads=(load,),
                      tau_claimed=None, duration=0.5, timestep=0.001, tolerance=1e-6)
             for k, q in enumerate(poses(arm, 5, seed=len(name)))]
    items = prepare_cases(specs, arm, cm)
    for it in items:
        ref = pinocchio_torques(path, arm, it.case.q, [(link, point, force, moment)])
        scale = it.tau_scale
        assert np.all(np.abs(it.tau_eq - ref) <= 1e-9 * scale), (name, it.tau_eq, ref)
        assert np.all(np.abs(it.tau_rec - ref) <= 1e-9 * scale), (name, it.tau_rec, ref)
        assert np.all(np.abs(it.tau_mujoco - ref) <= 1e-9 * scale), (name, it.tau_mujoco, ref)
        assert np.max(np.abs(ref)) > 1.0  # gravity and the load matter
    # the first two poses in MuJoCo: the exact torques hold, +1 % fails
    sims = [dataclasses.replace(c, tau_claimed=tuple(1.01 * it.tau_eq)) for c, it in zip(specs[:2], items)]
    for r in run_prepared(prepare_cases(sims, arm, cm)):
        assert r.passed, (name, r.case.q, r.analytic.verdict.reasons)
        assert not r.claimed.passed, (name, r.case.q)


# the textbook poses users type first: links along and across gravity, a wrist axis vertical (its torque is round-off
# of cancelling terms, its torque scale zero), joints at zero
TEXTBOOK = [0.0, -math.pi / 2, math.pi / 2, 0.0, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", list(ARMS))
def test_round_off_on_a_joint_nothing_acts_on_is_not_a_disagreement(name, tmp_path):
    """MuJoCo and tau_eq agree to round-off at the zero and textbook poses: no 'disagree' note, figures below
    the agreement threshold (UR5 at (0, -90, 90, 0, 0, 0) deg gave 2.15e-06 'relative' for a 1.1e-16 N m
    difference on wrist_3, whose scale is zero). Negative control: a difference beyond the round-off floor on
    that same joint (and a relative one on a loaded joint) is reported."""
    from eqcheck.sim.check import MUJOCO_AGREEMENT, mujoco_difference

    path = arm_file(name, tmp_path)
    arm = load_arm(path)
    cm = prepare(arm, path=path)
    lo = [j.range[0] if j.range else -math.inf for j in arm.joints]
    hi = [j.range[1] if j.range else math.inf for j in arm.joints]
    qs = [np.zeros(arm.nq), np.clip(TEXTBOOK[:arm.nq], lo, hi)]
    specs = [CaseSpec(name=f"p{k}", model_path=path, q=tuple(map(float, q)), gravity=True, loads=(),
                      tau_claimed=None, duration=0.05, timestep=0.001, tolerance=1e-6) for k, q in enumerate(qs)]
    items = prepare_cases(specs, arm, cm)
    for it in items:
        assert mujoco_difference(it) <= MUJOCO_AGREEMENT, (name, it.case.q, it.tau_eq, it.tau_mujoco, it.tau_floor)
        j = int(np.argmin(it.tau_scale))  # the joint with the least acting on it
        e = np.arange(arm.nq) == j
        within = dataclasses.replace(it, tau_mujoco=it.tau_eq + 0.5 * it.tau_floor * e)  # round-off: agreement
        assert mujoco_difference(within) <= MUJOCO_AGREEMENT, (name, j)
        beyond = 10 * max(it.tau_floor[j], MUJOCO_AGREEMENT * it.tau_scale[j])  # beyond round-off and 1e-9 rel.
        assert mujoco_difference(dataclasses.replace(it, tau_mujoco=it.tau_eq + beyond * e)) > MUJOCO_AGREEMENT
        k = int(np.argmax(it.tau_scale))
        off = dataclasses.replace(it, tau_mujoco=it.tau_mujoco + 1e-6 * it.tau_scale * (np.arange(arm.nq) == k))
        assert mujoco_difference(off) > MUJOCO_AGREEMENT, (name, k)
    for r in run_prepared(items):
        assert not any("disagree" in n for n in r.notes), (name, r.case.q, r.notes)
        assert r.mujoco_difference <= MUJOCO_AGREEMENT and r.recursive_difference <= MUJOCO_AGREEMENT

"""The seed report's own method, reproduced to explain its numbers (no MuJoCo).

The report computes ``tau_eq = -sum J_c^T S W`` with ``S = [[I, 0], [skew(c - p), I]]``: the
*twist* shifting matrix, where the wrench shifting law is needed (`analysis/NOTES_S_matrix.md`).
`tau_report_S` evaluates exactly that, so that a document can show by how much, and why, the
report's figures differ from the correct statics of `eqcheck.analysis.statics`.
"""

from __future__ import annotations

import numpy as np

from eqcheck.analysis.kinematics import forward_kinematics, point_jacobian
from eqcheck.analysis.statics import tau_eq_jacobian
from eqcheck.analysis.wrench import twist_shifting_matrix

__all__ = ["tau_report_S"]


def tau_report_S(arm, q, loads, *, gravity: bool, length: float = 1.0) -> np.ndarray:
    """tau_eq as the seed report computes it: -sum J_c^T S W with its S = [[I, 0], [skew(c - p), I]].

    That S is the twist shifting matrix (`analysis.wrench.twist_shifting_matrix(p - c)`): a force
    keeps acting as if at the centre of mass c (its moment (p - c) x F is lost), and a couple gains
    a "force" (c - p) x M. That spurious term has units N*<length>^2 and depends on the length unit
    the report computed in: it is evaluated in ``length`` (m per unit; the scenario's), as the
    report did in mm. Gravity acts at c and is unaffected. Returns SI (N m / N).
    """
    q = np.asarray(q, float)
    tau = np.asarray(tau_eq_jacobian(arm, q, (), gravity=gravity), float).copy() if gravity else np.zeros(arm.nq)
    kin = forward_kinematics(arm, q)
    for ld in loads:
        c = kin.coms[ld.body]
        p = kin.point(ld.body, np.asarray(ld.point))
        Jc = np.asarray(point_jacobian(arm, q, ld.body, arm.bodies[ld.body].com))
        S = twist_shifting_matrix(p - c)
        W = np.concatenate([ld.moment, ld.force])
        SW = S @ W
        # the force rows' spurious part (c - p) x M, re-expressed as the report's unit arithmetic gives it
        spurious = SW[3:] - W[3:]
        SW[3:] = W[3:] + spurious / length ** 2
        tau -= Jc.T @ SW
    return tau

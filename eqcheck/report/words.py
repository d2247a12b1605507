"""The words of a finding: one function per verdict or claim finding, shared by every output.

`eqcheck run` (terminal tables), `eqcheck inspect`, `eqcheck plot`, `eqcheck sweep` and the Markdown
report all name the same finding with the text these functions return, so that a case which
"does NOT hold in MuJoCo" in the terminal does not read "yes" in the report. Callers use them through
the module (``words.claim_in_mujoco(...)``); the tests replace a function by a marker and find the
marker in every output.

Findings:

* the check of a case (the analytic tau_eq held in MuJoCo): `verdict` -> PASS | FAIL | UNDECIDED | not simulated
* a claimed torque applied as stated in MuJoCo: `claim_in_mujoco` -> holds / does NOT hold in MuJoCo
* a claimed (printed, rounded) figure against tau_eq: `claim_to_digits` -> agrees / does NOT agree to its
  printed digits (the report's notes give the printed figures)
* how many of each: `tally`
* the pose's stability: `stability`
"""

from __future__ import annotations

__all__ = ["verdict", "claim_in_mujoco", "claim_to_digits", "tally", "stability"]

PASS, FAIL, UNDECIDED, NOT_SIMULATED = "PASS", "FAIL", "UNDECIDED", "not simulated"
_STATES = {"pass": PASS, "fail": FAIL, "undecided": UNDECIDED}


def verdict(passed) -> str:
    """The check of a case: 'PASS', 'FAIL', 'UNDECIDED', or 'not simulated' (None).

    ``passed``: the verdict's state ('pass' | 'fail' | 'undecided') or, from older
    callers and logs, a bool (True pass, False fail).
    """
    if isinstance(passed, str):
        return _STATES[passed]
    return {True: PASS, False: FAIL, None: NOT_SIMULATED}[None if passed is None else bool(passed)]


def claim_in_mujoco(passed) -> str:
    """A claimed torque applied as stated, judged in MuJoCo like tau_eq (tolerance, horizon).

    'holds in MuJoCo', 'does NOT hold in MuJoCo', 'cannot be judged in MuJoCo here (undecided)',
    or 'not simulated' (None). ``passed``: a state string or a bool, as for `verdict`.
    """
    if passed is None:
        return NOT_SIMULATED
    if passed == "undecided":
        return "cannot be judged in MuJoCo here (undecided)"
    return "holds in MuJoCo" if passed in (True, "pass") else "does NOT hold in MuJoCo"


def claim_to_digits(agrees: bool) -> str:
    """A printed figure against tau_eq: within half a unit of its last printed digit, or not."""
    return "agrees with tau_eq to its printed digits" if agrees else "does NOT agree with tau_eq to its printed digits"


def tally(passed, claimed=()) -> str:
    """'2/3 analytic cases pass; 1/2 claimed torques hold in MuJoCo' from the verdicts (bools)."""
    passed, claimed = [bool(p) for p in passed], [bool(c) for c in claimed]
    text = f"{sum(passed)}/{len(passed)} analytic cases pass"
    if claimed:
        text += f"; {sum(claimed)}/{len(claimed)} claimed torques hold in MuJoCo"
    return text


def stability(kind: str, growth_rate: float | None = None) -> str:
    """'unstable equilibrium (growth rate 3.3 1/s)', 'marginal equilibrium', 'stable equilibrium'."""
    text = f"{kind} equilibrium"
    if kind == "unstable" and growth_rate is not None:
        text += f" (growth rate {growth_rate:.3g} 1/s)"
    return text

"""``eqcheck inspect`` and ``eqcheck plot``: read the MCAP drift logs that ``eqcheck run`` writes.

Registered by `eqcheck.cli.main` (a module with ``register(subparsers)``). Both read the
log through `analysis.drift_log` (no MuJoCo needed); a corrupt or truncated
file is bad input: one line on stderr, exit status 2.
"""

from __future__ import annotations

import json
import sys
import textwrap
from pathlib import Path

from eqcheck.models.errors import InputError
from eqcheck.report import words

EXIT_OK, EXIT_INPUT = 0, 2


def _si_units(types) -> tuple[list[str], list[str], str]:
    """Per joint the unit of q (rad | m) and of effort (N*m | N), and the tolerance's unit ('rad', 'm' or 'rad, m')."""
    from eqcheck.report.format import joint_units

    qu, tu = joint_units(types, "rad", "m"), joint_units(types, "N*m", "N")
    return qu, tu, ", ".join(dict.fromkeys(qu))


def _load(args):
    from eqcheck.analysis.drift_log import load_log

    from eqcheck.models.errors import not_a_file

    path = Path(args.log)
    problem = not_a_file(path, what="log file")
    if problem is not None:
        raise problem
    log = load_log(path, partial=getattr(args, "partial", False))
    if not log.complete:
        print(f"eqcheck {args.command}: warning: {path}: damaged log, showing what is intact: "
              + "; ".join(log.problems), file=sys.stderr)
    return log


def _select(log, names):
    if not names:
        return list(log)
    missing = [n for n in names if n not in log.cases]
    if missing:
        raise InputError(str(log.path), "--case", f"no case {missing[0]!r} in the log; cases: {list(log.cases)}")
    return [log[n] for n in names]


def _wrap(text: str, indent: int) -> str:
    return textwrap.fill(text, width=110, initial_indent="", subsequent_indent=" " * indent)


def format_inspect(log, summary: dict) -> str:
    """The text report of `eqcheck inspect` (SI units, each figure with its unit)."""
    from eqcheck.report.format import fg as _fg, fquantity

    def fg(x, digits: int = 4) -> str:
        return _fg(x, digits, missing="n/a")

    m = log.meta
    sha = (m.get("scenario_sha256") or "")[:12]
    dec = m.get("decimate")
    logged = (f"about {m.get('auto_frames')} frames per run logged (--log-every auto)" if dec == "auto"
              else f"every {dec} step(s) logged")
    lines = [f"log {log.path}: {len(log)} case(s) of scenario {m.get('scenario_file')} (sha256 {sha}...), "
             f"MuJoCo {m.get('mujoco_version')}, {logged}; "
             + ("intact (all CRCs checked)" if log.complete else "DAMAGED: " + "; ".join(log.problems))]
    for c in summary["cases"]:
        types = c["joint_types"]
        qu, tu, tol_unit = _si_units(types)
        verdict = words.verdict(c.get("state") or c["passed"])
        lines.append("")
        lines.append(f"case {c['name']}: {verdict}   model {Path(c['model'] or '?').name} (sha256 "
                     f"{(c['model_sha256'] or '')[:12]}...), {c['integrator']}, timestep {c['timestep']:.4g} s, "
                     f"duration {c['duration']:.4g} s, tolerance {c['tolerance']:.3g} {tol_unit}")
        lines.append(f"  joints        {', '.join(f'{n} ({t})' for n, t in zip(c['joints'], types))}")
        lines.append(f"  q0            {fquantity(c['q0'], qu)}")
        lines.append(f"  tau_eq        {fquantity(c['tau_eq'], tu)}  (analytic)")
        if c["tau_claimed"] is not None:
            cl = c["runs"].get("claimed", {})
            holds = words.claim_in_mujoco(cl.get("verdict") or cl.get("passed"))
            lines.append(f"  tau claimed   {fquantity(c['tau_claimed'], tu)}  off by {fquantity(c['claimed_error'], tu, 4)}: {holds}")
        lines.append(f"  resolution    {fquantity(c['resolution'], tu, 2)}  (smallest torque error per joint that this "
                     "horizon and tolerance would catch)")
        if c.get("resolution_worst") is not None:
            lines.append(f"                worst direction {fg(c['resolution_worst'], 2)} (SI norm): any torque error "
                         "vector of larger norm is caught")
        rc = c.get("recomputed") or {}
        if rc.get("agrees") is not None:
            lines.append("                " + ("recomputed from the stored M, K_simulated, round-off floor and "
                                            "integrator: horizon and resolutions agree" if rc["agrees"] else
                                            f"recomputed from the stored model they DISAGREE: horizon "
                                            f"{fg(rc['horizon'], 4)} s, resolution {fquantity(rc['resolution'], tu, 2)}, "
                                            f"worst direction {fg(rc['resolution_worst'], 2)}"))
        v = c["verdict"] or {}
        if c["horizon"] is not None:
            lines.append(f"  horizon       {c['horizon']:.4g} s of {c['duration']:.4g} s: {v.get('method', '')}")
        st = c["stability"]
        agree = "agrees with" if st["agrees_with_simulator"] else "DISAGREES with"
        lines.append(f"  stability     {st['kind']}, growth rate {st['growth_rate']:.4g} 1/s (recomputed from the "
                     f"stored M and K_simulated; {agree} the simulator: {st['simulator']}, "
                     f"{fg(st['simulator_growth_rate'])} 1/s)")
        kp = st.get("loads_following_points") or {}
        if kp.get("K_difference"):
            lines.append("                " + _wrap(
                f"MuJoCo holds each load as a constant xfrc_applied (force at the centre of mass, couple fixed "
                f"at q0), whose stiffness K_simulated differs from K (the loads following their points) by up "
                f"to {kp['K_difference']:.3g} (an entry of dtau/dq, SI: N m/rad between revolute joints, N/m between "
                f"prismatic ones); the drift follows K_simulated. With K: {kp['kind']}, growth rate "
                f"{kp['growth_rate']:.4g} 1/s.", 16))
        lines.append("                " + _wrap(st["explanation"], 16))
        for reason in v.get("reasons", []):
            lines.append(f"  reason        {reason}")
        for advice in v.get("advice", []):
            lines.append(f"  to decide     {advice}")
        for warning in v.get("warnings", []):
            lines.append(f"  warning       {warning}")
        for label, r in c["runs"].items():
            lines.append(f"  {label} run  {r['steps_logged']} of {r['steps_simulated']} steps logged, tau "
                         f"{fquantity(r['tau'], tu)}")
            if r.get("max_drift") is None and r.get("verdict") is not None:  # the log's null: not finite
                lines.append("    max drift   diverged within the judged horizon (a state not finite, or MuJoCo "
                             "stopped simulating: the logged steps after that are not the case's motion)")
            else:
                lines.append(f"    max drift   {fquantity(r['max_drift_per_joint'], qu, 3)} within the judged "
                             f"horizon, {fquantity(r['max_drift_per_joint_full_run'], qu, 3)} over the whole run")
            lines.append(f"    final drift {fquantity(r['final_drift'], qu, 3)} at t = {fg(r['final_time'])} s")
            if r.get("residual") is not None:
                rl = r.get("residual_from_log") or {}
                check = {True: "; the logged first step gives the same", False: "; the logged first step DISAGREES: "
                         + fquantity(rl.get("tau"), tu, 3), None: ""}[rl.get("agrees")]
                lines.append(f"    at t = 0    residual {fquantity(r['residual'], tu, 3)}: {r.get('residual_text')}{check}")
            res = r["residual_torque"]
            early = r["residual_torque_early"]
            text = (f"    residual    {fquantity(res['tau'], tu, 5)} estimated from the drift (linear model "
                    f"M ddq + K_simulated dq = dtau, {res['samples']} samples to t = {fg(res['window'])} s; early-time t^2 fit: "
                    f"{fquantity(early['tau'], tu, 5)})")
            lines.append(text)
            if label == "analytic" and "residual_below_resolution" in r:
                lines.append("                " + ("below the resolution: consistent with exact torques"
                                                 if r["residual_below_resolution"] else
                                                 "ABOVE the resolution: the torques are off by about this much"))
            if "known_error" in r:
                lines.append(f"                the claimed torques are off by {fquantity(r['known_error'], tu, 5)}")
            if res.get("note"):
                lines.append(f"                ({res['note']})")
    return "\n".join(lines)


def cmd_inspect(args) -> int:
    from eqcheck.analysis.drift_analysis import summarize, summarize_case
    from eqcheck.analysis.drift_log import jsonable

    log = _load(args)
    cases = _select(log, args.case)
    if args.case:
        summary = jsonable({"log": str(log.path), "complete": log.complete, "problems": list(log.problems),
                          "meta": log.meta, "channels": log.channel_counts,
                          "cases": [summarize_case(c) for c in cases]})
    else:
        summary = summarize(log)
    if args.json:
        print(json.dumps(summary, indent=1, allow_nan=False))
    else:
        print(format_inspect(log, summary))
    return EXIT_OK


def _size(text: str | None):
    if text is None:
        return None
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise InputError("", "--size", f"expected WIDTHxHEIGHT in pixels, e.g. 1200x800, got {text!r}") from None
    if not (50 <= w <= 20000 and 50 <= h <= 20000):
        raise InputError("", "--size", f"width and height must be 50..20000 pixels, got {text!r}")
    return w, h


def cmd_plot(args) -> int:
    from eqcheck.report.plots import plot_drift

    size = _size(args.size)
    if not 10 <= args.dpi <= 1200:
        raise InputError("", "--dpi", f"must be 10..1200, got {args.dpi}")
    log = _load(args)
    cases = [c.name for c in _select(log, args.case)]
    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise InputError(str(out), "-o", "the plot file must end in .png, .pdf or .svg")
    from eqcheck.models.outfile import check_output_file

    check_output_file(out)
    path = plot_drift(log, out, cases=cases, size=size, dpi=args.dpi)
    print(f"wrote {path}: drift of {len(cases)} case(s)")
    return EXIT_OK


def register(sub) -> None:
    i = sub.add_parser(
        "inspect", help="summarise an MCAP drift log: drift, verdict, torques, stability, residual torque",
        description="Read an MCAP log written by 'eqcheck run' (no MuJoCo needed) and print, per case: max and "
                    "final drift per joint, the verdict, analytic and claimed torques, resolution, horizon, the "
                    "stability class and growth rate recomputed from the stored M and K_simulated (with why an "
                    "unstable pose drifts even with exact torques), and the residual torque estimated from the drift. "
                    "SI units. Exit 0, or 2 if the log is missing, corrupt or truncated.")
    i.add_argument("log", help="MCAP log file (.mcap)")
    i.add_argument("--json", action="store_true", help="print one JSON object instead of the text report")
    i.add_argument("--case", action="append", metavar="NAME", help="only this case (repeatable)")
    i.add_argument("--partial", action="store_true",
                   help="read what is intact of a damaged log instead of refusing it (a warning says what is not)")
    i.set_defaults(func=cmd_inspect)

    p = sub.add_parser(
        "plot", help="plot the drift of every case of an MCAP log (PNG)",
        description="Plot |q(t) - q0| per joint against simulated time, one panel per case (log scale when the "
                    "drift spans decades), the analytic run solid and the claimed run dashed, the tolerance as a "
                    "line and the judged horizon marked. Exit 0, or 2 on a bad or damaged log.")
    p.add_argument("log", help="MCAP log file (.mcap)")
    p.add_argument("-o", "--output", default="drift.png", help="image to write (.png, .pdf, .svg; default drift.png)")
    p.add_argument("--case", action="append", metavar="NAME", help="only this case (repeatable)")
    p.add_argument("--size", metavar="WxH", help="image size in pixels (default 1100 wide, 340 per case + 90)")
    p.add_argument("--dpi", type=int, default=100, help="resolution, dots per inch (default 100)")
    p.add_argument("--partial", action="store_true", help="plot what is intact of a damaged log")
    p.set_defaults(func=cmd_plot)

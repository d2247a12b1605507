"""`eqcheck sweep`: analytic tau_eq over the workspace, worst cases against the motor ratings,
the headroom map (.npz + .png), the worst poses verified in MuJoCo.

Picked up by `eqcheck.cli.main` through ``register(subparsers)``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path

from eqcheck.cli.options import LOAD_CONVENTION, parse_load as parse_load_text, parse_payload as parse_payload_text
from eqcheck.cli.options import add_unit_options, unit_names
from eqcheck.models import units
from eqcheck.models.errors import InputError

EXIT_OK, EXIT_FAIL = 0, 1
DEFAULT_SAMPLES = 10_000

HELP = f"""\
Sweep the analytic equilibrium torques over a grid or random samples of the joint space
(within the joint limits) and of a payload, report per joint the worst case against the
motor (capacity = |rating x gear|, headroom = capacity - |tau|), save the headroom map to
DIR (sweep.npz, sweep.png) and verify the K worst poses in MuJoCo.

units: every number of --grid, --load and --payload is in --angle-unit / --length-unit, which
  default to the model file's own units (a CAD file's [units] table; rad and m for MJCF).
  Masses are kg, forces N, couples N*<length unit>. The table and the JSON say which units they use.

poses:
  --grid JOINT=START:STOP:STEP[UNIT]   grid of one joint, both ends included (repeat per joint)
  --grid JOINT=VALUE[UNIT]             hold a joint at one value
  --grid JOINT=START:STOP[UNIT]        with --samples: sample that joint in [START, STOP] only
  --samples N                          N uniform random poses within the limits (seeded by --seed);
                                       default when no --grid is given: --samples 10000
  Joints not named by --grid: held at 0 (or the limit nearest 0) in a grid, sampled over their
  whole range with --samples. Unlimited revolute joints range over [-pi, pi].
  UNIT: {unit_names("angle")} (revolute), {unit_names("length")} (prismatic); optional, default
  --angle-unit / --length-unit (the model file's), e.g. joint1=0:180:10deg or slide=0:0.4:0.05m.

loads (world axes; points in the frame of BODY, a body, CAD part or site name):
  --load BODY:PX,PY,PZ:FX,FY,FZ[:MX,MY,MZ]     a force (N) and couple (N*<length unit>) in every
  --load BODY:FX,FY,FZ[,MX,MY,MZ][@PX,PY,PZ]   pose (point 'com' or no @point: the centre of mass
                                              of that part or link itself; a site's or massless
                                              frame's origin); repeatable
  --payload BODY:PX,PY,PZ:M0:M1:DM             a payload mass range in kg (both ends included), its
  --payload BODY:M0:M1:DM[@PX,PY,PZ]           weight m * gravity at the point: one more sweep
                                              dimension; BODY:M[@P] or BODY:P:M is one mass
  A point farther than twice the arm's reach from its body gets a warning (a unit mistake?).

{LOAD_CONVENTION}

output: DIR/sweep.npz (named SI arrays: capacity, payload_mass, joint_names, grid_shape,
  axis_<joint>, worst_* (the worst case per joint), hist_edges and hist_counts (per joint, of the
  worst payload's |tau| per pose), abs_tau_min/max; a grid: abs_tau_map and headroom_map (float32,
  grid shape x joints); with --save-poses also every pose: q, tau, headroom, utilisation (float32)),
  DIR/sweep.png (heat map for 2 swept joints
  of a grid, curves for 1, histograms otherwise; the colour is the worst case over the payloads at
  each pose, headroom red below 0; a joint whose torque is the same in every pose shows that value),
  a table (q in the units of the map's axes: --angle-unit, rad shown as deg; --length-unit) or
  (--json) one JSON object in SI.
cluster: --scheduler tls://HOST:PORT --tls-ca-file CA.pem --tls-cert CLIENT.pem --tls-key CLIENT.key
  runs the chunks on Dask. The scheduler and its workers must be TRUSTED: Dask unpickles what they
  send (which can run code in this process) and they compute the torques. Every chunk that comes
  back is checked (a float64 array of the right shape, finite, each joint's worst pose and a few
  random ones recomputed here) and a chunk that fails is refused (exit 2); that catches a torque
  made to look worse, not every altered pose. tcp:// is neither authenticated nor encrypted: use it
  on loopback or a trusted network only (a warning says so for any other host).
exit status: 0 every verified pose holds and no rated joint is beyond its capacity; 1 otherwise;
  2 bad input (one line on stderr).
"""

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_UNIT = r"[A-Za-z]*"


def _fail(field: str, message: str) -> InputError:
    return InputError("", field, message)


def _bounded(values, kind: str, scale: float, field: str, text: str):
    """``values`` (in the option's unit, SI factor ``scale``) within `models.bounds` for ``kind``."""
    from eqcheck.models.bounds import beyond

    for v in values:
        why = beyond(kind, v * scale)
        if why:
            raise _fail(field, f"{v:g} in {text!r} {why}")
    return values


def parse_grid(items, arm, *, angle_unit: str, length_unit: str) -> dict:
    """--grid strings -> {joint: (start, stop, step or None)} in SI."""
    kinds = {j.name: j.kind for j in arm.joints}
    out = {}
    for text in items or ():
        m = re.fullmatch(rf"\s*([^=\s]+)\s*=\s*({_NUM})(?::({_NUM}))?(?::({_NUM}))?\s*({_UNIT})\s*", text)
        if not m:
            raise _fail("--grid", f"malformed {text!r}: expected JOINT=START:STOP:STEP[UNIT] or JOINT=VALUE[UNIT], "
                                  "e.g. joint1=0:180:10deg")
        name, a, b, c, unit = m.groups()
        if name not in kinds:
            raise _fail("--grid", f"unknown joint {name!r} in {text!r}; the model's joints are {list(kinds)}")
        if name in out:
            raise _fail("--grid", f"joint {name!r} given twice")
        prismatic = kinds[name] == "prismatic"
        table, default = (units.LENGTH, length_unit) if prismatic else (units.ANGLE, angle_unit)
        unit = unit or default
        if unit not in table:
            raise _fail("--grid", f"unit {unit!r} in {text!r} does not fit the {kinds[name]} joint {name!r}; "
                                  f"use one of {sorted(table)}")
        f = table[unit]
        _bounded([float(x) for x in (a, b, c) if x is not None], "length" if prismatic else "angle", f, "--grid", text)
        start = float(a) * f
        joint = next(j for j in arm.joints if j.name == name)
        lim = joint.range if joint.range is not None or prismatic else (-math.pi, math.pi)
        lo_hi = [float(a)] + ([float(b)] if b is not None else [])
        if lim is not None and any(v * f < lim[0] - 1e-9 or v * f > lim[1] + 1e-9 for v in lo_hi):
            raise _fail("--grid", f"{text!r} is outside the limits of joint {name!r}: "
                                  f"[{lim[0] / f:.6g}, {lim[1] / f:.6g}] {unit}")
        if b is None:
            out[name] = (start, start, None)
        else:
            out[name] = (start, float(b) * f, None if c is None else float(c) * f)
    return out


def _resolve(arm, body: str, field: str):
    try:
        arm.locate(body)
    except ValueError as e:
        raise _fail(field, str(e)) from None


def _si_point(point, L: float):
    return None if point is None else tuple(v * L for v in point)


def parse_load(text: str, arm, *, length_unit: str):
    """--load (the forms of `eqcheck.cli.options.parse_load`) -> (body, point or None, force, moment) SI."""
    L = units.factor("length", length_unit)
    ld = parse_load_text(text, "--load")
    _resolve(arm, ld.body, "--load")
    if ld.point is not None:
        _bounded(ld.point, "length", L, "--load", text)
    _bounded(ld.force, "force", 1.0, "--load", text)
    _bounded(ld.moment, "moment", L, "--load", text)
    return ld.body, _si_point(ld.point, L), tuple(ld.force), tuple(x * L for x in ld.moment)


def parse_payload(text: str, arm, *, length_unit: str):
    """--payload BODY:PX,PY,PZ:M0:M1:DM, BODY:M0:M1:DM[@P] or BODY:M[@P] -> (body, point or None, masses kg)."""
    L = units.factor("length", length_unit)
    pl = parse_payload_text(text, "--payload", ranges=True)
    _resolve(arm, pl.body, "--payload")
    if pl.point is not None:
        _bounded(pl.point, "length", L, "--payload", text)
    _bounded((pl.masses[0], pl.masses[-1]), "mass", 1.0, "--payload", text)
    return pl.body, _si_point(pl.point, L), pl.masses


SCHEMES = ("tcp", "tls")


def scheduler_warning(address: str) -> str | None:
    """Why a scheduler address is risky, or None: plain tcp:// to a host that is not this machine's loopback."""
    import ipaddress
    from urllib.parse import urlsplit

    scheme = address.split("://", 1)[0] if "://" in address else "tcp"
    if scheme != "tcp":
        return None
    host = urlsplit(address if "://" in address else f"tcp://{address}").hostname or ""
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = host == "localhost"
    if loopback:
        return None
    return (f"--scheduler {address}: tcp:// to another host is neither authenticated nor encrypted, and Dask "
            "unpickles what it receives: whoever can reach that scheduler can run code in this process and alter "
            "the torques (each chunk is spot-checked, not proven); use tls:// with --tls-ca-file, --tls-cert and "
            "--tls-key, or a scheduler on this machine")


def scheduler_security(address: str, *, ca: str | None, cert: str | None, key: str | None):
    """The ``distributed.security.Security`` of a tls:// address (CA, client certificate and key), or None."""
    from eqcheck.models.errors import not_a_file

    scheme = address.split("://", 1)[0] if "://" in address else "tcp"
    if scheme not in SCHEMES:
        raise _fail("--scheduler", f"unsupported scheme {scheme!r} in {address!r}: use tls://HOST:PORT (or tcp:// "
                                   "on a trusted network)")
    given = {"--tls-ca-file": ca, "--tls-cert": cert, "--tls-key": key}
    if scheme == "tcp":
        extra = [k for k, v in given.items() if v]
        if extra:
            raise _fail(extra[0], f"needs a tls:// scheduler address, got {address!r}")
        return None
    missing = [k for k, v in given.items() if not v]
    if missing:
        raise _fail(missing[0], f"a tls:// scheduler needs {', '.join(given)} (missing {', '.join(missing)})")
    for option, path in given.items():
        problem = not_a_file(path, field=option, what="file")
        if problem is not None:
            raise problem
    from distributed.security import Security

    return Security(tls_ca_file=ca, tls_client_cert=cert, tls_client_key=key, require_encryption=True)


def _client(address: str | None, security=None):
    if not address:
        return None
    try:
        from distributed import Client
    except ImportError:
        raise _fail("--scheduler", "needs dask[distributed]: pip install 'eqcheck[cluster]'") from None
    try:
        return Client(address, timeout="10s", security=security)
    except (OSError, TimeoutError, ValueError) as e:
        raise _fail("--scheduler", f"cannot reach the Dask scheduler {address!r}: {' '.join(str(e).split())}") from None


def cmd_sweep(args) -> int:
    from eqcheck.report.sweep_map import MapChild

    # the map's child process starts first: it imports matplotlib while this process imports its own modules,
    # reads the model and sweeps the poses (a process that has matplotlib already draws the map itself); bad
    # input found meanwhile stops it at once (`MapChild.cancel`)
    mapper = MapChild.start() if "matplotlib.figure" not in sys.modules else None
    try:
        return _sweep(args, mapper)
    finally:
        if mapper is not None:
            mapper.cancel()  # (after finish: nothing left to do)


def _sweep(args, mapper) -> int:
    from eqcheck.analysis.sweep import Payload, make_spec, sweep
    from eqcheck.analysis.wrench import resolve_load
    from eqcheck.models.mjcf import load_arm
    from eqcheck.cli.progress import Steps
    from eqcheck.models.scenario import model_units, reach_warning
    from eqcheck.sim.sweep import save_npz, verify

    for name, val in (("--samples", args.samples), ("--chunk", args.chunk), ("--threads", args.threads)):
        if val is not None and val < 1:
            raise _fail(name, f"must be at least 1, got {val}")
    if args.verify < 0:
        raise _fail("--verify", f"must be >= 0, got {args.verify}")
    for name in ("duration", "timestep", "tolerance"):
        v = getattr(args, name)
        if v is not None and not (v > 0 and math.isfinite(v)):
            raise _fail(f"--{name}", f"must be a positive finite number, got {v}")
    from eqcheck.models.errors import not_a_file

    model = Path(args.model)
    problem = not_a_file(model, what="model file")
    if problem is not None:
        raise problem
    arm = load_arm(model)
    if not arm.nq:
        raise InputError(str(model), "model", f"{arm.name!r} has no joints: nothing to sweep")
    if args.verify:  # the verification's settings are refused before the sweep, not after its files exist
        from eqcheck.models.scenario import DEFAULT_CHECK, check_steps

        check_steps("", args.duration or DEFAULT_CHECK["duration"], args.timestep or DEFAULT_CHECK["timestep"],
                    nq=arm.nq)
    own = model_units(model)
    args.length_unit = args.length_unit or own[0]
    args.angle_unit = args.angle_unit or own[1]
    ranges = parse_grid(args.grid, arm, angle_unit=args.angle_unit, length_unit=args.length_unit)
    samples = args.samples
    if samples is None and not any(v[1] > v[0] for v in ranges.values()):
        samples = DEFAULT_SAMPLES
    loads = []
    load_specs = []
    warnings = []
    for k, text in enumerate(args.load or ()):
        body, point, force, moment = parse_load(text, arm, length_unit=args.length_unit)
        warnings.append(reach_warning(arm, body, point, where=f"--load {text}", length_unit=args.length_unit))
        loads.append(resolve_load(arm, body_or_part=body, point=point, force=force, moment=moment))
        load_specs.append({"body": body, "point": None if point is None else list(point), "force": list(force),
                           "moment": list(moment), "at": "point" if point is not None else arm.default_point(body).of})
    payload = None
    if args.payload:
        body, point, masses = parse_payload(args.payload, arm, length_unit=args.length_unit)
        warnings.append(reach_warning(arm, body, point, where=f"--payload {args.payload}",
                                      length_unit=args.length_unit))
        ld = resolve_load(arm, body_or_part=body, point=point, force=(0.0, 0.0, 0.0))
        payload = Payload(ld.body, ld.point, masses, body)
        payload_at = "point" if point is not None else arm.default_point(body).of
    warnings = [w for w in warnings if w]
    for w in warnings:
        print(f"eqcheck sweep: warning: {w}", file=sys.stderr)
    spec = make_spec(arm, ranges, samples=samples, seed=args.seed, loads=tuple(loads), payload=payload,
                     keep_poses=args.save_poses)
    from eqcheck.models.outfile import check_output_dir, make_output_dir

    out_dir = check_output_dir(args.output)  # checked now, created only once there is something to write
    security = None
    if args.scheduler:
        try:
            security = scheduler_security(args.scheduler, ca=args.tls_ca_file, cert=args.tls_cert, key=args.tls_key)
        except ImportError:
            raise _fail("--scheduler", "needs dask[distributed]: pip install 'eqcheck[cluster]'") from None
        risk = scheduler_warning(args.scheduler)
        if risk:
            print(f"eqcheck sweep: warning: {risk}", file=sys.stderr)
    elif args.tls_ca_file or args.tls_cert or args.tls_key:
        raise _fail("--tls-ca-file" if args.tls_ca_file else "--tls-cert" if args.tls_cert else "--tls-key",
                    "needs --scheduler tls://HOST:PORT")
    client = _client(args.scheduler, security)
    try:
        with Steps(spec.npose, "sweep", unit="pose", unit_scale=True) as steps:  # on a terminal only
            res = sweep(arm, spec, chunk=args.chunk, method=args.method, client=client,
                        threads=args.threads or os.cpu_count() or 1, progress=steps.part(spec.npose),
                        keep_poses=args.save_poses, ncandidate=max(64, args.verify))
    finally:
        if client is not None:
            client.close()
    from eqcheck.report.plots import plot_map, sweep_size  # not before the sweep: nothing there needs it

    with Steps(2 + bool(args.verify), "sweep: writing", min_total=1) as steps:  # on a terminal only
        steps.step("writing sweep.npz", 0)
        make_output_dir(out_dir)
        npz = save_npz(res, out_dir / "sweep.npz", save_poses=args.save_poses)
        steps.step("drawing sweep.png")
        angle_shown, length_shown = shown_units(args)
        drawing = dict(angle_unit=angle_shown, length_unit=length_shown,
                       title=f"{arm.name}: {spec.mode} sweep, {sweep_size(spec.npose, len(spec.payload_masses))}")
        if mapper is not None:  # drawn by the child while the worst poses are simulated here
            mapper.draw(res, out_dir / "sweep.png", **drawing)
        else:
            png = plot_map(res, out_dir / "sweep.png", **drawing)
        checks = []
        if args.verify:
            steps.step(f"verifying the {args.verify} worst poses in MuJoCo")
            checks = verify(res, arm, model, args.verify, duration=args.duration, timestep=args.timestep,
                            tolerance=args.tolerance)
        if mapper is not None:
            png = mapper.finish()
        steps.step("done")
    worst = res.worst()
    over = [w["joint"] for w in worst if w["headroom"] is not None and w["headroom"] < 0]
    passed = all(c.held for c in checks) and not over
    doc = {
        "model": str(model),
        "joints": list(res.joint_names),
        "joint_types": list(res.joint_kinds),
        "mode": spec.mode,
        "npose": spec.npose,
        "npayload": len(spec.payload_masses),
        "method": res.method,
        "seconds": res.seconds,
        "poses_per_second": spec.npose * len(spec.payload_masses) / res.seconds if res.seconds > 0 else None,
        "scheduler": args.scheduler,
        "gravity": list(arm.gravity),
        "loads": load_specs,
        "payload": None if payload is None else {"body": payload.label, "point": list(payload.point),
                                                  "masses": list(payload.masses), "at": payload_at},
        "worst": worst,
        "beyond_capacity": over,
        "verification": [c.to_json() for c in checks],
        "files": {"npz": str(npz), "png": str(png)},
        "units": {"angle": args.angle_unit, "length": args.length_unit, "note": "of the options; this JSON is SI"},
        "warnings": warnings,
        "passed": passed,
    }
    if args.json:
        print(json.dumps(doc, indent=1, allow_nan=False))
    else:
        print(_table(res, worst, checks, args, npz, png, over))
    return EXIT_OK if passed else EXIT_FAIL


def shown_units(args) -> tuple[str, str]:
    """(angle, length) unit of the map's axes and the table's q: --angle-unit (rad shown as deg) and
    --length-unit. One choice for both, so that the table's poses read off the map."""
    return ("deg" if args.angle_unit == "rad" else args.angle_unit), args.length_unit


def _table(res, worst, checks, args, npz, png, over) -> str:
    from eqcheck.report import words
    from eqcheck.report.format import drift_unit
    from eqcheck.report.plots import sweep_size

    angle_shown, length_shown = shown_units(args)
    A = units.ANGLE[angle_shown]
    L = units.LENGTH[length_shown]

    def qfmt(q):
        return "[" + ", ".join(f"{x / (L if k == 'prismatic' else A):.4g}" for x, k in zip(q, res.joint_kinds)) + "]"

    spec = res.spec
    lines = [f"{spec.mode} sweep of {sweep_size(spec.npose, len(spec.payload_masses))} "
             f"({res.method}, {res.seconds:.3g} s); q in {angle_shown} / {length_shown} (as on the map's axes), "
             "torques in N m / N",
             f"{'joint':12s} {'worst |tau|':>12s} {'capacity':>10s} {'headroom':>10s} {'use':>7s}  pose q, payload"]
    for w in worst:
        cap = "unrated" if w["capacity"] is None else f"{w['capacity']:.4g}"
        head = "-" if w["headroom"] is None else f"{w['headroom']:.4g}"
        use = "-" if w["utilisation"] is None else f"{100 * w['utilisation']:.1f}%"
        lines.append(f"{w['joint']:12s} {w['abs_tau']:12.5g} {cap:>10s} {head:>10s} {use:>7s}  "
                     f"{qfmt(w['q'])}, {w['payload_mass']:g} kg")
    if over:
        lines.append(f"BEYOND CAPACITY somewhere in the sweep: {over}")
    if checks:
        lines.append(f"verification of the {len(checks)} worst poses in MuJoCo ({res.method} torques as claimed):")
        unit = drift_unit(res.joint_kinds)
        for c in checks:
            verdict = words.verdict(c.held)
            lines.append(f"  {c.name:8s} q = {qfmt(c.q)}, payload {c.payload_mass:g} kg: {verdict}, "
                         f"max drift {c.max_drift:.3g} {unit} ({c.stability})")
            for r in c.reasons:
                lines.append(f"           {r}")
    else:
        lines.append("verification skipped (--verify 0)")
    lines.append(f"wrote {npz} and {png}")
    return "\n".join(lines)


def register(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="worst-case torques over the workspace and payloads, headroom map",
                              description=HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("model", help="CAD parameter file (.toml), MJCF (.xml) or URDF (.urdf)")
    p.add_argument("--grid", action="append", metavar="JOINT=START:STOP:STEP[UNIT]",
                   help="grid (or fixed value, or sampled range) of one joint; repeat per joint")
    p.add_argument("--samples", type=int, metavar="N", help="N random poses within the limits instead of a grid")
    p.add_argument("--seed", type=int, default=0, help="random seed for --samples (default 0)")
    p.add_argument("--load", action="append", metavar="BODY:PX,PY,PZ:FX,FY,FZ[:MX,MY,MZ]",
                   help="a fixed load ON the arm in every pose (repeatable; forms and convention above)")
    p.add_argument("--payload", metavar="BODY:PX,PY,PZ:M0:M1:DM",
                   help="payload mass range in kg at a point (forms above)")
    add_unit_options(p, angles="revolute --grid values and of displayed angles",
                     lengths="prismatic --grid values, load points and couples")
    p.add_argument("--verify", type=int, default=5, metavar="K",
                   help="verify the K worst poses in MuJoCo (default 5; 0 skips the simulation)")
    p.add_argument("--duration", type=float, help="simulated time per verified pose, s (default 2)")
    p.add_argument("--timestep", type=float, help="timestep, s (default 0.001)")
    p.add_argument("--tolerance", type=float, help="largest drift allowed, rad or m (default 1e-6)")
    p.add_argument("--method", default="kernel", choices=("kernel", "jacobian", "recursive"),
                   help="analytic engine: the sweep kernel (default) or analysis.statics' methods")
    p.add_argument("--chunk", type=int, metavar="N",
                   help="poses per chunk / Dask task (default 131072: two of the blocks random poses are drawn in)")
    p.add_argument("--threads", type=int, metavar="N", help="local threads for the chunks (default: all cores)")
    p.add_argument("--scheduler", metavar="tls://HOST:PORT",
                   help="run the chunks on this Dask scheduler (default: locally, in-process). The scheduler and "
                        "its workers must be TRUSTED: they run code in this process (Dask unpickles their "
                        "results) and compute the torques; every chunk is checked (type, shape, finite, a spot "
                        "check recomputed here), not proven. tls:// with the --tls-* options; tcp:// only on "
                        "loopback or a trusted network (a warning otherwise)")
    p.add_argument("--tls-ca-file", metavar="FILE", help="tls:// scheduler: the CA certificate (PEM) to trust")
    p.add_argument("--tls-cert", metavar="FILE", help="tls:// scheduler: this client's certificate (PEM)")
    p.add_argument("--tls-key", metavar="FILE", help="tls:// scheduler: this client's private key (PEM)")
    p.add_argument("--save-poses", action="store_true",
                   help="also write every pose and torque to sweep.npz (q, tau, headroom, utilisation as float32; "
                        "2e6 poses of 7 joints: ~220 MB). Default: what the sweep reports (worst cases, "
                        "histograms, the map of a grid)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units) instead of the table")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="directory for sweep.npz and sweep.png")
    p.set_defaults(func=cmd_sweep)

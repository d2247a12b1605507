"""`eqcheck`: the command line, a thin layer over the library.

Exit status: 0 when every analytic case passes (or the command succeeded),
1 when a check fails or is undecided, 2 on bad input (one line on stderr naming file, field and
value; no traceback) or an output that cannot be written (one line naming it:
a missing or read-only directory, a directory named as a file, a full disk),
141 when the reader of stdout went away (``eqcheck ... | head``: the output was
cut short, so no verdict was delivered; 141 = 128 + SIGPIPE is what a shell
reports for any Unix tool stopped that way, e.g. ``yes | head -1``), 130 on
SIGINT (Ctrl-C) and 143 on SIGTERM (one line; every output is atomic, so nothing
half-written is left).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
from pathlib import Path

from eqcheck.cli.options import LOAD_CONVENTION, add_pose_options
from eqcheck.models.errors import InputError, OutputError

EXIT_OK, EXIT_FAIL, EXIT_INPUT = 0, 1, 2
EXIT_PIPE = 141  # 128 + SIGPIPE: stdout's reader closed the pipe
EXIT_SIGINT, EXIT_SIGTERM = 128 + 2, 128 + 15  # the shell's convention for a process ended by a signal


class UsageError(InputError):
    def __init__(self, message: str):
        super().__init__("", "", message)


# -- build ------------------------------------------------------------------------------


def cmd_build(args) -> int:
    from eqcheck.models.mjcf import check_mjcf_name, load_arm, write_mjcf
    from eqcheck.models.outfile import check_output_file

    check_output_file(args.output)  # the output's name before the model is read: a bad one is reported first
    check_mjcf_name(args.output, field="--output")
    arm = load_arm(args.model)
    out = write_mjcf(arm, args.output, timestep=args.timestep)
    print(f"wrote {out}: {len(arm.bodies)} bodies, {arm.nq} joints {list(arm.joint_names)}, "
          f"{len(arm.motors)} motors, total mass {arm.total_mass:.6g} kg")
    return EXIT_OK


# -- run / torques ----------------------------------------------------------------------


def _scenarios(paths: list[str]) -> list[Path]:
    if paths:
        return [Path(p) for p in paths]
    from eqcheck.sim.check import default_scenarios

    found = default_scenarios()
    if not found:
        raise UsageError("no scenario given and no shipped scenarios found")
    return found


def _load(paths, overrides=None):
    from eqcheck.models.scenario import is_model_file, load_scenario

    out = []
    for p in _scenarios(paths):
        if is_model_file(p):
            raise InputError(str(p), "", "is a model file, not a scenario: give a scenario file, or a pose with "
                                         "--q Q1,Q2,... (one value per joint, model order)")
        out.append(load_scenario(p, overrides=overrides))
    return out


POSE_OPTIONS = ("load", "payload", "angle_unit", "length_unit", "no_gravity")


def _scenarios_of(args, overrides=None) -> list:
    """The scenarios of `run` / `torques`: the scenario files, or one pose of a model file (--q)."""
    if args.q is None:
        for opt in POSE_OPTIONS:
            if getattr(args, opt):
                raise UsageError(f"--{opt.replace('_', '-')}: only with --q (a pose straight from a model file); "
                                 "a scenario file says it in [[case.load]], [[case.payload]], [units], gravity")
        return _load(args.scenario, overrides)
    from eqcheck.cli.options import parse_load, parse_payload, parse_q
    from eqcheck.models.scenario import is_model_file, pose_scenario

    if len(args.scenario) != 1:
        raise UsageError(f"--q: give exactly one model file (CAD .toml, MJCF .xml or URDF .urdf), got "
                         f"{len(args.scenario)}")
    model = args.scenario[0]
    if Path(model).is_file() and not is_model_file(model):
        raise InputError(model, "--q", "is not a model file (a scenario has its own poses): give a CAD parameter "
                                       "file (.toml), MJCF (.xml) or URDF (.urdf) with --q")
    payloads = [(pl.body, pl.point, pl.masses[0]) for pl in (parse_payload(t) for t in args.payload or ())]
    return [pose_scenario(model, q=parse_q(args.q), angle_unit=args.angle_unit, length_unit=args.length_unit,
                          loads=[parse_load(t) for t in args.load or ()], payloads=payloads,
                          gravity=not args.no_gravity, **(overrides or {}))]


def _header(scenarios) -> dict:
    """The top of a `--json` document: the version and what was checked (scenario file(s), or the model of a pose)."""
    from eqcheck import __version__

    files = [str(sc.path) for sc in scenarios if not sc.origin]
    head = {"version": __version__, "scenario": files[0] if len(files) == 1 else (files or None)}
    models = [str(c.model_path) for sc in scenarios if sc.origin for c in sc.cases]
    if models:
        head["model"] = models[0] if len(models) == 1 else models
    return head


def run_summary(cases: list[dict]) -> dict:
    """{cases, passed, failed, undecided} of `run --json` case records (by their ``verdict`` when they have one)."""
    def verdict(c):
        v = c.get("verdict")
        if isinstance(v, str):
            return v
        return "pass" if c.get("passed") else "fail"

    kinds = [verdict(c) for c in cases]
    return {"cases": len(cases), "passed": kinds.count("pass"), "failed": kinds.count("fail"),
            "undecided": kinds.count("undecided")}


def cmd_run(args) -> int:
    from eqcheck.cli.progress import Steps
    from eqcheck.sim.check import check_scenario
    from eqcheck.report.tables import case_table

    overrides = {"duration": args.duration, "timestep": args.timestep, "tolerance": args.tolerance}
    scenarios = _scenarios_of(args, overrides)
    if not args.no_log:
        from eqcheck.models.outfile import check_output_dir

        check_output_dir(args.log_dir)  # before the simulation, not after it
    cases = []
    failed = False
    tables = []
    for sc in scenarios:
        with Steps(len(sc.cases), sc.path.name, unit="case", min_total=20) as steps:  # on a terminal only
            results = check_scenario(sc, progress=steps.part(len(sc.cases)),
                                     log_every=None if args.no_log else args.log_every)
        if not args.no_log:
            from eqcheck.sim.mcap_log import write_log

            path = write_log(results, scenario=sc, log_dir=Path(args.log_dir), decimate=args.log_every)
            results = [r.with_log(str(path)) for r in results]
        failed |= not all(r.passed for r in results)  # a fail or an undecided case
        if args.json:
            cases.extend(r.to_json() for r in results)
        else:
            tables.append(case_table(sc, results))
    if args.json:
        out = {**_header(scenarios), "summary": run_summary(cases), "cases": cases}
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        print("\n\n".join(tables))
    return EXIT_FAIL if failed else EXIT_OK


def cmd_torques(args) -> int:
    from eqcheck.sim.check import analytic_only
    from eqcheck.report.tables import torque_table

    scenarios = _scenarios_of(args)
    cases = []
    tables = []
    for sc in scenarios:
        results = analytic_only(sc)
        cases.extend(_torques_json(r) for r in results)
        tables.append(torque_table(sc, results))
    if args.json:
        singular = sum(any(s["singular"] for s in c["singularities"]) for c in cases)
        out = {**_header(scenarios), "summary": {"cases": len(cases), "singular": singular}, "cases": cases}
        print(json.dumps(out, indent=1, allow_nan=False))
    else:
        print("\n\n".join(tables))
    return EXIT_OK


def _torques_json(r) -> dict:
    from eqcheck.report.tables import singularity_flags

    d = r.to_json(simulation=False)
    d["singularities"] = singularity_flags(r)
    d["reactions"] = [{"joint": name, "force": list(map(float, rw[:3])), "moment": list(map(float, rw[3:]))}
                      for name, rw in zip(r.joints, r.reactions)]
    d["claimed"] = None if r.case.tau_claimed is None else {"tau": list(r.case.tau_claimed)}
    return d


# -- parser -----------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eqcheck",
        description="Verify static equilibrium of robot arms: analytic tau_eq (two methods), proven in MuJoCo.",
    )
    from eqcheck import __version__

    p.add_argument("--version", action="version", version=f"eqcheck {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    b = sub.add_parser("build", help="write the MJCF of a CAD parameter file (or re-export an MJCF)",
                       description="Build the MuJoCo model (MJCF) of an arm from its CAD parameter file.")
    b.add_argument("model", help="CAD parameter file (.toml), MJCF (.xml) or URDF (.urdf)")
    b.add_argument("-o", "--output", required=True,
                   help="MJCF file to write (into an existing folder); its name ends in .xml or .mjcf")
    b.add_argument("--timestep", type=float, default=0.001, help="simulation timestep in s (default 0.001)")
    b.set_defaults(func=cmd_build)

    r = sub.add_parser("run", help="check equilibrium of scenario cases (or of one pose: MODEL --q) in MuJoCo",
                       description="Apply analytic tau_eq (and any claimed torques) as constant actuator input, "
                                   "simulate headless, judge drift. Exit 0 if every analytic case passes, 1 if any "
                                   "fails or is undecided, 2 on bad input. One pose straight from a model file: "
                                   "eqcheck run MODEL --q Q1,Q2,... [--load ...] [--payload ...].",
                       epilog=LOAD_CONVENTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    r.add_argument("scenario", nargs="*", metavar="SCENARIO|MODEL",
                   help="scenario files (default: the shipped seed-report scenarios), or one model file with --q")
    r.add_argument("--duration", type=float, help="simulated time per case, s (overrides the scenario)")
    r.add_argument("--timestep", type=float, help="timestep, s (overrides the scenario)")
    r.add_argument("--tolerance", type=float, help="largest |q(t) - q0| allowed, rad or m (overrides the scenario)")
    r.add_argument("--log-dir", default="logs", help="directory for the MCAP log (default: logs/)")
    r.add_argument("--log-every", default="auto", metavar="N",
                   help="log every N-th step (1 = every step); default 'auto': about 25 evenly spaced frames per "
                        "run plus its first steps at growing spacing (the running max drift and the verdict "
                        "figures are over every step whatever is logged)")
    r.add_argument("--no-log", action="store_true", help="do not write an MCAP log")
    r.add_argument("--json", action="store_true", help="print one JSON object (SI units) instead of the table")
    add_pose_options(r)
    r.set_defaults(func=cmd_run)

    t = sub.add_parser("torques", help="analytic torques only (both methods, singularities, joint reactions)",
                       description="Compute tau_eq by the Jacobian and the recursive method, compare with "
                                   "MuJoCo's inverse dynamics; no simulation. One pose straight from a model file: "
                                   "eqcheck torques MODEL --q Q1,Q2,... [--load ...] [--payload ...].",
                       epilog=LOAD_CONVENTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    t.add_argument("scenario", nargs="*", metavar="SCENARIO|MODEL",
                   help="scenario files (default: the shipped seed-report scenarios), or one model file with --q")
    t.add_argument("--json", action="store_true", help="print one JSON object (SI units)")
    add_pose_options(t)
    t.set_defaults(func=cmd_torques)

    for register in _extra_commands():
        register(sub)
    return p


def _extra_commands():
    """Subcommands that live in their own modules (inspect and plot, import-simscape, report, sweep)."""
    from eqcheck.cli import logs, report, simscape, sweep

    return [logs.register, simscape.register, report.register, sweep.register]


def _check_numbers(args) -> None:
    for name in ("duration", "timestep", "tolerance"):
        v = getattr(args, name, None)
        if v is not None and not (v > 0 and v < float("inf")):
            raise UsageError(f"--{name}: must be a positive finite number, got {v}")
    every = getattr(args, "log_every", None)
    if every is not None and every != "auto":
        try:
            args.log_every = int(every)
        except ValueError:
            raise UsageError(f"--log-every: expected 'auto' or an integer, got {every!r}") from None
        if args.log_every < 1:
            raise UsageError(f"--log-every: must be at least 1, got {args.log_every}")


def _closed_pipe() -> int:
    """stdout's reader is gone: send whatever is still buffered to /dev/null, exit quietly with EXIT_PIPE.

    Without the redirection Python would try to flush stdout again at exit and print
    "Exception ignored ... BrokenPipeError" (Python's own advice for this case).
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):  # stdout without a file descriptor (captured in tests)
        pass
    return EXIT_PIPE


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like SIGINT's KeyboardInterrupt so that every cleanup runs."""


def _on_sigterm(signum, frame):
    raise Terminated()


def _os_error_line(e: OSError) -> str:
    """One line for an OS error on a file the user named (input or output): ``PATH: reason``."""
    from eqcheck.models.outfile import reason

    where = f"{e.filename}: " if getattr(e, "filename", None) else ""
    return where + reason(e)


def _attach_negative_values(argv: list[str]) -> list[str]:
    """``--q -30,60`` as ``--q=-30,60``: argparse would take a value starting with '-' for an option."""
    out, k = [], 0
    while k < len(argv):
        if argv[k] == "--q" and k + 1 < len(argv) and re.match(r"-[\d.]", argv[k + 1]):
            out.append(f"--q={argv[k + 1]}")
            k += 2
        else:
            out.append(argv[k])
            k += 1
    return out


def _blas_one_thread() -> None:
    """OpenBLAS (numpy's, scipy's) on one thread, unless the user chose: eqcheck's matrices are nq x nq, too
    small for BLAS threads to help, and OpenBLAS's threads spin on the cores after each call, taking them from
    MuJoCo's rollout threads (measured: the verdict's linear responses of 256 cases 3x slower, beside a rollout
    that then ran slower too). Before numpy is imported (the parser imports neither numpy nor MuJoCo).
    The sweep too: its kernel makes no BLAS call (its own threads do its work), and the threads OpenBLAS starts
    with numpy cost ~0.08 CPU-s in each of its processes (measured: the sweep and its map's child)."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def _headless() -> None:
    """This process never draws with OpenGL (pictures are made in a child process, `eqcheck.report.render`, with
    its own MUJOCO_GL): MuJoCo is imported without a GL backend (no GLFW import and library search, ~60 ms of
    every command's start), unless the user chose one."""
    if "mujoco" not in sys.modules:
        os.environ.setdefault("MUJOCO_GL", "disable")


def main(argv=None) -> int:
    """Run one command. Exit status 0/1 as the command says, 2 on bad input or an output that cannot be
    written (one line on stderr), 130 on SIGINT and 143 on SIGTERM (one line; nothing half-written is left).

    ``argv`` None: the process's own command line (the console script, ``python -m eqcheck``), after which the
    process exits: its objects are then frozen (`gc.freeze`) so that the interpreter's last collection does not
    walk them all again (numpy, MuJoCo and the command's results: 40-150 ms of every command's exit, measured).
    Every output is already closed by then (atomic writes); exit handlers still run."""
    status = _main(argv)
    if argv is None:
        import gc

        gc.freeze()
    return status


def _main(argv) -> int:
    import signal
    import threading

    parser = build_parser()
    argv = _attach_negative_values(sys.argv[1:] if argv is None else list(argv))
    try:
        args = parser.parse_args(argv)  # --help and --version print here
    except BrokenPipeError:
        return _closed_pipe()
    _headless()
    _blas_one_thread()
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        _check_numbers(args)
        status = args.func(args)
        sys.stdout.flush()  # a closed pipe shows up here rather than at interpreter exit
        return status
    except BrokenPipeError:
        return _closed_pipe()
    except (InputError, OutputError) as e:
        print(f"eqcheck {args.command}: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as e:
        print(f"eqcheck {args.command}: error: {_os_error_line(e)}", file=sys.stderr)
        return EXIT_INPUT
    except Terminated:
        print(f"eqcheck {args.command}: terminated (SIGTERM); nothing half-written was left", file=sys.stderr)
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        print(f"eqcheck {args.command}: interrupted; nothing half-written was left", file=sys.stderr)
        return EXIT_SIGINT
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())

"""`eqcheck report`: a self-contained Markdown report (tables, drift plots, pictures) of a check run.

Registered by `eqcheck.cli.main` (it imports this module and calls `register`).
"""

from __future__ import annotations

import shlex


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "report", help="write a Markdown report of a check run (tables, drift plots, pictures of the poses)",
        description="Run the equilibrium check of the scenarios and write DIR/NAME (Markdown) with its images in "
                    "DIR/img: per case the pose, the loads, tau_eq by both methods, MuJoCo's inverse dynamics, the "
                    "claimed torques and whether they hold, drift verdicts, resolution, horizon, stability, "
                    "singularity flags, a drift plot and a rendered picture. Tables are in the scenario's units. "
                    "Report notes (DIR_OF_SCENARIO/notes/NAME.toml) add the stated figures and explanations. "
                    "Exit 0 if every analytic case passes, 1 if one fails, 2 on bad input.")
    p.add_argument("scenario", nargs="*", help="scenario files (default: the shipped scenarios: the seed report's "
                                               "problems and the lecture's examples)")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="directory to write the report into (created if missing)")
    p.add_argument("--name", default="report.md", help="file name of the report in DIR (default report.md)")
    p.add_argument("--no-render", action="store_true", help="no pictures of the poses (no OpenGL needed)")
    p.add_argument("--no-plots", action="store_true", help="no drift plots")
    p.add_argument("--gl", default="egl,osmesa", metavar="LIST",
                   help="MUJOCO_GL backends to try for the pictures, in order (default egl,osmesa)")
    p.add_argument("--size", default="480x360", metavar="WxH", help="picture size in pixels (default 480x360)")
    p.add_argument("--no-notes", action="store_true", help="ignore report notes files")
    p.add_argument("--json", metavar="FILE", help="also write the results as JSON (SI units)")
    p.add_argument("--duration", type=float, help="simulated time per case, s (overrides the scenario)")
    p.add_argument("--timestep", type=float, help="timestep, s (overrides the scenario)")
    p.add_argument("--tolerance", type=float, help="largest |q(t) - q0| allowed, rad or m (overrides the scenario)")
    p.set_defaults(func=cmd_report)


def _size(text: str) -> tuple[int, int]:
    from eqcheck.cli.main import UsageError

    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size: expected WIDTHxHEIGHT in pixels, got {text!r}") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise UsageError(f"--size: {w}x{h} is outside 16..4096 pixels")
    return w, h


def command_line(scenarios, out_dir, name: str, extra=()) -> str:
    """The command as it appears in a report (paths relative to the project root)."""
    from eqcheck.report.format import display_path

    parts = ["eqcheck", "report", *[display_path(p) for p in scenarios], "-o", display_path(out_dir)]
    if name != "report.md":
        parts += ["--name", name]
    parts += list(extra)
    return " ".join(shlex.quote(x) for x in parts)


def versions() -> str:
    """'eqcheck X, MuJoCo Y': what made a user's report (the numbers depend on both)."""
    import mujoco

    from eqcheck import __version__

    return f"eqcheck {__version__}, MuJoCo {mujoco.__version__}"


def cmd_report(args) -> int:
    from eqcheck.cli.main import UsageError, _load, _scenarios

    if "/" in args.name or not args.name:
        raise UsageError(f"--name: a file name, not a path, got {args.name!r}")
    width, height = _size(args.size)
    from eqcheck.models.outfile import check_output_dir, check_output_file

    check_output_dir(args.output)  # before the check runs, not after it
    if args.json:
        check_output_file(args.json)
    overrides = {"duration": args.duration, "timestep": args.timestep, "tolerance": args.tolerance}
    paths = _scenarios(args.scenario)
    scenarios = _load(args.scenario, overrides)
    ncases = sum(len(sc.cases) for sc in scenarios)
    backends = () if args.no_render else tuple(b.strip() for b in args.gl.split(",") if b.strip())
    from eqcheck.report.render import prestart_render

    # the renderer child starts now: its imports and GL context are made while the cases are checked
    early = prestart_render(backends) if ncases else None
    try:
        return _check_and_write(args, scenarios, paths, ncases, backends, width, height, early)
    finally:
        if early is not None:
            early.cancel()  # when nothing took it (an error): it exits and its directory goes


def _check_and_write(args, scenarios, paths, ncases, backends, width, height, early) -> int:
    from eqcheck.cli.main import EXIT_FAIL, EXIT_OK
    from eqcheck.cli.progress import Steps
    from eqcheck.report.format import display_path
    from eqcheck.report.write import entries_for, write_report
    from eqcheck.sim.check import check_scenario

    steps = Steps(ncases * (1 + (not args.no_plots)) + (not args.no_render), "report", min_total=2)
    results = []
    for sc in scenarios:  # the check counts its preparation; then the plots, then the pictures
        results.append(check_scenario(sc, progress=steps.part(len(sc.cases))))
        steps.step(f"checked {display_path(sc.path)}", 0)
    entries = entries_for(scenarios, results, use_notes=not args.no_notes)
    extra = []
    for opt in ("duration", "timestep", "tolerance"):
        if getattr(args, opt) is not None:
            extra += [f"--{opt}", f"{getattr(args, opt):g}"]
    if args.no_notes:
        extra.append("--no-notes")
    command = command_line(paths, args.output, args.name, extra)
    with steps:
        out = write_report(entries, args.output, name=args.name, render=not args.no_render,
                           plots=not args.no_plots, backends=backends, width=width, height=height, command=command,
                           json_path=args.json, versions=versions(), progress=steps.step, early=early)
    n = sum(len(e.results) for e in entries)
    print(f"wrote {out.markdown} ({n} cases, {len(out.images)} images; pictures: {out.render_message})")
    if args.json:
        print(f"wrote {out.json}")
    failed = any(not r.passed for e in entries for r in e.results)
    return EXIT_FAIL if failed else EXIT_OK

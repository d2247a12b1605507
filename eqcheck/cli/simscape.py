"""`eqcheck import-simscape`: a Simscape Multibody CAD export becomes a checked model in one command."""

from __future__ import annotations

import sys


def cmd_import(args) -> int:
    from eqcheck.models.simscape import write_import
    from eqcheck.cli.main import UsageError

    gravity = None
    if args.gravity is not None:
        try:
            gravity = [float(x) for x in args.gravity.split(",")]
        except ValueError:
            gravity = []
        if len(gravity) != 3:
            raise UsageError(f"--gravity: expected three numbers 'gx,gy,gz' in m/s^2, got {args.gravity!r}")
    xml = False if args.no_xml else args.xml
    report = write_import(args.datafile, xml=xml, out_toml=args.output, gravity=gravity)
    print(report.summary())
    for w in report.warnings:
        print(f"warning: {w}", file=sys.stderr)
    for n in report.notes:
        print(f"note: {n}")
    print(f"next: eqcheck run {report.scenario}")
    return 0


def register(sub) -> None:
    p = sub.add_parser(
        "import-simscape",
        help="import a Simscape Multibody export (smiData *_DataFile.m + import XML)",
        description="Read a Simscape Multibody export (the *_DataFile.m that fills smiData, and the "
                    "<SimscapeMultibodyImportXML> file beside it) without executing it, and write a CAD parameter "
                    "file plus <stem>.scenario.toml holding the arm at the export pose under gravity.",
    )
    p.add_argument("datafile", help="the *_DataFile.m of the export")
    p.add_argument("--xml", help="the import XML (default: <stem>.xml beside the data file, if present)")
    p.add_argument("--no-xml", action="store_true",
                   help="ignore any XML; map instances to parts by the SolidWorks naming convention")
    p.add_argument("--gravity", metavar="GX,GY,GZ",
                   help="gravity in the export's world axes, m/s^2 (default 0,0,-9.80665; SolidWorks models "
                        "are often Y-up: 0,-9.80665,0)")
    p.add_argument("-o", "--output", required=True, help="CAD parameter file to write (.toml, into an existing folder)")
    p.set_defaults(func=cmd_import)

"""Markdown reports of equilibrium checks: tables, drift plots, pictures of the poses.

`write_report(entries, out_dir)` writes one self-contained Markdown file and its
images (``img/``) for the results of `eqcheck.sim.check.check_scenario`; the text itself
comes from `build_markdown`, a pure function of the results, the optional
report notes and the figure plan. Nothing in the text depends on the machine or
the moment: no timestamps, no absolute paths (paths are shown relative to the
current directory), round-off-level numbers (drifts, differences) are shown as
bounds, so that the committed document can be compared with a fresh run
(`tests/test_report.py`; `comparable` drops the image lines, which are the only
part allowed to differ).

Units: tables are in the scenario's units (its ``[units]``: q in deg / mm,
torques in N*<length> for revolute joints and N for prismatic ones, loads in N
and N*<length>); drifts and tolerances are rad (revolute) / m (prismatic), as the
check judges them. The optional JSON (`write_report(json_path=...)`) is SI.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

from eqcheck.models.errors import InputError

from .format import display_path, fq, is_prismatic, load_names
from .markdown import IMG_DIR, PICTURE_NOTE, Entry, Figures, build_markdown, case_ids
from .notes import load_notes, notes_path_for
from .plots import DriftPlots


# ======================================================================================
# images and files
# ======================================================================================
def comparable(text: str) -> str:
    """The document without the lines that may differ between machines (images, picture notes)."""
    keep = [ln for ln in text.splitlines() if not ln.startswith("![") and not ln.startswith(PICTURE_NOTE)]
    return re.sub(r"\n{3,}", "\n\n", "\n".join(keep)).strip() + "\n"


NUMBER = re.compile(r"[-\u2212+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def numbers(text: str) -> list[str]:
    """Every numeric token of a text (for tests: which numbers differ)."""
    return NUMBER.findall(text)


def pose_jobs(entries: list[Entry], out_dir: Path) -> tuple[list, dict]:
    """Render jobs (eqcheck.report.render.PoseJob) for every case, and the relative path of each picture by case key."""
    from eqcheck.report.render import LoadMark, PoseJob

    jobs, rel = [], {}
    for e, ids in zip(entries, case_ids(entries)):
        sc = e.scenario
        for r in e.results:
            key = ids[r.case.name].key
            cn = e.notes.cases.get(r.case.name) if e.notes else None
            names = load_names(cn, r.loads, r.case.loads)
            marks = tuple(LoadMark(ld.body, tuple(ld.point), tuple(ld.force), tuple(ld.moment), n)
                          for ld, n in zip(r.loads, names))
            pri = is_prismatic(r.arm)
            q = ", ".join(fq(x / (sc.length if p else sc.angle)) for x, p in zip(r.case.q, pri))
            name = f"{key}-pose.png"
            jobs.append(PoseJob(out=str(out_dir / IMG_DIR / name), model=str(r.case.model_path), q=tuple(r.case.q),
                                gravity=r.case.gravity, loads=marks, title=f"{r.case.name}   q = ({q})",
                                length_unit=sc.length_unit, length_scale=sc.length))
            rel[key] = f"{IMG_DIR}/{name}"
    return jobs, rel


@dataclass
class ReportOutput:
    markdown: Path
    images: list
    render_message: str
    json: Path | None = None


def write_report(entries: list[Entry], out_dir, *, name: str = "report.md", render: bool = True, plots: bool = True,
                 backends=None, width: int = 480, height: int = 360, command: str = "", json_path=None,
                 title: str | None = None, versions: str = "", progress=None, early=None) -> ReportOutput:
    """Write the Markdown report and its images into ``out_dir`` (images in ``out_dir/img``).

    ``render``: pictures of the poses through MuJoCo's offscreen renderer (`eqcheck.report.render`); when no
    GL backend works the report says so per case and keeps everything else. ``plots``: drift
    plots (matplotlib). ``backends``: MUJOCO_GL values to try (default EGL, then OSMesa).
    The files appear only when all are written (the Markdown after its images); on any failure
    ``out_dir`` keeps what it had, and an OS error is an `eqcheck.models.errors.OutputError`.
    ``progress(what)``, when given, is called after each drift plot and once after the pictures.
    ``early``: a renderer child started before the check (`eqcheck.report.render.prestart_render`) to use.
    """
    def done(what: str) -> None:
        if progress is not None:
            progress(what)

    from eqcheck.models.outfile import atomic_output, check_output_dir, check_output_file, staged_tree
    from eqcheck.report import render as rmod

    out_dir = check_output_dir(out_dir)
    jp = check_output_file(json_path) if json_path else None
    # everything is written into a hidden staging directory inside out_dir and moved into place at the end, the
    # Markdown last: a failure (full disk, signal) leaves out_dir as it was, and never a document without images
    tree = staged_tree(out_dir, last=(name,), label=name)
    with tree as stage:
        stage = stage.resolve()  # absolute: the pose renderer runs in a child process in a directory of its own
        figures = Figures()
        staged = []
        jobs, rel = pose_jobs(entries, stage)
        # the pictures render in a child process while the drift plots are drawn here: both cores draw. One child,
        # not two: a renderer child costs ~2 CPU-s before its first picture (MuJoCo, matplotlib, the GL context;
        # measured), more than a second one saves on 14 pictures, and on a shared machine CPU time is wall time
        finish = rmod.start_render(jobs, width=width, height=height, workers=1, early=early,
                                   backends=(rmod.BACKENDS if backends is None else tuple(backends)) if render else ())
        try:
            if plots:
                todo, keys = [], []
                for e, ids in zip(entries, case_ids(entries)):
                    for r in e.results:
                        if r.analytic is not None:
                            keys.append(ids[r.case.name].key)
                            todo.append((r, stage / IMG_DIR / f"{keys[-1]}-drift.png"))
                plotter = DriftPlots(width, height)  # one figure for all: its axes and ticks are made once
                for key, (r, out) in zip(keys, todo):
                    p = plotter.save(r, out)
                    figures.drift[key] = f"{IMG_DIR}/{p.name}"
                    staged.append(p)
                    done(f"drift plot {r.case.name}")
        finally:
            outcome = finish()  # also when a plot failed: no child is left behind
        done("pictures")
        for job in jobs:
            key = next(k for k, v in rel.items() if stage / v == Path(job.out))
            why = outcome.reason(job.out)
            if why is None:
                figures.pose[key] = rel[key]
                staged.append(Path(job.out))
            else:
                figures.status[key] = why
        figures.summary = outcome.message
        text = build_markdown(entries, figures=figures, command=command, title=title, versions=versions)
        with atomic_output(stage / name, "w", newline="\n") as f:
            f.write(text)
        if jp is not None:
            doc = {"cases": [r.to_json() for e in entries for r in e.results]}
            with atomic_output(jp, "w", newline="\n") as f:
                f.write(json.dumps(doc, indent=1, allow_nan=False))
    md = out_dir / name
    images = [out_dir / p.relative_to(stage) for p in staged]
    return ReportOutput(md, images, outcome.message, jp)


def entries_for(scenarios, results_list, *, use_notes: bool = True) -> list[Entry]:
    """Pair scenarios with results and their notes (``DIR/notes/NAME.toml`` when present)."""
    out = []
    for sc, res in zip(scenarios, results_list):
        notes = None
        if use_notes:
            p = notes_path_for(sc.path)
            if p.is_file():
                notes = load_notes(p)
                unknown = set(notes.cases) - {c.name for c in sc.cases}
                if unknown:
                    raise InputError(notes.path, "case", f"notes for cases not in {display_path(sc.path)}: "
                                                         f"{sorted(unknown)}")
        out.append(Entry(sc, list(res), notes))
    return out

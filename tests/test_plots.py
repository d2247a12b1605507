"""Figures, checked on the matplotlib objects (not pixels): nothing overprints the data or the titles,
the judged horizon is inside the axes, the axes say rad or m per joint type, curves drawn on top of
identical ones stay visible and the legend says so; the sweep map shows a constant joint's value instead
of a flat map, gives the zero-headroom contour a legend entry, says that the colour is the worst case
over the payloads, and its table gives q in the units of its axes."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from eqcheck.cli.main import main
from eqcheck.models.scenario import load_scenario
from eqcheck.report.plots import Curve, Panel, draw_panel, drift_figure, map_figure, new_figure

FIXTURES = Path(__file__).parent / "fixtures_logs"
REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    from eqcheck.analysis.drift_log import load_log
    from eqcheck.sim.check import check_scenario
    from eqcheck.sim.mcap_log import write_log

    sc = load_scenario(FIXTURES / "scenario.toml")
    return load_log(write_log(check_scenario(sc), scenario=sc, log_dir=tmp_path_factory.mktemp("logs")))


def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _overlap(a, b) -> bool:
    """Do two display-space boxes overlap (by more than a pixel)?"""
    return a.x0 < b.x1 - 1 and b.x0 < a.x1 - 1 and a.y0 < b.y1 - 1 and b.y0 < a.y1 - 1


def _panels(fig):
    return [ax for ax in fig.axes if ax.get_legend() is not None or ax.lines]


def _legend_labels(ax) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def _line(ax, prefix: str):
    return next(ln for ln in ax.lines if ln.get_label().startswith(prefix))


# ---------------------------------------------------------------------------------- drift plot of a log
@pytest.mark.parametrize("size", [None, (800, 600)])
def test_titles_and_legends_never_cover_the_data(log, size):
    fig = drift_figure(log, size=size)
    r = _drawn(fig)
    panels = _panels(fig)
    assert len(panels) == 3
    sup = fig._suptitle.get_window_extent(r)
    width, height = fig.bbox.width, fig.bbox.height
    for ax in panels:
        box = ax.get_window_extent(r)
        title = ax.title.get_window_extent(r)
        legend = ax.get_legend().get_window_extent(r)
        assert sup.y0 >= box.y1 and sup.y0 >= title.y1 - 1, "the figure title overprints a panel"
        assert not _overlap(legend, box), "the legend covers the curves"
        assert legend.x1 <= width + 1 and legend.y0 >= -1 and title.x1 <= width + 1, "clipped"
        for other in panels:
            if other is not ax:
                assert not _overlap(title, other.get_window_extent(r))
                assert not _overlap(legend, other.get_window_extent(r))
    assert sup.y1 <= height + 1


def test_the_judged_horizon_is_inside_the_axes(log):
    fig = drift_figure(log)
    for ax, case in zip(_panels(fig), log):
        line = _line(ax, "judged horizon")
        x = line.get_xdata()[0]
        lo, hi = ax.get_xlim()
        assert x == pytest.approx(case.horizon) and lo < x < hi - 0.02 * (hi - lo)
        assert "the whole run" in line.get_label()  # these cases are judged over their whole run


def test_axis_labels_say_rad_or_m_per_joint_type(log):
    fig = drift_figure(log)
    labels = {case.name: ax.get_ylabel() for ax, case in zip(_panels(fig), log)}
    assert labels["hang"].endswith("[rad]") and labels["reach"].endswith("[rad]")
    assert "m: lift" in labels["slide lift"] and "rad: wrist" in labels["slide lift"]
    assert "m" not in labels["hang"].split("[")[1] and "rad | m" not in labels["reach"]
    legend = _legend_labels(_panels(fig)[2])
    assert any(t.startswith("lift [m]") for t in legend) and any(t.startswith("wrist [rad]") for t in legend)


def test_curves_on_the_bottom_line_stay_visible_and_say_so(log):
    """'reach': tau_eq holds exactly (both joints' drift exactly 0), the claim drifts. The two zero curves lie on
    one line: the second gets markers at other samples, and the legend says both are exactly 0."""
    ax = _panels(drift_figure(log))[1]
    zero = [ln for ln in ax.lines if "exactly 0" in ln.get_label()]
    assert [ln.get_label().split(" [")[0] for ln in zero] == ["shoulder", "elbow"]
    assert all("tau_eq" in ln.get_label() and "bottom line" in ln.get_label() for ln in zero)
    a, b = zero
    assert np.array_equal(a.get_ydata(), b.get_ydata())
    assert a.get_marker() in ("None", None, "") and b.get_marker() not in ("None", None, "")
    lo, hi = ax.get_ylim()
    assert lo < a.get_ydata()[0] < hi  # on the bottom line, inside the axes
    moving = [ln for ln in ax.lines if "claimed" in ln.get_label()]
    assert len(moving) == 2 and all("exactly 0" not in ln.get_label() and ln.get_marker() in ("None", None, "")
                                    for ln in moving)


def _panel_of(curves, *, horizon=1.0, t_end=1.0):
    fig = new_figure(800, 300)
    ax = fig.add_subplot()
    draw_panel(ax, Panel("t", tuple(curves), 1e-6, horizon, t_end))
    return fig, ax


def test_identical_curves_are_told_apart_and_different_ones_are_not_marked():
    t = np.linspace(0, 1, 41)
    d = 1e-7 * t**2
    same = [Curve("a", "rad", "tau_eq", t, d, "C0"), Curve("b", "rad", "tau_eq", t, d.copy(), "C1"),
            Curve("c", "m", "claim", t, d.copy(), "C2", dashed=True)]
    _, ax = _panel_of(same)
    labels = [ln.get_label() for ln in ax.lines[:3]]
    assert labels[0] == "a [rad], tau_eq"
    assert labels[1].endswith("= a, tau_eq") and labels[2].endswith("= a, tau_eq")
    marks = [ln.get_marker() for ln in ax.lines[:3]]
    assert marks[0] in ("None", None, "") and marks[1] != marks[2] and "None" not in marks[1:]
    assert ax.lines[1].get_markevery() != ax.lines[2].get_markevery()  # markers at other samples
    # negative control: curves that differ anywhere are drawn plainly
    other = [Curve("a", "rad", "tau_eq", t, d, "C0"), Curve("b", "rad", "tau_eq", t, d * (1 + 1e-9), "C1")]
    _, ax = _panel_of(other)
    assert all("=" not in ln.get_label() and ln.get_marker() in ("None", None, "") for ln in ax.lines[:2])


def test_a_short_horizon_is_drawn_and_the_rest_shaded():
    t = np.linspace(0, 4, 81)
    _, ax = _panel_of([Curve("a", "rad", "tau_eq", t, 1e-9 * np.exp(t), "C0")], horizon=1.5, t_end=4.0)
    line = _line(ax, "judged horizon")
    assert "whole run" not in line.get_label() and line.get_xdata()[0] == 1.5
    assert any(p.get_label().startswith("not judged") for p in ax.patches)


def test_report_drift_plot_legend_below_the_axes(tmp_path):
    """The report's one-case plot (480 x 360 px): legend under the axes, inside the picture."""
    from eqcheck.report.plots import result_panel
    from eqcheck.sim.check import check_scenario

    sc = load_scenario(REPO / "models" / "scenarios" / "seed_report.toml")
    r = next(x for x in check_scenario(sc) if x.case.name == "ex2-p3")  # a P-R arm: m and rad
    fig = new_figure(480, 360)
    ax = fig.add_subplot()
    panel = result_panel(r)
    draw_panel(ax, panel, legend="below", fontsize=6.5)
    rd = _drawn(fig)
    box, legend = ax.get_window_extent(rd), ax.get_legend().get_window_extent(rd)
    assert legend.y1 <= box.y0 and legend.x0 >= -1 and legend.x1 <= 481
    assert "m: joint1" in ax.get_ylabel() and "rad: joint2" in ax.get_ylabel()
    # every curve of ex2-p3 (the exact claim holds) lies on the bottom line; all four are told apart
    labels = [ln.get_label() for ln in ax.lines if "bottom line" in ln.get_label()]
    assert len(labels) == 4
    assert len({ln.get_marker() for ln in ax.lines[:4]}) == 4


# ---------------------------------------------------------------------------------- sweep map
def _sweep(model, ranges, *, payload=None):
    from eqcheck.analysis.sweep import Payload, make_spec, sweep
    from eqcheck.analysis.wrench import resolve_load
    from eqcheck.models.mjcf import load_arm

    arm = load_arm(model)
    pl = None
    if payload:
        body, point, masses = payload
        ld = resolve_load(arm, body_or_part=body, point=point, force=(0.0, 0.0, 0.0))
        pl = Payload(ld.body, ld.point, masses, body)
    spec = make_spec(arm, ranges, samples=None, seed=0, loads=(), payload=pl)
    return sweep(arm, spec, threads=1)


@pytest.fixture(scope="module")
def rated_model(tmp_path_factory):
    from arms import rated_rr

    p = tmp_path_factory.mktemp("rated") / "rated.toml"
    p.write_text(textwrap.dedent(rated_rr(gear1=2, rating1=750, rating2=5000, name="rated_rr")))
    return p


def test_a_constant_joint_shows_its_value_not_a_flat_map():
    """The P-R arm's slider is horizontal and gravity -y: tau1 = 0 in every pose. Its panel has no colour
    map and no colour bar, and says the value; the revolute joint's panel has both (negative control)."""
    deg = np.pi / 180
    res = _sweep(REPO / "models" / "seed_arm_pr.toml", {"joint1": (0.0, 0.2, 0.02), "joint2": (-90 * deg, 90 * deg,
                                                                                               10 * deg)},
                 payload=("link2", (0.5, 0, 0), (0.0, 0.1, 0.2)))
    assert np.abs(res.tau[..., 0]).max() == 0.0
    fig = map_figure(res)
    _drawn(fig)
    slider, hinge = fig.axes[0], fig.axes[1]
    assert not slider.collections and any("in every pose" in t.get_text() for t in slider.texts)
    assert hinge.collections  # the heat map
    colorbars = [ax for ax in fig.axes if ax not in (slider, hinge)]
    assert len(colorbars) == 1  # the hinge's only
    assert slider.get_xlabel() == "joint2 [deg]" and slider.get_ylabel() == "joint1 [m]"
    assert "worst case over the 3 payloads" in fig._suptitle.get_text()


def test_zero_headroom_contour_has_a_legend_entry(rated_model):
    deg = np.pi / 180
    res = _sweep(rated_model, {"j1": (0.0, 180 * deg, 5 * deg), "j2": (-90 * deg, 90 * deg, 5 * deg)},
                 payload=("link2", (0.3, 0, 0), (0.0, 0.25, 0.5)))
    fig = map_figure(res)
    r = _drawn(fig)
    j1, j2 = fig.axes[0], fig.axes[1]
    assert any("zero headroom" in t for t in _legend_labels(j1))
    assert not any("zero headroom" in t for t in _legend_labels(j2))  # j2 has headroom everywhere: no contour
    for ax in (j1, j2):
        assert not _overlap(ax.get_legend().get_window_extent(r), ax.get_window_extent(r))
    assert "worst case over the 3 payloads (0 to 0.5 kg)" in fig._suptitle.get_text()
    # one colour scale per meaning: zero headroom is the middle of the colour map on every rated panel
    for ax in (j1, j2):
        norm = ax.collections[0].norm
        assert norm(0.0) == pytest.approx(0.5)


def test_sweep_table_gives_q_in_the_units_of_the_map(rated_model, tmp_path, capsys):
    """--angle-unit rad: the map's axes are in deg, and so are the table's poses (j2's worst at
    q = (55, -55) deg, not (0.9599, -0.9599))."""
    assert main(["sweep", str(rated_model), "--grid", "j1=0:180:5deg", "--grid", "j2=-90:90:5deg", "--verify", "0",
                 "--angle-unit", "rad", "--length-unit", "m", "-o", str(tmp_path)]) == 1  # j1 beyond its capacity
    out = capsys.readouterr().out
    assert "q in deg / m (as on the map's axes)" in out
    row = next(ln for ln in out.splitlines() if ln.startswith("j2 "))
    assert "[55, -55]" in row, row
    assert "0.9599" not in out


def test_sweep_help_lists_the_units_it_accepts():
    from eqcheck.cli.sweep import HELP
    from eqcheck.models import units

    line = next(ln for ln in HELP.splitlines() if ln.strip().startswith("UNIT:"))
    m = re.match(r"\s*UNIT: (.*) \(revolute\), (.*) \(prismatic\)", line)
    assert m, line
    assert set(m.group(1).split(" | ")) == set(units.ANGLE)
    assert set(m.group(2).split(" | ")) == set(units.LENGTH)


# ---------------------------------------------------------------------------------- layouts without an engine
@pytest.fixture(scope="module")
def shipped_results():
    from eqcheck.sim.check import check_scenario

    out = []
    for f in sorted((REPO / "models" / "scenarios").glob("*.toml")):
        out += [r for r in check_scenario(load_scenario(f)) if r.analytic is not None]
    return out


def _inside(box, width, height) -> bool:
    return box.x0 >= -0.5 and box.y0 >= -0.5 and box.x1 <= width + 0.5 and box.y1 <= height + 0.5


def test_report_drift_plots_keep_their_layout_without_a_layout_engine(shipped_results, tmp_path):
    """Every drift plot of the shipped report, drawn on ONE reused figure placed by fit_axes (no constrained
    layout): the legend under the x labels and inside the picture, the title above the axes, the y labels
    inside, nothing over the data; and each picture is pixel for pixel the one a fresh figure gives."""
    from PIL import Image

    from eqcheck.report.plots import DriftPlots, drift_plot

    plots = DriftPlots(480, 360)
    for k, r in enumerate(shipped_results):
        path = plots.save(r, tmp_path / f"reused{k}.png")
        fig, ax = plots.fig, plots.ax
        assert fig.get_layout_engine() is None, r.case.name
        rd = _drawn(fig)
        box, legend = ax.get_window_extent(rd), ax.get_legend().get_window_extent(rd)
        xlabels, ylabels = ax.xaxis.get_tightbbox(rd), ax.yaxis.get_tightbbox(rd)
        title = ax.title.get_window_extent(rd)
        assert legend.y1 <= xlabels.y0 and legend.y1 <= box.y0, r.case.name  # under the axes and its x labels
        assert title.y0 >= box.y1 - 1 and ylabels.x1 <= box.x0 + 1
        for part in (legend, xlabels, ylabels, title):
            assert _inside(part, 480, 360), (r.case.name, part)
        assert ax.get_ylabel().startswith("|q(t)") and "horizon" in " ".join(_legend_labels(ax))
        fresh = drift_plot(r, tmp_path / f"fresh{k}.png")
        assert np.array_equal(np.asarray(Image.open(path).convert("RGB")), np.asarray(Image.open(fresh).convert("RGB")))


def test_fit_axes_says_when_the_decorations_cannot_fit():
    """Negative control: a cell too small for the labels is refused (the caller then uses constrained layout)."""
    from eqcheck.report.plots import fit_axes

    fig = new_figure(480, 360, layout=None)
    ax = fig.add_axes((0.1, 0.1, 0.8, 0.8))
    ax.set_xlabel("x label")
    ax.set_ylabel("y label")
    ax.set_title("a title")
    assert fit_axes(ax)
    assert not fit_axes(ax, (0, 0, 60, 50))


def test_sweep_map_fit_layout_keeps_every_panel_in_its_place(rated_model):
    """The map laid out by fit_axes: every panel with its title, labels, colour bar and legend inside the figure
    and under the figure title, no two panels' decorations overlapping, legends under their axes."""
    from matplotlib.transforms import Bbox

    from eqcheck.analysis.sweep import make_spec, sweep
    from eqcheck.models.mjcf import load_arm

    deg = np.pi / 180
    arm = load_arm(REPO / "models" / "seed_arm_rr.toml")
    maps = {
        "heat": _sweep(rated_model, {"j1": (0.0, 180 * deg, 5 * deg), "j2": (-90 * deg, 90 * deg, 5 * deg)},
                       payload=("link2", (0.3, 0, 0), (0.0, 0.25, 0.5))),
        "constant": _sweep(REPO / "models" / "seed_arm_pr.toml", {"joint1": (0.0, 0.2, 0.02),
                                                                   "joint2": (-90 * deg, 90 * deg, 10 * deg)}),
        "curve": _sweep(rated_model, {"j1": (0.0, 180 * deg, 5 * deg)}),
        "histograms": sweep(arm, make_spec(arm, samples=5000, seed=1), threads=1),
    }
    for name, res in maps.items():
        fig = map_figure(res)
        assert fig.get_layout_engine() is None, name
        r = _drawn(fig)
        w, h = fig.bbox.width, fig.bbox.height
        sup = fig._suptitle.get_window_extent(r)
        panels = [ax for ax in fig.axes if ax.get_title()]
        bars = [ax for ax in fig.axes if not ax.get_title()]
        assert len(panels) == len(res.joint_names)
        boxes = []
        for ax in panels:
            mine = [b for b in bars if abs(b.get_position().y0 - ax.get_position().y0) < 1e-9
                    and b.get_position().x0 > ax.get_position().x1]
            box = Bbox.union([ax.get_tightbbox(r)] + [b.get_tightbbox(r) for b in mine])
            assert _inside(box, w, h) and box.y1 <= sup.y0 + 0.5, name
            if ax.get_legend() is not None and name in ("heat", "curve"):
                assert ax.get_legend().get_window_extent(r).y1 <= ax.xaxis.get_tightbbox(r).y0, name
            for b in mine:
                assert b.get_window_extent(r).x0 >= ax.get_window_extent(r).x1  # the bar beside, not on, the map
            boxes.append(box)
        for i, a in enumerate(boxes):
            assert not any(_overlap(a, b) for b in boxes[i + 1:]), name
        assert _inside(sup, w, h)


def test_the_map_drawn_from_its_arrays_is_the_same_picture(rated_model, tmp_path):
    """MapData survives its trip to the drawing child (an .npz read with allow_pickle=False): the same PNG."""
    import io

    from eqcheck.report.plots import MapData, plot_map

    deg = np.pi / 180
    res = _sweep(rated_model, {"j1": (0.0, 180 * deg, 5 * deg), "j2": (-90 * deg, 90 * deg, 5 * deg)},
                 payload=("link2", (0.3, 0, 0), (0.0, 0.25, 0.5)))
    buf = io.BytesIO()
    np.savez(buf, **MapData.of(res).to_arrays())
    with np.load(io.BytesIO(buf.getvalue()), allow_pickle=False) as a:
        back = MapData.from_arrays(a)
    a = plot_map(res, tmp_path / "a.png")
    b = plot_map(back, tmp_path / "b.png")
    assert a.read_bytes() == b.read_bytes()


def test_log_tick_labels_in_plain_text_are_the_numbers():
    from eqcheck.report.plots import PlainLogFormatter, _plain

    sup = str.maketrans("\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b", "0123456789-")
    fig = new_figure(300, 300, layout=None)
    ax = fig.add_subplot()
    ax.set_yscale("log")
    ax.set_ylim(1e-13, 1e-4)
    f = PlainLogFormatter()
    f.set_axis(ax.yaxis)
    f.set_locs(ax.yaxis.get_majorticklocs())
    for x in (1e-12, 1e-6, 1.0, 1e3):
        text = f(x)
        assert "$" not in text and float("1e" + text[2:].translate(sup)) == x
    assert _plain(r"$\mathdefault{5\times10^{-7}}$") == "5\u00d710\u207b\u2077"
    assert _plain(r"$\mathdefault{\alpha}$") == r"$\mathdefault{\alpha}$"  # anything else stays as it was

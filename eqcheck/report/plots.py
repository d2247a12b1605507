"""Figures (matplotlib, Agg backend: no display needed): drift plots of a log, sweep headroom maps.

`plot_drift(log, "drift.png")`: one panel per case, |q(t) - q0| of every joint
against simulated time (log scale when the drift spans decades), the analytic
run solid and the claimed run dashed, the tolerance as a horizontal line and the
judged horizon marked (the time after it shaded: not judged).
`plot_map(result, "sweep.png")`: the headroom map of a workspace sweep.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from eqcheck.models.arm import PRISMATIC

from . import words
from .format import DRIFT_FLOOR_SHARE, fg, printable

if TYPE_CHECKING:
    from eqcheck.analysis.drift_log import Log

DEFAULT_WIDTH = 1100  # px
PANEL_HEIGHT = 340  # px per case
EXTRA_HEIGHT = 90  # px: figure title and margins


def default_size(ncases: int) -> tuple[int, int]:
    """(width, height) in pixels of the plot of ``ncases`` panels."""
    return DEFAULT_WIDTH, PANEL_HEIGHT * max(ncases, 1) + EXTRA_HEIGHT


def new_figure(width: int, height: int, *, dpi: int = 100, layout: str | None = "constrained"):
    """A matplotlib Figure of ``width`` x ``height`` pixels on the Agg canvas (no display), constrained layout:
    titles, labels and legends outside the axes get room of their own instead of overprinting.

    ``layout=None``: no layout engine; the caller places its axes (`fit_axes`: the same room for the
    decorations, measured once instead of at every draw, and one draw per picture instead of two)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout=layout)
    FigureCanvasAgg(fig)
    return fig


LEGEND_GAP = 5.0  # px between the x axis' labels and a legend placed below them


def fit_axes(ax, cell=None, *, pad: float = 4.0, legend_below: bool = False, passes: int = 3,
             companions=(), stable: bool = False) -> bool:
    """Place ``ax`` so that everything drawn around it (tick labels, axis labels, title, legend) lies inside
    ``cell`` (x0, y0, x1, y1 in figure pixels, default the whole figure), ``pad`` pixels in: what constrained
    layout guarantees for one axes, measured from the artists themselves (their extents in this renderer), the
    axes' edges on whole pixels.

    ``legend_below``: the axes' legend hangs under everything else (its x axis' tick labels and label),
    `LEGEND_GAP` px lower, centred under the axes: never on the data. Measures again after a move until nothing
    moves (ticks can change with the axes' size), at most ``passes`` times. ``companions``: (axes, gap, width)
    placed at the right of ``ax``, as high as it, ``gap`` px away and ``width`` px wide (a colour bar), their
    decorations inside the cell too. ``stable``: the caller's ticks do not depend on the axes' size (fixed
    locators), so the decorations measured once are those of the placed axes: placed without measuring again.
    Returns False when the decorations cannot fit (the axes would all but vanish): the caller lays it out
    another way."""
    from matplotlib.transforms import offset_copy

    fig = ax.figure
    r = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    x0, y0, x1, y1 = cell if cell is not None else (0.0, 0.0, W, H)
    legend = ax.get_legend() if legend_below else None
    if legend is not None:
        legend.set_in_layout(False)  # measured on its own: it goes under the rest
        legend.set_loc("upper center")
    from matplotlib.transforms import Bbox

    for k in range(max(passes, 1) + 1):
        a = ax.bbox
        for cax, gap, wide in companions:
            cax.set_position([(a.x1 + gap) / W, a.y0 / H, wide / W, a.height / H])
        b = Bbox.union([ax.get_tightbbox(r)] + [cax.get_tightbbox(r) for cax, _, _ in companions])
        drop = 0.0
        if legend is not None:
            under = a.y0 - b.y0 + LEGEND_GAP  # from the axes' bottom to the legend's top, px
            legend.set_bbox_to_anchor((0.5, 0.0), transform=offset_copy(ax.transAxes, fig=fig, x=0.0, y=-under,
                                                                          units="dots"))
            lb = legend.get_window_extent(r)
            drop = LEGEND_GAP + lb.height
            if lb.width > x1 - x0 - 2 * pad:
                return False
        left, right = round(x0 + pad + (a.x0 - b.x0)), round(x1 - pad - (b.x1 - a.x1))
        bottom, top = round(y0 + pad + drop + (a.y0 - b.y0)), round(y1 - pad - (b.y1 - a.y1))
        if right - left < 0.2 * (x1 - x0) or top - bottom < 0.2 * (y1 - y0):
            return False
        if max(abs(left - a.x0), abs(right - a.x1), abs(bottom - a.y0), abs(top - a.y1)) < 0.5:
            return True
        if k == passes:
            return False
        ax.set_position([left / W, bottom / H, (right - left) / W, (top - bottom) / H])
        if stable:
            for cax, gap, wide in companions:
                cax.set_position([(right + gap) / W, bottom / H, wide / W, (top - bottom) / H])
            return True
    return False


class DriftPlots:
    """The report's drift plots (`drift_plot`), drawn one after another on ONE figure and axes: the axes' ticks
    (matplotlib builds a tick from many objects) and the canvas are made once, each plot's curves, lines,
    legend, limits and texts replaced, the axes placed by `fit_axes` from where the last plot left them.
    The pictures are those of `drift_plot` on a fresh figure (tests/test_plots.py)."""

    def __init__(self, width: int = 480, height: int = 360, *, dpi: int = 100):
        self.width, self.height, self.dpi = width, height, dpi
        self.fig = self.ax = None

    def _axes(self):
        if self.fig is None:
            self.fig = new_figure(self.width, self.height, dpi=self.dpi, layout=None)
            self.ax = self.fig.add_axes((0.12, 0.45, 0.84, 0.48))
            return self.ax
        ax = self.ax
        for artist in (*ax.lines, *ax.patches, *ax.collections, *ax.texts, *ax.images):
            artist.remove()
        if ax.get_legend() is not None:
            ax.get_legend().remove()
        ax.set_autoscale_on(True)
        ax.relim()
        return ax

    def save(self, result, out, *, title: str = "") -> Path:
        """Draw the drift plot of ``result`` and write it to ``out`` (a palette PNG). Returns the path."""
        import matplotlib

        with matplotlib.rc_context({"text.hinting": TEXT_HINTING}):  # measured and drawn alike
            return self._save(result, out, title=title)

    def _save(self, result, out, *, title: str) -> Path:
        ax = self._axes()
        draw_panel(ax, result_panel(result, title=title), legend="below", fontsize=6.5)
        size_free_ticks(ax)
        fig = self.fig
        # ticks that do not depend on the axes' size: the decorations are measured once, the axes placed in one go
        if not fit_axes(ax, legend_below=True, stable=True):  # decorations too large for a fixed place: a figure
            self.fig = self.ax = None
            legend = ax.get_legend()
            legend.set_in_layout(True)
            legend.set_bbox_to_anchor((0.5, -0.2), transform=ax.transAxes)
            fig.set_layout_engine("constrained")
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        return save_figure(fig, out, dpi=self.dpi, palette=256)  # a palette PNG is a fraction of the size


DRIFT_TIME_BINS = 5  # at most this many intervals between the time ticks of a report's drift plot (0, 0.5, .. 2 s)
DRIFT_LINEAR_BINS = 6  # ... between the ticks of a linear drift axis
DRIFT_LOG_TICKS = 11  # at most this many decades labelled on a logarithmic drift axis (what 'auto' gave at 480x360)


def size_free_ticks(ax) -> None:
    """Tick locators of a drift panel that do not depend on the axes' size (matplotlib's 'auto' ones count the room
    for labels), so that `fit_axes` can place the axes from one measurement (``stable=True``)."""
    from matplotlib.ticker import LogLocator, MaxNLocator, NullLocator

    steps = [1, 2, 2.5, 5, 10]
    ax.xaxis.set_major_locator(MaxNLocator(nbins=DRIFT_TIME_BINS, steps=steps))
    if ax.get_yscale() == "log":
        ax.yaxis.set_major_locator(LogLocator(numticks=DRIFT_LOG_TICKS))
        if not isinstance(ax.yaxis.get_minor_locator(), NullLocator):
            ax.yaxis.set_minor_locator(LogLocator(subs="auto", numticks=DRIFT_LOG_TICKS))
    else:
        ax.yaxis.set_major_locator(MaxNLocator(nbins=DRIFT_LINEAR_BINS, steps=steps))


# FreeType's hinting off for the report's plots: matplotlib 3.11 renders text glyph by glyph, and a hinted glyph
# costs twice an unhinted one (text was ~3/4 of a drift plot's drawing); the letters are as legible at this size
TEXT_HINTING = "no_hinting"
DRAW_CEILING = 1e100  # rad | m: drifts beyond it (a run that diverged) are drawn at it
MINOR_DECADES = 6  # a log axis spanning more decades has no minor ticks (matplotlib drops them above 10)


def save_figure(fig, path, *, dpi: int, palette: int | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically, in the format of its suffix (png, pdf, svg).

    ``palette``: quantise a PNG to that many colours (flat-colour figures shrink to a
    fraction); the file appears only when complete (`eqcheck.models.outfile`).
    """
    import io

    from eqcheck.models.outfile import check_output_file, write_atomic

    path = check_output_file(path)
    fmt = path.suffix.lower().lstrip(".") or "png"
    data = None
    if palette and fmt == "png":
        data = palette_png(fig, dpi=dpi, colors=palette)
    if data is None:
        buf = io.BytesIO()
        fig.savefig(buf, dpi=dpi, format=fmt)
        data = buf.getvalue()
    return write_atomic(path, data)


def palette_png(fig, *, dpi: int, colors: int) -> bytes | None:
    """``fig`` drawn at ``dpi`` and written as a PNG of at most ``colors`` colours (`eqcheck.report.palette`:
    octree buckets coloured by their pixels' mean), straight from the canvas' pixels (the same pixels savefig
    would write; no PNG encoded and decoded on the way); None without Pillow or when it fails (the caller writes
    the full-colour PNG)."""
    try:
        import numpy as np

        from .palette import png_bytes

        if fig.dpi != dpi:
            fig.set_dpi(dpi)
        fig.canvas.draw()
        return png_bytes(np.asarray(fig.canvas.buffer_rgba())[:, :, :3], colors=colors)
    except Exception:  # no Pillow, or it failed: keep the full-colour PNG
        return None


def joint_unit(kind: str) -> str:
    """The unit of a joint's q and drift: 'm' (prismatic) or 'rad' (revolute)."""
    return "m" if kind == PRISMATIC else "rad"


_MATHTEXT = re.compile(r"\$\\mathdefault\{(.*)\}\$")
_POWER = re.compile(r"\^\{([-+]?[0-9.]+)\}")
_SUPERSCRIPT = str.maketrans("0123456789-+.", "\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079\u207b\u207a\u00b7")


def _plain(label: str) -> str:
    """A log tick label of matplotlib's (mathtext: ``$\\mathdefault{10^{-6}}$``) as plain text (10\u207b\u2076): no
    mathtext parser per label; anything else is returned as it was."""
    m = _MATHTEXT.fullmatch(label)
    if not m:
        return label
    inner = _POWER.sub(lambda p: p.group(1).translate(_SUPERSCRIPT), m.group(1).replace("\\times", "\u00d7"))
    if any(c in inner for c in "\\{}^$_"):
        return label
    return inner[:1].replace("-", "\u2212") + inner[1:]


def _log_formatter_class():
    from matplotlib.ticker import LogFormatterSciNotation

    class _PlainLog(LogFormatterSciNotation):
        """matplotlib's log-axis labels (the same ticks labelled, the same values) in plain text."""

        def __call__(self, x, pos=None):
            return _plain(super().__call__(x, pos))

    return _PlainLog


def PlainLogFormatter():  # noqa: N802 - a class made on first use (matplotlib is imported only when drawing)
    """A `matplotlib.ticker.LogFormatterSciNotation` whose labels are plain text (10\u207b\u2076, 5\u00d710\u207b\u2077)."""
    global _PLAIN_LOG
    if _PLAIN_LOG is None:
        _PLAIN_LOG = _log_formatter_class()
    return _PLAIN_LOG()


_PLAIN_LOG = None


# -- drift panels (one per case), shared by `eqcheck plot` and the report ----------------------------
MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")  # for curves drawn on top of an identical one


@dataclass(frozen=True, eq=False)
class Curve:
    """One joint's |q(t) - q0| in one run: ``time`` (n,) s, ``absd`` (n,) rad (revolute) or m (prismatic)."""

    joint: str
    unit: str  # "rad" | "m"
    run: str  # the run's name in the legend ("analytic tau_eq", "claim", ...)
    time: np.ndarray
    absd: np.ndarray
    color: object
    dashed: bool = False


@dataclass(frozen=True, eq=False)
class Panel:
    """A drift panel: its curves, the tolerance (rad|m), the judged horizon and the run's end (s).

    ``floor``: a |drift| at or below it is drawn on the panel's bottom line (0: exact zeros only; the report
    uses a floor far below the tolerance so that its pictures do not depend on round-off)."""

    title: str
    curves: tuple
    tolerance: float
    horizon: float | None
    t_end: float
    floor: float = 0.0


def _unit_text(curves) -> str:
    """'rad', 'm', or 'rad (joint1, joint2); m (slide)' when a panel mixes joint kinds."""
    by_unit: dict = {}
    for c in curves:
        by_unit.setdefault(c.unit, [])
        if c.joint not in by_unit[c.unit]:
            by_unit[c.unit].append(c.joint)
    if len(by_unit) <= 1:
        return next(iter(by_unit), "rad")
    return "; ".join(f"{u}: {', '.join(js)}" for u, js in by_unit.items())


def draw_panel(ax, panel: Panel, *, legend: str = "right", fontsize: float = 8) -> None:
    """Draw one drift panel on ``ax``; the legend sits outside the axes ("right" or "below"), never on the data.

    Log scale when the drift spans decades; values at or below ``panel.floor`` (exact zeros by default) lie on
    the bottom line and say so in the legend; a curve identical to one drawn before it gets markers of its
    own (at other samples) and its legend entry names the curve it coincides with."""
    tol = panel.tolerance
    # a diverged run's drift can reach float64's range, where log-axis limits and ticks overflow: cap what is drawn
    ys = [np.where(np.isfinite(c.absd), np.minimum(c.absd, DRAW_CEILING), np.nan) for c in panel.curves]
    pos = np.concatenate([y[np.isfinite(y) & (y > panel.floor)] for y in ys] + [np.zeros(0)])
    with np.errstate(over="ignore", divide="ignore"):
        use_log = bool(pos.size > 0 and (pos.max() / max(pos.min(), 1e-300) > 100 or tol / pos.max() > 100
                                         or pos.max() / tol > 100))
    if use_log or panel.floor > 0:
        lo = min(float(pos.min()) if pos.size else tol, tol)
        hi = max(float(pos.max()) if pos.size else tol, tol)
        bottom = panel.floor if panel.floor > 0 else lo / 10
        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(PlainLogFormatter())
        if math.log10(hi * 5) - math.log10(bottom / 3) > MINOR_DECADES:  # a comb of marks too close to read
            from matplotlib.ticker import NullLocator

            ax.yaxis.set_minor_locator(NullLocator())
        ax.set_ylim(bottom / 3, hi * 5)
    else:
        bottom = 0.0
        top = max(tol, float(pos.max()) if pos.size else 0.0) * 1.15
        ax.set_yscale("linear")  # (an axes used before may be logarithmic)
        ax.set_ylim(-0.04 * top, top)
    ys = [np.where(np.isnan(y) | (y > panel.floor), y, bottom) for y in ys]
    groups: list = []  # [index of the first curve, members]
    for i, (c, y) in enumerate(zip(panel.curves, ys)):
        for g in groups:
            first = panel.curves[g[0]]
            if np.array_equal(first.time, c.time) and np.array_equal(ys[g[0]], y, equal_nan=True):
                g.append(i)
                break
        else:
            groups.append([i])
    floor_text = "exactly 0" if panel.floor <= 0 else f"< {fg(panel.floor, 1)}"
    for g in groups:
        for k, i in enumerate(g):
            c, y = panel.curves[i], ys[i]
            label = f"{c.joint} [{c.unit}], {c.run}"
            on_bottom = bool(np.all(np.isnan(y) | (y == bottom))) and np.any(y == bottom)
            if on_bottom:
                label += f": {floor_text} (bottom line)"
            elif np.any(y >= DRAW_CEILING):
                label += f" (beyond {DRAW_CEILING:.0e} drawn at it)"
            elif k:
                first = panel.curves[g[0]]
                label += f" = {first.joint}, {first.run}"
            style = {"ls": "--" if c.dashed else "-", "lw": 1.4 if k == 0 else 1.0}
            if k:
                step = max(2, len(y) // 8)
                style.update(marker=MARKERS[(k - 1) % len(MARKERS)], markevery=(k * step // len(g), step), ms=5,
                             mfc="none", mew=1.2)
            ax.plot(c.time, y, color=c.color, label=label, **style)
    unit = _unit_text(panel.curves)
    ax.axhline(tol, color="black", ls=":", lw=1.6, label=f"tolerance {tol:.3g} " + (unit if ";" not in unit else
                                                                                      "rad | m"))
    t_end = panel.t_end
    if t_end > 0:
        ax.set_xlim(0, t_end * 1.04)  # a little room: a horizon at the run's end stays visible
    hz = panel.horizon
    if hz is not None:
        whole = hz >= t_end - 1e-12
        ax.axvline(hz, color="0.35", ls="-.", lw=1.2,
                   label=f"judged horizon {hz:.4g} s" + (" (the whole run)" if whole else ""))
        if not whole:
            ax.axvspan(hz, t_end, color="0.85", alpha=0.6, lw=0, label="not judged (round-off amplified)")
    ax.set_title(printable(panel.title), fontsize=fontsize + 2.5, loc="left", y=1.0)  # above the axes
    ax.set_xlabel("simulated time t [s]", fontsize=fontsize + 1)
    ax.set_ylabel(f"|q(t) \u2212 q0| [{unit}]", fontsize=fontsize + 1)
    ax.tick_params(labelsize=fontsize)
    ax.grid(True, which="major", alpha=0.3)
    if legend == "below":
        longest = max(len(lb) for lb in ax.get_legend_handles_labels()[1])
        ax.legend(fontsize=fontsize, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2 if longest <= 36 else 1,
                  framealpha=0.9, borderaxespad=0)
    else:
        ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0), framealpha=0.9, borderaxespad=0)


def log_panel(case) -> Panel:
    """The drift panel of one case of a log (`analysis.drift_log.CaseLog`)."""
    import matplotlib

    colors = matplotlib.colormaps["tab10"].colors
    curves = []
    for label, run_name, dashed in (("analytic", "tau_eq", False), ("claimed", "claimed", True)):
        run = case.runs.get(label)
        if run is None or run.drift.size == 0:
            continue
        absd = np.abs(run.drift)
        for j, (name, kind) in enumerate(zip(case.joints, case.joint_types)):
            curves.append(Curve(name, joint_unit(kind), run_name, run.time, absd[:, j], colors[j % len(colors)],
                                dashed))
    t_end = case.duration
    if case.analytic is not None and case.analytic.time.size:
        t_end = float(case.analytic.time[-1])
    from eqcheck.analysis.drift_analysis import stability

    st = stability(case.M, case.K_simulated) if case.nq else None
    title = f"case {case.name}: {words.verdict(case.passed)}"
    if st is not None:
        title += ", " + words.stability(st.kind, st.growth_rate)
    if case.claimed is not None:
        title += ";\nthe claim " + words.claim_in_mujoco(case.claimed.passed)
    return Panel(title, tuple(curves), case.tolerance, case.horizon, t_end)


def drift_figure(log: Log, *, cases=None, size: tuple[int, int] | None = None, dpi: int = 100):
    """The drift figure of ``log`` (or of the named ``cases``): one panel per case (a matplotlib Figure)."""
    selected = [log[c] for c in cases] if cases else list(log)
    if not selected:
        raise ValueError("no case to plot")
    w, h = size or default_size(len(selected))
    fig = new_figure(w, h, dpi=dpi)
    axes = fig.subplots(len(selected), 1, squeeze=False)[:, 0]
    for ax, case in zip(axes, selected):
        draw_panel(ax, log_panel(case))
    fig.suptitle(f"Drift from the holding pose - {Path(log.path).name}", fontsize=12)
    return fig


def plot_drift(log: Log, output, *, cases=None, size: tuple[int, int] | None = None, dpi: int = 100) -> Path:
    """Write the drift plot of ``log`` (or of the named ``cases``) to ``output`` (PNG, PDF or SVG by its suffix).

    ``size``: (width, height) in pixels, default `default_size`. Returns the path.
    """
    fig = drift_figure(log, cases=cases, size=size, dpi=dpi)
    return save_figure(fig, output, dpi=dpi)


# -- sweep headroom map ---------------------------------------------------------------
def _display(kind: str, angle_unit: str, length_unit: str) -> tuple[float, str]:
    from eqcheck.models import units

    if kind == PRISMATIC:
        return units.LENGTH[length_unit], length_unit
    return units.ANGLE[angle_unit], angle_unit


CONSTANT_REL = 1e-9  # a joint whose map varies by less than this share of the sweep's largest |tau| is constant


def sweep_size(npose: int, npayload: int) -> str:
    """'1369 poses x 6 payloads', '37 poses x 1 payload'."""
    return f"{npose} pose{'s' * (npose != 1)} x {npayload} payload{'s' * (npayload != 1)}"


def _cell_edges(v) -> tuple[float, float]:
    """The extent of a heat map's cells centred on the grid values ``v`` (as pcolormesh 'nearest' draws them)."""
    half = 0.5 * float(np.min(np.diff(v))) if len(v) > 1 else 0.5
    return float(v[0]) - half, float(v[-1]) + half


def _payload_text(masses) -> str:
    """How the colour treats the payloads: the worst case over them, or the one payload."""
    m = np.asarray(masses, float)
    if m.size > 1:
        return (f"colour: the worst case over the {m.size} payloads ({m.min():g} to {m.max():g} kg) at each pose "
                "(headroom: the lowest; |tau|: the largest)")
    return "no payload" if m.size == 0 or m[0] == 0 else f"payload {m[0]:g} kg"


MAP_DPI = 110  # the sweep map is drawn (and written) at this resolution
TICK_BINS = 8  # at most this many intervals between the ticks of a map's axis (matplotlib's 'auto' gives ~9 here)


@dataclass(frozen=True, eq=False)
class MapData:
    """What the map of a sweep shows (SI), taken from a `analysis.sweep.SweepResult` (`of`): small arrays that
    can be handed to another process (`to_arrays` / `from_arrays`: plain numpy arrays, no pickle).

    ``swept`` the swept joints' indices; ``axis_values`` per joint its grid values (grid sweeps); ``pose_map``
    (npose x nq) the worst payload's |tau| per pose, only for a grid of 1 or 2 swept joints (else None);
    ``hi`` (nq,) the largest |tau_j|; ``worst``: per joint {"abs_tau", "payload_mass", "q"} of its worst case;
    ``hist_edges`` / ``hist_counts``: per joint the histogram of the worst payload's |tau_j| per pose."""

    mode: str
    npose: int
    grid_shape: tuple
    swept: tuple
    axis_values: tuple
    joint_names: tuple
    joint_kinds: tuple
    capacity: np.ndarray
    hi: np.ndarray
    payload_masses: np.ndarray
    pose_map: np.ndarray | None
    worst: tuple
    hist_edges: tuple
    hist_counts: tuple

    @classmethod
    def of(cls, result) -> MapData:
        spec = result.spec
        swept = tuple(int(j) for j in spec.swept_joints)
        mapped = spec.mode == "grid" and len(swept) in (1, 2)
        worst = tuple({"abs_tau": w["abs_tau"], "payload_mass": w["payload_mass"], "q": list(w["q"])}
                      for w in result.worst())
        hists = [result.histogram(j) for j in range(len(result.joint_names))]
        return cls(spec.mode, int(spec.npose), tuple(int(n) for n in spec.grid_shape), swept,
                   tuple(np.asarray(a.values(), float) for a in spec.axes), tuple(result.joint_names),
                   tuple(result.joint_kinds), np.asarray(result.capacity, float), np.asarray(result.summary.hi, float),
                   np.asarray(result.payload_masses, float),
                   np.asarray(result.pose_map(), float) if mapped else None, worst,
                   tuple(np.asarray(e, float) for e, _ in hists), tuple(np.asarray(c, np.int64) for _, c in hists))

    def to_arrays(self) -> dict:
        """Named numpy arrays (numbers and unicode text only: `numpy.load` reads them with allow_pickle=False)."""
        nq = len(self.joint_names)
        out = {"mode": np.array(self.mode), "npose": np.array(self.npose, np.int64),
               "grid_shape": np.array(self.grid_shape, np.int64), "swept": np.array(self.swept, np.int64),
               "joint_names": np.array(self.joint_names, dtype=str), "joint_kinds": np.array(self.joint_kinds, dtype=str),
               "capacity": self.capacity, "hi": self.hi, "payload_masses": self.payload_masses,
               "worst_abs_tau": np.array([w["abs_tau"] for w in self.worst], float),
               "worst_payload_mass": np.array([w["payload_mass"] for w in self.worst], float),
               "worst_q": np.array([w["q"] for w in self.worst], float).reshape(nq, -1)}
        if self.pose_map is not None:
            out["pose_map"] = self.pose_map
        for j in range(nq):
            out[f"axis_values_{j}"] = self.axis_values[j]
            out[f"hist_edges_{j}"] = self.hist_edges[j]
            out[f"hist_counts_{j}"] = self.hist_counts[j]
        return out

    @classmethod
    def from_arrays(cls, a) -> MapData:
        names = tuple(str(x) for x in a["joint_names"])
        nq = len(names)
        worst = tuple({"abs_tau": float(a["worst_abs_tau"][j]), "payload_mass": float(a["worst_payload_mass"][j]),
                       "q": [float(x) for x in a["worst_q"][j]]} for j in range(nq))
        return cls(str(a["mode"]), int(a["npose"]), tuple(int(n) for n in a["grid_shape"]),
                   tuple(int(j) for j in a["swept"]), tuple(np.asarray(a[f"axis_values_{j}"]) for j in range(nq)),
                   names, tuple(str(x) for x in a["joint_kinds"]), np.asarray(a["capacity"]), np.asarray(a["hi"]),
                   np.asarray(a["payload_masses"]), np.asarray(a["pose_map"]) if "pose_map" in a else None, worst,
                   tuple(np.asarray(a[f"hist_edges_{j}"]) for j in range(nq)),
                   tuple(np.asarray(a[f"hist_counts_{j}"]) for j in range(nq)))


def map_figure(result, *, angle_unit: str = "deg", length_unit: str = "m", title: str = "", layout: str = "fit"):
    """The headroom map of a sweep (a matplotlib Figure): heat maps over the two swept joints (a grid with 2
    swept joints), curves (1), or per-joint histograms of |tau| (anything else). The colour is the headroom
    (capacity - |tau|, diverging at 0: red = beyond the motor) of rated joints and |tau| of unrated ones, the
    worst over the payloads. A joint whose value is the same in every pose shows that value, not a flat map.

    ``layout`` "fit": each panel placed in its cell of the grid by `fit_axes` (its colour bar beside it, legends
    under the x labels), measured once at `MAP_DPI`; "constrained": matplotlib's constrained layout (also what
    "fit" falls back to when a panel's decorations cannot fit its cell)."""
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    lean = layout == "fit"

    d = result if isinstance(result, MapData) else MapData.of(result)
    nq = len(d.joint_names)
    swept = d.swept
    mapped = d.mode == "grid" and len(swept) in (1, 2)
    absd = d.pose_map if mapped else None  # worst payload per pose: (npose x nq); histograms otherwise
    rated = np.isfinite(d.capacity)
    hi = d.hi
    scale = float(np.max(hi[np.isfinite(hi)], initial=0.0))
    ncol = min(nq, 3) or 1
    nrow = max(1, math.ceil(nq / ncol))
    fig = new_figure(int(480 * ncol), int(430 * nrow + 50), layout=None if lean else "constrained")
    fig.set_dpi(MAP_DPI)
    if lean:  # the panels only (no empty axes in the last row), placed by fit_axes below
        axes = [[fig.add_axes((0.1, 0.1, 0.8, 0.8)) if r * ncol + c < nq else None for c in range(ncol)]
                for r in range(nrow)]
    else:
        axes = fig.subplots(nrow, ncol, squeeze=False)
    bars: dict = {}  # panel axes -> its colour bar's axes (placed beside it by fit_axes)
    below: set = set()  # panel axes whose legend hangs under the x labels

    def colorbar(mesh, ax, label):
        if not lean:
            return fig.colorbar(mesh, ax=ax, label=label)
        bars[ax] = fig.add_axes((0.0, 0.0, 0.01, 0.01))
        bar = fig.colorbar(mesh, cax=bars[ax], label=label)
        bar.locator = MaxNLocator(nbins=TICK_BINS, steps=[1, 2, 2.5, 5, 10])  # as the panels': size-free ticks
        return bar

    worst = d.worst
    for j in range(nq):
        ax = axes[j // ncol][j % ncol]
        name = d.joint_names[j]
        eff = "N" if d.joint_kinds[j] == PRISMATIC else "N m"
        what = "headroom" if rated[j] else "|tau| (unrated)"
        label = f"{what} [{eff}]"
        if mapped:
            val = d.capacity[j] - absd[:, j] if rated[j] else absd[:, j]
            constant = val.size == 0 or float(np.ptp(val)) <= CONSTANT_REL * max(scale, 1e-300)
        w = worst[j]
        star = f"worst |tau| {w['abs_tau']:.4g} {eff} ({w['payload_mass']:g} kg)"
        if d.mode == "grid" and len(swept) == 2:
            a, b = swept
            fa, ua = _display(d.joint_kinds[a], angle_unit, length_unit)
            fb, ub = _display(d.joint_kinds[b], angle_unit, length_unit)
            va, vb = d.axis_values[a] / fa, d.axis_values[b] / fb
            ax.set_xlabel(f"{d.joint_names[b]} [{ub}]")
            ax.set_ylabel(f"{d.joint_names[a]} [{ua}]")
            if constant:
                ax.set_xlim(*_cell_edges(vb))
                ax.set_ylim(*_cell_edges(va))
                ax.text(0.5, 0.5, f"{what}\n{float(val[0]) if val.size else 0.0:.4g} {eff}\nin every pose of the map",
                        transform=ax.transAxes, ha="center", va="center", fontsize=10,
                        bbox={"facecolor": "0.95", "edgecolor": "0.6"})
            else:
                grid = val.reshape(d.grid_shape)
                # move the two swept axes last; the other axes have one value each
                img = np.moveaxis(grid, (a, b), (-2, -1)).reshape(len(va), len(vb))
                if rated[j]:  # one colour per headroom on every panel: red below 0, green above, white at 0
                    span = max(abs(float(img.min())), abs(float(img.max())), 1e-300)
                    mesh = ax.pcolormesh(vb, va, img, shading="nearest", cmap="RdYlGn",
                                         norm=Normalize(vmin=-span, vmax=span))
                    cbar = colorbar(mesh, ax, label)
                    cbar.ax.set_ylim(float(img.min()), float(img.max()))  # the bar shows the values on the map
                else:
                    mesh = ax.pcolormesh(vb, va, img, shading="nearest", cmap="viridis")
                    colorbar(mesh, ax, label)
                handles = []
                if rated[j] and img.min() < 0 < img.max():
                    ax.contour(vb, va, img, levels=[0.0], colors="k", linewidths=1.2)
                    handles.append(Line2D([], [], color="k", lw=1.2, label="zero headroom: |tau| = capacity"))
                handles += ax.plot(w["q"][b] / fb, w["q"][a] / fa, "k*", ms=12, mfc="white", label=star)
                ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=7,
                          borderaxespad=0)
                below.add(ax)
        elif d.mode == "grid" and len(swept) == 1:
            a = swept[0]
            fa, ua = _display(d.joint_kinds[a], angle_unit, length_unit)
            ax.plot(d.axis_values[a] / fa, val, "-", label=what + (" (the same in every pose)" if constant else ""))
            ax.set_xlabel(f"{d.joint_names[a]} [{ua}]")
            ax.set_ylabel(label)
            if rated[j]:
                ax.axhline(0.0, color="r", lw=0.8, label="zero headroom: |tau| = capacity")
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), borderaxespad=0)
            below.add(ax)
        else:
            edges, counts = d.hist_edges[j], d.hist_counts[j]  # counted as the chunks finished (`SweepSummary`)
            ax.stairs(counts, edges, fill=True, color="tab:blue", alpha=0.8)
            if rated[j]:
                ax.axvline(d.capacity[j], color="r", lw=1.2, label="capacity")
                ax.legend(fontsize=7)
            ax.set_xlabel(f"|tau| [{eff}]" + (", the worst payload of each pose" if len(d.payload_masses) > 1
                                               else ""))
            ax.set_ylabel("poses")
        ax.set_title(f"{name}: worst |tau| = {w['abs_tau']:.4g} {eff}", fontsize=9, y=1.0)
        if lean:  # ticks that do not depend on the axes' size: its decorations are measured once
            for axis in (ax.xaxis, ax.yaxis):
                if axis.get_scale() == "linear":
                    axis.set_major_locator(MaxNLocator(nbins=TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
    for j in range(nq, nrow * ncol if not lean else 0):
        axes[j // ncol][j % ncol].axis("off")
    head = title or f"{d.mode} sweep: {sweep_size(d.npose, len(d.payload_masses))}"
    sup = fig.suptitle(f"{head}\n{_payload_text(d.payload_masses)}", fontsize=10)
    if lean:
        r = fig.canvas.get_renderer()
        W = fig.bbox.width
        top = sup.get_window_extent(r).y0 - 4.0  # the panels' cells: the rest of the figure, row by row
        cw, ch = W / ncol, top / nrow
        for j in range(nq):
            ax = axes[j // ncol][j % ncol]
            row, col = divmod(j, ncol)
            cell = (col * cw, top - (row + 1) * ch, (col + 1) * cw, top - row * ch)
            bar = [(bars[ax], 12.0, 16.0)] if ax in bars else []
            if not fit_axes(ax, cell, legend_below=ax in below, companions=bar, stable=True):
                return map_figure(d, angle_unit=angle_unit, length_unit=length_unit, title=title,
                                  layout="constrained")
    return fig


def plot_map(result, path, *, angle_unit: str = "deg", length_unit: str = "m", title: str = "") -> Path:
    """Write `map_figure` to ``path`` (PNG), its text unhinted as the report's plots' (`TEXT_HINTING`: ~15 % of
    the map's drawing, on the sweep's critical path). Returns the path."""
    import matplotlib

    with matplotlib.rc_context({"text.hinting": TEXT_HINTING}):  # measured and drawn alike
        return save_figure(map_figure(result, angle_unit=angle_unit, length_unit=length_unit, title=title), path,
                           dpi=MAP_DPI)


# -- one case of a report ---------------------------------------------------------------
def result_panel(result, *, title: str = "") -> Panel:
    """The drift panel of a check result (`sim.check.CaseResult`): tau_eq solid, the claim dashed; drifts below
    1e-3 of the report's drift bound (itself 1e-3 of the tolerance) on the bottom line."""
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    tol = result.case.tolerance
    curves = []
    for run_name, run, dashed in (("tau_eq", result.analytic, False), ("claim", result.claimed, True)):
        if run is None:
            continue
        absd = np.abs(np.asarray(run.drift))
        for j, (name, joint) in enumerate(zip(result.arm.joint_names, result.arm.joints)):
            curves.append(Curve(name, joint_unit(joint.kind), run_name, np.asarray(run.time), absd[:, j],
                                colors[j % len(colors)], dashed))
    hz = t_end = None
    if result.analytic is not None:
        hz = result.analytic.verdict.horizon
        t_end = float(result.analytic.time[-1])
    return Panel(title or f"{result.case.name}: drift in MuJoCo", tuple(curves), tol, hz,
                 t_end if t_end is not None else result.case.duration, floor=DRIFT_FLOOR_SHARE * tol * 1e-3)


def drift_plot(result, out: Path, *, title: str = "", width: int = 480, height: int = 360) -> Path:
    """|q(t) - q0| per joint for tau_eq (solid) and the claim (dashed), log scale, tolerance, horizon (a PNG)."""
    return DriftPlots(width, height).save(result, out, title=title)

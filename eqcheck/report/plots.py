"""Figures (matplotlib, Agg backend: no display needed): drift plots of a log, sweep headroom maps.

`plot_drift(log, "drift.png")`: one panel per case, |q(t) - q0| of every joint
against simulated time (log scale when the drift spans decades), the analytic
run solid and the claimed run dashed, the tolerance as a horizontal line and the
judged horizon marked (the time after it shaded: not judged).
`plot_map(result, "sweep.png")`: the headroom map of a workspace sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eqcheck.analysis.drift_log import Log, stability
from eqcheck.models.arm import PRISMATIC

from . import words
from .format import DRIFT_FLOOR_SHARE, fg

DEFAULT_WIDTH = 1100  # px
PANEL_HEIGHT = 340  # px per case
EXTRA_HEIGHT = 90  # px: figure title and margins


def default_size(ncases: int) -> tuple[int, int]:
    """(width, height) in pixels of the plot of ``ncases`` panels."""
    return DEFAULT_WIDTH, PANEL_HEIGHT * max(ncases, 1) + EXTRA_HEIGHT


def new_figure(width: int, height: int, *, dpi: int = 100):
    """A matplotlib Figure of ``width`` x ``height`` pixels on the Agg canvas (no display), constrained layout:
    titles, labels and legends outside the axes get room of their own instead of overprinting."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


DRAW_CEILING = 1e100  # rad | m: drifts beyond it (a run that diverged) are drawn at it


def save_figure(fig, path, *, dpi: int, palette: int | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically, in the format of its suffix (png, pdf, svg).

    ``palette``: quantise a PNG to that many colours (flat-colour figures shrink to a
    fraction); the file appears only when complete (`eqcheck.models.outfile`).
    """
    import io

    from eqcheck.models.outfile import check_output_file, write_atomic

    path = check_output_file(path)
    fmt = path.suffix.lower().lstrip(".") or "png"
    buf = io.BytesIO()
    fig.savefig(buf, dpi=dpi, format=fmt)
    data = buf.getvalue()
    if palette and fmt == "png":
        try:
            from PIL import Image

            im = Image.open(io.BytesIO(data)).convert("RGB")
            small = io.BytesIO()
            im.quantize(colors=palette, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(
                small, format="PNG", optimize=True)
            data = small.getvalue()
        except Exception:  # no Pillow, or it failed: keep the full-colour PNG
            pass
    return write_atomic(path, data)


def joint_unit(kind: str) -> str:
    """The unit of a joint's q and drift: 'm' (prismatic) or 'rad' (revolute)."""
    return "m" if kind == PRISMATIC else "rad"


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
        ax.set_ylim(bottom / 3, hi * 5)
    else:
        bottom = 0.0
        top = max(tol, float(pos.max()) if pos.size else 0.0) * 1.15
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
    ax.set_title(panel.title, fontsize=fontsize + 2.5, loc="left")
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


def map_figure(result, *, angle_unit: str = "deg", length_unit: str = "m", title: str = ""):
    """The headroom map of a sweep (a matplotlib Figure): heat maps over the two swept joints (a grid with 2
    swept joints), curves (1), or per-joint histograms of |tau| (anything else). The colour is the headroom
    (capacity - |tau|, diverging at 0: red = beyond the motor) of rated joints and |tau| of unrated ones, the
    worst over the payloads. A joint whose value is the same in every pose shows that value, not a flat map."""
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    spec = result.spec
    nq = len(result.joint_names)
    swept = spec.swept_joints
    mapped = spec.mode == "grid" and len(swept) in (1, 2)
    absd = result.pose_map() if mapped else None  # worst payload per pose: (npose x nq); histograms otherwise
    rated = np.isfinite(result.capacity)
    hi = result.summary.hi
    scale = float(np.max(hi[np.isfinite(hi)], initial=0.0))
    ncol = min(nq, 3) or 1
    nrow = max(1, math.ceil(nq / ncol))
    fig = new_figure(int(480 * ncol), int(430 * nrow + 50))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    worst = result.worst()
    for j in range(nq):
        ax = axes[j // ncol][j % ncol]
        name = result.joint_names[j]
        eff = "N" if result.joint_kinds[j] == PRISMATIC else "N m"
        what = "headroom" if rated[j] else "|tau| (unrated)"
        label = f"{what} [{eff}]"
        if mapped:
            val = result.capacity[j] - absd[:, j] if rated[j] else absd[:, j]
            constant = val.size == 0 or float(np.ptp(val)) <= CONSTANT_REL * max(scale, 1e-300)
        w = worst[j]
        star = f"worst |tau| {w['abs_tau']:.4g} {eff} ({w['payload_mass']:g} kg)"
        if spec.mode == "grid" and len(swept) == 2:
            a, b = swept
            fa, ua = _display(result.joint_kinds[a], angle_unit, length_unit)
            fb, ub = _display(result.joint_kinds[b], angle_unit, length_unit)
            va, vb = spec.axes[a].values() / fa, spec.axes[b].values() / fb
            ax.set_xlabel(f"{result.joint_names[b]} [{ub}]")
            ax.set_ylabel(f"{result.joint_names[a]} [{ua}]")
            if constant:
                ax.set_xlim(*_cell_edges(vb))
                ax.set_ylim(*_cell_edges(va))
                ax.text(0.5, 0.5, f"{what}\n{float(val[0]) if val.size else 0.0:.4g} {eff}\nin every pose of the map",
                        transform=ax.transAxes, ha="center", va="center", fontsize=10,
                        bbox={"facecolor": "0.95", "edgecolor": "0.6"})
            else:
                grid = val.reshape(spec.grid_shape)
                # move the two swept axes last; the other axes have one value each
                img = np.moveaxis(grid, (a, b), (-2, -1)).reshape(len(va), len(vb))
                if rated[j]:  # one colour per headroom on every panel: red below 0, green above, white at 0
                    span = max(abs(float(img.min())), abs(float(img.max())), 1e-300)
                    mesh = ax.pcolormesh(vb, va, img, shading="nearest", cmap="RdYlGn",
                                         norm=Normalize(vmin=-span, vmax=span))
                    cbar = fig.colorbar(mesh, ax=ax, label=label)
                    cbar.ax.set_ylim(float(img.min()), float(img.max()))  # the bar shows the values on the map
                else:
                    mesh = ax.pcolormesh(vb, va, img, shading="nearest", cmap="viridis")
                    fig.colorbar(mesh, ax=ax, label=label)
                handles = []
                if rated[j] and img.min() < 0 < img.max():
                    ax.contour(vb, va, img, levels=[0.0], colors="k", linewidths=1.2)
                    handles.append(Line2D([], [], color="k", lw=1.2, label="zero headroom: |tau| = capacity"))
                handles += ax.plot(w["q"][b] / fb, w["q"][a] / fa, "k*", ms=12, mfc="white", label=star)
                ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=7,
                          borderaxespad=0)
        elif spec.mode == "grid" and len(swept) == 1:
            a = swept[0]
            fa, ua = _display(result.joint_kinds[a], angle_unit, length_unit)
            ax.plot(spec.axes[a].values() / fa, val, "-", label=what + (" (the same in every pose)" if constant else ""))
            ax.set_xlabel(f"{result.joint_names[a]} [{ua}]")
            ax.set_ylabel(label)
            if rated[j]:
                ax.axhline(0.0, color="r", lw=0.8, label="zero headroom: |tau| = capacity")
            ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), borderaxespad=0)
        else:
            edges, counts = result.histogram(j)  # counted as the chunks finished (`SweepSummary`)
            ax.stairs(counts, edges, fill=True, color="tab:blue", alpha=0.8)
            if rated[j]:
                ax.axvline(result.capacity[j], color="r", lw=1.2, label="capacity")
                ax.legend(fontsize=7)
            ax.set_xlabel(f"|tau| [{eff}]" + (", the worst payload of each pose" if len(result.payload_masses) > 1
                                               else ""))
            ax.set_ylabel("poses")
        ax.set_title(f"{name}: worst |tau| = {w['abs_tau']:.4g} {eff}", fontsize=9)
    for j in range(nq, nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    head = title or f"{spec.mode} sweep: {sweep_size(spec.npose, len(result.payload_masses))}"
    fig.suptitle(f"{head}\n{_payload_text(result.payload_masses)}", fontsize=10)
    return fig


def plot_map(result, path, *, angle_unit: str = "deg", length_unit: str = "m", title: str = "") -> Path:
    """Write `map_figure` to ``path`` (PNG). Returns the path."""
    return save_figure(map_figure(result, angle_unit=angle_unit, length_unit=length_unit, title=title), path,
                       dpi=110)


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
    dpi = 100
    fig = new_figure(width, height, dpi=dpi)
    draw_panel(fig.add_subplot(1, 1, 1), result_panel(result, title=title), legend="below", fontsize=6.5)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, out, dpi=dpi, palette=64)  # a palette PNG is a fraction of the size

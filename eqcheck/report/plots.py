"""Figures (matplotlib, Agg backend: no display needed): drift plots of a log, sweep headroom maps.

`plot_drift(log, "drift.png")`: one panel per case, |q(t) - q0| of every joint
against simulated time (log scale when the drift spans decades), the analytic
run solid and the claimed run dashed, the tolerance as a horizontal line and the
judged horizon marked (the time after it shaded: not judged).
`plot_map(result, "sweep.png")`: the headroom map of a workspace sweep.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from eqcheck.analysis.drift_log import Log, stability
from eqcheck.models.arm import PRISMATIC

from .format import DRIFT_FLOOR_SHARE, fg

DEFAULT_WIDTH = 1100  # px
PANEL_HEIGHT = 340  # px per case
EXTRA_HEIGHT = 90  # px: figure title and margins


def default_size(ncases: int) -> tuple[int, int]:
    """(width, height) in pixels of the plot of ``ncases`` panels."""
    return DEFAULT_WIDTH, PANEL_HEIGHT * max(ncases, 1) + EXTRA_HEIGHT


def _unit(types) -> str:
    kinds = {"m" if t == "prismatic" else "rad" for t in types}
    return " | ".join(sorted(kinds)) if kinds else "rad"


def plot_drift(log: Log, output, *, cases=None, size: tuple[int, int] | None = None, dpi: int = 100) -> Path:
    """Write the drift plot of ``log`` (or of the named ``cases``) to ``output`` (PNG by its suffix).

    ``size``: (width, height) in pixels, default `default_size`. Returns the path.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    selected = [log[c] for c in cases] if cases else list(log)
    if not selected:
        raise ValueError("no case to plot")
    w, h = size or default_size(len(selected))
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(selected), 1, squeeze=False)[:, 0]
    colors = matplotlib.colormaps["tab10"].colors
    for ax, case in zip(axes, selected):
        unit = _unit(case.joint_types)
        positive = []
        zero_runs = []
        drawn = False
        for label, style in (("analytic", "-"), ("claimed", "--")):
            run = case.runs.get(label)
            if run is None or run.drift.size == 0:
                continue
            absd = np.abs(run.drift)
            good = absd[np.isfinite(absd) & (absd > 0)]
            positive.append(good)
            if not good.size:
                zero_runs.append(label)
            shown = np.where(absd > 0, absd, np.nan)  # zeros have no place on a log axis; gaps mean exactly 0
            for j, name in enumerate(case.joints):
                ax.plot(run.time, shown[:, j], style, color=colors[j % len(colors)], lw=1.4 if label == "analytic"
                        else 1.1, label=f"{name} ({'analytic tau_eq' if label == 'analytic' else 'claimed tau'})")
                drawn = True
        pos = np.concatenate(positive) if positive else np.zeros(0)
        use_log = pos.size > 0 and (pos.max() / max(pos.min(), 1e-300) > 100 or case.tolerance / pos.max() > 100
                                    or pos.max() / case.tolerance > 100)
        if use_log:
            ax.set_yscale("log")
            lo = min(float(pos.min()), case.tolerance)
            hi = max(float(pos.max()), case.tolerance)
            ax.set_ylim(lo / 5, hi * 5)
        ax.axhline(case.tolerance, color="crimson", ls=":", lw=1.6, label=f"tolerance {case.tolerance:.3g} {unit}")
        hz = case.horizon
        t_end = case.duration
        if case.analytic is not None and case.analytic.time.size:
            t_end = float(case.analytic.time[-1])
        if hz is not None:
            ax.axvline(hz, color="black", ls="-.", lw=1.2, label=f"judged horizon {hz:.4g} s")
            if hz < t_end - 1e-12:
                ax.axvspan(hz, t_end, color="0.85", alpha=0.6, lw=0, label="not judged (round-off amplified)")
        if zero_runs and drawn:
            which = " and ".join("analytic tau_eq" if z == "analytic" else "claimed tau" for z in zero_runs)
            ax.text(0.99, 0.04, f"{which}: drift exactly 0 at every logged step", transform=ax.transAxes,
                    ha="right", va="bottom", fontsize=9, color="0.25",
                    bbox={"facecolor": "white", "edgecolor": "0.7", "alpha": 0.9})
        if not use_log:
            top = max(case.tolerance, float(pos.max()) if pos.size else 0.0) * 1.15
            ax.set_ylim(0, top)
        ax.set_xlim(0, t_end)
        st = stability(case.M, case.K_simulated) if case.nq else None
        verdict = {True: "PASS", False: "FAIL", None: "not simulated"}[case.passed]
        title = f"case {case.name}: {verdict}"
        if st is not None:
            title += f", {st.kind} equilibrium" + (f" (growth rate {st.growth_rate:.3g} 1/s)"
                                                   if st.kind == "unstable" else "")
        if case.claimed is not None:
            title += "; claimed torques " + ("hold" if case.claimed.passed else "do NOT hold")
        ax.set_title(title, fontsize=11, loc="left")
        ax.set_xlabel("simulated time t [s]")
        ax.set_ylabel(f"|q(t) - q0| [{unit}]")
        ax.grid(True, which="major", alpha=0.3)
        ax.legend(fontsize=8, loc="upper left", ncol=2, framealpha=0.85)
    fig.suptitle(f"Drift from the holding pose - {Path(log.path).name}", fontsize=12)
    fig.tight_layout(rect=(0, 0, 1, 1 - 30 / h))
    out = Path(output)
    fig.savefig(out, dpi=dpi)
    return out


# -- sweep headroom map ---------------------------------------------------------------
def _display(kind: str, angle_unit: str, length_unit: str) -> tuple[float, str]:
    from eqcheck.models import units

    if kind == PRISMATIC:
        return units.LENGTH[length_unit], length_unit
    return units.ANGLE[angle_unit], angle_unit


def plot_map(result, path, *, angle_unit: str = "deg", length_unit: str = "m", title: str = "") -> Path:
    """A PNG: heat maps over the two swept joints (grid with 2 swept joints), curves (1),
    or per-joint histograms of |tau| (anything else). The colour is the headroom
    (capacity - |tau|) of rated joints and |tau| of unrated ones, at the worst payload."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    spec = result.spec
    nq = len(result.joint_names)
    swept = spec.swept_joints
    absd = np.abs(result.tau).max(axis=1)  # worst payload per pose: (npose x nq)
    rated = np.isfinite(result.capacity)
    ncol = min(nq, 3) or 1
    nrow = max(1, math.ceil(nq / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.8 * nrow), squeeze=False)
    worst = result.worst()
    for j in range(nq):
        ax = axes[j // ncol][j % ncol]
        name = result.joint_names[j]
        eff = "N" if result.joint_kinds[j] == PRISMATIC else "N m"
        val = result.capacity[j] - absd[:, j] if rated[j] else absd[:, j]
        label = f"headroom {eff}" if rated[j] else f"|tau| {eff} (unrated)"
        if spec.mode == "grid" and len(swept) == 2:
            a, b = swept
            fa, ua = _display(result.joint_kinds[a], angle_unit, length_unit)
            fb, ub = _display(result.joint_kinds[b], angle_unit, length_unit)
            va, vb = spec.axes[a].values() / fa, spec.axes[b].values() / fb
            grid = val.reshape(spec.grid_shape)
            # move the two swept axes last; the other axes have one value each
            img = np.moveaxis(grid, (a, b), (-2, -1)).reshape(len(va), len(vb))
            cmap = "RdYlGn" if rated[j] else "viridis"
            mesh = ax.pcolormesh(vb, va, img, shading="nearest", cmap=cmap)
            fig.colorbar(mesh, ax=ax, label=label)
            w = worst[j]
            ax.plot(w["q"][b] / fb, w["q"][a] / fa, "k*", ms=12, label="worst")
            if rated[j] and img.min() < 0 < img.max():
                ax.contour(vb, va, img, levels=[0.0], colors="k", linewidths=1.0)
            ax.set_xlabel(f"{result.joint_names[b]} ({ub})")
            ax.set_ylabel(f"{result.joint_names[a]} ({ua})")
            ax.legend(loc="upper right", fontsize=7)
        elif spec.mode == "grid" and len(swept) == 1:
            a = swept[0]
            fa, ua = _display(result.joint_kinds[a], angle_unit, length_unit)
            ax.plot(result.q[:, a] / fa, val, "-")
            ax.set_xlabel(f"{result.joint_names[a]} ({ua})")
            ax.set_ylabel(label)
            if rated[j]:
                ax.axhline(0.0, color="r", lw=0.8)
        else:
            ax.hist(absd[:, j], bins=60, color="tab:blue", alpha=0.8)
            if rated[j]:
                ax.axvline(result.capacity[j], color="r", lw=1.2, label="capacity")
                ax.legend(fontsize=7)
            ax.set_xlabel(f"|tau| {eff}")
            ax.set_ylabel("poses")
        ax.set_title(f"{name}: worst |tau| = {worst[j]['abs_tau']:.4g} {eff}", fontsize=9)
    for j in range(nq, nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    fig.suptitle(title or f"{spec.mode} sweep: {result.q.shape[0]} poses x {len(result.payload_masses)} payloads",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# -- one case of a report ---------------------------------------------------------------
def drift_plot(result, out: Path, *, title: str = "", width: int = 480, height: int = 360) -> Path:
    """|q(t) - q0| per joint for tau_eq (solid) and the claim (dashed), log scale, tolerance, horizon."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]
    tol = result.case.tolerance
    floor = DRIFT_FLOOR_SHARE * tol * 1e-3
    names = result.arm.joint_names
    shown_any = False
    zero = []
    for label, run, style in (("tau_eq", result.analytic, "-"), ("claim", result.claimed, "--")):
        if run is None:
            continue
        absd = np.abs(run.drift)
        if not np.any(absd > floor):
            zero.append(label)
        y = np.maximum(absd, floor)
        for j, n in enumerate(names):
            ax.plot(run.time, y[:, j], style, color=colors[j % len(colors)], lw=1.3 if style == "-" else 1.1,
                    label=f"{n}, {label}")
            shown_any = True
    ax.set_yscale("log")
    ax.axhline(tol, color="black", ls=":", lw=1.2, label=f"tolerance {tol:.3g}")
    if result.analytic is not None:
        hz = result.analytic.verdict.horizon
        t_end = float(result.analytic.time[-1])
        if hz < t_end - 1e-12:
            ax.axvspan(hz, t_end, color="0.85", alpha=0.7, lw=0, label="not judged")
        ax.set_xlim(0, t_end)
    ax.set_ylim(floor / 3, max(tol * 30, float(np.max([np.max(np.abs(r.drift)) for r in (result.analytic, result.claimed)
                                                            if r is not None] + [tol])) * 3))
    sub = f"\n{' and '.join(zero)}: drift below {fg(floor, 1)}, drawn on the bottom line" if zero else ""
    ax.set_xlabel("simulated time (s)", fontsize=8)
    ax.set_ylabel("|q(t) \u2212 q0| (rad | m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(True, which="major", alpha=0.3)
    if shown_any:
        ax.legend(fontsize=6.5, loc="best", framealpha=0.9)
    ax.set_title((title or f"{result.case.name}: drift in MuJoCo") + sub, fontsize=8, loc="left")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    try:  # a palette PNG is a fraction of the size
        from PIL import Image

        im = Image.open(out).convert("RGB")
        im.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(out, optimize=True)
    except Exception:
        pass
    return out

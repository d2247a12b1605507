"""Drift plots of a log (matplotlib, Agg backend: no display needed).

`plot_drift(log, "drift.png")`: one panel per case, |q(t) - q0| of every joint
against simulated time (log scale when the drift spans decades), the analytic
run solid and the claimed run dashed, the tolerance as a horizontal line and the
judged horizon marked (the time after it shaded: not judged).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from analysis.drift_log import Log, stability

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

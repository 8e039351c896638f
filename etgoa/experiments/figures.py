"""The experiments' figures, PNG and SVG: deliveries (paper Fig. 2), confidence over time (Fig. 3),
an example map (Fig. 1) and a reliability diagram. Matplotlib's object API on the Agg canvas: no
pyplot state. Every interval is a 95 % one (Wilson for proportions, Student t for means) and
every figure says how many episodes each point stands on.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib import patheffects
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.collections import PatchCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Circle
from scipy import stats

from etgoa.experiments.common import STRATEGY_LABELS
from etgoa.experiments.maps import ExampleMap
from etgoa.experiments.stats import wilson
from mission_specs.model.hazards import CRATER, DUST

STRATEGY_COLORS = {"random": "#9e9e9e", "goa": "#1f77b4", "etgoa": "#d62728", "periodic": "#2ca02c"}
ARM_COLORS = ["#1f77b4", "#ff7f0e"]  # the paper: easy->hard->easy blue, hard->easy->hard orange


def new_figure(w: float, h: float) -> Figure:
    """A `w` x `h` inch figure on its own Agg canvas: no pyplot state to leak between figures or threads."""
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """`path` (PNG) and the same figure as SVG beside it (vector, for papers); returns `path`."""
    path = Path(path)
    # "tight": legends placed outside the axes are kept inside the saved image
    fig.savefig(path, bbox_inches="tight", pad_inches=0.05)
    fig.savefig(path.with_suffix(".svg"), bbox_inches="tight", pad_inches=0.05)
    return path


def file_names(made: Sequence[Path]) -> list[str]:
    """The files `save_figure` wrote for each PNG: it and its SVG."""
    return [name for p in made for name in (p.name, p.with_suffix(".svg").name)]


def outlined(color: str = "black", width: float = 2.5) -> list:
    """A text outline, so labels stay readable over any hazard."""
    return [patheffects.withStroke(linewidth=width, foreground=color)]


def mean_ci(mean, sd_pop, n, level: float = 0.95):
    """(lo, hi) of the Student t interval of a mean from its population sd (ddof 0) and n; NaN when n < 2."""
    mean, sd_pop, n = (np.asarray(a, float) for a in (mean, sd_pop, n))
    with np.errstate(all="ignore"):
        t = np.where(n >= 2, stats.t.ppf(0.5 + level / 2, np.maximum(n - 1, 1)), np.nan)
        half = t * sd_pop / np.sqrt(np.maximum(n - 1, 1))  # sd (ddof 1) / sqrt(n) = sd_pop / sqrt(n - 1)
    return mean - half, mean + half


def deliveries(envs: Mapping[str, Mapping[str, dict]], path: Path) -> Path:
    """Grouped bars: deliveries per strategy, one group per environment, 95 % Wilson intervals."""
    return save_figure(deliveries_figure(envs), path)


def deliveries_figure(envs: Mapping[str, Mapping[str, dict]]) -> Figure:
    fig = new_figure(7.5, 4.0)
    ax = fig.add_subplot()
    env_names = list(envs)
    strategies = list(dict.fromkeys(s for e in envs.values() for s in e))
    width = 0.8 / max(len(strategies), 1)
    for j, s in enumerate(strategies):
        xs, ks, errs = [], [], [[], []]
        for i, env in enumerate(env_names):
            if s not in envs[env]:
                continue
            k, n = envs[env][s]["deliveries"], envs[env][s]["episodes"]
            lo, hi = wilson(k, n)
            xs.append(i + (j - (len(strategies) - 1) / 2) * width)
            ks.append(k)
            errs[0].append(max(k - lo * n, 0.0))
            errs[1].append(max(hi * n - k, 0.0))
        bars = ax.bar(xs, ks, width * 0.92, yerr=errs, capsize=3, color=STRATEGY_COLORS.get(s),
                      label=STRATEGY_LABELS.get(s, s))
        ax.bar_label(bars, padding=2, fontsize=8)
    n_max = max(v["episodes"] for e in envs.values() for v in e.values())
    ax.set_xticks(range(len(env_names)), env_names)
    ax.set_ylim(0, n_max * 1.15)
    ax.set_ylabel(f"deliveries (of {n_max} episodes)")
    ax.set_title("Experiment 1: deliveries per strategy and environment (95 % Wilson intervals)", fontsize=10)
    ax.spines[["top", "right"]].set_visible(False)
    # below the axes, clear of every bar and its interval
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=8, ncols=len(strategies), frameon=False)
    fig.tight_layout()
    return fig


def confidence(arms: Mapping[str, dict], events: Sequence[int], path: Path) -> Path:
    """Mean reported confidence per step for each arm with its 95 % t interval (a step function:
    it holds between assessments), events as vertical lines; below, the episodes each point is
    the mean of (those still running: episodes end when delivered or broken).

    arms[arm] = {"mean": [...], "std": [...] (ddof 0), "n": [...]} per step (None where no episode ran).
    """
    fig = new_figure(7.5, 5.2)
    ax, axn = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    n_max = 0
    for j, (arm, tr) in enumerate(arms.items()):
        m = np.array([np.nan if v is None else v for v in tr["mean"]], float)
        s = np.array([np.nan if v is None else v for v in tr["std"]], float)
        n = np.array(tr["n"], float)
        t = np.arange(len(m))
        c = ARM_COLORS[j % len(ARM_COLORS)]
        lo, hi = mean_ci(m, s, n)
        ax.plot(t, m, color=c, lw=2, drawstyle="steps-post", label=arm.replace("_", " -> "))
        ax.fill_between(t, np.clip(lo, 0, 1), np.clip(hi, 0, 1), color=c, alpha=0.2, lw=0, step="post")
        axn.plot(t, n, color=c, lw=1.5, drawstyle="steps-post")
        n_max = max(n_max, int(np.nanmax(n)) if len(n) else 0)
    for e in events:
        for a in (ax, axn):
            a.axvline(e, color="k", ls="--", lw=1)
        ax.text(e, 1.02, f" event t = {e}", fontsize=8, va="bottom")
    ax.set_ylim(-0.02, 1.1)
    ax.set_ylabel("reported confidence\n(delivery GOA)")
    ax.set_title("Experiment 2: ET-GOA confidence over time (mean, 95 % t interval)", pad=14, fontsize=10)
    # beside the axes: confidence may sit anywhere in [0, 1], so no corner inside is safe
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8, title="arm", title_fontsize=8, frameon=False)
    axn.set_ylim(0, n_max * 1.1 + 1)
    axn.set_ylabel("episodes\nrunning (n)", fontsize=8)
    axn.set_xlabel("step")
    axn.tick_params(labelsize=8)
    for a in (ax, axn):
        a.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    return save_figure(fig, path)


def draw_hazards(ax, dust, craters) -> None:
    """Dust zones under craters, each kind one collection of (x, y, r) circles: a patch apiece made the
    axes re-measure its limits per circle and the save measure each again (most of a map figure's time)."""
    for circles, style in ((dust, dict(fc="#4a90d9", ec="#1f4e8c", alpha=0.45, lw=0.5, zorder=1)),
                           (craters, dict(fc="white", ec="#d62728", lw=1.0, alpha=0.9, zorder=2))):
        if len(circles):
            ax.add_collection(PatchCollection([Circle((x, y), r) for x, y, r in circles], match_original=False,
                                              **style), autolim=False)


def _draw_map(ax, m: ExampleMap, phase) -> None:
    W, H = m.size
    ax.set_facecolor("#3a3a3a")
    draw_hazards(ax, [(x, y, r) for x, y, r, kind in phase.hazards if int(kind) == DUST],
                 [(x, y, r) for x, y, r, kind in phase.hazards if int(kind) == CRATER])
    if len(phase.path) > 1:
        ax.plot(phase.path[:, 0], phase.path[:, 1], color="#ffd54f", lw=1.2, zorder=3)
    rx, ry = phase.rover
    ax.add_patch(Circle((rx, ry), m.fov_radius, fc="none", ec="#ff9800", lw=1.5, zorder=3))
    ax.plot([rx], [ry], "o", color="#ff9800", ms=5, zorder=4)
    ax.plot([m.start[0]], [m.start[1]], "s", color="white", ms=4, zorder=4)
    draw_goals(ax, m.goals, m.reach_radius, (W, H))
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(-0.5, H - 0.5)
    ax.set_aspect("equal")
    ax.set_title(phase.title, fontsize=9)
    ax.set_xlabel("x (cells, east)", fontsize=8)
    ax.tick_params(labelsize=7)


def draw_goals(ax, goals, reach_radius: float, size) -> None:
    """Goals as green discs with their names on top of everything, outlined, kept inside the axes."""
    W, H = size
    for name, gx, gy in goals:
        ax.add_patch(Circle((gx, gy), reach_radius, fc="#2ca02c", ec="#145214", alpha=0.95, zorder=5))
        dx = -8 if gx > W - 6 else 8  # labels near the right or top edge go inside
        dy = -10 if gy > H - 5 else 8
        ax.annotate(name, (gx, gy), xytext=(dx, dy), textcoords="offset points", color="white", fontsize=9,
                    fontweight="bold", ha="right" if dx < 0 else "left", va="top" if dy < 0 else "bottom",
                    zorder=9, path_effects=outlined())


def map_legend_handles(path_label: str = "rover path") -> list:
    """Proxy artists for the map's legend (circles drawn as patches have no legend entry of their own)."""
    mk = dict(ls="none", markersize=9)
    return [Line2D([], [], marker="o", mfc="white", mec="#d62728", label="crater", **mk),
            Line2D([], [], marker="o", mfc="#4a90d9", mec="#1f4e8c", alpha=0.6, label="dust zone", **mk),
            Line2D([], [], marker="o", mfc="#2ca02c", mec="#145214", label="goal (reach radius)", **mk),
            Line2D([], [], color="#ffd54f", lw=1.5, label=path_label),
            Line2D([], [], marker="o", mfc="none", mec="#ff9800", label="rover and field of view", **mk),
            Line2D([], [], marker="s", color="white", mec="black", ls="none", markersize=5, label="start")]


def example_maps(maps: Sequence[ExampleMap], path: Path) -> Path:
    """One row per map, one panel per phase: craters white/red, dust blue, goals green, FOV orange."""
    cols = max(len(m.phases) for m in maps)
    fig = new_figure(3.3 * cols, 3.5 * len(maps))
    for i, m in enumerate(maps):
        for j, ph in enumerate(m.phases):
            ax = fig.add_subplot(len(maps), cols, i * cols + j + 1)
            _draw_map(ax, m, ph)
            if j == 0:
                ax.set_ylabel(f"{m.name}\n{m.strategy}, seed {m.seed}, "
                              f"{'delivered' if m.delivered else 'not delivered'}\ny (cells, north)", fontsize=8)
    fig.suptitle("Example world instance (truth map per phase)", fontsize=10)
    fig.tight_layout()
    # below every panel (the saved image is cropped to include it), so it covers no axis label
    fig.legend(handles=map_legend_handles(), loc="upper center", bbox_to_anchor=(0.5, 0.0), ncols=3, fontsize=8,
               frameon=False)
    return save_figure(fig, path)


def reliability(table: Sequence[dict], ece: float, title: str, path: Path) -> Path:
    """Observed delivery frequency against the mean reported probability per bin (95 % Wilson),
    and below it the episodes per bin (so no count sits on the tick labels)."""
    return save_figure(reliability_figure(table, ece, title), path)


def reliability_figure(table: Sequence[dict], ece: float, title: str) -> Figure:
    fig = new_figure(4.8, 6.0)
    ax, axn = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3.2, 1]})
    ax.plot([0, 1], [0, 1], color="k", ls="--", lw=1, label="perfect calibration")
    rows = [r for r in table if r["n"]]
    xs = [r["predicted"] for r in rows]
    ys = [r["observed"] for r in rows]
    ci = np.array([wilson(round(r["observed"] * r["n"]), r["n"]) for r in rows]).reshape(-1, 2)
    yerr = np.clip(np.vstack([np.array(ys) - ci[:, 0], ci[:, 1] - np.array(ys)]), 0, None)
    ax.errorbar(xs, ys, yerr=yerr, fmt="o-", color="#d62728", capsize=3,
                label=f"GOA at t = 0 (ECE = {ece:.3f}),\n95 % Wilson intervals")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.04, 1.04)  # points at 0 and 1 whole, not halved by the frame
    ax.set_ylabel("delivered (fraction)")
    ax.set_title(title, fontsize=9)
    # above the axes, not in a corner: an overconfident model's points fill the lower right
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.08), fontsize=8, ncols=2, frameon=False)
    width = min(0.08, 0.9 / max(len(table), 1))
    bars = axn.bar(xs, [r["n"] for r in rows], width=width, color="#d62728", alpha=0.6)
    axn.bar_label(bars, padding=1, fontsize=7)
    axn.set_yscale("log")
    axn.set_ylim(0.8, max([r["n"] for r in rows], default=1) * 6)
    axn.set_ylabel("episodes\nper bin", fontsize=8)
    axn.set_xlabel("reported success probability (bin mean)")
    axn.tick_params(labelsize=8)
    for a in (ax, axn):
        a.spines[["top", "right"]].set_visible(False)
    fig.tight_layout()
    return fig


K_COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]


def reliability_by_k_figure(name: str, by_k: Mapping[str, dict]) -> Figure:
    """Calibration in mission, one spec: a small reliability diagram per k (asked at step k, then
    committed), side by side on the same axes, rather than one tangle of curves; the marker area is
    the bin's episodes; the legend is below the panels, on none of them."""
    ks = [k for k, s in by_k.items() if any(r["n"] for r in s["table"])] or list(by_k)[:1]
    cols = min(len(ks), 4)
    rows_n = -(-len(ks) // cols)
    fig = new_figure(2.5 * cols + 0.4, 2.6 * rows_n + 0.7)
    axes = np.atleast_1d(fig.subplots(rows_n, cols, sharex=True, sharey=True, squeeze=False)).ravel()
    for j, (ax, k) in enumerate(zip(axes, ks)):
        s = by_k[k]
        ax.plot([0, 1], [0, 1], color="k", ls="--", lw=1)
        rows = [r for r in s["table"] if r["n"]]
        color = K_COLORS[j % len(K_COLORS)]
        if rows:
            xs = np.array([r["predicted"] for r in rows])
            ys = np.array([r["observed"] for r in rows])
            n = np.array([r["n"] for r in rows])
            ci = np.array([wilson(round(r["observed"] * r["n"]), r["n"]) for r in rows]).reshape(-1, 2)
            yerr = np.clip(np.vstack([ys - ci[:, 0], ci[:, 1] - ys]), 0, None)
            ax.errorbar(xs, ys, yerr=yerr, fmt="-", lw=1, color=color, capsize=2, alpha=0.8)
            ax.scatter(xs, ys, s=8 + 60 * np.sqrt(n / n.max()), color=color, zorder=3, edgecolors="white", linewidths=0.5)
        ece = "n/a" if s["ece"] is None or not np.isfinite(s["ece"]) else f"{s['ece']:.3f}"
        ax.set_title(f"k = {k}: ECE {ece}, n {s['n']}", fontsize=8.5)
        ax.set_xlim(-0.03, 1.03)
        ax.set_ylim(-0.05, 1.05)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7.5)
        ax.spines[["top", "right"]].set_visible(False)
    for ax in axes[len(ks):]:
        ax.set_visible(False)
    for ax in axes[::cols]:
        ax.set_ylabel("delivered (fraction)", fontsize=8)
    for ax in axes[(rows_n - 1) * cols:]:
        ax.set_xlabel("predicted (bin mean)", fontsize=8)
    fig.suptitle(f"{name}: asked at step k, then committed", fontsize=9.5)
    handles = [Line2D([], [], color="k", ls="--", lw=1, label="perfect calibration"),
               Line2D([], [], color="#555", marker="o", lw=1, label="observed per bin, 95 % Wilson interval "
                      "(marker area: episodes in the bin)")]
    fig.tight_layout()
    fig.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncols=2, fontsize=7.5, frameon=False)
    return fig

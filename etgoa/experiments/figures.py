"""The PNG figures: deliveries (paper Fig. 2), confidence over time (Fig. 3), an example map
(Fig. 1) and a reliability diagram. Matplotlib's object API on the Agg canvas: no pyplot state.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from etgoa.experiments.maps import ExampleMap
from etgoa.model.hazards import CRATER, DUST

STRATEGY_LABELS = {"random": "random", "goa": "GOA", "etgoa": "ET-GOA", "periodic": "periodic"}
STRATEGY_COLORS = {"random": "#9e9e9e", "goa": "#1f77b4", "etgoa": "#d62728", "periodic": "#2ca02c"}
ARM_COLORS = ["#1f77b4", "#ff7f0e"]  # the paper: easy->hard->easy blue, hard->easy->hard orange


def _figure(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path)
    return path


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson interval of a proportion k / n."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def deliveries(envs: Mapping[str, Mapping[str, dict]], path: Path) -> Path:
    """Grouped bars: deliveries per strategy, one group per environment, 95 % Wilson intervals."""
    fig = _figure(7.5, 4.0)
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
    ax.set_title("Experiment 1: deliveries per strategy and environment (95 % Wilson intervals)")
    ax.legend(loc="lower left", fontsize=8, ncols=len(strategies))
    fig.tight_layout()
    return _save(fig, path)


def confidence(arms: Mapping[str, dict], events: Sequence[int], path: Path) -> Path:
    """Mean +- sd of the reported confidence per step for each arm (a step function: it holds
    between assessments); events as vertical lines.

    arms[arm] = {"mean": [...], "std": [...], "n": [...]} per step (None where no episode ran).
    """
    fig = _figure(7.5, 4.0)
    ax = fig.add_subplot()
    for j, (arm, tr) in enumerate(arms.items()):
        m = np.array([np.nan if v is None else v for v in tr["mean"]], float)
        s = np.array([np.nan if v is None else v for v in tr["std"]], float)
        t = np.arange(len(m))
        c = ARM_COLORS[j % len(ARM_COLORS)]
        label = f"{arm.replace('_', ' -> ')} (n = {tr['n'][0]} at t = 0, {tr['n'][-1]} at t = {len(m) - 1})"
        ax.plot(t, m, color=c, lw=2, drawstyle="steps-post", label=label)
        ax.fill_between(t, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), color=c, alpha=0.2, lw=0,
                        step="post")
    for e in events:
        ax.axvline(e, color="k", ls="--", lw=1)
        ax.text(e, 1.02, f" event t = {e}", fontsize=8, va="bottom")
    ax.set_ylim(-0.02, 1.1)
    ax.set_xlabel("step")
    ax.set_ylabel("reported confidence (delivery GOA)")
    ax.set_title("Experiment 2: ET-GOA confidence over time (mean +- sd)", pad=14)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)


def _draw_map(ax, m: ExampleMap, phase) -> None:
    W, H = m.size
    ax.set_facecolor("#3a3a3a")
    for x, y, r, kind in phase.hazards:
        if int(kind) == DUST:
            ax.add_patch(Circle((x, y), r, fc="#4a90d9", ec="#1f4e8c", alpha=0.45, lw=0.5))
    for x, y, r, kind in phase.hazards:
        if int(kind) == CRATER:
            ax.add_patch(Circle((x, y), r, fc="white", ec="#d62728", lw=1.0, alpha=0.9))
    for name, gx, gy in m.goals:
        ax.add_patch(Circle((gx, gy), m.reach_radius, fc="#2ca02c", ec="#145214", alpha=0.9))
        ax.annotate(name, (gx, gy), xytext=(4, 4), textcoords="offset points", color="#b6f2b6", fontsize=8)
    if len(phase.path) > 1:
        ax.plot(phase.path[:, 0], phase.path[:, 1], color="#ffd54f", lw=1.2)
    rx, ry = phase.rover
    ax.add_patch(Circle((rx, ry), m.fov_radius, fc="none", ec="#ff9800", lw=1.5))
    ax.plot([rx], [ry], "o", color="#ff9800", ms=5)
    ax.plot([m.start[0]], [m.start[1]], "s", color="white", ms=4)
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(-0.5, H - 0.5)
    ax.set_aspect("equal")
    ax.set_title(phase.title, fontsize=9)
    ax.tick_params(labelsize=7)


def example_maps(maps: Sequence[ExampleMap], path: Path) -> Path:
    """One row per map, one panel per phase: craters white/red, dust blue, goals green, FOV orange."""
    cols = max(len(m.phases) for m in maps)
    fig = _figure(3.3 * cols, 3.5 * len(maps))
    for i, m in enumerate(maps):
        for j, ph in enumerate(m.phases):
            ax = fig.add_subplot(len(maps), cols, i * cols + j + 1)
            _draw_map(ax, m, ph)
            if j == 0:
                ax.set_ylabel(f"{m.name}\n{m.strategy}, seed {m.seed}\n"
                              f"{'delivered' if m.delivered else 'not delivered'}", fontsize=8)
    fig.suptitle("Example world instance: rover and FOV (orange), goals (green), dust (blue), craters (white)",
                 fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def reliability(table: Sequence[dict], ece: float, title: str, path: Path) -> Path:
    """Observed delivery frequency against the mean reported probability per bin, with counts."""
    fig = _figure(4.8, 4.8)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], color="k", ls="--", lw=1, label="perfect calibration")
    rows = [r for r in table if r["n"]]
    xs = [r["predicted"] for r in rows]
    ys = [r["observed"] for r in rows]
    ci = np.array([wilson(round(r["observed"] * r["n"]), r["n"]) for r in rows]).reshape(-1, 2)
    yerr = np.clip(np.vstack([np.array(ys) - ci[:, 0], ci[:, 1] - np.array(ys)]), 0, None)
    ax.errorbar(xs, ys, yerr=yerr, fmt="o-", color="#d62728", capsize=3,
                label=f"GOA at t = 0 (ECE = {ece:.3f}); 95 % Wilson")
    for r in rows:
        ax.annotate(str(r["n"]), (r["predicted"], r["observed"]), xytext=(4, -10), textcoords="offset points",
                    fontsize=7)
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.set_aspect("equal")
    ax.set_xlabel("reported success probability (bin mean)")
    ax.set_ylabel("delivered (fraction)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return _save(fig, path)

"""The frontier figure: delivery rate against CPU seconds per episode (log scale), one marker per
setting with 95 % intervals on both axes, the Pareto frontier drawn through the points no other beats.
Two panels: the CPU of watching for a trigger and assessing (the experiment's measure), and of the
assessments alone (what a strategy that computes no SI would pay)."""
from __future__ import annotations

from pathlib import Path

from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from etgoa.experiments.figures import STRATEGY_COLORS, new_figure, save_figure
from etgoa.experiments.frontier import pareto

FAMILY_STYLE = {  # family -> (label, colour, marker)
    "evidence": ("ET-GOA, evidence trigger", STRATEGY_COLORS["etgoa"], "o"),
    "si": ("ET-GOA, the paper's SI trigger", "#ff7f0e", "s"),
    "periodic": ("periodic", STRATEGY_COLORS["periodic"], "^"),
    "goa": ("GOA (t = 0 only)", STRATEGY_COLORS["goa"], "D"),
}
PANELS = (("cpu_ms", "watching + assessing"), ("assess_cpu_ms", "assessments alone"))


def frontier(results: dict, path: Path) -> Path:
    return save_figure(frontier_figure(results), path)


def frontier_figure(results: dict):
    pts = results["points"]
    fig = new_figure(12.0, 5.4)
    axes = fig.subplots(1, 2, sharey=True)
    for ax, (key, title) in zip(axes, PANELS):
        seen = set()
        for name, s in pts.items():
            label, color, marker = FAMILY_STYLE[s["family"]]
            x, y = s[f"{key}_mean"] / 1e3, s["delivery_rate"]
            (xlo, xhi), (ylo, yhi) = (v / 1e3 for v in s[f"{key}_ci"]), s["delivery_ci"]
            ax.errorbar([x], [y], xerr=[[x - xlo], [xhi - x]], yerr=[[y - ylo], [yhi - y]], fmt=marker,
                        color=color, ms=6, capsize=2, lw=1, label=None if s["family"] in seen else label,
                        mec="black" if name == results["reference"] else color)
            seen.add(s["family"])
            ax.annotate(name.split(" ", 1)[-1] if s["family"] != "goa" else "GOA", (x, y),
                        textcoords="offset points", xytext=(4, 4), fontsize=7, color=color)
        front = pareto(list(pts), pts, f"{key}_mean")
        ax.plot([pts[a][f"{key}_mean"] / 1e3 for a in front], [pts[a]["delivery_rate"] for a in front],
                color="black", lw=1, ls="--", zorder=0, label="Pareto frontier (means)")
        ax.set_xscale("log")
        # the sweep spans about one decade: 1-2-5 ticks in plain numbers, the minor ones unlabelled
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel(f"process CPU s / episode, {title}")
        ax.set_title(title, fontsize=10)
        ax.spines[["top", "right"]].set_visible(False)
    axes[0].set_ylabel("delivery rate")
    n = next(iter(pts.values()))["episodes"]
    fig.suptitle(f"Compute frontier: {n} paired episodes per setting, seed {results['seed']} "
                 f"(95 % bootstrap intervals; labels: delta or period)", fontsize=10)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", fontsize=8, ncols=len(labels), frameon=False)
    return fig

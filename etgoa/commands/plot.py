"""`etgoa plot RECORD --out DIR`: a recorded run's confidence timeline and its map, as PNG and SVG.

From the same record `etgoa replay` reads (an `etgoa run --out` folder, its run.mcap, or a
.tlog with --spec): `timeline.png/.svg`, each goal's reported confidence held between assessments, the
assessments marked by trigger, and below it the Surprise Index of every step against its
threshold (the replayed core's, which with unchanged settings is the recorded one); and
`map.png/.svg`, the hazards the rover detected, its path, the goals and where it ended.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

GOAL_COLORS = ["#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"]
TRIGGER_MARKERS = {"initial": "o", "surprise": "v", "outlook": "P", "exhausted": "s", "periodic": "D", "resume": "^"}


def timeline(assessments: list[dict], steps: list[dict], delta: dict, names: list[str], end: dict,
             title: str, path: Path) -> Path:
    """assessments: {step, trigger, goal (chosen), goals: name -> confidence}; steps: {step, si} per step."""
    from etgoa.experiments.figures import new_figure, save_figure

    fig = new_figure(7.5, 5.4)
    ax, axs = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    last = max([end["step"]] + [a["step"] for a in assessments])
    for j, name in enumerate(names):
        c = GOAL_COLORS[j % len(GOAL_COLORS)]
        pts = [(a["step"], a["goals"][name]) for a in assessments if name in a["goals"]]
        if not pts:
            continue
        xs = [p[0] for p in pts] + [last]
        ys = [p[1] for p in pts] + [pts[-1][1]]
        ax.plot(xs, ys, color=c, lw=1.8, drawstyle="steps-post", label=name)
        for a in assessments:  # filled: the goal chosen at that assessment
            if name in a["goals"]:
                chosen = a["goal"] == name
                ax.plot([a["step"]], [a["goals"][name]], TRIGGER_MARKERS.get(a["trigger"], "o"), color=c,
                        mfc=c if chosen else "white", ms=8 if chosen else 6, zorder=4)
    for a in assessments:
        for axis in (ax, axs):
            axis.axvline(a["step"], color="0.6", lw=0.8, ls=":", zorder=1)
    kinds = list(dict.fromkeys(a["trigger"] for a in assessments))
    from matplotlib.lines import Line2D

    handles, _ = ax.get_legend_handles_labels()
    handles += [Line2D([], [], marker=TRIGGER_MARKERS.get(k, "o"), color="0.3", ls="none", label=f"{k} assessment")
                for k in kinds]
    handles.append(Line2D([], [], marker="o", color="0.3", mfc="white", ls="none", label="hollow: not chosen"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8, frameon=False)
    ax.set_ylim(-0.03, 1.05)
    ax.set_ylabel("reported confidence\n(delivery GOA)")
    ax.set_title(title, fontsize=10)
    # the Surprise Index per step: the lower, the more surprising; at or below delta it triggers
    floor = 1e-4
    for m, c in zip(delta, ("#d62728", "#4a90d9", "#2ca02c")):
        xs = [s["step"] for s in steps if s["si"].get(m) is not None]
        ys = [max(s["si"][m], floor) for s in steps if s["si"].get(m) is not None]
        axs.plot(xs, ys, ".-", color=c, lw=1, ms=4, label=f"SI {m}")
        axs.axhline(max(delta[m], floor), color=c, ls="--", lw=1)
    axs.set_yscale("log")
    axs.set_ylim(floor * 0.7, 1.6)
    axs.set_ylabel("Surprise Index\n(low = surprising)", fontsize=8)
    axs.set_xlabel("step")
    axs.tick_params(labelsize=8)
    d_txt = ", ".join(f"{m} {d:g}" for m, d in delta.items())
    handles, _ = axs.get_legend_handles_labels()
    handles.append(Line2D([], [], color="0.3", ls="--", label=f"threshold delta ({d_txt})"))
    axs.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1), fontsize=8, frameon=False)
    axs.text(1.01, 0.0, f"SI < {floor:g}\ndrawn at {floor:g}", transform=axs.transAxes, fontsize=7, va="bottom")
    for axis in (ax, axs):
        axis.spines[["top", "right"]].set_visible(False)
        axis.set_xlim(-1, last + 1)
    fig.tight_layout()
    return save_figure(fig, path)


def run_map(view, frames: list, end: dict, title: str, path: Path) -> Path:
    """The hazards detected at any step, the rover's path, goals, start and where the run ended."""

    from etgoa.experiments.figures import (
        draw_goals,
        draw_hazards,
        map_legend_handles,
        new_figure,
        outlined,
        save_figure,
    )

    W, H = view.world.width, view.world.height
    fig = new_figure(6.4, 5.6)
    ax = fig.add_subplot()
    ax.set_facecolor("#3a3a3a")
    seen = sorted({(h.kind, h.x, h.y, h.r) for _, hazards in frames for h in hazards})
    draw_hazards(ax, [(x, y, r) for kind, x, y, r in seen if kind == "dust"],
                 [(x, y, r) for kind, x, y, r in seen if kind != "dust"])
    P = np.array([(s.x, s.y) for s, _ in frames], float)
    if len(P) > 1:
        ax.plot(P[:, 0], P[:, 1], color="#ffd54f", lw=1.4, zorder=3)
    sx, sy = view.world.start
    ax.plot([sx], [sy], "s", color="white", mec="black", ms=5, zorder=4)
    names = list(view.goal_table.names)
    draw_goals(ax, [(n, g.x, g.y) for n, g in zip(names, view.goals)], view.world.reach_radius, (W, H))
    handles = map_legend_handles("rover path (reported)")[:4] + map_legend_handles()[5:]
    if len(P):
        ex, ey = P[-1]
        mark = {"delivered": "*", "broken": "X"}.get(end["outcome"], "o")
        ax.plot([ex], [ey], mark, color="#ff9800", mec="black", ms=14, zorder=7)
        ax.annotate(f"{end['outcome']} (t = {end['step']})", (ex, ey), xytext=(0, -12), textcoords="offset points",
                    ha="center", va="top", color="white", fontsize=8, zorder=8, path_effects=outlined())
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], marker=mark, color="#ff9800", mec="black", ls="none", ms=10, label="end"))
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(-0.5, H - 0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("x (cells, east)")
    ax.set_ylabel("y (cells, north)")
    ax.set_title(title, fontsize=10)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.02, 1), fontsize=8, frameon=False,
              title="hazards: as detected", title_fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def end_of(rec, result) -> dict:
    """How the recorded run ended, from its last frame's flags."""
    from etgoa_msgs.mavlink import etgoa as mav

    if not rec.frames:
        return {"outcome": "unknown", "step": 0}
    s = rec.frames[-1][0]
    outcome = ("delivered" if s.flags & mav.ETGOA_SENSOR_FLAGS_REACHED else
               "broken" if s.flags & mav.ETGOA_SENSOR_FLAGS_BROKEN else
               "over" if s.flags & mav.ETGOA_SENSOR_FLAGS_EPISODE_OVER else "last frame")
    return {"outcome": outcome, "step": int(s.step), "hits": int(s.hits)}


def configure(p):
    p.add_argument("record", help="an etgoa run --out folder, its run.mcap, or a SITL .tlog (then --spec)")
    p.add_argument("--out", required=True, help="folder for timeline.png/.svg and map.png/.svg")
    p.add_argument("--spec", help="the mission spec that ran (default: the record's run.json)")
    p.add_argument("--seed", type=int, help="the episode seed (default: the record's, else 0)")
    from etgoa.commands.replay import add_source_argument

    add_source_argument(p)


def main(args) -> int:
    from etgoa.commands.replay import open_record, replay, settings_view

    loaded = open_record("plot", args.record, args.spec, args.seed, need_frames=False, source=args.source)
    if loaded is None:
        return 2
    rec, spec = loaded
    view = settings_view(spec)
    from mission_specs.model.chart import a_priori_map

    result = replay(rec, view, a_priori_map(spec, rec.seed), rec.strategy) if rec.frames else {"decisions": [], "steps": [], "strategy": None}
    if rec.log_records:  # what the companion reported; the replay gives the per-step SI
        assessments = [{"step": r["step"], "trigger": r["trigger"], "goal": r["chosen"],
                        "goals": {g["name"]: g["confidence"] for g in r["goals"]}} for r in rec.log_records]
    else:
        assessments = result["decisions"]
    if not assessments:
        print(f"etgoa plot: {args.record}: no assessments recorded and no frames to replay", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    end = end_of(rec, result)
    if not rec.frames:
        end = {"outcome": "end", "step": assessments[-1]["step"]}
    names = list(view.goal_table.names)
    what = f"{Path(spec.path).stem}, seed {rec.seed}, {result['strategy'] or view.assessment.strategy}"
    made = [timeline(assessments, result["steps"], view.assessment.delta, names, end,
                     f"{what}: confidence per goal ({end['outcome']} at t = {end['step']})", out / "timeline.png")]
    if rec.frames:
        made.append(run_map(view, rec.frames, end, f"{what}: path and hazards detected", out / "map.png"))
    for p in made:
        print(f"{p} {p.with_suffix('.svg')}")
    return 0

"""report.md, the summary lines and the verdicts of the compute frontier (frontier.py's results)."""
from __future__ import annotations

from typing import Mapping

from etgoa.experiments import verdicts
from etgoa.experiments.frontier import fewer_beyond_noise, more_beyond_noise
from etgoa.experiments.report import fp, fx
from etgoa.experiments.verdicts import Verdict, signed

SI_AT_SHIPPED = "si 0.05"
PERIODIC_OF_EXPERIMENT1 = "periodic 10"


def _s(ms: float | None, nd: int = 3) -> str:
    return fx(None if ms is None else ms / 1e3, nd)


def _ci_s(ci) -> str:
    return f"{ci[0] / 1e3:.3f}..{ci[1] / 1e3:.3f}"


def beats_beyond_noise(c: Mapping) -> bool:
    """Whether a point is better than the reference by the data, not just by its means: significantly
    more deliveries at a CPU not shown to be higher, or significantly less CPU at deliveries not shown
    to be fewer."""
    lo, hi = c["cpu_ratio_ci"]
    return (more_beyond_noise(c) and lo <= 1.0) or (hi < 1.0 and not fewer_beyond_noise(c))


def _dominates(a: Mapping, b: Mapping) -> bool:
    """a at most b's CPU and at least its delivery rate, by the means, better in one."""
    return (a["cpu_ms_mean"] <= b["cpu_ms_mean"] and a["delivery_rate"] >= b["delivery_rate"]
            and (a["cpu_ms_mean"] < b["cpu_ms_mean"] or a["delivery_rate"] > b["delivery_rate"]))


def cheaper_verdict(res: Mapping, other: str, statement: str) -> Verdict | None:
    """The shipped ET-GOA against `other`: not fewer deliveries (McNemar) at less CPU (the paired ratio's
    interval above 1)."""
    pts = res["points"]
    if other not in pts:
        return None
    c = pts[other]["against_reference"]
    ref = pts[res["reference"]]
    lo, hi = c["cpu_ratio_ci"]
    text = (f"deliveries {ref['deliveries']} vs {pts[other]['deliveries']} of {ref['episodes']} (McNemar p "
            f"{fp(c['mcnemar']['p'])}), {other}'s CPU {fx(c['cpu_ratio'], 2)}x the shipped setting's "
            f"(95 % CI {lo:.2f}..{hi:.2f}; assessments alone {fx(c['assess_cpu_ratio'], 2)}x)")
    held = not more_beyond_noise(c) and lo > 1.0
    within = None if held else bool(not more_beyond_noise(c) and hi >= 1.0)
    return Verdict(f"shipped ET-GOA vs {other}", held, text, within, statement)


def undominated_verdict(res: Mapping, family: str | None, name: str, statement: str) -> Verdict:
    """No point (of `family`, or any) beats the shipped ET-GOA on both axes by the means; a miss is
    beyond noise when some dominating point beats it by the data."""
    pts, ref = res["points"], res["reference"]
    rivals = [a for a, s in pts.items() if a != ref and (family is None or s["family"] == family)]
    dominating = [a for a in rivals if _dominates(pts[a], pts[ref])]
    beyond = [a for a in dominating if beats_beyond_noise(pts[a]["against_reference"])]
    if not dominating:
        text = f"none of {', '.join(rivals)} has at most its CPU and at least its delivery rate"
    else:
        text = "; ".join(f"{a}: delivery rate {signed(pts[a]['against_reference']['delivery_diff'], 3)} "
                         f"(McNemar p {fp(pts[a]['against_reference']['mcnemar']['p'])}) at "
                         f"{fx(pts[a]['against_reference']['cpu_ratio'], 2)}x the CPU" for a in dominating)
    held = not dominating
    return Verdict(name, held, text, None if held else not beyond, statement)


def frontier_verdicts(res: Mapping) -> list[Verdict]:
    out = [v for v in (
        cheaper_verdict(res, PERIODIC_OF_EXPERIMENT1, "Experiment 1's comparison, by CPU: not fewer deliveries "
                                                      "at less CPU"),
        cheaper_verdict(res, SI_AT_SHIPPED, "the evidence trigger against the paper's at the same delta: "
                                            "not fewer deliveries at less CPU")) if v]
    out.append(undominated_verdict(res, "periodic", "no periodic setting dominates the shipped ET-GOA",
                                   "by the means: at most its CPU with at least its delivery rate"))
    out.append(undominated_verdict(res, None, "the shipped ET-GOA is on the frontier",
                                   "no setting of the sweep dominates it by the means"))
    return out


def _setting(name: str, s: Mapping) -> str:
    value = name.split(" ", 1)[-1]
    return {"evidence": f"ET-GOA evidence, delta {value}", "si": f"ET-GOA SI, delta {value}",
            "periodic": f"periodic every {value}", "goa": "GOA (t = 0 only)"}[s["family"]]


def table(res: Mapping) -> list[str]:
    """One row per point: the frontier's table (README and report.md)."""
    pts, ref, front = res["points"], res["reference"], set(res["pareto"])
    lines = ["| setting | delivery rate (95 % CI) | CPU s / episode (95 % CI) | of it assessing "
             "| assessments / episode | vs shipped: delivery diff (95 % CI), McNemar p "
             "| vs shipped: CPU ratio (95 % CI) | frontier |",
             "|---|---|---|---|---|---|---|---|"]
    for name, s in pts.items():
        c = s.get("against_reference")
        diff = "reference" if c is None else (f"{signed(c['delivery_diff'], 3)} ({signed(c['delivery_diff_ci'][0], 3)}"
                                              f"..{signed(c['delivery_diff_ci'][1], 3)}), p {fp(c['mcnemar']['p'])}")
        ratio = "1" if c is None else f"{c['cpu_ratio']:.2f} ({c['cpu_ratio_ci'][0]:.2f}..{c['cpu_ratio_ci'][1]:.2f})"
        lines.append(f"| {'**' if name == ref else ''}{_setting(name, s)}{'**' if name == ref else ''} | "
                     f"{s['delivery_rate']:.3f} ({s['delivery_ci'][0]:.3f}..{s['delivery_ci'][1]:.3f}) | "
                     f"{_s(s['cpu_ms_mean'])} ({_ci_s(s['cpu_ms_ci'])}) | {_s(s['assess_cpu_ms_mean'])} | "
                     f"{s['assessments_mean']:.1f} | {diff} | {ratio} | {'yes' if name in front else ''} |")
    return lines


def _compute(res: Mapping) -> list[str]:
    lines = ["| setting | watching CPU s | assessing CPU s | core CPU s (belief too) | assessment wall s "
             "| assessing CPU ms / assessment | triggers |", "|---|---|---|---|---|---|---|"]
    for name, s in res["points"].items():
        trig = ", ".join(f"{k} {n}" for k, n in s["triggers"].items())
        lines.append(f"| {_setting(name, s)} | {_s(s['watch_cpu_ms_mean'])} | {_s(s['assess_cpu_ms_mean'])} | "
                     f"{_s(s['core_cpu_ms_mean'])} | {_s(s['compute_ms_mean'])} | "
                     f"{fx(s['assess_cpu_ms_per_assessment'], 1)} | {trig} |")
    return lines


def report(res: Mapping, command: str = "") -> str:
    n = next(iter(res["points"].values()))["episodes"]
    specs = ", ".join(f"`{name}` ({res['weights'][name]:.3g})" for name in res["specs"])
    a = "; ".join(f"{name}: belief {v['belief']}, {v['predictive']} predictive, outlook {v['outlook']}, "
                  f"{v['rollouts']} rollouts, horizon {v['horizon']}" for name, v in res["assessment"].items())
    out = [f"# Compute frontier: deliveries against CPU per episode", ""]
    if command:
        out += [f"`{command}`", ""]
    out += verdicts.summary(frontier_verdicts(res))
    out += [f"Specs (weight): {specs}. {n} episodes per setting (episode seeds {res['seed']} x 1000003 + i, "
            f"i < {res['episodes']}, the same for every setting), transport {res['transport']}, "
            f"{res['timing']['executor']}. Every setting keeps the spec's assessment but for the field it sweeps: {a}.",
            "",
            "CPU is process CPU (`time.process_time`) measured inside the episode: the assessments plus watching for a "
            "trigger at every step (the SIs, the trigger's update, the outlook, absorbing the step). The core computes "
            "the SIs whatever the strategy (each decision reports them), so periodic and GOA pay for watching too: "
            "the column *of it assessing* is the assessments alone. Intervals: 95 % bootstrap "
            f"({res.get('bootstrap', 2000)} paired resamples of the episodes, stratified by spec); the differences "
            "against the shipped setting (bold) are paired by episode seed.", ""]
    out += table(res) + ["", "## Compute", ""] + _compute(res)
    out += ["", f"Pareto frontier by the means (CPU, delivery rate): {', '.join(res['pareto'])}.", "",
            f"Wall {res['timing'].get('total_s', res['timing']['experiment_s']):.0f} s.", ""]
    return "\n".join(out)


def summary_lines(res: Mapping) -> list[str]:
    n = next(iter(res["points"].values()))["episodes"]
    lines = [f"Compute frontier: {n} episodes per setting, seed {res['seed']}"]
    for name, s in res["points"].items():
        lines.append(f"  {name:14s} delivery {s['delivery_rate']:.3f}  CPU {_s(s['cpu_ms_mean'])} s/episode "
                     f"({s['assessments_mean']:.1f} assessments){'  *' if name in res['pareto'] else ''}")
    for v in frontier_verdicts(res):
        lines.append(f"  {v.name}: {'held' if v.held else verdicts.noise_word(v)}")
    return lines

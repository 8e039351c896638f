"""report.md for each experiment: tables, statistics, hypothesis verdicts, calibration, compute."""
from __future__ import annotations

from etgoa.experiments import verdicts
from etgoa.experiments.common import STRATEGY_LABELS

NOISE_NOTE = (
    "The world model M is the truth's own transition function (`sitl_sim.world.transition`) with the "
    "truth's parameters: actuation noise (any action replaced by one of the other three with p = "
    "`vehicle.action_noise`) everywhere, dust slip (p = `vehicle.dust_slip`) inside dust, the same crater-hit, "
    "breaking and reach rules, and the same delivery budget. Only its random numbers differ (the episode's model "
    "stream, independent of the truth's motion stream) and its map is the agent's belief. In the static "
    "environment the a-priori map is the truth, so the remaining error is Monte Carlo: with R rollouts the "
    "reported probability has sd sqrt(p(1-p)/R) <= 0.5/sqrt(R) (0.016 at R = 1000), plus the finite number of "
    "episodes per bin.")


def fp(p) -> str:
    if p is None:
        return "n/a"
    return "< 1e-16" if p < 1e-16 else f"{p:.3g}"


def pv(p) -> str:
    """'p = 0.0123' or 'p < 1e-16'."""
    f = fp(p)
    return f"p {f}" if f.startswith("<") else f"p = {f}"


def fx(x, nd: int = 3) -> str:
    return "n/a" if x is None else f"{x:.{nd}f}"


def verdict(ok) -> str:
    return "**holds**" if ok else "**FAILS**"


def _t(t: dict) -> str:
    return f"t({fx(t['df'], 1)}) = {fx(t['t'], 2)}, {pv(t['p'])}"


def strategy_label(s: str) -> str:
    """A strategy as the paper names it (`etgoa` -> `ET-GOA`); unknown ones as they are."""
    return STRATEGY_LABELS.get(s, s)


def _compute_table(groups: dict) -> list[str]:
    lines = ["| group | strategy | episodes | assessments / episode (sd) | assessment ms / episode | ms / assessment "
             "| episode wall ms | triggers |", "|---|---|---|---|---|---|---|---|"]
    for g, by_s in groups.items():
        for s, v in by_s.items():
            trig = ", ".join(f"{k} {n}" for k, n in v["triggers"].items()) or "none"
            lines.append(f"| {g} | {strategy_label(s)} | {v['episodes']} | {fx(v['assessments_mean'], 2)} "
                         f"({fx(v['assessments_sd'], 2)}) | {fx(v['compute_ms_mean'], 1)} | "
                         f"{fx(v['compute_ms_per_assessment'], 2)} | {fx(v['wall_ms_mean'], 1)} | {trig} |")
    return lines


def _calibration(cal: dict) -> list[str]:
    lines = [f"GOA strategy, static environment, the chosen goal's reported success probability at t = 0 against "
             f"the realized delivery: {cal['episodes']} episodes ({cal['seeds']}), {cal['rollouts']} rollouts per "
             f"goal.", "",
             f"- **ECE = {cal['ece']:.4f}** (target <= 0.05: {'met' if cal['ece'] <= 0.05 else 'NOT met'}); "
             f"Brier score {cal['brier']:.4f}; mean reported {fx(cal['mean_predicted'])}, observed delivery rate "
             f"{fx(cal['observed_rate'])}; Spiegelhalter's z = {fx(cal['spiegelhalter_z'], 2)} ("
             f"{pv(cal['spiegelhalter_p'])}; a small p would mean miscalibration). "
             f"{cal['episodes'] - cal['episodes_below_top_bin']} of the {cal['episodes']} episodes fall in the top bin; "
             f"over the other {cal['episodes_below_top_bin']} alone the ECE is {fx(cal['ece_below_top_bin'])}.", "",
             "| bin | n | mean reported | observed | observed - reported |", "|---|---|---|---|---|"]
    for r in cal["table"]:
        lines.append(f"| [{r['lo']:.1f}, {r['hi']:.1f}{']' if r['hi'] >= 1 else ')'} | {r['n']} | "
                     f"{fx(r['predicted'])} | {fx(r['observed'])} | {fx(r['gap'])} |")
    return lines + ["", NOISE_NOTE]


def performance(res: dict) -> str:
    st, envs = res["stats"], res["environments"]
    strategies = list(dict.fromkeys(s for e in envs.values() for s in e))
    found = verdicts.performance_verdicts(res)
    by_name = {v.name: v for v in found}
    L = ["# Experiment 1: improvements to performance", "", *verdicts.summary(found),
         "## Setup", "",
         f"{res['episodes']} episodes per strategy and environment, seed {res['seed']} (episode i uses seed "
         f"{res['seed']} * 1000003 + i for every strategy and environment: the paired design), transport "
         f"`{res['transport']}`, rollouts {', '.join(f'{k} {v}' for k, v in res['rollouts'].items())} "
         f"({res.get('assessment_settings', '')}), "
         f"{res['jobs']} jobs. Wall time: experiment {res['timing']['experiment_s']:.1f} s, calibration "
         f"{res['timing']['calibration_s']:.1f} s ({res['timing']['calibration_extra_episodes']} extra episodes).",
         "", "## Deliveries", "",
         "| environment | " + " | ".join(strategy_label(s) for s in strategies) + " |",
         "|---|" + "---|" * len(strategies)]
    for env, by_s in envs.items():
        L.append(f"| {env} | " + " | ".join(f"{by_s[s]['deliveries']}/{by_s[s]['episodes']}" if s in by_s else "-"
                                            for s in strategies) + " |")
    L += ["", "## Statistics", ""]
    if "environment" in st:
        L.append(f"- Static vs dynamic deliveries (Student t, all episodes of the paper's three conditions, as the "
                 f"paper's t(598)): {_t(st['environment'])}; static mean {fx(st['environment']['mean_a'])}, dynamic "
                 f"{fx(st['environment']['mean_b'])}. Over all four strategies: {_t(st['environment_all'])}.")
    for env, e in st["per_environment"].items():
        a, a4 = e["anova"], e["anova_all"]
        L.append(f"- {env}: one-way ANOVA over {', '.join(map(strategy_label, a['groups']))}: F({a['df_between']}, "
                 f"{a['df_within']}) = {fx(a['F'], 2)}, {pv(a['p'])}; over all four: F({a4['df_between']}, "
                 f"{a4['df_within']}) = {fx(a4['F'], 2)}, {pv(a4['p'])}.")
    L += ["", "Tukey HSD (diff = mean of the first minus the second, in deliveries per episode):", "",
          "| environment | pair | diff | p (three conditions) | p (all four) |", "|---|---|---|---|---|"]
    for env, e in st["per_environment"].items():
        for pair, v in e["tukey_all"].items():
            three = e["tukey"].get(pair)
            L.append(f"| {env} | {pair} | {fx(v['diff'], 2)} | {fp(three['p']) if three else '-'} | {fp(v['p'])} |")
    L += ["", "## Hypotheses", "", f"Judged on Tukey HSD over the paper's three conditions, alpha = {st['alpha']}.", ""]
    for h, v in st["hypotheses"].items():
        L.append(f"- **{h}** ({v['statement']}): {verdict(v['holds'])}")
        for name, c in v["checks"].items():
            L.append(f"  - {name}: diff {fx(c['diff'], 2)}, {pv(c['p'])} -> {'yes' if c['holds'] else 'no'}")
    L += ["", "## Assessments and compute per strategy", "",
          "Assessment time is the ET-GOA core's own time (rollouts, outcome assessment, experience buffer); episode "
          "wall time includes the truth world.", ""]
    L += _compute_table(envs)
    if res.get("against_periodic"):
        L += ["", "ET-GOA against periodic re-assessment on the same episodes (the trigger exists to save compute: "
              "the target is at least periodic's deliveries, or fewer with paired McNemar p > 0.05, at at most half "
              "its assessments per episode):", "",
              "| environment | deliveries ET-GOA / periodic | only ET-GOA / only periodic | McNemar p | "
              "assessments / episode ET-GOA / periodic | ratio | target |", "|---|---|---|---|---|---|---|"]
        for env, c in res["against_periodic"].items():
            m = c["mcnemar"]
            L.append(f"| {env} | {c['deliveries'][0]} / {c['deliveries'][1]} | {m['only_a']} / {m['only_b']} | "
                     f"{fp(m['p'])} | {fx(c['assessments'][0], 2)} / {fx(c['assessments'][1], 2)} | "
                     f"{fx(c['ratio'], 2)} | {verdicts.noise_word(by_name[f'ET-GOA vs periodic, {env}'])} |")
    L += ["", "## Calibration", ""]
    L += _calibration(res["calibration"]) if res.get("calibration") else ["Not run (--calibration-episodes 0)."]
    if res.get("calibration_main"):
        L += ["", "For contrast, over the main episodes (the same t = 0 probability; in the dynamic environment the "
              "map changes at the event without the agent knowing, so no t = 0 assessment can be calibrated there):", ""]
        for env, c in res["calibration_main"].items():
            L.append(f"- {env}, GOA: ECE {fx(c['ece'])} over {c['episodes']} episodes (mean reported "
                     f"{fx(c['mean_predicted'])}, delivered {fx(c['observed_rate'])})")
    L += ["", "## Files", "", "`results.json`, `episodes.csv` (one row per environment, strategy and episode), "
          + ", ".join(f"`{f}`" for f in res.get("figures", [])) + ". The example map is episode 0 run in-process."]
    return "\n".join(L) + "\n"


def difficulty(res: dict) -> str:
    st = res["stats"]
    a, b = st["arms"]
    arms = res["arms"]
    L = ["# Experiment 2: detecting changes in difficulty", "", *verdicts.summary(verdicts.difficulty_verdicts(res)),
         "## Setup", "",
         f"{res['episodes']} episodes per arm, seed {res['seed']} (episode i uses seed {res['seed']} * 1000003 + i in "
         f"both arms), strategy {strategy_label(res['strategy'])}, transport `{res['transport']}`, rollouts "
         f"{', '.join(f'{k} {v}' for k, v in res['rollouts'].items())} ({res.get('assessment_settings', '')}), "
         f"{res['jobs']} jobs, events at steps "
         f"{', '.join(map(str, res['events']))}. Wall time {res['timing']['experiment_s']:.1f} s.", "",
         "Points: the initial assessment (t = 0) and, after each event, the first assessment at or after the "
         "event's step and before the next event's step. An episode without one (the rover broke before the "
         "event, or ET-GOA did not re-assess in that window) gives null there; n is given per point and the "
         "Welch t-tests use the available values.", "",
         "## Confidence at the initial assessment and after each event", "",
         f"| point | {a} mean (sd) | n | {b} mean (sd) | n | Welch t | p | expected higher | verdict |",
         "|---|---|---|---|---|---|---|---|---|"]
    for name, t in st["points"].items():
        L.append(f"| {name} | {fx(t['mean_a'])} ({fx(t['sd_a'])}) | {t['n_a']} | {fx(t['mean_b'])} ({fx(t['sd_b'])}) "
                 f"| {t['n_b']} | t({fx(t['df'], 1)}) = {fx(t['t'], 2)} | {fp(t['p'])} | {t['expected_higher'] or '-'} "
                 f"| {'yes' if t['holds'] else 'no'} |")
    h3 = st["hypotheses"]["H3"]
    L += ["", "## Hypothesis", "", f"- **H3** ({h3['statement']}), alpha = {st['alpha']}: {verdict(h3['holds'])}", ""]
    steps_lines = []
    for arm, v in arms.items():
        for p, s in v["assessment_steps"].items():
            got = [x for x in s if x is not None]
            if got and p != "initial":
                steps_lines.append(f"- {arm}, {p}: assessment step median {sorted(got)[len(got) // 2]}, "
                                   f"range {min(got)}-{max(got)}, missing {len(s) - len(got)}")
    L += ["When the after-event assessments happened:", ""] + steps_lines
    L += ["", "Missing values per point (ended before the event / no assessment in the window):", ""]
    for arm, v in arms.items():
        L.append(f"- {arm}: " + "; ".join(f"{p} {m['ended_before_event']} / {m['no_assessment_in_window']}"
                                          for p, m in v["missing"].items()))
    ss = res.get("stats_settled")
    if ss:
        L += ["", "Sensitivity: dropping episodes that ended before an event keeps only the survivors of the hard "
              "phase. Counting them at their known outcome instead (broken 0, delivered 1):", ""]
        for name, t in ss["points"].items():
            L.append(f"- {name}: {a} {fx(t['mean_a'])} (n {t['n_a']}) vs {b} {fx(t['mean_b'])} (n {t['n_b']}), "
                     f"Welch t({fx(t['df'], 1)}) = {fx(t['t'], 2)}, {pv(t['p'])}: "
                     f"{'yes' if t['holds'] else 'no'}")
        L.append(f"- H3 on these values: {verdict(ss['hypotheses']['H3']['holds'])}")
    L += ["", "## Assessments and compute per arm", ""]
    L += _compute_table({arm: {res["strategy"]: v} for arm, v in arms.items()})
    L += ["", "## Files", "", "`results.json`, `episodes.csv` (one row per arm and episode), "
          + ", ".join(f"`{f}`" for f in res.get("figures", [])) + ". The example map is episode 0 run in-process."]
    return "\n".join(L) + "\n"

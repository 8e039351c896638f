"""Calibration over a declared mission population: pooled at the missions' frequencies, per spec, and on
subgroups defined by what the agent itself had seen when asked.

    etgoa experiment calibration --population mission_specs/populations/shipped.toml [--split test]

The episodes are the in-mission calibration's (in_mission.py: asked at k, then committed) on the split's
seeds. Record i of spec s gets weight pi_s / N_s (pi_s the spec's normalised weight, N_s the episodes
run of it), so the pooled figures at k are those of missions drawn from the population and still
running at k. A subgroup keeps the records whose agent had (or had not) seen something by k, a
property of the agent's information only, so an honest agent should be calibrated on each.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np

from etgoa.experiments import calibration_experiment, same_information
from etgoa.experiments.files import shown_path
from etgoa.experiments.population import Population
from etgoa.experiments.weighted_calibration import weighted_calibration

# what the agent had seen by k: each name a subgroup (the record field's value), None = not recorded
SUBGROUPS = {
    "map contradicted": ("map_contradicted", True),
    "map not contradicted": ("map_contradicted", False),
    "a-priori hazard refuted": ("refuted", True),
    "hazard no map had seen": ("unmapped_seen", True),
    "dust seen": ("dust_seen", True),
    "no dust yet": ("dust_seen", False),
}
TARGET_POOLED_ECE, TARGET_SUBGROUP_ECE, TARGET_Z, SUBGROUP_MIN_N = 0.03, 0.05, 3.0, 200
TARGET_K = (15, 25, 35)


def weights_for(rows: Sequence[dict], pop: Population, names: Sequence[str], episodes: int) -> np.ndarray:
    """pi_s / N_s per record (names[j] is member j's spec name in the rows)."""
    weight = {name: m.weight for name, m in zip(names, pop.members)}
    return np.array([weight[r["spec"]] / episodes for r in rows])


def _stats(rows: Sequence[dict], w: np.ndarray | None) -> dict:
    return weighted_calibration([r["predicted"] for r in rows], [bool(r["delivered"]) for r in rows], w)


def _ok(s: dict, ece_target: float) -> bool:
    return (s["ece"] is not None and s["ece"] <= ece_target
            and all(s[z] is not None and abs(s[z]) < TARGET_Z for z in ("spiegelhalter_z", "citl_z")))


def summarize(rows: Sequence[dict], w: np.ndarray, at: Sequence[int], names: Sequence[str]) -> dict:
    """{"pooled": k -> stats, "per_spec": spec -> k -> stats, "subgroups": name -> k -> stats}, with targets."""
    rows = [dict(r, dust_seen=r.get("dust_steps", 0) > 0) for r in rows]
    out = {"pooled": {}, "per_spec": {n: {} for n in names}, "subgroups": {g: {} for g in SUBGROUPS}}
    for k in at:
        idx = [i for i, r in enumerate(rows) if r["at"] == k]
        s = _stats([rows[i] for i in idx], w[idx])
        s["target"] = _ok(s, TARGET_POOLED_ECE) if k in TARGET_K else None
        out["pooled"][str(k)] = s
        for n in names:
            out["per_spec"][n][str(k)] = _stats([rows[i] for i in idx if rows[i]["spec"] == n], None)
        for g, (field, value) in SUBGROUPS.items():
            keep = [i for i in idx if rows[i].get(field) is value]
            s = _stats([rows[i] for i in keep], w[keep])
            s["target"] = (_ok(s, TARGET_SUBGROUP_ECE) if k in TARGET_K and s["n"] >= SUBGROUP_MIN_N else None)
            out["subgroups"][g][str(k)] = s
    return out


def run(pop: Population, split: str, at: Sequence[int], jobs: int = 1, progress: bool = True,
        scheduler: str | None = None, episodes: int | None = None, specs=None) -> tuple[dict, list[dict]]:
    """The population's calibration on `split`'s seeds (`episodes` overrides the split's count; `specs`,
    the members' loaded specs with the command line's overrides)."""
    from companion.rollout_kernel import compiled_path

    seeds = pop.seeds(split)
    n = episodes or seeds.episodes
    base, rows = calibration_experiment.run(specs, n, seeds.seed, at, jobs, progress, scheduler)
    names = [calibration_experiment.spec_name(s) for s in specs]
    w = weights_for(rows, pop, names, n)
    results = {
        "experiment": "calibration", "population": shown_path(pop.path), "split": split, "seed": seeds.seed,
        "episodes": n, "episodes_declared": seeds.episodes, "at": list(at), "jobs": jobs,
        "weights": {name: m.weight for name, m in zip(names, pop.members)},
        "settings": base["settings"], "rollout_path": "compiled" if compiled_path() else "numpy",
        "records": base["records"],
        "population_summary": summarize(rows, w, at, names),
        "summary": base["summary"], "same_information": base["same_information"], "timing": base["timing"],
    }
    return results, rows


def _f(x, fmt="{:.3f}") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def _verdict(t) -> str:
    return "" if t is None else ("met" if t else "MISSED")


def _row(label: str, k: str, s: dict) -> str:
    return (f"| {label} | {k} | {s['n']} | {_f(s['n_eff'], '{:.0f}')} | {_f(s['mean_predicted'])} | "
            f"{_f(s['observed'])} | {_f(s['ece'])} | {_f(s['brier'])} | {_f(s['spiegelhalter_z'], '{:+.2f}')} | "
            f"{_f(s['citl_z'], '{:+.2f}')} | {_verdict(s.get('target'))} |")


HEAD = ["| | k | n | n_eff | mean predicted | observed | ECE | Brier | Spiegelhalter z | CITL z | target |",
        "|---|---|---|---|---|---|---|---|---|---|---|"]


def report(res: dict, command: str = "") -> str:
    ps = res["population_summary"]
    weights = ", ".join(f"{n} {w:.3f}" for n, w in res["weights"].items())
    lines = [f"# Calibration over the population {Path(res['population']).name}: {res['split']} seeds",
             "", f"Population `{res['population']}`, {res['split']} split: run seed {res['seed']}, {res['episodes']} "
             f"episodes per spec (the file declares {res['episodes_declared']}); weights {weights}.",
             f"Settings: {res['settings']}; {res.get('rollout_path', 'unrecorded')} rollout path.", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += ["Asked at step k (a pure question: the episode runs on undisturbed), then committed to the answer. "
              "Pooled figures weigh each record by its spec's weight over its spec's episodes; n_eff is Kish's "
              "effective size. ECE over 10 equal bins; Spiegelhalter z and calibration-in-the-large (CITL) z, "
              f"|z| >= {TARGET_Z:g} miscalibrated. Targets (k = {', '.join(map(str, TARGET_K))}): pooled ECE <= "
              f"{TARGET_POOLED_ECE}, subgroups with n >= {SUBGROUP_MIN_N} ECE <= {TARGET_SUBGROUP_ECE}, both |z| < "
              f"{TARGET_Z:g}.", "", "## Pooled", ""] + HEAD
    lines += [_row("pooled", k, s) for k, s in ps["pooled"].items()]
    lines += ["", "### Pooled reliability per bin (weighted; interval: Wilson at n_eff)", "",
              "| k | bin | n | n_eff | predicted | observed | 95 % interval |", "|---|---|---|---|---|---|---|"]
    for k, s in ps["pooled"].items():
        for b in s["table"]:
            if b["n"]:
                lo, hi = b["interval"]
                lines.append(f"| {k} | {b['lo']:.1f}-{b['hi']:.1f} | {b['n']} | {b['n_eff']:.0f} | "
                             f"{b['predicted']:.3f} | {b['observed']:.3f} | {lo:.3f}-{hi:.3f} |")
    lines += ["", "## Subgroups by what the agent had seen by k (pooled weights)", ""] + HEAD
    for g, by_k in ps["subgroups"].items():
        lines += [_row(g, k, s) for k, s in by_k.items() if s["n"]]
    lines += ["", "## Per spec (unweighted)", ""] + HEAD
    for name, by_k in ps["per_spec"].items():
        lines += [_row(name, k, s) for k, s in by_k.items()]
    lines += same_information.report_lines(res.get("same_information", []))
    lines += ["", f"Wall time {res['timing']['experiment_s']:.0f} s with {res['jobs']} jobs."]
    return "\n".join(lines) + "\n"


def figure(title: str, by_k: dict, path_stem: Path) -> list[str]:
    """A reliability diagram, one curve per k, each bin's Wilson interval at its effective size."""
    from etgoa.experiments.figures import new_figure

    fig = new_figure(5.6, 5.2)
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1], color="k", ls="--", lw=1, label="perfect calibration")
    colors = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]
    for j, (k, s) in enumerate(by_k.items()):
        rows = [b for b in s["table"] if b["n"]]
        if not rows:
            continue
        xs = np.array([b["predicted"] for b in rows])
        ys = np.array([b["observed"] for b in rows])
        ci = np.array([b["interval"] for b in rows]).reshape(-1, 2)
        yerr = np.clip(np.vstack([ys - ci[:, 0], ci[:, 1] - ys]), 0, None)
        ax.errorbar(xs + 0.006 * (j - 1.5), ys, yerr=yerr, fmt="o-", ms=4, capsize=2, color=colors[j % len(colors)],
                    label=f"k = {k}: ECE {_f(s['ece'])}, CITL z {_f(s['citl_z'], '{:+.1f}')}, n {s['n']}")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.08)
    ax.set_aspect("equal")
    ax.set_xlabel("predicted probability of delivery (bin mean)")
    ax.set_ylabel("delivered (fraction, 95 % Wilson interval at n_eff)")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper left", fontsize=7, frameon=True)
    fig.tight_layout()
    made = []
    for ext in ("png", "svg"):
        p = path_stem.with_suffix(f".{ext}")
        fig.savefig(p)
        made.append(p.name)
    return made


def write_figures(res: dict, out: Path) -> list[str]:
    ps = res["population_summary"]
    made = figure(f"population {Path(res['population']).stem}, pooled ({res['split']} seeds)", ps["pooled"],
                  out / "reliability-pooled")
    for g, by_k in ps["subgroups"].items():
        slug = g.replace(" ", "-").replace("/", "-")
        made += figure(f"population {Path(res['population']).stem}: {g}", by_k, out / f"reliability-{slug}")
    for name, by_k in ps["per_spec"].items():
        made += figure(f"{name} ({res['split']} seeds)", by_k, out / f"reliability-{name}")
    return made


def summary_lines(res: dict) -> list[str]:
    ps = res["population_summary"]
    lines = [f"Calibration over {Path(res['population']).name} ({res['split']} seeds, run seed {res['seed']}, "
             f"{res['episodes']} episodes per spec)"]
    for label, by_k in [("pooled", ps["pooled"])] + list(ps["subgroups"].items()):
        parts = [f"k={k} ECE {_f(s['ece'])} z {_f(s['spiegelhalter_z'], '{:+.1f}')} CITL {_f(s['citl_z'], '{:+.1f}')}"
                 f" (n {s['n']}){' ' + _verdict(s.get('target')) if s.get('target') is not None else ''}"
                 for k, s in by_k.items() if s["n"]]
        lines.append(f"  {label:24s} " + "  ".join(parts))
    return lines

"""What fires ET-GOA's assessments, and what they cost against periodic re-assessment's.

    python -m bench.trigger_anatomy [--spec experiment1_dynamic] [--seed 11] [--episodes 200] [--period 10]

Runs the spec's ET-GOA and periodic every P steps on the same episodes, back to back in one process
(so their process CPU meets the same machine), and prints per kind of assessment (initial, surprise,
outlook, exhausted, periodic) how many an episode, at which steps, at what CPU and horizon, and how
often each changed the goal; then the count a trigger would need to reach half periodic's
assessment CPU, beside what an oracle that re-assessed only to change the goal would spend.

Last, an estimate (not a measurement) of a two-stage assessment: n1 rollouts per goal first, stop
when the best goal's Wilson interval clears every other's, else go on to the spec's rollouts. It
replays each recorded assessment's goal probabilities as the truth, draws what the first stage
would have seen and takes the CPU as linear in the rollouts (optimistic: an assessment has fixed
costs), for both strategies alike and for ET-GOA alone.

For training seeds only (the shipped population's is 11): nothing may be chosen on a test seed.
Episode 0 is run once before the record: the first call loads the compiled kernels.
"""
from __future__ import annotations

import argparse
import math
from collections import Counter
from dataclasses import replace

import numpy as np

from etgoa.experiments.inprocess_episode import run_episode
from etgoa.experiments.inprocess_transport import policies_for
from etgoa.experiments.population import held_out_seeds
from etgoa.experiments.runner import episode_seed
from mission_specs import resolve
from mission_specs.load import load_spec


def records(spec, period: int, seed: int, episodes: int) -> dict[str, list]:
    pol = policies_for(spec)
    settings = {"etgoa": ("etgoa", spec),
                "periodic": ("periodic", replace(spec, assessment=replace(spec.assessment, period=period)))}
    run_episode(spec, pol, "etgoa", episode_seed(seed, 0))  # warm-up, not recorded
    out: dict[str, list] = {k: [] for k in settings}
    for i in range(episodes):
        for name, (strategy, sp) in settings.items():
            out[name].append(run_episode(sp, pol, strategy, episode_seed(seed, i)))
    return out


def describe(name: str, results: list, delta: dict) -> dict:
    n = len(results)
    every = [a for r in results for a in r.assessments]
    again = [a for a in every if a.trigger != "initial"]
    changed = [a for a in again if a.chosen != a.previous]
    cpu = np.mean([r.assess_cpu_ms for r in results])
    print(f"{name}: {sum(r.delivered for r in results)} of {n} delivered; assessment CPU {cpu:.1f} ms an episode; "
          f"{len(again) / n:.2f} re-assessments an episode, {len(changed) / n:.2f} of them changed the goal "
          f"({len(changed) / max(len(again), 1):.2f}); {sum(len(r.assessments) == 1 for r in results)} episodes "
          "with none")
    for kind, k in Counter(a.trigger for a in every).most_common():
        xs = [a for a in every if a.trigger == kind]
        q = np.percentile([a.step for a in xs], [10, 50, 90])
        goal = "" if kind == "initial" else f", changed the goal {np.mean([a.chosen != a.previous for a in xs]):.2f}"
        print(f"  {kind:9s} {k / n:.2f} an episode, steps {q[0]:.0f}/{q[1]:.0f}/{q[2]:.0f} (10/50/90 %), "
              f"CPU {np.mean([a.cpu_ms for a in xs]):.2f} ms, horizon {np.mean([a.steps for a in xs]):.0f}{goal}")
    fired = Counter("+".join(sorted(m for m, v in a.evidence.items() if v >= 1.0 / delta[m]))
                    for a in every if a.trigger == "surprise")
    if fired:
        print("  surprise, by the marginals whose evidence reached 1 / delta:",
              {k or "?": round(v / n, 2) for k, v in fired.items()})
    return {"n": n, "cpu": cpu, "initial": np.mean([a.cpu_ms for a in every if a.trigger == "initial"]),
            "again": np.mean([a.cpu_ms for a in again]) if again else 0.0, "changed": len(changed) / n,
            "per_episode": len(again) / n}


def two_stage(results: list, n1: int, rollouts: int, rng) -> tuple[float, float]:
    """(CPU an episode as run, estimated with the two-stage stop)."""
    def wilson(p, n, z=1.96):
        c = (p + z * z / (2 * n)) / (1 + z * z / n)
        h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return c - h, c + h
    full = staged = 0.0
    for r in results:
        for a in r.assessments:
            seen = rng.binomial(n1, [g.success_probability for g in a.goals]) / n1
            best = int(np.argmax(seen))
            clear = all(wilson(seen[g], n1)[1] < wilson(seen[best], n1)[0] for g in range(len(seen)) if g != best)
            full += a.cpu_ms
            staged += a.cpu_ms * (n1 / rollouts if clear else 1.0)
    return full / len(results), staged / len(results)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--spec", default="experiment1_dynamic")
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--period", type=int, default=10)
    args = ap.parse_args(argv)
    held_out = held_out_seeds()
    if args.seed in held_out:
        ap.error(f"--seed {args.seed} is a test seed ({held_out[args.seed]}): this reads training seeds only")
    spec = load_spec(resolve(args.spec))
    recs = records(spec, args.period, args.seed, args.episodes)
    delta = spec.assessment.delta
    e = describe("ET-GOA", recs["etgoa"], delta)
    p = describe(f"periodic every {args.period}", recs["periodic"], delta)
    print(f"assessment CPU ratio {e['cpu'] / p['cpu']:.3f}; by count "
          f"{(1 + e['per_episode']) / (1 + p['per_episode']):.3f}")
    need = (0.5 * p["cpu"] - e["initial"]) / e["again"]
    oracle = e["initial"] + e["changed"] * e["again"]
    print(f"half periodic's CPU allows ET-GOA {need:.2f} re-assessments an episode at its CPU each (it makes "
          f"{e['per_episode']:.2f}); re-assessing only to change the goal would cost {oracle:.1f} ms "
          f"({oracle / p['cpu']:.2f} of periodic's)")
    rollouts = spec.assessment.rollouts
    for n1 in (100, 250, 500):
        rng = np.random.default_rng(0)
        ef, es = two_stage(recs["etgoa"], n1, rollouts, rng)
        pf, ps = two_stage(recs["periodic"], n1, rollouts, rng)
        print(f"two-stage estimate, {n1} rollouts first: ratio {ef / pf:.3f} as run, {es / ps:.3f} with both staged, "
              f"{es / pf:.3f} with ET-GOA alone staged")


if __name__ == "__main__":
    main()

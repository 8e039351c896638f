"""`etgoa episode SPEC`: one in-process episode with a live text view of the rover and its reports."""
from __future__ import annotations

import sys
import time

import mission_specs
from companion.report_text import detail_report, short_report
from etgoa.experiments.inprocess_episode import run_episode
from mission_specs.model.policies import spec_policies
from mission_specs import STRATEGIES, load_spec_or_report


def configure(p):
    p.add_argument("spec", help="mission-spec file (TOML), or the name of a shipped spec")
    p.add_argument("--seed", type=int, default=0, help="episode seed (the world instance)")
    p.add_argument("--strategy", choices=STRATEGIES, help="override the spec's strategy")
    p.add_argument("--delay", type=float, default=0.0, help="seconds to pause per step, to watch it")


def _fmt_si(si: dict) -> str:
    return " ".join(f"{m}={'-' if v is None else f'{v:.2f}'}" for m, v in si.items())


def main(args) -> int:
    spec = load_spec_or_report(mission_specs.resolve(args.spec))
    if spec is None:
        return 2
    policies = spec_policies(spec)
    names = [g.name for g in spec.goals]
    tty = sys.stdout.isatty()

    def on_step(obs, dec):
        if dec is not None and dec.assessment is not None:
            rec = dec.assessment
            if tty:
                print("\r\033[K", end="")
            print(f"[t={obs.step:3d}] {short_report(rec, names)}")
            print(f"        {detail_report(rec)}")
            if dec.changed:
                print(f"        goal changed -> {names[dec.goal]}")
        status = (f"t={obs.step:3d} pos=({obs.x:2d},{obs.y:2d}) craters={obs.craters:2d} dust={obs.dust:2d} "
                  f"hits={obs.hits} goal={names[dec.goal] if dec else '-'} si[{_fmt_si(dec.si) if dec else ''}]")
        if tty:
            print("\r\033[K" + status, end="", flush=True)
        if args.delay:
            time.sleep(args.delay)

    t0 = time.perf_counter()
    res = run_episode(spec, policies, args.strategy or spec.assessment.strategy, args.seed, on_step)
    if tty:
        print()
    outcome = "delivered" if res.delivered else ("broken" if res.broken else "not delivered")
    print(f"outcome: {outcome} at {res.goal} after {res.steps} steps, {res.hits} crater hits, "
          f"{len(res.assessments)} assessment{'' if len(res.assessments) == 1 else 's'} ({res.compute_ms:.0f} ms), wall {time.perf_counter() - t0:.1f} s")
    return 0

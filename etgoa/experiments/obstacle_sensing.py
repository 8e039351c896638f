"""Does sensing through OBSTACLE_DISTANCE decide as the dialect does? In-process, episode by episode.

    python -m etgoa.experiments.obstacle_sensing [SPEC ...] --episodes N --seed S [--out FILE.json]

Per episode seed it runs the in-process episode twice on the same world: once as the dialect
reports it (the reference, `run_episode`), once with the observation's hazards taken from
`--sensing obstacle` (companion/sensing/obstacle.py) fed the very messages the SITL sends with
`--obstacle-distance` (sitl_sim/sensing.py `sweep_messages`), packed and decoded as on the link.
The position, crater hits and outcome flags are the truth's, as over MAVLink in lockstep, so the
lockstep test can hold the live path to these episodes decision for decision
(tests/e2e/test_e2e_obstacle_sensing.py). It prints, per spec, how often the two decide alike.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

from companion.sensing.obstacle import ObstacleSensing
from etgoa.experiments.inprocess_episode import SensedWorld, run_episode
from etgoa.experiments.runner import episode_seeds
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.observation import Observation
from sitl_sim.rover import HEADING_DEG
from sitl_sim.sensing import sweep_messages

SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps")


class ObstacleWorld(SensedWorld):
    """The truth world sensed through the SITL's OBSTACLE_DISTANCE, as `--sensing obstacle` reads it."""

    def reset(self, seed: int) -> Observation:
        self.heading = 0.0  # the SITL rover's heading at reset
        self.sensing = ObstacleSensing(self.view, seed, clock=lambda: 0.0)
        self._tx = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._rx = mav.MAVLink(None)
        return self._sense(super().reset(seed))

    def step(self, target) -> Observation:
        x0, y0 = self.world.xy
        obs = super().step(target)
        self.heading = HEADING_DEG.get((obs.x - x0, obs.y - y0), self.heading)
        return self._sense(obs)

    def _sense(self, obs: Observation) -> Observation:
        for m in sweep_messages(self.world.spec, self.world.hazards, *self.world.xy, self.heading, 1000 * obs.step):
            self.sensing.on_message(self._rx.decode(bytearray(m.pack(self._tx))))
        r = self.sensing.read(obs.step, obs.x, obs.y)
        return replace(obs, craters=r.craters, dust=r.dust, in_dust=r.in_dust, detections=r.detections)


def run_obstacle_episode(spec, policies, strategy: str, seed: int):
    return run_episode(spec, policies, strategy, seed, sensed_world=ObstacleWorld)


def compare(spec, policies, seeds, strategy: str = "etgoa") -> dict:
    rows = []
    for s in seeds:
        a = run_episode(spec, policies, strategy, s)
        b = run_obstacle_episode(spec, policies, strategy, s)
        sa, sb = a.summary(), b.summary()
        rows.append({"seed": s, "same": all(sa[k] == sb[k] for k in SAME) and a.goals_per_step == b.goals_per_step,
                     "dialect": {k: sa[k] for k in SAME}, "obstacle": {k: sb[k] for k in SAME}})
    n = len(rows)
    return {
        "spec": Path(spec.path).stem, "episodes": n, "strategy": strategy,
        "identical_decisions": sum(r["same"] for r in rows),
        "delivered": {"dialect": sum(r["dialect"]["delivered"] for r in rows),
                      "obstacle": sum(r["obstacle"]["delivered"] for r in rows)},
        "assessments_per_episode": {k: round(sum(len(r[k]["trigger_steps"]) for r in rows) / max(n, 1), 2)
                                    for k in ("dialect", "obstacle")},
        "rows": rows,
    }


def main(argv=None) -> int:
    from mission_specs import load_spec_or_report, resolve
    from mission_specs.model.policies import spec_policies

    p = argparse.ArgumentParser(prog="python -m etgoa.experiments.obstacle_sensing", description=__doc__.splitlines()[0])
    p.add_argument("specs", nargs="*", default=["experiment1_static", "experiment1_dynamic"], metavar="SPEC")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=0, help="run seed S; episode i uses seed S * 1000003 + i")
    p.add_argument("--strategy", default="etgoa")
    p.add_argument("--out", type=Path, default=None, help="write the per-episode rows here (JSON)")
    args = p.parse_args(argv)
    if args.episodes < 1:
        print("--episodes must be >= 1", file=sys.stderr)
        return 2
    results = []
    for name in args.specs:
        spec = load_spec_or_report(resolve(name))
        if spec is None:
            return 2
        res = compare(spec, spec_policies(spec), episode_seeds(args.seed, args.episodes), args.strategy)
        results.append(res)
        print(f"{res['spec']}: {res['identical_decisions']}/{res['episodes']} episodes decided alike; delivered "
              f"dialect {res['delivered']['dialect']} obstacle {res['delivered']['obstacle']}; assessments per "
              f"episode dialect {res['assessments_per_episode']['dialect']} "
              f"obstacle {res['assessments_per_episode']['obstacle']}", flush=True)
    if args.out:
        args.out.write_text(json.dumps({"seed": args.seed, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

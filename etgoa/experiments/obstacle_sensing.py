"""Does sensing through OBSTACLE_DISTANCE decide as the dialect does? In-process, episode by episode.

    python -m etgoa.experiments.obstacle_sensing [SPEC ...] --episodes N --seed S [--out FILE.json]

Per episode seed it runs the in-process episode three times on the same world: as the dialect
reports it (the reference, `run_episode`), and twice with the observation's hazards taken from
`--sensing obstacle` (companion/sensing/obstacle.py) fed the very messages the SITL sends with
`--obstacle-distance` (sitl_sim/sensing.py `sweep_messages`), packed and decoded as on the link:
dust from the step's dialect frame (`--obstacle-dust auto` on this project's SITL) and dust from
the a-priori map only (`prior`: a vehicle with standard messages alone). The position, crater
hits and outcome flags are the truth's, as over MAVLink in lockstep, so the lockstep test can
hold the live path to these episodes decision for decision (tests/e2e/test_e2e_obstacle_sensing.py).
It prints, per spec and path, deliveries, breakages, hits, assessments and how often the path
decided exactly as the dialect did.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from functools import partial
from pathlib import Path

from companion.live.frames import Frame, hazard
from companion.sensing.obstacle import ObstacleSensing
from etgoa.experiments.inprocess_episode import SensedWorld, run_episode
from etgoa.experiments.runner import episode_seeds
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.chart import a_priori_map
from mission_specs.model.observation import Observation
from sitl_sim.rover import HEADING_DEG
from sitl_sim.sensing import sweep_messages
from sitl_sim.services import telemetry as tm

SAME = ("delivered", "broken", "steps", "hits", "goal", "trigger_steps")


class ObstacleWorld(SensedWorld):
    """The truth world sensed through the SITL's OBSTACLE_DISTANCE, as `--sensing obstacle` reads it;
    with `dust` "auto" the step's dialect frame (ETGOA_SENSOR + ETGOA_DETECTIONS, as the SITL sends
    it) gives the dust, as it does over MAVLink from this project's SITL."""

    def __init__(self, world, view, dust: str = "auto"):
        super().__init__(world, view)
        self.dust = dust

    def reset(self, seed: int, noise_seed: int | None = None) -> Observation:
        self.heading = 0.0  # the SITL rover's heading at reset
        self.sensing = ObstacleSensing(self.view, a_priori_map(self.world.spec, seed), dust=self.dust,
                                       clock=lambda: 0.0)
        self._tx = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_AUTOPILOT1)
        self._rx = mav.MAVLink(None)
        return self._sense(super().reset(seed, noise_seed))

    def step(self, target) -> Observation:
        x0, y0 = self.world.xy
        obs = super().step(target)
        self.heading = HEADING_DEG.get((obs.x - x0, obs.y - y0), self.heading)
        return self._sense(obs)

    def _sense(self, obs: Observation) -> Observation:
        for m in sweep_messages(self.world.spec, self.world.hazards, *self.world.xy, self.heading, 1000 * obs.step):
            self.sensing.on_message(self._rx.decode(bytearray(m.pack(self._tx))))
        r = self.sensing.read(obs.step, obs.x, obs.y, self._frame(obs))
        return replace(obs, craters=r.craters, dust=r.dust, in_dust=r.in_dust, detections=r.detections)

    def _frame(self, obs: Observation) -> Frame:
        """The step's dialect frame as the companion assembles it from the SITL's bundle."""
        flags = mav.ETGOA_SENSOR_FLAGS_IN_DUST if obs.in_dust else 0
        msgs = [self._rx.decode(bytearray(m.pack(self._tx)))
                for m in tm.sensing_bundle(1000 * obs.step, obs, *self.world.measured, flags, 0)]
        fr = Frame(sensor=msgs[0])
        for m in msgs[1:]:
            if m.get_type() == "ETGOA_DETECTIONS":
                fr.detections[m.first] = [hazard(m.kind[i], m.x[i], m.y[i], m.radius[i]) for i in range(m.count)]
        return fr


def run_obstacle_episode(spec, policies, strategy: str, seed: int, dust: str = "auto"):
    return run_episode(spec, policies, strategy, seed, sensed_world=partial(ObstacleWorld, dust=dust))


PATHS = ("dialect", "obstacle", "obstacle_prior_dust")  # reference; dust from the frame; dust from the prior


def compare(spec, policies, seeds, strategy: str = "etgoa") -> dict:
    rows = []
    for s in seeds:
        eps = {"dialect": run_episode(spec, policies, strategy, s),
               "obstacle": run_obstacle_episode(spec, policies, strategy, s, "auto"),
               "obstacle_prior_dust": run_obstacle_episode(spec, policies, strategy, s, "prior")}
        summ = {k: e.summary() for k, e in eps.items()}
        row = {"seed": s, **{k: {f: summ[k][f] for f in SAME} for k in PATHS}}
        for k in PATHS[1:]:
            row[f"{k}_same"] = all(summ[k][f] == summ["dialect"][f] for f in SAME) and \
                eps[k].goals_per_step == eps["dialect"].goals_per_step
        rows.append(row)
    n = len(rows)
    return {
        "spec": Path(spec.path).stem, "episodes": n, "strategy": strategy,
        "identical_decisions": {k: sum(r[f"{k}_same"] for r in rows) for k in PATHS[1:]},
        "delivered": {k: sum(r[k]["delivered"] for r in rows) for k in PATHS},
        "broken": {k: sum(r[k]["broken"] for r in rows) for k in PATHS},
        "mean_hits": {k: round(sum(r[k]["hits"] for r in rows) / max(n, 1), 3) for k in PATHS},
        "assessments_per_episode": {k: round(sum(len(r[k]["trigger_steps"]) for r in rows) / max(n, 1), 2)
                                    for k in PATHS},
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
        for k in PATHS:
            same = "" if k == "dialect" else f"; decided as the dialect {res['identical_decisions'][k]}/{res['episodes']}"
            print(f"{res['spec']} {k}: delivered {res['delivered'][k]}/{res['episodes']}, broken {res['broken'][k]}, "
                  f"mean hits {res['mean_hits'][k]}, assessments/episode {res['assessments_per_episode'][k]}{same}",
                  flush=True)
    if args.out:
        args.out.write_text(json.dumps({"seed": args.seed, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The calibration experiment's question leaves the agent it asks as it was: the answer at k = 35 is
the same whether or not the agent was asked before, at k = 15 and 25 (issue 17: the asked copy
shared the running trigger, and each question reset its accumulated evidence)."""
from __future__ import annotations

from etgoa.experiments import in_mission
from mission_specs import load_spec
import mission_specs

SEEDS = range(1000, 1012)  # episode seeds of no reported run


def test_earlier_questions_do_not_change_a_later_answer():
    spec = load_spec(mission_specs.resolve("experiment1_dynamic"))
    differing = []
    for seed in SEEDS:
        alone = in_mission.run(spec, "at=35", seed)["records"]
        after = [r for r in in_mission.run(spec, "at=15,25,35", seed)["records"] if r["at"] == 35]
        if alone != after:
            differing.append(seed)
    assert not differing, f"the k = 35 answer changed after earlier questions for seeds {differing}"

"""What the companion is told before it meets the vehicle: the mission as the agent sees it and how to run it.

Settings are values fixed for the companion's life, so one frozen object carries them; the
things with a lifetime of their own (the link, the feed, the sensing source, the bench's hooks)
are handed to `Companion` beside it, because it uses and closes them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission_specs.model.agent_view import AgentView


# eq=False: the policies are an array, whose == is elementwise; two settings are the same only if identical
@dataclass(frozen=True, eq=False)
class CompanionSettings:
    view: AgentView  # the agent's view of the mission: never the truth
    vehicle_id: str  # its name on the zenoh feed
    seed: int  # the vehicle's ETGOA_SEED: names the chart below; seeds the agent's own draws (own domain)
    chart: np.ndarray  # the a-priori map of episode `seed`, issued on the truth's side (mission_specs.model.chart)
    strategy: str
    policies: object  # (G, C) greedy actions per goal (mission_specs.model.policies)
    log_path: str | None = None  # the JSONL assessment log
    goal_by: str = "mission"  # "mission" (upload, AUTO) or "reposition" (DO_REPOSITION, GUIDED)
    step_timeout: float = 1.0  # own steps: a step after this many seconds in one cell (armed)
    # how far it may act on the vehicle (authority.py); the CLI picks the default from the vehicle
    authority: str = "command"
    may_arm: bool = True  # arm the vehicle itself when it drives (else the operator arms)
    confidence_hz: float = 1.0  # NAMED_VALUE_FLOAT rate (0: only at assessments)
    request_streams: bool = True  # SET_MESSAGE_INTERVAL for what it reads (companion/streams.py)

    @classmethod
    def of(cls, spec, vehicle_id: str, seed: int = 0, strategy: str | None = None, policies=None,
           **rest) -> CompanionSettings:
        """Settings for the MissionSpec `spec`, of which the companion keeps the agent's view and the chart
        of episode `seed`; the spec's own strategy and greedy policies where none are given."""
        from mission_specs.model.chart import a_priori_map
        from mission_specs.model.policies import spec_policies

        view = AgentView.of(spec)
        return cls(view, vehicle_id, seed, a_priori_map(spec, seed), strategy or view.assessment.strategy,
                   spec_policies(view) if policies is None else policies, **rest)

"""The companion's state of one episode, replaced whole when the vehicle restarts; a step's pending work.

Everything an episode knows lives in `Episode`; a restarted vehicle gets a fresh `Episode()`,
so no field can be forgotten when resetting. What survives episodes (counters, the link's
health, the STATUSTEXT id) belongs to the loop and the reports.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from companion.core import Decision
from companion.live.frames import FrameBuffer
from companion.live.plausibility import History
from mission_specs.model.observation import Observation


@dataclass
class StepWork:
    """What one step's frame still asks of the companion, in order, each part once: make the
    decided goal the vehicle's mission, announce a goal change, report the assessment, start
    driving (an episode's first step), end the episode, publish telemetry, acknowledge (lockstep).

    Kept in `Episode.work` until done, so a link failure mid-way is finished, not repeated,
    when the vehicle answers again (the core has already decided; it must not decide twice).
    """

    obs: Observation
    dec: Decision | None
    lockstep: bool
    arrived: float  # perf_counter when the frame's last datagram was read
    previous: int | None = None  # the confirmed goal before this step's decision
    start: dict | None = None  # the `started` event's detail, on an episode's first step
    finish: bool = False
    recovered: bool = False  # finish as delivered: the vehicle's mission state says so, not this frame
    announced: bool = False
    reported: bool = False


@dataclass
class Episode:
    """One episode of the vehicle as the companion follows it."""

    frames: FrameBuffer = field(default_factory=FrameBuffer)
    core: object = None  # the ET-GOA core, made on the episode's first frame
    position: object = None  # PositionEstimator, likewise
    goal: int | None = None  # the goal the vehicle's mission is confirmed to drive to
    last_step: int = -1  # the latest step decided on
    history: History = field(default_factory=History)  # what accepted frames said (plausibility)
    vehicle_ms: int | None = None  # newest ETGOA_SENSOR time_boot_ms of this boot
    work: StepWork | None = None  # the step being acted on (left over when the link failed mid-way)
    mission_item: int | None = None
    mission_state: int | None = None  # MISSION_CURRENT.mission_state, the latest seen
    goal_item_reached: bool = False  # MISSION_ITEM_REACHED of our goal item since our last upload
    check_due: bool = False  # frames were missed: ask the vehicle's mission state before the core acts
    checked_step: int = -1  # the frame whose step a resync has already checked
    delivered_goal: int | None = None  # the goal the vehicle completed its mission to, unseen by us
    resync_due: bool = False  # the link came back: resync with the next frame
    first: object = None  # an episode's first frame, waiting for a second one to bear it out
    witnessed: bool = False  # the vehicle's frames have borne out where the episode starts
    last_decision: Decision | None = None
    last_confidence: float | None = None
    outcome: str | None = None
    final: Observation | None = None  # the observation that ended the episode
    decisions: list = field(default_factory=list)  # {step, goal, trigger} per assessment
    goals_per_step: list = field(default_factory=list)  # the decided goal at each step

    def summary(self, seed: int, strategy: str, names, episodes: int, restarts: int, rejected: dict) -> dict:
        """As `EpisodeResult.summary()` reports it in-process, plus the companion's counts."""
        f = self.final
        return {"seed": seed, "strategy": strategy, "delivered": self.outcome == "delivered",
                "broken": bool(f and f.broken), "steps": f.step if f else self.last_step,
                "hits": f.hits if f else None, "goal": None if self.goal is None else names[self.goal],
                "assessments": len(self.decisions), "trigger_steps": [d["step"] for d in self.decisions],
                "goals_chosen": [d["goal"] for d in self.decisions], "goals_per_step": list(self.goals_per_step),
                "episodes": episodes, "vehicle_restarts": restarts, "rejected": rejected}


@dataclass
class RestartWitness:
    """A restart claimed by frames, believed only on the vehicle's own evidence: a second frame of
    the claimed new boot/episode (its step and clock consistent with the first claim), and a
    heartbeat since the claim showing the vehicle disarmed (a rebooted or reset vehicle is
    disarmed in HOLD). A frame that continues the current episode meanwhile voids the claim."""

    step: int
    clock_ms: int
    since: float  # link clock when claimed
    frames: int = 1

    def same_claim(self, step: int, clock_ms: int) -> bool:
        return step >= self.step and clock_ms >= self.clock_ms

    def proven(self, last_heartbeat: float, armed: bool) -> bool:
        return self.frames >= 2 and last_heartbeat > self.since and not armed

"""The companion's state of one episode, replaced whole when the vehicle restarts; a step's pending work.

Everything an episode knows lives in `Episode`; a restarted vehicle gets a fresh `Episode()`,
so no field can be forgotten when resetting. What survives episodes (counters, the link's
health, the STATUSTEXT id) belongs to the episode run, the resync and the reports.

An episode changes only through its methods below, grouped by the module that calls them, so
who changes what is one search away (tests/companion/test_live_episode_state.py keeps field
assignments out of every other module).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from companion.core import Decision
from companion.live.frames import FrameBuffer
from companion.live.plausibility import History
from mission_specs.model.goals import delivered
from mission_specs.model.observation import Observation


@dataclass
class StepWork:
    """What one step's frame still asks of the companion, in order, each part once: make the
    decided goal the vehicle's mission, announce a goal change, report the assessment, start
    driving (an episode's first step), end the episode, acknowledge (lockstep), publish telemetry.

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
    unconfirmed: set = field(default_factory=set)  # goals sent since the last confirmed one (mission.py, operator.py)

    # ---- intake.py: which frames are believed
    def hold_first(self, m) -> None:
        """`m` may start the episode, once a second frame bears it out."""
        self.first = m

    def bear_out(self) -> None:
        self.witnessed = True

    # ---- router.py: what the vehicle reports between frames
    def note_clock(self, time_boot_ms: int) -> None:
        self.vehicle_ms = time_boot_ms if self.vehicle_ms is None else max(self.vehicle_ms, time_boot_ms)

    def note_mission_current(self, seq: int, state: int | None = None) -> None:
        """MISSION_CURRENT, heard or asked for (mission.py too); no `state`: only the item is known."""
        self.mission_item = seq
        if state is not None:
            self.mission_state = state

    def note_goal_item_reached(self) -> None:
        self.goal_item_reached = True

    # ---- mission.py
    def goal_sent(self, goal: int) -> None:
        """A new goal goes to the vehicle: a MISSION_ITEM_REACHED from before is not of it, and until it
        is confirmed the vehicle may hold either mission (an upload it accepted whose ack, or whose
        make-current, we never heard; after two such re-targets, any of them)."""
        self.goal_item_reached = False
        self.unconfirmed.add(goal)

    def ours(self, goal: int | None) -> bool:
        """Could a mission to `goal`, read back from the vehicle, be one we put there?"""
        return goal is not None and (goal == self.goal or goal in self.unconfirmed)

    # ---- steps.py
    def position_estimator(self, make):
        """The episode's position filter, made by `make()` on its first frame."""
        if self.position is None:
            self.position = make()
        return self.position

    # ---- episode_run.py: deciding on frames
    def begin(self, core, goal: int | None) -> None:
        """The first frame decided on: the core is made; `goal` is the mission found on the vehicle, if any."""
        self.core, self.goal = core, goal

    def decided(self, dec: Decision, names) -> None:
        self.last_decision = dec
        self.goals_per_step.append(dec.goal)
        if dec.assessment is not None:
            self.decisions.append({"step": dec.step, "goal": names[dec.goal], "trigger": dec.trigger})

    def handled(self, s, lockstep: bool) -> None:
        """Frame `s` was decided on: later frames are checked against it."""
        self.last_step = s.step
        self.history = History(s.step, s.x, s.y, s.hits, lockstep)

    # ---- episode_run.py, actions.py, resync.py
    def confirm_goal(self, goal: int | None) -> None:
        """The vehicle's mission is known to drive to `goal` (sent and confirmed, or read back)."""
        self.goal = goal
        self.unconfirmed.clear()

    # ---- actions.py: carrying out a step's work
    def working_on(self, w: StepWork) -> None:
        self.work = w

    def work_done(self) -> None:
        self.work = None

    def note_confidence(self, confidence: float) -> None:
        self.last_confidence = confidence

    def end(self, obs: Observation, recovered: bool, delivery_budget: int) -> str:
        """The episode's outcome from its last observation (`recovered`: the vehicle's mission state
        says delivered, in a frame we did not see)."""
        self.final = obs
        if recovered or delivered(obs.reached, obs.broken, obs.step, delivery_budget):
            self.outcome = "delivered"
        elif obs.broken:
            self.outcome = "broken"
        else:
            self.outcome = "not_delivered"
        return self.outcome

    # ---- resync.py: frames missed, the link lost and back
    def missed_frames(self) -> None:
        """Ask the vehicle's mission state before the core acts again."""
        self.check_due = True

    def missed_checked(self, delivered_goal: int | None, step: int | None = None) -> None:
        """The vehicle was asked: `delivered_goal` it completed meanwhile (None: not delivered);
        `step`, the frame in hand, needs no second asking."""
        self.delivered_goal = delivered_goal
        self.check_due = False
        if step is not None:
            self.checked_step = step

    def resync_needed(self) -> None:
        self.resync_due = True

    def resync_started(self) -> None:
        self.resync_due = False

    def resync_failed(self, realtime: bool) -> None:
        """Again with the next frame; in real time frames go on meanwhile, so they count as missed."""
        self.resync_due = True
        self.check_due = self.check_due or realtime

    def drop_work(self) -> None:
        """The vehicle has finished: what the step in hand still asked is void."""
        self.work = None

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

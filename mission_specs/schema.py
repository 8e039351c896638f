"""The mission-spec schema: frozen dataclasses whose field metadata declare each TOML field once.

A field readable from TOML carries a `Num`, `Text` or `Custom` check in its metadata (made by
`num()`, `text()`, `custom()`): its TOML key, default, bounds and choices live there and nowhere
else; the reader (`mission_specs.read`) walks them, and the allow-lists of keys come from
them too. The choice lists (STRATEGIES, ...) are here so commands use the same ones.
"""
from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields
from functools import cached_property
from typing import Any

from mission_specs.model.goals import GoalTable

HAZARD_KINDS = ("crater", "dust")
EVENT_ACTIONS = ("replace", "add", "remove")
GENERATORS = ("clusters", "uniform")
STRATEGIES = ("random", "goa", "etgoa", "periodic")
SI_METHODS = ("exact", "gaussian")
MAPPINGS = ("margin", "expit", "tanh")
OUTCOMES = ("delivered", "crater_hits", "time")
MARGINALS = ("craters", "dust")
EXPERIMENTS = ("performance", "difficulty", "")
BELIEFS = ("probabilistic", "certain")
MOTION_MODELS = ("learnt", "fixed")
RELOCATE_NEAR = ("", "goals", "sightings", "uniform")  # "": the prior's placement mixture
CHANGE_UNITS = ("group", "hazard")
# how the vehicle drives to a goal: the goal's Q-learnt grid policy (the paper), or a straight line
# from where the goal was given, as ArduPilot and PX4 drive a waypoint in AUTO (mission_specs.model.navigation)
NAVIGATIONS = ("policy", "straight")
OUTLOOKS = ("choice", "off")
PREDICTIVES = ("conditioned", "marginal")
TRIGGERS = ("evidence", "si")

# Resource limits: every spec the validator accepts must run in bounded time and memory.
MAX_FILE_BYTES = 1 << 20  # a spec file; the shipped ones are ~5 KiB
MAX_CELLS = 100_000  # grid cells (each side is 3..1000 as well)
MAX_GOALS = 100
MAX_GENERATED = 100_000  # per generator and kind
MAX_HAZARDS = 20_000  # hazards a spec can place in all: the initial map plus every event's
MAX_MAP_WORK = 50_000_000  # cells x hazards x (events + 1): the per-cell tables built per map
MAX_EVENTS = 1_000
MAX_ROLLOUT_BYTES = 512 << 20  # one assessment's arrays: goals x rollouts x steps x ROLLOUT_BYTES
ROLLOUT_BYTES = 32  # bytes per rollout and step in companion.rollouts.simulate and the SI tables
MAX_TRAINING_STEPS = 50_000_000  # goals x policy.episodes x policy.max_steps (pure-Python Q-learning)
MAX_BINS = 1_000
INT32_MAX = 2**31 - 1  # MAVLink carries positions as int32 degrees * 1e7
SEED_MAX = 2**32 - 1


class SpecError(Exception):
    """One or more problems in a spec file; `problems` holds one line each."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


# --------------------------------------------------------------------------- field declarations


@dataclass(frozen=True)
class Num:
    """A number field: its bounds (inclusive unless lo_open), integer or not."""

    lo: float
    hi: float
    integer: bool = False
    lo_open: bool = False


@dataclass(frozen=True)
class Text:
    """A string field, optionally one of `choices`."""

    choices: tuple[str, ...] | None = None


@dataclass(frozen=True)
class Custom:
    """A field with a reader of its own (pairs, lists, nested tables); declared for its key."""


def _meta(check, key, required, only=None, truth=False, table=None):
    return {"check": check, "key": key, "required": required, "only": only, "truth": truth, "table": table}


def num(default: Any, lo: float, hi: float, *, integer: bool = False, lo_open: bool = False, key: str | None = None,
        required: bool = False, only: str | None = None, truth: bool = False, table: str | None = None):
    """A number field. `only`: the generator kind it applies to; `truth`: [truth] may override it;
    `table`: the inline table of its section that holds it (world.origin)."""
    return field(default=default, metadata=_meta(Num(lo, hi, integer, lo_open), key, required, only, truth, table))


def text(default: Any, choices: tuple[str, ...] | None = None, *, key: str | None = None, required: bool = False,
         truth: bool = False):
    return field(default=default, metadata=_meta(Text(choices), key, required, truth=truth))


def custom(default: Any = MISSING, *, key: str | None = None, only: str | None = None, factory=MISSING):
    meta = _meta(Custom(), key, False, only)
    if factory is not MISSING:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)


def declared(cls) -> list:
    """The TOML-readable fields of a schema class, in declaration (= reading) order."""
    return [f for f in fields(cls) if "check" in f.metadata]


def key_of(f) -> str:
    return f.metadata["key"] or f.name


def keys_of(cls, table: str | None = None) -> set[str]:
    """The TOML keys a table of this class allows (`table`: those of one of its inline tables)."""
    out = {key_of(f) for f in declared(cls) if f.metadata["table"] == table}
    if table is None:
        out |= {f.metadata["table"] for f in declared(cls) if f.metadata["table"]}
    return out


def decl(cls, name: str):
    """The declaration of one field by its attribute name."""
    return next(f for f in fields(cls) if f.name == name)


# --------------------------------------------------------------------------- the schema


@dataclass(frozen=True)
class Hazard:
    kind: str  # "crater" | "dust"
    x: float
    y: float
    r: float


HAZARD_R = 2.0  # an explicit hazard's radius when [x, y] gives none
HAZARD_R_CHECK = Num(0, 1000, lo_open=True)  # and its bounds when [x, y, r] gives one


@dataclass(frozen=True)
class Generator:
    """A seeded hazard generator; materialised by mission_specs.model.hazards."""

    kind: str = text(None, GENERATORS, required=True)  # "clusters" | "uniform"
    craters: int = num(0, 0, MAX_GENERATED, integer=True)  # craters per cluster (clusters) or in all (uniform)
    dust: int = num(0, 0, MAX_GENERATED, integer=True)
    clusters: int = num(2, 1, MAX_GOALS, integer=True, only="clusters")
    centre_jitter: float = num(7.0, 0, 1000, only="clusters")  # cluster centre = goal + U(-j, j) per axis
    spread: tuple[float, float] = custom((2.0, 7.0), only="clusters")  # cluster sigma ~ U(lo, hi)
    dust_extra_spread: float = num(4.0, 0, 1000, only="clusters")  # dust sigma = crater sigma + this
    radius: float = num(2.0, 0, 1000, lo_open=True)
    goals: tuple[str, ...] = custom((), only="clusters")  # clusters around these goals; empty = all goals
    around: tuple[tuple[float, float], ...] = custom((), only="clusters")  # or around these cells instead
    keep_clear: float = num(0.0, 0, 2000, only="uniform")  # uniform: no centre this near the start / goals

    @property
    def count(self) -> int:
        """Hazards this generator places."""
        return (self.craters + self.dust) * (self.clusters if self.kind == "clusters" else 1)


SPREAD_MAX = 1000.0


HAZARD_SET_KEYS = {"craters", "dust", "generate"}  # explicit craters, explicit dust, generators


@dataclass(frozen=True)
class HazardSet:
    explicit: tuple[Hazard, ...] = ()  # [hazards] craters and dust, read by mission_specs.read
    generators: tuple[Generator, ...] = ()

    @property
    def count(self) -> int:
        return len(self.explicit) + sum(g.count for g in self.generators)


@dataclass(frozen=True)
class Event:
    step: int = num(None, 1, 100_000, integer=True, required=True)
    action: str = text(None, EVENT_ACTIONS, required=True)  # replace | add | remove
    hazards: HazardSet = HazardSet()
    kinds: tuple[str, ...] = custom(HAZARD_KINDS)  # "remove" without explicit hazards: remove all of these


EVENT_KEYS = keys_of(Event) - {"hazards"} | HAZARD_SET_KEYS


@dataclass(frozen=True)
class Spawn:
    """Hazards that appear at random steps and places (truth only): Poisson(rate) new ones per step."""

    kind: str = text(None, HAZARD_KINDS, required=True)
    rate: float = num(None, 0, 10, lo_open=True, required=True)  # expected new hazards per step
    radius: float = num(2.0, 0, 1000, lo_open=True)
    first_step: int = num(1, 1, 100_000, integer=True)
    last_step: int = num(100_000, 1, 100_000, integer=True)  # clipped to the episode


@dataclass(frozen=True)
class Goal:
    name: str = text(None, required=True)
    x: int = custom(None, key="cell")
    y: int = 0


@dataclass(frozen=True)
class World:
    width: int = custom(50, key="size")
    height: int = 50
    cell_size_m: float = num(1.0, 0.1, 100.0)
    origin_lat: float = num(40.0, -89.0, 89.0, key="lat", table="origin")
    origin_lon: float = num(-105.0, -180.0, 180.0, key="lon", table="origin")
    origin_alt_m: float = num(1600.0, -1000.0, 20000.0, key="alt_m", table="origin")
    start: tuple[int, int] = custom(None)
    reach_radius: float = num(2.0, 0, 100.0)


@dataclass(frozen=True)
class Vehicle:
    breaking_hits: int = num(5, 1, 1000, integer=True)
    dust_slip: float = num(0.5, 0, 1, truth=True)  # P(action replaced by one of the other 3) inside dust
    action_noise: float = num(0.1, 0, 1, truth=True)  # P(any action replaced by one of the other 3)
    fov_radius: float = num(10.0, 0, 1000)
    dust_position_noise_m: float = num(0.0, 0, 1000, truth=True)  # sigma of reported position in dust
    dust_miss: float = num(0.0, 0, 1, truth=True)  # P(a hazard in view goes unreported while the rover is in dust)
    navigation: str = text("policy", NAVIGATIONS, truth=True)  # how it drives to a goal (NAVIGATIONS)


def truth_keys() -> set[str]:
    """The [vehicle] fields a [truth] table may override."""
    return {key_of(f) for f in declared(Vehicle) if f.metadata["truth"]}


@dataclass(frozen=True)
class Policy:
    episodes: int = num(10_000, 1, 1_000_000, integer=True)
    alpha: float = num(0.1, 0, 1, lo_open=True)
    gamma: float = num(0.6, 0, 1)
    epsilon: float = num(0.5, 0, 1)
    max_steps: int = num(200, 1, 100_000, integer=True)
    seed: int = num(0, 0, SEED_MAX, integer=True)


@dataclass(frozen=True)
class Belief:
    """The agent's map and motion belief (companion.map_belief, companion.motion_belief)."""

    kind: str = text("probabilistic", BELIEFS)  # certain: the paper's a-priori map, corrected in view only
    map_samples: int = num(25, 1, 1000, integer=True)  # maps drawn per assessment
    prior_trust: float = num(0.9, 0, 0.999, lo_open=True)  # prior mean P(an a-priori hazard is still there)
    prior_trust_strength: float = num(2.0, 0, 1e6, lo_open=True)  # its weight in confirmations (weak: a few contradictions say the map changed)
    unmapped_per_map: float = num(0.5, 0, 1e5, lo_open=True)  # prior mean of unmapped hazards on the grid
    unmapped_strength: float = num(20.0, 0, 1e9, lo_open=True)  # its weight, in cells seen
    unmapped_radius: float = num(7.0, 0, 1000)  # cells a sighting or an empty view informs
    unmapped_global_weight: float = num(20.0, 0, 1e9)  # cells: pull toward the rate seen over the whole view
    relocate: float = num(0.5, 0, 1)  # once the map shows out of date: P(a missing group of hazards lies elsewhere)
    # how much each refutation (a-priori hazard refuted, seen one gone) counts against "moved rather than gone";
    # 1 as before the field existed; the prior fit learns it (etgoa/experiments/prior_fit.py)
    relocate_refutation_weight: float = num(1.0, 0, 1e6)
    # 1: one moved-or-gone draw per sample for all its lost groups (an event moves clusters together); 0: a
    # draw per group, as before the field existed
    relocate_together: int = num(0, 0, 1, integer=True)
    # 1: a sample's lost groups the map holds by one goal move as one rigid unit, units with a large group by
    # goals of their own (strays with their cluster, clusters apart); 0: each group placed on its own, as before
    relocate_jointly: int = num(0, 0, 1, integer=True)
    # 1: while the belief relocates, the sightings the a-priori hazards missing in every sample account for are left
    # out of the unmapped-hazard rate (a moved hazard found is no evidence of new ones); 0: all count, as before
    unmapped_explained: int = num(0, 0, 1, integer=True)
    group_link: float = num(4.0, 0, 1000)  # cells: a-priori hazards this close move as one group
    change_unit: str = text("group", CHANGE_UNITS)  # what an out-of-date map loses or moves: whole groups or single hazards
    # when the chart goes stale (companion.map_belief, "the chart's two states"); change_rate 0: the trust is
    # time-invariant, prior_trust alone, as before these were fitted
    change_rate: float = num(0.0, 0, 1)  # prior P(the chart loses hazards at some step of the mission)
    change_step_lo: int = num(0, 0, 100_000, integer=True)  # that step, uniform over lo..hi
    change_step_hi: int = num(0, 0, 100_000, integer=True)
    changed_trust: float = num(0.5, 0, 0.999, lo_open=True)  # once changed: prior mean P(a chart group is still there)
    changed_trust_strength: float = num(2.0, 0, 1e6, lo_open=True)  # its weight in confirmations
    # hazards no map had per cell, with the chart changed and not: each one the sensor finds since tau weighs
    # "changed at tau" by their Poisson ratio; 0 for either: finds say nothing of the chart
    changed_new_per_cell: float = num(0.0, 0, 1e6)
    unchanged_new_per_cell: float = num(0.0, 0, 1e6)
    # where a moved group lands: a mixture of three generic components, weights normally from the prior file
    place_near_goals: float = num(0.0, 0, 1)  # near the goals, at the distances the map's groups lie from them
    place_near_sightings: float = num(0.0, 0, 1)  # near the hazards seen that no map had
    place_uniform: float = num(1.0, 0, 1)  # anywhere not yet seen
    relocate_near: str = text("", RELOCATE_NEAR)  # old specs: one component alone (weight 1); "" the mixture
    motion: str = text("learnt", MOTION_MODELS)  # fixed: the [vehicle] noise values as they are
    motion_strength: float = num(12.0, 0, 1e9, lo_open=True)  # pseudo-observations behind [vehicle]
    motion_dust_strength: float = num(3.0, 0, 1e9, lo_open=True)  # the same for the slip inside dust
    # log-odds added to [vehicle]'s values to centre the priors: a population whose truths slip more than
    # their specs say is learnt by the prior fit (0: centred on [vehicle], as before the centres were fitted)
    motion_shift: float = num(0.0, -20, 20)  # on action_noise
    motion_dust_shift: float = num(0.0, -20, 20)  # on the total slip inside dust (motion_belief.dust_total_slip)
    # a prior file's [[prior.motion_components]], (weight, shift, dust_shift, strength, dust_strength) each: the motion
    # prior as a mixture of such pairs of Betas (companion.motion_belief); () the one pair above, as before the field
    motion_components: tuple = ()
    # a prior file's [prior.recalibration] (mission_specs.recalibration.Recalibration): a monotone map of the reported
    # probability of delivery per cell of what the agent has seen; None: the raw probability, as before the field
    recalibration: object = None
    prior: str = text("shipped")  # the prior file the values this table leaves out come from (mission_specs.priors)
    prior_path: str = ""  # that file, resolved (set by the reader)
    explicit: frozenset = frozenset()  # the fields this spec's [belief] set itself: they win over the prior file's


@dataclass(frozen=True)
class Outcome:
    name: str = text(None, OUTCOMES, required=True)  # delivered | crater_hits | time
    # delivered: 1; crater_hits: max acceptable hits; time: max acceptable steps
    threshold: float = num(1.0, 1, 1_000_000)
    # ordered classes: for time, edges in steps
    bins: tuple[float, ...] = custom(())


BIN_MAX = 1_000_000


@dataclass(frozen=True)
class Assessment:
    strategy: str = text("etgoa", STRATEGIES)
    rollouts: int = num(1000, 1, 100_000, integer=True)
    horizon: int = num(250, 1, 100_000, integer=True)
    delta: dict[str, float] = custom(factory=lambda: {"craters": 0.05, "dust": 0.05})
    si_method: str = text("exact", SI_METHODS)
    gaussian_sigma_floor: float = num(1.0, 0, 1000, lo_open=True)
    # the prediction an observation's SI is taken against: "marginal", the paper's per-step
    # marginals of the rollouts; "conditioned", the rollouts reweighted by the path seen since
    predictive: str = text("conditioned", PREDICTIVES)
    # "choice": also re-assess when the last assessment's rollouts that agree with what the vehicle
    # sees now say its goal has fallen below what the best alternative was worth (conditioned predictive only)
    outlook: str = text("choice", OUTLOOKS)
    bandwidth: float = num(1.0, 0, 1000, lo_open=True)  # counts: the conditioned predictive's tolerance
    # when to re-assess: "si", the paper's first step with SI <= delta; "evidence", when the
    # evidence against the predictive accumulated since the last assessment reaches 1 / delta
    trigger: str = text("evidence", TRIGGERS)
    mapping: str = text("margin", MAPPINGS)
    period: int = num(10, 1, 100_000, integer=True)
    outcomes: tuple[Outcome, ...] = custom((Outcome("delivered"),))


DELTA_CHECK = Num(0, 1)  # each marginal's SI threshold (or one number for all)


@dataclass(frozen=True)
class Episode:
    steps: int = num(100, 1, 100_000, integer=True)
    # steps from t=0 within which reaching the goal counts as delivered; default: steps
    delivery_budget: int = num(100, 1, 100_000, integer=True)


@dataclass(frozen=True)
class Experiment:
    name: str = text("", EXPERIMENTS)  # "performance" | "difficulty" | ""
    condition: str = text("")  # e.g. "static", "dynamic", "easy_hard_easy"
    strategies: tuple[str, ...] = custom(STRATEGIES)
    episodes: int = num(100, 1, 10_000_000, integer=True)


@dataclass(frozen=True)
class Mission:
    """The [mission] table; its values land on MissionSpec (name, description, seed)."""

    name: str = text(None)  # default: the file name without .toml
    description: str = text("")
    seed: int = num(0, 0, SEED_MAX, integer=True)


@dataclass(frozen=True)
class MissionSpec:
    path: str
    name: str
    description: str
    world: World
    goals: tuple[Goal, ...]
    vehicle: Vehicle  # the agent's model of its vehicle
    hazards: HazardSet
    events: tuple[Event, ...]
    episode: Episode
    assessment: Assessment
    policy: Policy
    experiment: Experiment
    seed: int = 0
    truth: Vehicle | None = None  # the truth's vehicle when [truth] overrides [vehicle]
    belief: Belief = Belief()
    spawns: tuple[Spawn, ...] = ()  # [[spawns]]: random appearances, like the events known to the truth only

    @property
    def truth_vehicle(self) -> Vehicle:
        """The vehicle the truth world and the SITL move: [vehicle] with [truth]'s overrides."""
        return self.vehicle if self.truth is None else self.truth

    @cached_property
    def goal_table(self) -> GoalTable:
        return GoalTable.of(self.goals, self.world.reach_radius)

    def goal_index(self, name: str) -> int:
        try:
            return self.goal_table.index(name)
        except ValueError:
            raise KeyError(name) from None


TABLES = ("mission", "world", "goals", "vehicle", "truth", "hazards", "events", "spawns", "episode", "assessment",
          "belief", "policy", "experiment")

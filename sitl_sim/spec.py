"""Mission-spec files: load a TOML spec into frozen dataclasses, or report every problem.

A problem names the file, the field path, the line where it can be found, and what is wrong;
`load_spec` raises `SpecError` carrying all of them, so `etgoa validate` can print one line
each. The format is documented in docs/spec-format.md.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - 3.10
    import tomli as tomllib

HAZARD_KINDS = ("crater", "dust")
EVENT_ACTIONS = ("replace", "add", "remove")
GENERATORS = ("clusters", "uniform")
STRATEGIES = ("random", "goa", "etgoa", "periodic")
SI_METHODS = ("exact", "gaussian")
MAPPINGS = ("margin", "expit", "tanh")
OUTCOMES = ("delivered", "crater_hits", "time")
MARGINALS = ("craters", "dust")


class SpecError(Exception):
    """One or more problems in a spec file; `problems` holds one line each."""

    def __init__(self, problems: list[str]):
        super().__init__("\n".join(problems))
        self.problems = problems


@dataclass(frozen=True)
class Hazard:
    kind: str  # "crater" | "dust"
    x: float
    y: float
    r: float


@dataclass(frozen=True)
class Generator:
    """A seeded hazard generator; materialised by sitl_sim.hazards."""

    kind: str  # "clusters" | "uniform"
    craters: int  # craters per cluster (clusters) or in all (uniform)
    dust: int
    clusters: int = 2
    centre_jitter: float = 7.0  # cluster centre = goal + U(-j, j) per axis
    spread: tuple[float, float] = (2.0, 7.0)  # cluster sigma ~ U(lo, hi)
    dust_extra_spread: float = 4.0  # dust sigma = crater sigma + this
    radius: float = 2.0
    goals: tuple[str, ...] = ()  # clusters around these goals; empty = drawn from all goals
    around: tuple[tuple[float, float], ...] = ()  # or around these cells instead of goals
    keep_clear: float = 0.0  # uniform: no hazard centre within this distance of start / goals


@dataclass(frozen=True)
class HazardSet:
    explicit: tuple[Hazard, ...] = ()
    generators: tuple[Generator, ...] = ()


@dataclass(frozen=True)
class Event:
    step: int
    action: str  # replace | add | remove
    hazards: HazardSet = HazardSet()
    kinds: tuple[str, ...] = HAZARD_KINDS  # for "remove" without explicit hazards: remove all of these


@dataclass(frozen=True)
class Goal:
    name: str
    x: int
    y: int


@dataclass(frozen=True)
class World:
    width: int
    height: int
    cell_size_m: float
    origin_lat: float
    origin_lon: float
    origin_alt_m: float
    start: tuple[int, int]
    reach_radius: float


@dataclass(frozen=True)
class Vehicle:
    breaking_hits: int = 5
    dust_slip: float = 0.5  # P(commanded action replaced by one of the other 3) inside dust
    action_noise: float = 0.1  # P(any action replaced by one of the other 3): actuation noise
    fov_radius: float = 10.0
    dust_position_noise_m: float = 0.0  # sigma of reported-position noise inside dust (SITL)


@dataclass(frozen=True)
class Policy:
    episodes: int = 10_000
    alpha: float = 0.1
    gamma: float = 0.6
    epsilon: float = 0.5
    max_steps: int = 200
    seed: int = 0


@dataclass(frozen=True)
class Outcome:
    name: str  # delivered | crater_hits | time
    # ordered classes: for crater_hits, class edges in hits; for time, edges in steps.
    threshold: float = 1.0  # delivered: 1; crater_hits: max acceptable hits; time: max acceptable steps
    bins: tuple[float, ...] = ()


@dataclass(frozen=True)
class Assessment:
    strategy: str = "etgoa"
    rollouts: int = 1000
    horizon: int = 250
    delta: dict[str, float] = field(default_factory=lambda: {"craters": 0.05, "dust": 0.05})
    si_method: str = "exact"
    gaussian_sigma_floor: float = 1.0
    mapping: str = "margin"
    period: int = 10
    outcomes: tuple[Outcome, ...] = (Outcome("delivered"),)
    seed: int = 0


@dataclass(frozen=True)
class Episode:
    steps: int = 100
    delivery_budget: int = 100  # steps from t=0 within which reaching the goal counts as delivered


@dataclass(frozen=True)
class Experiment:
    name: str = ""  # "performance" | "difficulty" | ""
    condition: str = ""  # e.g. "static", "dynamic", "easy_hard_easy"
    strategies: tuple[str, ...] = STRATEGIES
    episodes: int = 100


@dataclass(frozen=True)
class MissionSpec:
    path: str
    name: str
    description: str
    world: World
    goals: tuple[Goal, ...]
    vehicle: Vehicle
    hazards: HazardSet
    events: tuple[Event, ...]
    episode: Episode
    assessment: Assessment
    policy: Policy
    experiment: Experiment
    seed: int = 0

    def goal_index(self, name: str) -> int:
        for i, g in enumerate(self.goals):
            if g.name == name:
                return i
        raise KeyError(name)


# --------------------------------------------------------------------------- reading


class _Reader:
    """Walks the parsed TOML, converting fields and collecting problems with their paths."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.lines = text.splitlines()
        self.problems: list[str] = []

    # -- locating a field path in the text, for the line number
    def _line_of(self, fpath: str) -> int | None:
        parts = [p for p in re.split(r"\.(?![^\[]*\])", fpath) if p]
        section_line = 0
        # find the deepest table header that is a prefix of the path
        best = None
        for depth in range(len(parts), 0, -1):
            name = ".".join(re.sub(r"\[\d+\]$", "", p) for p in parts[:depth])
            idx = re.findall(r"\[(\d+)\]$", parts[depth - 1])
            nth = int(idx[0]) if idx else 0
            hdr = re.compile(r"^\s*\[\[?\s*" + re.escape(name) + r"\s*\]\]?\s*(#.*)?$")
            count = -1
            for i, line in enumerate(self.lines):
                if hdr.match(line):
                    count += 1
                    if count == nth:
                        best = (i, depth)
                        break
            if best:
                break
        if best:
            section_line, depth = best
            rest = parts[depth:]
        else:
            rest = parts
        if not rest:
            return section_line + 1
        key = re.sub(r"\[\d+\]$", "", rest[0])
        keyre = re.compile(r"^\s*" + re.escape(key) + r"\s*=")
        for i in range(section_line, len(self.lines)):
            if i > section_line and best and self.lines[i].lstrip().startswith("[") and i != section_line:
                if re.match(r"^\s*\[", self.lines[i]) and not keyre.match(self.lines[i]):
                    break
            if keyre.match(self.lines[i]):
                return i + 1
        return section_line + 1 if best else None

    def problem(self, fpath: str, what: str) -> None:
        line = self._line_of(fpath) if fpath else None
        where = f"{self.path}:{line}" if line else self.path
        self.problems.append(f"{where}: {fpath or '<top>'}: {what}")

    # -- typed getters; each returns the default (or None) after recording a problem
    def table(self, d: dict, key: str, fpath: str, required: bool = False) -> dict:
        if key not in d:
            if required:
                self.problem(fpath, "missing required table")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            self.problem(fpath, f"must be a table, got {type(v).__name__}")
            return {}
        return v

    def unknown(self, d: dict, allowed: set[str], prefix: str) -> None:
        for k in d:
            if k not in allowed:
                self.problem(f"{prefix}.{k}" if prefix else k, f"unknown field (allowed: {', '.join(sorted(allowed))})")

    def number(self, d: dict, key: str, fpath: str, default=None, *, integer=False, lo=None, hi=None,
               lo_open=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            self.problem(fpath, f"must be {'an integer' if integer else 'a number'}, got {v!r}")
            return default
        if isinstance(v, float) and not math.isfinite(v):
            self.problem(fpath, f"must be finite, got {v!r}")
            return default
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.problem(fpath, f"must be {'>' if lo_open else '>='} {lo}, got {v!r}")
            return default
        if hi is not None and v > hi:
            self.problem(fpath, f"must be <= {hi}, got {v!r}")
            return default
        return v

    def string(self, d: dict, key: str, fpath: str, default=None, *, choices=None, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if not isinstance(v, str):
            self.problem(fpath, f"must be a string, got {v!r}")
            return default
        if choices and v not in choices:
            self.problem(fpath, f"must be one of {', '.join(choices)}, got {v!r}")
            return default
        return v

    def pair(self, d: dict, key: str, fpath: str, default=None, *, integer=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        ok = isinstance(v, list) and len(v) == 2 and all(
            isinstance(e, (int, float)) and not isinstance(e, bool) and (not integer or isinstance(e, int)) for e in v)
        if not ok:
            self.problem(fpath, f"must be a pair of {'integers' if integer else 'numbers'} [a, b], got {v!r}")
            return default
        return (v[0], v[1])


def _read_hazard_set(r: _Reader, d: dict, fpath: str, spec_goals: list[str], size: tuple[int, int]) -> HazardSet:
    explicit: list[Hazard] = []
    gens: list[Generator] = []
    for kind, key in (("crater", "craters"), ("dust", "dust")):
        if key not in d:
            continue
        lst = d[key]
        if not isinstance(lst, list):
            r.problem(f"{fpath}.{key}", f"must be a list of [x, y, r], got {lst!r}")
            continue
        for i, h in enumerate(lst):
            ok = (isinstance(h, list) and len(h) in (2, 3)
                  and all(isinstance(e, (int, float)) and not isinstance(e, bool) for e in h))
            if not ok:
                r.problem(f"{fpath}.{key}", f"item {i} must be [x, y] or [x, y, r], got {h!r}")
                continue
            x, y = float(h[0]), float(h[1])
            rad = float(h[2]) if len(h) == 3 else 2.0
            if not (0 <= x < size[0] and 0 <= y < size[1]):
                r.problem(f"{fpath}.{key}", f"item {i} centre ({x:g}, {y:g}) lies outside the {size[0]}x{size[1]} grid")
                continue
            if rad <= 0:
                r.problem(f"{fpath}.{key}", f"item {i} radius must be > 0, got {rad:g}")
                continue
            explicit.append(Hazard(kind, x, y, rad))
    gen_list = d.get("generate", [])
    if isinstance(gen_list, dict):
        gen_list = [gen_list]
    if not isinstance(gen_list, list):
        r.problem(f"{fpath}.generate", "must be a table or an array of tables")
        gen_list = []
    for i, g in enumerate(gen_list):
        gp = f"{fpath}.generate[{i}]"
        if not isinstance(g, dict):
            r.problem(gp, "must be a table")
            continue
        r.unknown(g, {"kind", "craters", "dust", "clusters", "centre_jitter", "spread", "dust_extra_spread",
                      "radius", "goals", "keep_clear", "around"}, gp)
        kind = r.string(g, "kind", f"{gp}.kind", choices=GENERATORS, required=True)
        craters = r.number(g, "craters", f"{gp}.craters", 0, integer=True, lo=0)
        dust = r.number(g, "dust", f"{gp}.dust", 0, integer=True, lo=0)
        clusters = r.number(g, "clusters", f"{gp}.clusters", 2, integer=True, lo=1)
        jitter = r.number(g, "centre_jitter", f"{gp}.centre_jitter", 7.0, lo=0)
        spread = r.pair(g, "spread", f"{gp}.spread", (2.0, 7.0))
        if spread and (spread[0] < 0 or spread[1] < spread[0]):
            r.problem(f"{gp}.spread", f"must be [lo, hi] with 0 <= lo <= hi, got {list(spread)}")
        dextra = r.number(g, "dust_extra_spread", f"{gp}.dust_extra_spread", 4.0, lo=0)
        radius = r.number(g, "radius", f"{gp}.radius", 2.0, lo=0, lo_open=True)
        keep = r.number(g, "keep_clear", f"{gp}.keep_clear", 0.0, lo=0)
        goals = g.get("goals", [])
        if not isinstance(goals, list) or not all(isinstance(n, str) for n in goals):
            r.problem(f"{gp}.goals", f"must be a list of goal names, got {goals!r}")
            goals = []
        for n in goals:
            if n not in spec_goals:
                r.problem(f"{gp}.goals", f"unknown goal {n!r} (goals: {', '.join(spec_goals)})")
        around = g.get("around", [])
        if not isinstance(around, list) or not all(
                isinstance(c, list) and len(c) == 2 and all(isinstance(e, (int, float)) and not isinstance(e, bool)
                                                            for e in c) for c in around):
            r.problem(f"{gp}.around", f"must be a list of [x, y] cells, got {around!r}")
            around = []
        if around and goals:
            r.problem(f"{gp}.around", "give either goals or around, not both")
        pool = len(around) or len(goals) or len(spec_goals)
        if kind == "clusters" and clusters is not None and pool and clusters > pool:
            r.problem(f"{gp}.clusters", f"{clusters} clusters need as many distinct centres, have {pool}")
        if kind:
            gens.append(Generator(kind, craters or 0, dust or 0, clusters or 2, float(jitter or 0),
                                  tuple(map(float, spread or (2.0, 7.0))), float(dextra or 0), float(radius or 2.0),
                                  tuple(goals), tuple((float(c[0]), float(c[1])) for c in around),
                                  float(keep or 0)))
    return HazardSet(tuple(explicit), tuple(gens))


def parse_spec(text: str, path: str = "<spec>") -> MissionSpec:
    """Parse and validate spec text; raises SpecError listing every problem."""
    r = _Reader(path, text)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"at line (\d+)", msg)
        where = f"{path}:{m.group(1)}" if m else path
        raise SpecError([f"{where}: <syntax>: invalid TOML: {msg}"]) from None

    r.unknown(doc, {"mission", "world", "goals", "vehicle", "hazards", "events", "episode", "assessment",
                    "policy", "experiment"}, "")
    mission = r.table(doc, "mission", "mission")
    r.unknown(mission, {"name", "description", "seed"}, "mission")
    name = r.string(mission, "name", "mission.name", Path(path).stem)
    desc = r.string(mission, "description", "mission.description", "")
    seed = r.number(mission, "seed", "mission.seed", 0, integer=True, lo=0)

    w = r.table(doc, "world", "world", required=True)
    r.unknown(w, {"size", "cell_size_m", "origin", "start", "reach_radius"}, "world")
    size = r.pair(w, "size", "world.size", (50, 50), integer=True)
    if size[0] < 3 or size[1] < 3 or size[0] > 1000 or size[1] > 1000:
        r.problem("world.size", f"each side must be within 3..1000, got {list(size)}")
        size = (50, 50)
    cell = r.number(w, "cell_size_m", "world.cell_size_m", 1.0, lo=0, lo_open=True)
    origin = r.table(w, "origin", "world.origin")
    r.unknown(origin, {"lat", "lon", "alt_m"}, "world.origin")
    lat = r.number(origin, "lat", "world.origin.lat", 40.0, lo=-89.0, hi=89.0)
    lon = r.number(origin, "lon", "world.origin.lon", -105.0, lo=-180.0, hi=180.0)
    alt = r.number(origin, "alt_m", "world.origin.alt_m", 1600.0)
    start = r.pair(w, "start", "world.start", None, integer=True, required=True)
    if start and not (0 <= start[0] < size[0] and 0 <= start[1] < size[1]):
        r.problem("world.start", f"cell {list(start)} lies outside the {size[0]}x{size[1]} grid")
    reach = r.number(w, "reach_radius", "world.reach_radius", 2.0, lo=0)

    goals_raw = doc.get("goals", [])
    goals: list[Goal] = []
    if not isinstance(goals_raw, list) or not goals_raw:
        r.problem("goals", "must be a non-empty array of [[goals]] tables")
        goals_raw = []
    names_seen: set[str] = set()
    for i, g in enumerate(goals_raw):
        gp = f"goals[{i}]"
        if not isinstance(g, dict):
            r.problem(gp, "must be a table")
            continue
        r.unknown(g, {"name", "cell"}, gp)
        gname = r.string(g, "name", f"{gp}.name", required=True)
        gcell = r.pair(g, "cell", f"{gp}.cell", None, integer=True, required=True)
        if gname is not None:
            if gname in names_seen:
                r.problem(f"{gp}.name", f"duplicate goal name {gname!r}")
            if not re.fullmatch(r"[A-Za-z0-9_]{1,8}", gname):
                r.problem(f"{gp}.name", f"must be 1-8 letters, digits or _, got {gname!r}")
            names_seen.add(gname)
        if gcell and not (0 <= gcell[0] < size[0] and 0 <= gcell[1] < size[1]):
            r.problem(f"{gp}.cell", f"cell {list(gcell)} lies outside the {size[0]}x{size[1]} grid")
            gcell = None
        if gname and gcell:
            goals.append(Goal(gname, int(gcell[0]), int(gcell[1])))
    goal_names = [g.name for g in goals]

    v = r.table(doc, "vehicle", "vehicle")
    r.unknown(v, {"breaking_hits", "dust_slip", "action_noise", "fov_radius", "dust_position_noise_m"}, "vehicle")
    vehicle = Vehicle(
        breaking_hits=r.number(v, "breaking_hits", "vehicle.breaking_hits", 5, integer=True, lo=1),
        dust_slip=float(r.number(v, "dust_slip", "vehicle.dust_slip", 0.5, lo=0, hi=1)),
        action_noise=float(r.number(v, "action_noise", "vehicle.action_noise", 0.1, lo=0, hi=1)),
        fov_radius=float(r.number(v, "fov_radius", "vehicle.fov_radius", 10.0, lo=0)),
        dust_position_noise_m=float(r.number(v, "dust_position_noise_m", "vehicle.dust_position_noise_m", 0.0, lo=0)),
    )

    hz = r.table(doc, "hazards", "hazards")
    r.unknown(hz, {"craters", "dust", "generate"}, "hazards")
    hazards = _read_hazard_set(r, hz, "hazards", goal_names, size)

    ep = r.table(doc, "episode", "episode")
    r.unknown(ep, {"steps", "delivery_budget"}, "episode")
    steps = r.number(ep, "steps", "episode.steps", 100, integer=True, lo=1, hi=100_000)
    budget = r.number(ep, "delivery_budget", "episode.delivery_budget", steps, integer=True, lo=1)
    episode = Episode(steps, budget)

    events: list[Event] = []
    ev_raw = doc.get("events", [])
    if not isinstance(ev_raw, list):
        r.problem("events", "must be an array of [[events]] tables")
        ev_raw = []
    for i, e in enumerate(ev_raw):
        epth = f"events[{i}]"
        if not isinstance(e, dict):
            r.problem(epth, "must be a table")
            continue
        r.unknown(e, {"step", "action", "craters", "dust", "generate", "kinds"}, epth)
        st = r.number(e, "step", f"{epth}.step", None, integer=True, lo=1, required=True)
        if st is not None and st > steps:
            r.problem(f"{epth}.step", f"step {st} is after the episode's last step {steps}")
        act = r.string(e, "action", f"{epth}.action", None, choices=EVENT_ACTIONS, required=True)
        hs = _read_hazard_set(r, e, epth, goal_names, size)
        kinds = e.get("kinds", list(HAZARD_KINDS))
        if not isinstance(kinds, list) or not all(k in HAZARD_KINDS for k in kinds):
            r.problem(f"{epth}.kinds", f"must be a list drawn from {', '.join(HAZARD_KINDS)}, got {kinds!r}")
            kinds = list(HAZARD_KINDS)
        if act == "remove" and hs.generators:
            r.problem(f"{epth}.generate", "a remove event takes explicit hazards or kinds, not a generator")
        if act in ("add",) and not hs.explicit and not hs.generators:
            r.problem(epth, "an add event needs craters, dust or generate")
        if st is not None and act is not None:
            events.append(Event(st, act, hs, tuple(kinds)))
    events.sort(key=lambda e: e.step)

    a = r.table(doc, "assessment", "assessment")
    r.unknown(a, {"strategy", "rollouts", "horizon", "delta", "si_method", "gaussian_sigma_floor", "mapping",
                  "period", "outcomes", "seed"}, "assessment")
    delta_raw = a.get("delta", {"craters": 0.05, "dust": 0.05})
    delta: dict[str, float] = {}
    if isinstance(delta_raw, (int, float)) and not isinstance(delta_raw, bool):
        delta_raw = {m: delta_raw for m in MARGINALS}
    if not isinstance(delta_raw, dict) or not delta_raw:
        r.problem("assessment.delta", f"must be a number or a table of marginal = threshold, got {delta_raw!r}")
        delta_raw = {"craters": 0.05, "dust": 0.05}
    for m, dv in delta_raw.items():
        if m not in MARGINALS:
            r.problem(f"assessment.delta.{m}", f"unknown marginal (monitored marginals: {', '.join(MARGINALS)})")
            continue
        val = r.number(delta_raw, m, f"assessment.delta.{m}", None, lo=0, hi=1)
        if val is not None:
            delta[m] = float(val)
    outcomes: list[Outcome] = []
    oc_raw = a.get("outcomes", [{"name": "delivered"}])
    if not isinstance(oc_raw, list) or not oc_raw:
        r.problem("assessment.outcomes", "must be a non-empty array of tables")
        oc_raw = [{"name": "delivered"}]
    for i, o in enumerate(oc_raw):
        op = f"assessment.outcomes[{i}]"
        if not isinstance(o, dict):
            r.problem(op, "must be a table")
            continue
        r.unknown(o, {"name", "threshold", "bins"}, op)
        on = r.string(o, "name", f"{op}.name", None, choices=OUTCOMES, required=True)
        thr = r.number(o, "threshold", f"{op}.threshold", 1.0, lo=0)
        bins = o.get("bins", [])
        if not isinstance(bins, list) or not all(isinstance(b, (int, float)) and not isinstance(b, bool) for b in bins) \
                or any(b2 <= b1 for b1, b2 in zip(bins, bins[1:])):
            r.problem(f"{op}.bins", f"must be an increasing list of numbers, got {bins!r}")
            bins = []
        if on:
            outcomes.append(Outcome(on, float(thr), tuple(float(b) for b in bins)))
    if outcomes and outcomes[0].name != "delivered":
        r.problem("assessment.outcomes[0].name", "the first outcome must be 'delivered' (goal choice uses it)")
    assessment = Assessment(
        strategy=r.string(a, "strategy", "assessment.strategy", "etgoa", choices=STRATEGIES),
        rollouts=r.number(a, "rollouts", "assessment.rollouts", 1000, integer=True, lo=1, hi=1_000_000),
        horizon=r.number(a, "horizon", "assessment.horizon", 250, integer=True, lo=1, hi=100_000),
        delta=delta or {"craters": 0.05, "dust": 0.05},
        si_method=r.string(a, "si_method", "assessment.si_method", "exact", choices=SI_METHODS),
        gaussian_sigma_floor=float(r.number(a, "gaussian_sigma_floor", "assessment.gaussian_sigma_floor", 1.0, lo=0,
                                            lo_open=True)),
        mapping=r.string(a, "mapping", "assessment.mapping", "margin", choices=MAPPINGS),
        period=r.number(a, "period", "assessment.period", 10, integer=True, lo=1),
        outcomes=tuple(outcomes) or (Outcome("delivered"),),
        seed=r.number(a, "seed", "assessment.seed", 0, integer=True, lo=0),
    )

    p = r.table(doc, "policy", "policy")
    r.unknown(p, {"episodes", "alpha", "gamma", "epsilon", "max_steps", "seed"}, "policy")
    policy = Policy(
        episodes=r.number(p, "episodes", "policy.episodes", 10_000, integer=True, lo=1, hi=10_000_000),
        alpha=float(r.number(p, "alpha", "policy.alpha", 0.1, lo=0, hi=1, lo_open=True)),
        gamma=float(r.number(p, "gamma", "policy.gamma", 0.6, lo=0, hi=1)),
        epsilon=float(r.number(p, "epsilon", "policy.epsilon", 0.5, lo=0, hi=1)),
        max_steps=r.number(p, "max_steps", "policy.max_steps", 200, integer=True, lo=1),
        seed=r.number(p, "seed", "policy.seed", 0, integer=True, lo=0),
    )

    x = r.table(doc, "experiment", "experiment")
    r.unknown(x, {"name", "condition", "strategies", "episodes"}, "experiment")
    strategies = x.get("strategies", list(STRATEGIES))
    if not isinstance(strategies, list) or not strategies or not all(s in STRATEGIES for s in strategies):
        r.problem("experiment.strategies", f"must be a non-empty list drawn from {', '.join(STRATEGIES)}, got {strategies!r}")
        strategies = list(STRATEGIES)
    experiment = Experiment(
        name=r.string(x, "name", "experiment.name", "", choices=("performance", "difficulty", "")),
        condition=r.string(x, "condition", "experiment.condition", ""),
        strategies=tuple(strategies),
        episodes=r.number(x, "episodes", "experiment.episodes", 100, integer=True, lo=1),
    )

    if r.problems:
        raise SpecError(r.problems)
    return MissionSpec(
        path=path, name=name, description=desc,
        world=World(int(size[0]), int(size[1]), float(cell), float(lat), float(lon), float(alt),
                    (int(start[0]), int(start[1])), float(reach)),
        goals=tuple(goals), vehicle=vehicle, hazards=hazards, events=tuple(events), episode=episode,
        assessment=assessment, policy=policy, experiment=experiment, seed=seed,
    )


def load_spec(path: str | Path) -> MissionSpec:
    """Load a spec file; raises SpecError (one line per problem) for unreadable or invalid files."""
    p = str(path)
    try:
        text = Path(p).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError([f"{p}: <file>: no such file"]) from None
    except (OSError, UnicodeDecodeError) as e:
        raise SpecError([f"{p}: <file>: cannot read: {e}"]) from None
    return parse_spec(text, p)

"""Reading a spec's tables other than its hazards: world, goals, vehicle and truth, assessment, the rest.

Each field's default, bounds and choices come from its declaration (mission_specs.schema);
these functions add what ties fields together.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import replace

from mission_specs.model.goals import in_reach
from mission_specs.read import Reader, finite, is_num, show
from mission_specs.read_hazards import grid_text as _grid
from mission_specs.read_hazards import inside as _inside
from mission_specs.schema import (
    BIN_MAX,
    DELTA_CHECK,
    MARGINALS,
    MAX_BINS,
    STRATEGIES,
    Assessment,
    Episode,
    Experiment,
    Goal,
    Mission,
    Outcome,
    Belief,
    Policy,
    Spawn,
    Vehicle,
    World,
    declared,
    key_of,
    keys_of,
    truth_keys,
)


def read_table(r: Reader, doc: dict, key: str, cls, **defaults) -> dict:
    """Every declared Num/Text field of a simple table, by name; `defaults` override declared ones."""
    t = r.table(doc, key, key)
    r.unknown(t, keys_of(cls), key)
    return {f.name: r.get(t, cls, f.name, key, **({"default": defaults[f.name]} if f.name in defaults else {}))
            for f in declared(cls) if type(f.metadata["check"]).__name__ != "Custom"}


def read_mission(r: Reader, doc: dict, stem: str) -> dict:
    return read_table(r, doc, "mission", Mission, name=stem)


def read_world(r: Reader, doc: dict):
    w = r.table(doc, "world", "world", required=True)
    if not w:  # missing or not a table: said once, nothing more to check
        return None, World.cell_size_m, (World.origin_lat, World.origin_lon, World.origin_alt_m), None, \
            World.reach_radius
    r.unknown(w, keys_of(World), "world")
    size = r.pair(w, "size", "world.size", (World.width, World.height), integer=True)
    if not (3 <= size[0] <= 1000 and 3 <= size[1] <= 1000):
        r.problem("world.size", f"each side must be within 3..1000, got {show(list(size))}")
        size = None
    cell = r.get(w, World, "cell_size_m", "world")
    origin = r.table(w, "origin", "world.origin")
    r.unknown(origin, keys_of(World, "origin"), "world.origin")
    lat = r.get(origin, World, "origin_lat", "world.origin")
    lon = r.get(origin, World, "origin_lon", "world.origin")
    alt = r.get(origin, World, "origin_alt_m", "world.origin")
    start = r.pair(w, "start", "world.start", None, integer=True, required=True)
    if start and not _inside(start, size):
        r.problem("world.start", f"cell {show(list(start))} lies outside the {_grid(size)} grid")
        start = None
    reach = r.get(w, World, "reach_radius", "world")
    return size, cell, (lat, lon, alt), start, reach


def read_goals(r: Reader, doc: dict, size, start, reach) -> list[Goal]:
    raw = doc.get("goals")
    if raw is None:
        r.problem("goals", "missing required array of [[goals]] tables")
        return []
    if not isinstance(raw, list) or not raw:
        r.problem("goals", f"must be a non-empty array of [[goals]] tables, got {show(raw)}")
        return []
    goals: list[Goal] = []
    names: set[str] = set()
    for i, g in enumerate(raw):
        gp = f"goals[{i}]"
        if not isinstance(g, dict):
            r.problem(gp, f"must be a table, got {show(g)}")
            continue
        r.unknown(g, keys_of(Goal), gp)
        name = r.get(g, Goal, "name", gp)
        cell = r.pair(g, "cell", f"{gp}.cell", None, integer=True, required=True)
        if name is not None:
            if name in names:
                r.problem(f"{gp}.name", f"duplicate goal name {show(name)}")
                name = None
            elif not re.fullmatch(r"[A-Za-z0-9_]{1,8}", name):
                r.problem(f"{gp}.name", f"must be 1-8 letters, digits or _, got {show(name)}")
                name = None
            else:
                names.add(name)
        if cell is not None:
            if not _inside(cell, size):
                r.problem(f"{gp}.cell", f"cell {list(cell)} lies outside the {_grid(size)} grid")
                cell = None
            elif any((q.x, q.y) == tuple(cell) for q in goals):
                other = next(q.name for q in goals if (q.x, q.y) == tuple(cell))
                r.problem(f"{gp}.cell", f"cell {list(cell)} is already the cell of goal {show(other)}")
                cell = None
            elif start and reach is not None and in_reach(math.hypot(cell[0] - start[0], cell[1] - start[1]), reach):
                r.problem(f"{gp}.cell", f"cell {list(cell)} is within reach_radius {reach:g} of the start "
                                        f"{list(start)}: it would count as reached before the rover moves")
        if name and cell:
            goals.append(Goal(name, int(cell[0]), int(cell[1])))
    return goals


def read_vehicle(r: Reader, doc: dict) -> Vehicle:
    return Vehicle(**read_table(r, doc, "vehicle", Vehicle))


def read_truth(r: Reader, doc: dict, vehicle: Vehicle) -> Vehicle | None:
    """[truth]: the truth world's and the SITL's vehicle, [vehicle] with these fields overridden."""
    if "truth" not in doc:
        return None
    t = r.table(doc, "truth", "truth")
    allowed = truth_keys()
    r.unknown(t, allowed, "truth")
    given = {f.name: r.get(t, Vehicle, f.name, "truth", default=None) for f in declared(Vehicle)
             if f.name in allowed and f.name in t}
    return replace(vehicle, **{k: v for k, v in given.items() if v is not None})


def _read_outcomes(r: Reader, a: dict, breaking_hits: int) -> list[Outcome]:
    raw = a.get("outcomes", [{"name": "delivered"}])
    if not isinstance(raw, list) or not raw:
        r.problem("assessment.outcomes", f"must be a non-empty array of [[assessment.outcomes]] tables, got {show(raw)}")
        return []
    out: list[Outcome] = []
    seen: set[str] = set()
    for i, o in enumerate(raw):
        op = f"assessment.outcomes[{i}]"
        if not isinstance(o, dict):
            r.problem(op, f"must be a table, got {show(o)}")
            continue
        r.unknown(o, keys_of(Outcome), op)
        name = r.get(o, Outcome, "name", op)
        duplicate = name in seen
        if duplicate:
            r.problem(f"{op}.name", f"outcome {show(name)} is listed twice")
        elif name:
            seen.add(name)
        if i == 0 and name not in (None, "delivered"):
            r.problem(f"{op}.name", 'the first outcome must be "delivered" (goal choice uses it)')
        threshold, bins = 1.0, ()
        if name == "delivered":
            for k in ("threshold", "bins"):
                if k in o:
                    r.problem(f"{op}.{k}", 'does not apply to "delivered" (its classes are no / yes)')
        elif name == "crater_hits":
            if "bins" in o:
                r.problem(f"{op}.bins", 'does not apply to "crater_hits" (its classes are 0..breaking_hits hits)')
            # max acceptable hits; breaking_hits hits is broken, so at most breaking_hits - 1
            threshold = r.number(o, "threshold", f"{op}.threshold", 1, integer=True, lo=0, hi=breaking_hits - 1)
        elif name == "time":
            threshold = r.get(o, Outcome, "threshold", op, default=None)
            if "threshold" not in o:
                r.problem(f"{op}.threshold", "missing required field")
            rb = o.get("bins", [])
            if not isinstance(rb, list) or not all(is_num(b) and finite(b) for b in rb) \
                    or any(b2 <= b1 for b1, b2 in zip(rb, rb[1:])) or any(b < 1 for b in rb if is_num(b)):
                r.problem(f"{op}.bins", f"must be an increasing list of step counts >= 1, got {show(rb)}")
                rb = None
            elif len(rb) > MAX_BINS or any(b > BIN_MAX for b in rb):
                r.problem(f"{op}.bins", f"must have at most {MAX_BINS} bins, each <= {BIN_MAX}, got {show(rb)}")
                rb = None
            elif rb and threshold is not None and threshold not in rb:
                r.problem(f"{op}.threshold", f"must be one of the bins {show(rb)} (a class edge), got {show(threshold)}")
            bins = tuple(float(b) for b in rb or ())
        if name and threshold is not None and not duplicate:
            out.append(Outcome(name, float(threshold), bins))
    return out


def _read_delta(r: Reader, a: dict) -> dict[str, float]:
    default = Assessment().delta
    raw = a.get("delta", default)
    c = DELTA_CHECK
    if is_num(raw):
        val = r.number(a, "delta", "assessment.delta", None, lo=c.lo, hi=c.hi)
        return {m: float(val) for m in MARGINALS} if val is not None else {}
    if not isinstance(raw, dict) or not raw:
        r.problem("assessment.delta", f"must be a number or a table of marginal = threshold, got {show(raw)}")
        return {}
    delta: dict[str, float] = {}
    for m in raw:
        if m not in MARGINALS:
            close = difflib.get_close_matches(m, MARGINALS, n=1, cutoff=0.6)
            hint = f"did you mean {show(close[0])}?" if close else f"monitored marginals: {', '.join(MARGINALS)}"
            r.problem(f"assessment.delta.{m}", f"unknown marginal ({hint})")
            continue
        val = r.number(raw, m, f"assessment.delta.{m}", None, lo=c.lo, hi=c.hi)
        if val is not None:
            delta[m] = float(val)
    return delta


def read_assessment(r: Reader, doc: dict, breaking_hits: int) -> Assessment:
    a = r.table(doc, "assessment", "assessment")
    r.unknown(a, keys_of(Assessment), "assessment")
    delta = _read_delta(r, a)
    outcomes = _read_outcomes(r, a, breaking_hits)
    simple = {f.name: r.get(a, Assessment, f.name, "assessment") for f in declared(Assessment)
              if type(f.metadata["check"]).__name__ != "Custom"}
    return Assessment(**simple, delta=delta or Assessment().delta, outcomes=tuple(outcomes) or Assessment.outcomes)


def read_episode(r: Reader, doc: dict) -> Episode:
    ep = r.table(doc, "episode", "episode")
    r.unknown(ep, keys_of(Episode), "episode")
    steps = r.get(ep, Episode, "steps", "episode")
    return Episode(steps, r.get(ep, Episode, "delivery_budget", "episode", default=steps))


def read_policy(r: Reader, doc: dict) -> Policy:
    return Policy(**read_table(r, doc, "policy", Policy))


def read_belief(r: Reader, doc: dict) -> Belief:
    """The [belief] table over its prior file's values: a field the table sets wins over the file."""
    from mission_specs.priors import PriorError, apply_prior, read_prior, resolve_prior

    belief = Belief(**read_table(r, doc, "belief", Belief))
    t = doc.get("belief") if isinstance(doc.get("belief"), dict) else {}
    explicit = frozenset(f.name for f in declared(Belief) if key_of(f) in t)
    try:
        prior = read_prior(resolve_prior(belief.prior, r.path))
    except PriorError as e:
        r.problem("belief.prior", str(e))
        return belief
    return apply_prior(belief, prior, explicit)


def read_experiment(r: Reader, doc: dict) -> Experiment:
    x = r.table(doc, "experiment", "experiment")
    r.unknown(x, keys_of(Experiment), "experiment")
    strategies = r.names(x, "strategies", "experiment.strategies", STRATEGIES, choices=STRATEGIES, nonempty=True)
    return Experiment(name=r.get(x, Experiment, "name", "experiment"),
                      condition=r.get(x, Experiment, "condition", "experiment"),
                      strategies=tuple(strategies or STRATEGIES), episodes=r.get(x, Experiment, "episodes", "experiment"))


def read_spawns(r: Reader, doc: dict, steps: int) -> list[Spawn]:
    raw = doc.get("spawns", [])
    if not isinstance(raw, list):
        r.problem("spawns", f"must be an array of [[spawns]] tables, got {show(raw)}")
        return []
    out = []
    for i, t in enumerate(raw):
        sp = f"spawns[{i}]"
        if not isinstance(t, dict):
            r.problem(sp, f"must be a table, got {show(t)}")
            continue
        r.unknown(t, keys_of(Spawn), sp)
        got = {f.name: r.get(t, Spawn, f.name, sp) for f in declared(Spawn)}
        if got["first_step"] is not None and got["first_step"] > steps:
            r.problem(f"{sp}.first_step", f"step {got['first_step']} is after the episode's last step {steps} "
                                          "(episode.steps)")
            continue
        if None not in (got["first_step"], got["last_step"]) and got["last_step"] < got["first_step"]:
            r.problem(f"{sp}.last_step", f"{got['last_step']} is before first_step {got['first_step']}")
            continue
        if None not in got.values():
            out.append(Spawn(**got))
    return out


"""Parsing spec text: TOML to a validated MissionSpec, with the resource limits that keep every accepted spec runnable.

`parse_spec` reads every table (mission_specs.sections, .read_hazards) and then checks
what only the whole spec decides: that the grid's corners can be carried as MAVLink int32
degE7 positions and that no episode needs more cells, hazards, events, rollout memory or
policy training than the limits in mission_specs.schema allow.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from mission_specs.model.geo import GridFrame
from mission_specs import sections as sec
from mission_specs.read import Reader
from mission_specs.read_hazards import Ctx, read_events, read_prior
from mission_specs.schema import (
    INT32_MAX,
    MAX_CELLS,
    MAX_EVENTS,
    MAX_GOALS,
    MAX_HAZARDS,
    MAX_MAP_WORK,
    MAX_ROLLOUT_BYTES,
    MAX_TRAINING_STEPS,
    ROLLOUT_BYTES,
    TABLES,
    MissionSpec,
    SpecError,
    World,
)

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - 3.10
    import tomli as tomllib


def _toml(text: str, path: str) -> dict:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
        if m:
            raise SpecError([f"{path}:{m.group(1)}: <syntax>: invalid TOML: {msg[:m.start()]} "
                             f"(column {m.group(2)})"]) from None
        m = re.search(r"\s*\(at end of document\)$", msg)
        where = f"{path}:{text.count(chr(10)) + 1}" if m else path
        raise SpecError([f"{where}: <syntax>: invalid TOML: {msg}"]) from None
    except RecursionError:
        raise SpecError([f"{path}: <syntax>: invalid TOML: arrays or tables nested too deeply"]) from None
    except ValueError as e:  # an integer too long for int() (more than 4300 digits)
        raise SpecError([f"{path}: <syntax>: invalid TOML: {e}"]) from None


def parse_spec(text: str, path: str = "<spec>") -> MissionSpec:
    """Parse and validate spec text; raises SpecError listing every problem."""
    doc = _toml(text, path)
    try:
        return _read(doc, text, path)
    except RecursionError:  # nesting tomllib accepts but the line scanner or a message cannot walk
        raise SpecError([f"{path}: <syntax>: arrays or tables nested too deeply to read"]) from None


def _read(doc: dict, text: str, path: str) -> MissionSpec:
    r = Reader(path, text)
    r.unknown(doc, set(TABLES), "")
    mission = sec.read_mission(r, doc, Path(path).stem)
    size, cell, (lat, lon, alt), start, reach = sec.read_world(r, doc)
    goals = sec.read_goals(r, doc, size, start, reach)
    ctx = Ctx(size, goals, [g.name for g in goals], start)
    vehicle = sec.read_vehicle(r, doc)
    truth = sec.read_truth(r, doc, vehicle)
    hazards = read_prior(r, doc, ctx)
    episode = sec.read_episode(r, doc)
    events = read_events(r, doc, ctx, episode.steps, hazards)
    spawns = sec.read_spawns(r, doc, episode.steps)
    assessment = sec.read_assessment(r, doc, vehicle.breaking_hits)
    policy = sec.read_policy(r, doc)
    belief = sec.read_belief(r, doc)
    experiment = sec.read_experiment(r, doc)
    if r.problems:
        raise SpecError(r.sorted_problems())
    world = World(int(size[0]), int(size[1]), float(cell), float(lat), float(lon), float(alt),
                  (int(start[0]), int(start[1])), float(reach))
    spec = MissionSpec(
        path=path, name=mission["name"], description=mission["description"], world=world, goals=tuple(goals),
        vehicle=vehicle, hazards=hazards, events=tuple(events), episode=episode, assessment=assessment,
        policy=policy, experiment=experiment, seed=mission["seed"], truth=truth if truth != vehicle else None, belief=belief,
        spawns=tuple(spawns),
    )
    check_limits(r, spec, doc)
    if r.problems:
        raise SpecError(r.sorted_problems())
    return spec


def _corners(w: World):
    return [(0, 0), (w.width - 1, 0), (0, w.height - 1), (w.width - 1, w.height - 1)]


def check_limits(r: Reader, spec: MissionSpec, doc: dict) -> None:
    """What a valid spec may still ask too much of: the geo frame, cells, hazards, memory, training."""
    w = spec.world
    frame = GridFrame.from_spec(spec)
    for x, y in _corners(w):
        lat, lon = frame.cell_to_latlon(x, y)
        lat_e7, lon_e7 = lat * 1e7, lon * 1e7
        if not (abs(lat) <= 90.0 and abs(lat_e7) <= INT32_MAX and abs(lon_e7) <= INT32_MAX):
            r.problem("world.origin", f"the grid's corner cell [{x}, {y}] lies at lat {lat:.7f}, lon {lon:.7f}: "
                                      "a MAVLink position (int32 degrees x 1e7) cannot carry it")
            break
    cells = w.width * w.height
    if cells > MAX_CELLS:
        r.problem("world.size", f"{w.width}x{w.height} = {cells} cells, more than the limit of {MAX_CELLS}")
    if len(spec.goals) > MAX_GOALS:
        r.problem("goals", f"{len(spec.goals)} goals, more than the limit of {MAX_GOALS}")
    if len(spec.events) > MAX_EVENTS:
        r.problem("events", f"{len(spec.events)} events, more than the limit of {MAX_EVENTS}")
    # spawns: a generous bound on what Poisson(rate) per step places (mean + 4 sd + 10); the world
    # tabulates only the new hazards of a step, so they add cells x spawned to the map work
    spans = [max(0, min(sp.last_step, spec.episode.steps) - sp.first_step + 1) for sp in spec.spawns]
    mean = sum(sp.rate * n for sp, n in zip(spec.spawns, spans))
    spawned = int(mean + 4 * mean ** 0.5 + 10) if spec.spawns else 0
    rebuilds = len(spec.events)
    placed = spec.hazards.count + sum(e.hazards.count for e in spec.events) + spawned
    if placed > MAX_HAZARDS:
        r.problem("hazards", f"the initial map and the events place {placed} hazards, more than the limit of "
                             f"{MAX_HAZARDS}")
    elif cells * placed * (rebuilds + 1) > MAX_MAP_WORK:
        work = cells * placed * (rebuilds + 1)
        r.problem("hazards", f"cells x hazards x (events + 1) = {cells} x {placed} x {rebuilds + 1} = {work}, "
                             f"more than the limit of {MAX_MAP_WORK} (the per-cell map tables)")
    a, e = spec.assessment, spec.episode
    steps = min(a.horizon, max(e.delivery_budget, e.steps))
    need = len(spec.goals) * a.rollouts * steps * ROLLOUT_BYTES
    if need > MAX_ROLLOUT_BYTES:
        r.problem("assessment.rollouts", f"{len(spec.goals)} goals x {a.rollouts} rollouts x {steps} steps need "
                                         f"about {math.ceil(need / 2**20)} MiB per assessment, more than the limit "
                                         f"of {MAX_ROLLOUT_BYTES >> 20} MiB")
    p = spec.policy
    training = len(spec.goals) * p.episodes * p.max_steps
    if training > MAX_TRAINING_STEPS:
        r.problem("policy.episodes", f"{len(spec.goals)} goals x {p.episodes} episodes x {p.max_steps} max_steps = "
                                     f"{training} training steps, more than the limit of {MAX_TRAINING_STEPS}")

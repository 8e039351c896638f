"""Reading a spec's hazards: explicit hazards, seeded generators, and the events that change the map.

Bounds and defaults come from the declarations in mission_specs.schema; what is checked
here is what ties fields together (inside the grid, fields of the generator's kind, removes
that match something placed before).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from mission_specs.read import Reader, finite, is_num, show
from mission_specs.schema import (
    EVENT_KEYS,
    HAZARD_KINDS,
    HAZARD_R,
    HAZARD_R_CHECK,
    HAZARD_SET_KEYS,
    SPREAD_MAX,
    Event,
    Generator,
    Goal,
    Hazard,
    HazardSet,
    declared,
    key_of,
    keys_of,
)


def inside(cell, size) -> bool:
    return size is None or (0 <= cell[0] < size[0] and 0 <= cell[1] < size[1])


def grid_text(size) -> str:
    return f"{size[0]}x{size[1]}"


@dataclass
class Ctx:
    """What later sections need from earlier ones (None where an earlier section was wrong)."""

    size: tuple[int, int] | None
    goals: list[Goal]
    goal_names: list[str]
    start: tuple[int, int] | None


def _read_explicit(r: Reader, d: dict, fpath: str, ctx: Ctx) -> list[Hazard]:
    out: list[Hazard] = []
    for kind, key in (("crater", "craters"), ("dust", "dust")):
        if key not in d:
            continue
        lst = d[key]
        kp = f"{fpath}.{key}"
        if not isinstance(lst, list):
            r.problem(kp, f"must be a list of [x, y] or [x, y, r], got {show(lst)}")
            continue
        for i, h in enumerate(lst):
            hp = f"{kp}[{i}]"
            if not (isinstance(h, list) and len(h) in (2, 3) and all(is_num(e) and finite(e) for e in h)):
                r.problem(hp, f"must be [x, y] or [x, y, r], got {show(h)}")
                continue
            if not inside(h, ctx.size):  # before float(): a huge integer would overflow it
                r.problem(hp, f"centre ({h[0]:g}, {h[1]:g}) lies outside the {grid_text(ctx.size)} grid"
                          if all(abs(e) < 1e300 for e in h[:2]) else f"centre lies outside the {grid_text(ctx.size)} grid")
                continue
            x, y = float(h[0]), float(h[1])
            if len(h) == 3 and not h[2] <= HAZARD_R_CHECK.hi:
                r.problem(hp, f"radius must be <= {HAZARD_R_CHECK.hi}, got {show(h[2])}")
                continue
            rad = float(h[2]) if len(h) == 3 else HAZARD_R
            if rad <= HAZARD_R_CHECK.lo:
                r.problem(hp, f"radius must be > {HAZARD_R_CHECK.lo}, got {rad:g}")
                continue
            out.append(Hazard(kind, x, y, rad))
    return out


def _read_generator(r: Reader, g: Any, gp: str, ctx: Ctx) -> Generator | None:
    if not isinstance(g, dict):
        r.problem(gp, f"must be a table, got {show(g)}")
        return None
    r.unknown(g, keys_of(Generator), gp)
    kind = r.get(g, Generator, "kind", gp)
    if kind:
        for f in declared(Generator):
            only, k = f.metadata["only"], key_of(f)
            if only and k in g and only != kind:
                r.problem(f"{gp}.{k}", f"applies only to kind = {show(only)} generators, this one is {show(kind)}")
    craters = r.get(g, Generator, "craters", gp)
    dust = r.get(g, Generator, "dust", gp)
    if "craters" not in g and "dust" not in g:
        r.problem(gp, "generates nothing: give craters and/or dust counts")
    elif g.get("craters", 0) == 0 and g.get("dust", 0) == 0 and craters == 0 and dust == 0:
        r.problem(gp, "generates nothing: craters and dust are both 0")
    radius = r.get(g, Generator, "radius", gp)
    clusters = r.get(g, Generator, "clusters", gp)
    jitter = r.get(g, Generator, "centre_jitter", gp)
    default_spread = Generator.spread
    spread = r.pair(g, "spread", f"{gp}.spread", default_spread)
    if spread[0] < 0 or spread[1] < spread[0]:
        r.problem(f"{gp}.spread", f"must be [lo, hi] with 0 <= lo <= hi, got {list(spread)}")
        spread = default_spread
    elif spread[1] > SPREAD_MAX:
        r.problem(f"{gp}.spread", f"must be [lo, hi] with hi <= {SPREAD_MAX:g}, got {show(list(spread))}")
        spread = default_spread
    dextra = r.get(g, Generator, "dust_extra_spread", gp)
    keep = r.get(g, Generator, "keep_clear", gp)
    goals = r.names(g, "goals", f"{gp}.goals", choices=ctx.goal_names, noun="goal")
    around: list[tuple[float, float]] = []
    raw = g.get("around", [])
    if not isinstance(raw, list):
        r.problem(f"{gp}.around", f"must be a list of [x, y] cells, got {show(raw)}")
        raw = []
    for j, c in enumerate(raw):
        cp = f"{gp}.around[{j}]"
        if not (isinstance(c, list) and len(c) == 2 and all(is_num(e) and finite(e) for e in c)):
            r.problem(cp, f"must be an [x, y] cell, got {show(c)}")
        elif not inside(c, ctx.size):
            r.problem(cp, f"cell {show(c)} lies outside the {grid_text(ctx.size)} grid")
        else:
            around.append((float(c[0]), float(c[1])))
    if "around" in g and "goals" in g:
        r.problem(f"{gp}.around", "give either goals or around, not both")
    if kind == "clusters" and clusters is not None:
        if "around" in g:
            pool, what = len(raw), "cells in around"
        elif "goals" in g:
            pool, what = len(g["goals"]) if isinstance(g["goals"], list) else 0, "goals listed"
        else:
            pool, what = len(ctx.goal_names), "goals in the spec"
        if clusters > pool:
            r.problem(f"{gp}.clusters", f"{clusters} clusters need as many distinct centres, there are {pool} {what}")
    if kind == "uniform" and keep and ctx.size and ctx.start and (craters or dust):
        xs, ys = np.meshgrid(np.arange(ctx.size[0]), np.arange(ctx.size[1]), indexing="ij")
        clear = np.ones(xs.shape, bool)
        for cx, cy in [ctx.start] + [(q.x, q.y) for q in ctx.goals]:
            clear &= np.hypot(xs - cx, ys - cy) >= keep
        if not clear.any():
            r.problem(f"{gp}.keep_clear", f"{keep:g} leaves no cell of the grid clear of the start and goals")
    if not kind or goals is None:
        return None
    return Generator(kind, int(craters), int(dust), int(clusters), float(jitter), tuple(map(float, spread)),
                     float(dextra), float(radius), tuple(goals), tuple(around), float(keep))


def read_hazard_set(r: Reader, d: dict, fpath: str, ctx: Ctx) -> HazardSet:
    explicit = _read_explicit(r, d, fpath, ctx)
    gens: list[Generator] = []
    raw = d.get("generate", [])
    if isinstance(raw, dict):  # one [fpath.generate] table
        entries = [(f"{fpath}.generate", raw)]
    elif isinstance(raw, list):
        entries = [(f"{fpath}.generate[{i}]", g) for i, g in enumerate(raw)]
    else:
        r.problem(f"{fpath}.generate", f"must be a table or an array of tables, got {show(raw)}")
        entries = []
    for gp, g in entries:
        gen = _read_generator(r, g, gp, ctx)
        if gen is not None:
            gens.append(gen)
    return HazardSet(tuple(explicit), tuple(gens))


def read_prior(r: Reader, doc: dict, ctx: Ctx) -> HazardSet:
    hz = r.table(doc, "hazards", "hazards")
    r.unknown(hz, HAZARD_SET_KEYS, "hazards")
    return read_hazard_set(r, hz, "hazards", ctx)


def _hkey(h: Hazard) -> tuple:
    return (h.kind, round(h.x, 6), round(h.y, 6), round(h.r, 6))


def _placeable(hs: HazardSet) -> set:
    """(kind, radius) of what a set's generators can place."""
    return {(kind, g.radius) for g in hs.generators for kind, n in (("crater", g.craters), ("dust", g.dust)) if n}


def read_events(r: Reader, doc: dict, ctx: Ctx, steps: int, initial: HazardSet) -> list[Event]:
    raw = doc.get("events", [])
    if not isinstance(raw, list):
        r.problem("events", f"must be an array of [[events]] tables, got {show(raw)}")
        return []
    read: list[tuple[str, Event]] = []
    for i, e in enumerate(raw):
        ep = f"events[{i}]"
        if not isinstance(e, dict):
            r.problem(ep, f"must be a table, got {show(e)}")
            continue
        r.unknown(e, EVENT_KEYS, ep)
        step = r.get(e, Event, "step", ep)
        if step is not None and step > steps:
            r.problem(f"{ep}.step", f"step {step} is after the episode's last step {steps} (episode.steps)")
            step = None
        act = r.get(e, Event, "action", ep)
        hs = read_hazard_set(r, e, ep, ctx)
        kinds = r.names(e, "kinds", f"{ep}.kinds", HAZARD_KINDS, choices=HAZARD_KINDS, nonempty=True)
        given = "craters" in e or "dust" in e
        if act is not None and act != "remove" and "kinds" in e:
            r.problem(f"{ep}.kinds", f"applies only to remove events, this one is {show(act)}")
        if act == "remove":
            if "generate" in e:
                r.problem(f"{ep}.generate", "a remove event takes explicit hazards or kinds, not a generator")
            if given and "kinds" in e:
                r.problem(f"{ep}.kinds", "give either explicit hazards to remove or kinds, not both")
        if act == "add" and not given and "generate" not in e:
            r.problem(ep, "an add event needs craters, dust or generate")
        if step is not None and act is not None and kinds is not None:
            read.append((ep, Event(step, act, hs, tuple(kinds))))
    read.sort(key=lambda pe: pe[1].step)  # stable: events of one step fire in file order
    _check_removes(r, read, initial)
    return [ev for _, ev in read]


def _check_removes(r: Reader, read: list[tuple[str, Event]], initial: HazardSet) -> None:
    """A remove event's explicit hazards must match something placed before it."""
    explicit = {_hkey(h) for h in initial.explicit}
    generated = _placeable(initial)
    for ep, ev in read:
        if ev.action == "remove":
            if ev.hazards.generators:  # reported already; what it would remove is unknowable
                continue
            if ev.hazards.explicit:
                counters = {"crater": 0, "dust": 0}
                for h in ev.hazards.explicit:
                    key = "craters" if h.kind == "crater" else "dust"
                    hp = f"{ep}.{key}[{counters[h.kind]}]"
                    counters[h.kind] += 1
                    could_be_generated = (h.kind, h.r) in generated and h.x.is_integer() and h.y.is_integer()
                    if _hkey(h) not in explicit and not could_be_generated:
                        r.problem(hp, f"removes nothing: no {h.kind} at ({h.x:g}, {h.y:g}) with radius {h.r:g} "
                                      f"is placed before step {ev.step}")
                    explicit.discard(_hkey(h))
            else:
                explicit = {k for k in explicit if k[0] not in ev.kinds}
                generated = {k for k in generated if k[0] not in ev.kinds}
            continue
        new_explicit = {_hkey(h) for h in ev.hazards.explicit}
        if ev.action == "replace":
            explicit, generated = new_explicit, _placeable(ev.hazards)
        else:
            explicit |= new_explicit
            generated |= _placeable(ev.hazards)

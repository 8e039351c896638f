"""Mission-spec files: load a TOML spec into frozen dataclasses, or report every problem.

A problem names the file, the field path, the line where it can be found, and what is wrong;
`load_spec` raises `SpecError` carrying all of them, so `etgoa validate` can print one line
each. The format is documented in docs/spec-format.md.
"""
from __future__ import annotations

import bisect
import difflib
import json
import math
import re
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from etgoa.model.goals import GoalTable, in_reach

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
    """A seeded hazard generator; materialised by etgoa.model.hazards."""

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

    @cached_property
    def goal_table(self) -> GoalTable:
        return GoalTable.of(self.goals, self.world.reach_radius)

    def goal_index(self, name: str) -> int:
        try:
            return self.goal_table.index(name)
        except ValueError:
            raise KeyError(name) from None


# --------------------------------------------------------------------------- locating lines


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


_PARENT = re.compile(r"^(.*?)(\[\d+\]|\.[^.\[\]]*)$")


def _parent(path: str) -> str:
    m = _PARENT.match(path)
    return m.group(1) if m else ""


class _Scanner:
    """Finds the line of every table, key and array element in *valid* TOML text.

    Keys are concrete paths in the form problems use: `world.origin.lat`, `goals[1].cell`,
    `hazards.craters[3]`, `events[1].generate[0].kind`. Arrays of tables are counted per
    parent element (so the first `[[events.generate]]` after the second `[[events]]` is
    `events[1].generate[0]`); dotted keys, inline tables and arrays spanning lines get
    entries of their own. It runs only after tomllib has accepted the text, so it can skip
    what it does not need without judging it.
    """

    def __init__(self, text: str):
        self.s = text
        self.n = len(text)
        self.i = 0
        self.newlines = [k for k, ch in enumerate(text) if ch == "\n"]
        self.lines: dict[str, int] = {}
        self.aot: dict[str, int] = {}  # concrete path of an array of tables -> elements so far

    def run(self) -> dict[str, int]:
        table = ""
        while True:
            self.skip_ws()
            if self.i >= self.n:
                return self.lines
            start = self.i
            if self.s[self.i] == "[":
                table = self.header()
            else:
                self.keyval(table)
            if self.i == start:  # never stall, whatever the text
                self.i += 1

    def mark(self, path: str, pos: int) -> None:
        if path and path not in self.lines:
            self.lines[path] = bisect.bisect_left(self.newlines, pos) + 1

    def peek(self) -> str:
        return self.s[self.i] if self.i < self.n else ""

    def skip_ws(self, newlines: bool = True) -> None:
        while self.i < self.n:
            c = self.s[self.i]
            if c in " \t\r" or (newlines and c == "\n"):
                self.i += 1
            elif c == "#":
                while self.i < self.n and self.s[self.i] != "\n":
                    self.i += 1
            else:
                return

    def header(self) -> str:
        pos = self.i
        aot = self.s.startswith("[[", self.i)
        self.i += 2 if aot else 1
        keys = self.key()
        self.skip_ws(False)
        self.i += 2 if aot else 1
        path = ""
        for j, k in enumerate(keys):
            path = _join(path, k)
            if aot and j == len(keys) - 1:
                idx = self.aot.get(path, 0)
                self.aot[path] = idx + 1
                self.mark(path, pos)
                path = f"{path}[{idx}]"
            elif path in self.aot:
                path = f"{path}[{self.aot[path] - 1}]"
            self.mark(path, pos)
        return path

    def keyval(self, table: str) -> None:
        pos = self.i
        path = table
        for k in self.key():
            path = _join(path, k)
            self.mark(path, pos)
        self.skip_ws(False)
        if self.peek() == "=":
            self.i += 1
        self.skip_ws(False)
        self.value(path)

    def key(self) -> list[str]:
        keys = []
        while True:
            self.skip_ws(False)
            if self.peek() in ("'", '"'):
                keys.append(self.string())
            else:
                j = self.i
                while self.i < self.n and (self.s[self.i].isalnum() or self.s[self.i] in "_-"):
                    self.i += 1
                keys.append(self.s[j:self.i])
            self.skip_ws(False)
            if self.peek() != ".":
                return keys
            self.i += 1

    def string(self) -> str:
        s = self.s
        q3 = s[self.i:self.i + 3]
        if q3 in ('"""', "'''"):
            self.i += 3
            while self.i < self.n:
                if q3 == '"""' and s[self.i] == "\\":
                    self.i += 2
                    continue
                if s.startswith(q3, self.i):
                    self.i += 3
                    for _ in range(2):  # up to two more quotes still belong to the string
                        if self.peek() == q3[0]:
                            self.i += 1
                    return ""
                self.i += 1
            return ""
        q = s[self.i]
        self.i += 1
        j = self.i
        while self.i < self.n and s[self.i] != q and s[self.i] != "\n":
            if q == '"' and s[self.i] == "\\":
                self.i += 1
            self.i += 1
        out = s[j:self.i]
        self.i += 1
        return out

    def value(self, path: str) -> None:
        c = self.peek()
        if c in ("'", '"'):
            self.string()
        elif c == "[":
            self.i += 1
            idx = 0
            while self.i < self.n:
                self.skip_ws()
                if self.peek() == "]":
                    self.i += 1
                    return
                start = self.i
                self.mark(f"{path}[{idx}]", self.i)
                self.value(f"{path}[{idx}]")
                self.skip_ws()
                if self.peek() == ",":
                    self.i += 1
                idx += 1
                if self.i == start:
                    self.i += 1
        elif c == "{":
            self.i += 1
            while self.i < self.n:
                self.skip_ws()
                if self.peek() == "}":
                    self.i += 1
                    return
                if self.peek() == ",":
                    self.i += 1
                    continue
                start = self.i
                sub = path
                for k in self.key():
                    sub = _join(sub, k)
                    self.mark(sub, start)
                self.skip_ws(False)
                if self.peek() == "=":
                    self.i += 1
                self.skip_ws(False)
                self.value(sub)
                if self.i == start:
                    self.i += 1
        else:  # number, boolean, date: up to the next delimiter
            while self.i < self.n and self.s[self.i] not in ",]}\n#":
                self.i += 1


def key_lines(text: str) -> dict[str, int]:
    """Field path -> 1-based line, for TOML text that tomllib accepts (best effort otherwise)."""
    sc = _Scanner(text)
    try:
        return sc.run()
    except (IndexError, ValueError):  # pragma: no cover - the scanner only sees valid TOML
        return sc.lines


# --------------------------------------------------------------------------- reading


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml(e)}" for k, e in v.items()) + " }"
    return str(v)


def _show(v: Any) -> str:
    """A value as it would be written in TOML, cut short for long lists and tables."""
    s = _toml(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


class _Reader:
    """Walks the parsed TOML, converting fields and collecting problems with their paths."""

    def __init__(self, path: str, text: str):
        self.path = path
        self.lines = key_lines(text)
        self.problems: list[str] = []
        self._order: list[int] = []

    def line_of(self, fpath: str) -> int | None:
        """The field's own line, else the line of the nearest enclosing table that exists."""
        p = fpath
        while p:
            if p in self.lines:
                return self.lines[p]
            p = _parent(p)
        return None

    def problem(self, fpath: str, what: str) -> None:
        line = self.line_of(fpath) if fpath else None
        where = f"{self.path}:{line}" if line else self.path
        self.problems.append(f"{where}: {fpath or '<top>'}: {what}")
        self._order.append(line or 0)

    def sorted_problems(self) -> list[str]:
        """In file order (problems without a line first); problems of one line in reading order."""
        return [p for _, _, p in sorted(zip(self._order, range(len(self.problems)), self.problems))]

    # -- typed getters; each returns the default (or None) after recording a problem
    def table(self, d: dict, key: str, fpath: str, required: bool = False) -> dict:
        if key not in d:
            if required:
                self.problem(fpath, "missing required table")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            self.problem(fpath, f"must be a table, got {_show(v)}")
            return {}
        return v

    def unknown(self, d: dict, allowed, prefix: str) -> None:
        for k in d:
            if k not in allowed:
                close = difflib.get_close_matches(k, sorted(allowed), n=1, cutoff=0.6)
                hint = f"did you mean {_show(close[0])}?" if close else f"allowed: {', '.join(sorted(allowed))}"
                self.problem(_join(prefix, k), f"unknown field ({hint})")

    def number(self, d: dict, key: str, fpath: str, default=None, *, integer=False, lo=None, hi=None,
               lo_open=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if not _is_num(v) or (integer and not isinstance(v, int)):
            self.problem(fpath, f"must be {'an integer' if integer else 'a number'}, got {_show(v)}")
            return default
        if isinstance(v, float) and not math.isfinite(v):
            self.problem(fpath, f"must be finite, got {_show(v)}")
            return default
        if lo is not None and (v < lo or (lo_open and v == lo)):
            self.problem(fpath, f"must be {'>' if lo_open else '>='} {lo}, got {_show(v)}")
            return default
        if hi is not None and v > hi:
            self.problem(fpath, f"must be <= {hi}, got {_show(v)}")
            return default
        return v

    def string(self, d: dict, key: str, fpath: str, default=None, *, choices=None, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        if not isinstance(v, str):
            self.problem(fpath, f"must be a string, got {_show(v)}")
            return default
        if choices and v not in choices:
            close = difflib.get_close_matches(v, choices, n=1, cutoff=0.6)
            hint = f" (did you mean {_show(close[0])}?)" if close else ""
            self.problem(fpath, f"must be one of {', '.join(c for c in choices if c)}, got {_show(v)}{hint}")
            return default
        return v

    def pair(self, d: dict, key: str, fpath: str, default=None, *, integer=False, required=False):
        if key not in d:
            if required:
                self.problem(fpath, "missing required field")
            return default
        v = d[key]
        ok = isinstance(v, list) and len(v) == 2 and all(
            _is_num(e) and (not integer or isinstance(e, int)) and math.isfinite(e) for e in v)
        if not ok:
            self.problem(fpath, f"must be a pair of {'integers' if integer else 'numbers'} [a, b], got {_show(v)}")
            return default
        return (v[0], v[1])

    def names(self, d: dict, key: str, fpath: str, default=(), *, choices=None, noun=None, nonempty=False):
        """A list of distinct strings, each checked on its own path `fpath[i]`; None if any is wrong."""
        if key not in d:
            return list(default)
        v = d[key]
        if not isinstance(v, list):
            self.problem(fpath, f"must be a list of strings, got {_show(v)}")
            return None
        if nonempty and not v:
            self.problem(fpath, "must not be empty")
            return None
        out: list[str] = []
        ok = True
        for i, s in enumerate(v):
            ep = f"{fpath}[{i}]"
            if not isinstance(s, str):
                self.problem(ep, f"must be a string, got {_show(s)}")
                ok = False
            elif choices is not None and s not in choices:
                if noun:
                    self.problem(ep, f"unknown {noun} {_show(s)} ({noun}s: {', '.join(choices) or 'none'})")
                else:
                    self.problem(ep, f"must be one of {', '.join(choices)}, got {_show(s)}")
                ok = False
            elif s in out:
                self.problem(ep, f"{_show(s)} is listed twice")
                ok = False
            else:
                out.append(s)
        return out if ok else None


def _inside(cell, size) -> bool:
    return size is None or (0 <= cell[0] < size[0] and 0 <= cell[1] < size[1])


def _grid(size) -> str:
    return f"{size[0]}x{size[1]}"


HAZARD_SET_FIELDS = {"craters", "dust", "generate"}
GENERATOR_FIELDS = {"kind", "craters", "dust", "radius", "clusters", "centre_jitter", "spread", "dust_extra_spread",
                    "goals", "around", "keep_clear"}
ONLY_FOR = {"clusters": "clusters", "centre_jitter": "clusters", "spread": "clusters", "dust_extra_spread": "clusters",
            "goals": "clusters", "around": "clusters", "keep_clear": "uniform"}
MAX_GENERATED = 100_000  # per generator and kind


@dataclass
class _Ctx:
    """What later sections need from earlier ones (None where an earlier section was wrong)."""

    size: tuple[int, int] | None
    goals: list[Goal]
    goal_names: list[str]
    start: tuple[int, int] | None


def _read_explicit(r: _Reader, d: dict, fpath: str, ctx: _Ctx) -> list[Hazard]:
    out: list[Hazard] = []
    for kind, key in (("crater", "craters"), ("dust", "dust")):
        if key not in d:
            continue
        lst = d[key]
        kp = f"{fpath}.{key}"
        if not isinstance(lst, list):
            r.problem(kp, f"must be a list of [x, y] or [x, y, r], got {_show(lst)}")
            continue
        for i, h in enumerate(lst):
            hp = f"{kp}[{i}]"
            if not (isinstance(h, list) and len(h) in (2, 3) and all(_is_num(e) and math.isfinite(e) for e in h)):
                r.problem(hp, f"must be [x, y] or [x, y, r], got {_show(h)}")
                continue
            x, y = float(h[0]), float(h[1])
            rad = float(h[2]) if len(h) == 3 else 2.0
            if not _inside((x, y), ctx.size):
                r.problem(hp, f"centre ({x:g}, {y:g}) lies outside the {_grid(ctx.size)} grid")
                continue
            if rad <= 0:
                r.problem(hp, f"radius must be > 0, got {rad:g}")
                continue
            out.append(Hazard(kind, x, y, rad))
    return out


def _read_generator(r: _Reader, g: Any, gp: str, ctx: _Ctx) -> Generator | None:
    if not isinstance(g, dict):
        r.problem(gp, f"must be a table, got {_show(g)}")
        return None
    r.unknown(g, GENERATOR_FIELDS, gp)
    kind = r.string(g, "kind", f"{gp}.kind", choices=GENERATORS, required=True)
    if kind:
        for k, only in ONLY_FOR.items():
            if k in g and only != kind:
                r.problem(f"{gp}.{k}", f"applies only to kind = {_show(only)} generators, this one is {_show(kind)}")
    craters = r.number(g, "craters", f"{gp}.craters", 0, integer=True, lo=0, hi=MAX_GENERATED)
    dust = r.number(g, "dust", f"{gp}.dust", 0, integer=True, lo=0, hi=MAX_GENERATED)
    if "craters" not in g and "dust" not in g:
        r.problem(gp, "generates nothing: give craters and/or dust counts")
    elif g.get("craters", 0) == 0 and g.get("dust", 0) == 0 and craters == 0 and dust == 0:
        r.problem(gp, "generates nothing: craters and dust are both 0")
    radius = r.number(g, "radius", f"{gp}.radius", 2.0, lo=0, lo_open=True)
    clusters = r.number(g, "clusters", f"{gp}.clusters", 2, integer=True, lo=1)
    jitter = r.number(g, "centre_jitter", f"{gp}.centre_jitter", 7.0, lo=0)
    spread = r.pair(g, "spread", f"{gp}.spread", (2.0, 7.0))
    if spread[0] < 0 or spread[1] < spread[0]:
        r.problem(f"{gp}.spread", f"must be [lo, hi] with 0 <= lo <= hi, got {list(spread)}")
        spread = (2.0, 7.0)
    dextra = r.number(g, "dust_extra_spread", f"{gp}.dust_extra_spread", 4.0, lo=0)
    keep = r.number(g, "keep_clear", f"{gp}.keep_clear", 0.0, lo=0)
    goals = r.names(g, "goals", f"{gp}.goals", choices=ctx.goal_names, noun="goal")
    around: list[tuple[float, float]] = []
    raw = g.get("around", [])
    if not isinstance(raw, list):
        r.problem(f"{gp}.around", f"must be a list of [x, y] cells, got {_show(raw)}")
        raw = []
    for j, c in enumerate(raw):
        cp = f"{gp}.around[{j}]"
        if not (isinstance(c, list) and len(c) == 2 and all(_is_num(e) and math.isfinite(e) for e in c)):
            r.problem(cp, f"must be an [x, y] cell, got {_show(c)}")
        elif not _inside(c, ctx.size):
            r.problem(cp, f"cell {c} lies outside the {_grid(ctx.size)} grid")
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


def _read_hazard_set(r: _Reader, d: dict, fpath: str, ctx: _Ctx) -> HazardSet:
    explicit = _read_explicit(r, d, fpath, ctx)
    gens: list[Generator] = []
    raw = d.get("generate", [])
    if isinstance(raw, dict):  # one [fpath.generate] table
        entries = [(f"{fpath}.generate", raw)]
    elif isinstance(raw, list):
        entries = [(f"{fpath}.generate[{i}]", g) for i, g in enumerate(raw)]
    else:
        r.problem(f"{fpath}.generate", f"must be a table or an array of tables, got {_show(raw)}")
        entries = []
    for gp, g in entries:
        gen = _read_generator(r, g, gp, ctx)
        if gen is not None:
            gens.append(gen)
    return HazardSet(tuple(explicit), tuple(gens))


def _read_world(r: _Reader, doc: dict):
    w = r.table(doc, "world", "world", required=True)
    if not w:  # missing or not a table: said once, nothing more to check
        return None, 1.0, (40.0, -105.0, 1600.0), None, 2.0
    r.unknown(w, {"size", "cell_size_m", "origin", "start", "reach_radius"}, "world")
    size = r.pair(w, "size", "world.size", (50, 50), integer=True)
    if not (3 <= size[0] <= 1000 and 3 <= size[1] <= 1000):
        r.problem("world.size", f"each side must be within 3..1000, got {list(size)}")
        size = None
    cell = r.number(w, "cell_size_m", "world.cell_size_m", 1.0, lo=0, lo_open=True)
    origin = r.table(w, "origin", "world.origin")
    r.unknown(origin, {"lat", "lon", "alt_m"}, "world.origin")
    lat = r.number(origin, "lat", "world.origin.lat", 40.0, lo=-89.0, hi=89.0)
    lon = r.number(origin, "lon", "world.origin.lon", -105.0, lo=-180.0, hi=180.0)
    alt = r.number(origin, "alt_m", "world.origin.alt_m", 1600.0)
    start = r.pair(w, "start", "world.start", None, integer=True, required=True)
    if start and not _inside(start, size):
        r.problem("world.start", f"cell {list(start)} lies outside the {_grid(size)} grid")
        start = None
    reach = r.number(w, "reach_radius", "world.reach_radius", 2.0, lo=0)
    return size, cell, (lat, lon, alt), start, reach


def _read_goals(r: _Reader, doc: dict, size, start, reach) -> list[Goal]:
    raw = doc.get("goals")
    if raw is None:
        r.problem("goals", "missing required array of [[goals]] tables")
        return []
    if not isinstance(raw, list) or not raw:
        r.problem("goals", f"must be a non-empty array of [[goals]] tables, got {_show(raw)}")
        return []
    goals: list[Goal] = []
    names: set[str] = set()
    for i, g in enumerate(raw):
        gp = f"goals[{i}]"
        if not isinstance(g, dict):
            r.problem(gp, f"must be a table, got {_show(g)}")
            continue
        r.unknown(g, {"name", "cell"}, gp)
        name = r.string(g, "name", f"{gp}.name", required=True)
        cell = r.pair(g, "cell", f"{gp}.cell", None, integer=True, required=True)
        if name is not None:
            if name in names:
                r.problem(f"{gp}.name", f"duplicate goal name {_show(name)}")
                name = None
            elif not re.fullmatch(r"[A-Za-z0-9_]{1,8}", name):
                r.problem(f"{gp}.name", f"must be 1-8 letters, digits or _, got {_show(name)}")
                name = None
            else:
                names.add(name)
        if cell is not None:
            if not _inside(cell, size):
                r.problem(f"{gp}.cell", f"cell {list(cell)} lies outside the {_grid(size)} grid")
                cell = None
            elif any((q.x, q.y) == tuple(cell) for q in goals):
                other = next(q.name for q in goals if (q.x, q.y) == tuple(cell))
                r.problem(f"{gp}.cell", f"cell {list(cell)} is already the cell of goal {_show(other)}")
                cell = None
            elif start and reach is not None and in_reach(math.hypot(cell[0] - start[0], cell[1] - start[1]), reach):
                r.problem(f"{gp}.cell", f"cell {list(cell)} is within reach_radius {reach:g} of the start "
                                        f"{list(start)}: it would count as reached before the rover moves")
        if name and cell:
            goals.append(Goal(name, int(cell[0]), int(cell[1])))
    return goals


def _read_vehicle(r: _Reader, doc: dict) -> Vehicle:
    v = r.table(doc, "vehicle", "vehicle")
    r.unknown(v, {"breaking_hits", "dust_slip", "action_noise", "fov_radius", "dust_position_noise_m"}, "vehicle")
    return Vehicle(
        breaking_hits=r.number(v, "breaking_hits", "vehicle.breaking_hits", 5, integer=True, lo=1),
        dust_slip=float(r.number(v, "dust_slip", "vehicle.dust_slip", 0.5, lo=0, hi=1)),
        action_noise=float(r.number(v, "action_noise", "vehicle.action_noise", 0.1, lo=0, hi=1)),
        fov_radius=float(r.number(v, "fov_radius", "vehicle.fov_radius", 10.0, lo=0)),
        dust_position_noise_m=float(r.number(v, "dust_position_noise_m", "vehicle.dust_position_noise_m", 0.0, lo=0)),
    )


def _hkey(h: Hazard) -> tuple:
    return (h.kind, round(h.x, 6), round(h.y, 6), round(h.r, 6))


def _read_events(r: _Reader, doc: dict, ctx: _Ctx, steps: int, initial: HazardSet) -> list[Event]:
    raw = doc.get("events", [])
    if not isinstance(raw, list):
        r.problem("events", f"must be an array of [[events]] tables, got {_show(raw)}")
        return []
    read: list[tuple[str, Event]] = []
    for i, e in enumerate(raw):
        ep = f"events[{i}]"
        if not isinstance(e, dict):
            r.problem(ep, f"must be a table, got {_show(e)}")
            continue
        r.unknown(e, {"step", "action", "kinds"} | HAZARD_SET_FIELDS, ep)
        step = r.number(e, "step", f"{ep}.step", None, integer=True, lo=1, required=True)
        if step is not None and step > steps:
            r.problem(f"{ep}.step", f"step {step} is after the episode's last step {steps} (episode.steps)")
            step = None
        act = r.string(e, "action", f"{ep}.action", None, choices=EVENT_ACTIONS, required=True)
        hs = _read_hazard_set(r, e, ep, ctx)
        kinds = r.names(e, "kinds", f"{ep}.kinds", HAZARD_KINDS, choices=HAZARD_KINDS, nonempty=True)
        given = "craters" in e or "dust" in e
        if act is not None and act != "remove" and "kinds" in e:
            r.problem(f"{ep}.kinds", f"applies only to remove events, this one is {_show(act)}")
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
    # A remove event's explicit hazards must match something placed before it.
    explicit = {_hkey(h) for h in initial.explicit}
    generated = {(g_kind, g.radius) for g in initial.generators for g_kind, n in (("crater", g.craters),
                                                                                   ("dust", g.dust)) if n}
    for ep, ev in read:
        if ev.action == "remove":
            if ev.hazards.generators:  # reported above; what it would remove is unknowable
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
        new_generated = {(kind, g.radius) for g in ev.hazards.generators
                         for kind, n in (("crater", g.craters), ("dust", g.dust)) if n}
        if ev.action == "replace":
            explicit, generated = new_explicit, new_generated
        else:
            explicit |= new_explicit
            generated |= new_generated
    return [ev for _, ev in read]


def _read_outcomes(r: _Reader, a: dict, breaking_hits: int) -> list[Outcome]:
    raw = a.get("outcomes", [{"name": "delivered"}])
    if not isinstance(raw, list) or not raw:
        r.problem("assessment.outcomes", f"must be a non-empty array of [[assessment.outcomes]] tables, got {_show(raw)}")
        return []
    out: list[Outcome] = []
    seen: set[str] = set()
    for i, o in enumerate(raw):
        op = f"assessment.outcomes[{i}]"
        if not isinstance(o, dict):
            r.problem(op, f"must be a table, got {_show(o)}")
            continue
        r.unknown(o, {"name", "threshold", "bins"}, op)
        name = r.string(o, "name", f"{op}.name", None, choices=OUTCOMES, required=True)
        duplicate = name in seen
        if duplicate:
            r.problem(f"{op}.name", f"outcome {_show(name)} is listed twice")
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
            threshold = r.number(o, "threshold", f"{op}.threshold", None, lo=1, required=True)
            rb = o.get("bins", [])
            if not isinstance(rb, list) or not all(_is_num(b) and math.isfinite(b) for b in rb) \
                    or any(b2 <= b1 for b1, b2 in zip(rb, rb[1:])) or any(b < 1 for b in rb if _is_num(b)):
                r.problem(f"{op}.bins", f"must be an increasing list of step counts >= 1, got {_show(rb)}")
                rb = None
            elif rb and threshold is not None and threshold not in rb:
                r.problem(f"{op}.threshold", f"must be one of the bins {_show(rb)} (a class edge), got {_show(threshold)}")
            bins = tuple(float(b) for b in rb or ())
        if name and threshold is not None and not duplicate:
            out.append(Outcome(name, float(threshold), bins))
    return out


def _read_delta(r: _Reader, a: dict) -> dict[str, float]:
    raw = a.get("delta", {"craters": 0.05, "dust": 0.05})
    if _is_num(raw):
        val = r.number(a, "delta", "assessment.delta", None, lo=0, hi=1)
        return {m: float(val) for m in MARGINALS} if val is not None else {}
    if not isinstance(raw, dict) or not raw:
        r.problem("assessment.delta", f"must be a number or a table of marginal = threshold, got {_show(raw)}")
        return {}
    delta: dict[str, float] = {}
    for m in raw:
        if m not in MARGINALS:
            close = difflib.get_close_matches(m, MARGINALS, n=1, cutoff=0.6)
            hint = f"did you mean {_show(close[0])}?" if close else f"monitored marginals: {', '.join(MARGINALS)}"
            r.problem(f"assessment.delta.{m}", f"unknown marginal ({hint})")
            continue
        val = r.number(raw, m, f"assessment.delta.{m}", None, lo=0, hi=1)
        if val is not None:
            delta[m] = float(val)
    return delta


def parse_spec(text: str, path: str = "<spec>") -> MissionSpec:
    """Parse and validate spec text; raises SpecError listing every problem."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        msg = str(e)
        m = re.search(r"\s*\(at line (\d+), column (\d+)\)$", msg)
        if m:
            raise SpecError([f"{path}:{m.group(1)}: <syntax>: invalid TOML: {msg[:m.start()]} "
                             f"(column {m.group(2)})"]) from None
        m = re.search(r"\s*\(at end of document\)$", msg)
        where = f"{path}:{text.count(chr(10)) + 1}" if m else path
        raise SpecError([f"{where}: <syntax>: invalid TOML: {msg}"]) from None
    r = _Reader(path, text)

    r.unknown(doc, {"mission", "world", "goals", "vehicle", "hazards", "events", "episode", "assessment",
                    "policy", "experiment"}, "")
    mission = r.table(doc, "mission", "mission")
    r.unknown(mission, {"name", "description", "seed"}, "mission")
    name = r.string(mission, "name", "mission.name", Path(path).stem)
    desc = r.string(mission, "description", "mission.description", "")
    seed = r.number(mission, "seed", "mission.seed", 0, integer=True, lo=0)

    size, cell, (lat, lon, alt), start, reach = _read_world(r, doc)
    goals = _read_goals(r, doc, size, start, reach)
    ctx = _Ctx(size, goals, [g.name for g in goals], start)
    vehicle = _read_vehicle(r, doc)

    hz = r.table(doc, "hazards", "hazards")
    r.unknown(hz, HAZARD_SET_FIELDS, "hazards")
    hazards = _read_hazard_set(r, hz, "hazards", ctx)

    ep = r.table(doc, "episode", "episode")
    r.unknown(ep, {"steps", "delivery_budget"}, "episode")
    steps = r.number(ep, "steps", "episode.steps", 100, integer=True, lo=1, hi=100_000)
    budget = r.number(ep, "delivery_budget", "episode.delivery_budget", steps, integer=True, lo=1, hi=100_000)
    episode = Episode(steps, budget)

    events = _read_events(r, doc, ctx, steps, hazards)

    a = r.table(doc, "assessment", "assessment")
    r.unknown(a, {"strategy", "rollouts", "horizon", "delta", "si_method", "gaussian_sigma_floor", "mapping",
                  "period", "outcomes"}, "assessment")
    delta = _read_delta(r, a)
    outcomes = _read_outcomes(r, a, vehicle.breaking_hits)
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
    )

    p = r.table(doc, "policy", "policy")
    r.unknown(p, {"episodes", "alpha", "gamma", "epsilon", "max_steps", "seed"}, "policy")
    policy = Policy(
        episodes=r.number(p, "episodes", "policy.episodes", 10_000, integer=True, lo=1, hi=10_000_000),
        alpha=float(r.number(p, "alpha", "policy.alpha", 0.1, lo=0, hi=1, lo_open=True)),
        gamma=float(r.number(p, "gamma", "policy.gamma", 0.6, lo=0, hi=1)),
        epsilon=float(r.number(p, "epsilon", "policy.epsilon", 0.5, lo=0, hi=1)),
        max_steps=r.number(p, "max_steps", "policy.max_steps", 200, integer=True, lo=1, hi=100_000),
        seed=r.number(p, "seed", "policy.seed", 0, integer=True, lo=0),
    )

    x = r.table(doc, "experiment", "experiment")
    r.unknown(x, {"name", "condition", "strategies", "episodes"}, "experiment")
    strategies = r.names(x, "strategies", "experiment.strategies", STRATEGIES, choices=STRATEGIES, nonempty=True)
    experiment = Experiment(
        name=r.string(x, "name", "experiment.name", "", choices=("performance", "difficulty", "")),
        condition=r.string(x, "condition", "experiment.condition", ""),
        strategies=tuple(strategies or STRATEGIES),
        episodes=r.number(x, "episodes", "experiment.episodes", 100, integer=True, lo=1, hi=10_000_000),
    )

    if r.problems:
        raise SpecError(r.sorted_problems())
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
        data = Path(p).read_bytes()
    except FileNotFoundError:
        raise SpecError([f"{p}: <file>: no such file"]) from None
    except IsADirectoryError:
        raise SpecError([f"{p}: <file>: is a directory, not a spec file"]) from None
    except PermissionError:
        raise SpecError([f"{p}: <file>: cannot read: permission denied"]) from None
    except OSError as e:
        raise SpecError([f"{p}: <file>: cannot read: {e.strerror or e}"]) from None
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = data[:e.start].count(b"\n") + 1
        raise SpecError([f"{p}:{line}: <file>: not UTF-8 text (byte 0x{data[e.start]:02x} at offset {e.start}); "
                         "a spec is a TOML text file"]) from None
    return parse_spec(text, p)


def load_spec_or_report(path, stream=None):
    """For commands: the spec, or None after printing one line per problem (the caller exits 2)."""
    import sys

    try:
        return load_spec(path)
    except SpecError as e:
        for line in e.problems:
            print(line, file=stream or sys.stderr)
        return None

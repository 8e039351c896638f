"""A spec fuzzer: generated and mutated specs are a clean SpecError, or load and run one episode to the end.

Mutations start from the shipped specs in mission_specs/ (values swapped for hostile ones, lines
dropped or duplicated, keys renamed); generated specs are built from scratch with values inside
and outside the declared ranges. A spec that loads runs one in-process episode
(`etgoa.experiments.inprocess_episode.run_episode`) with small settings (straight-line policies instead
of Q-learning, at most 16 rollouts and 40 steps), within bounded time and peak RSS.

A few dozen examples in the normal suite; with ETGOA_CAMPAIGN=1, >= 500 per test and a one-line
summary (clean errors / runs / worst time / worst RSS) on the terminal.
"""
from __future__ import annotations

import dataclasses
import os
import re
import resource
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from etgoa.experiments.inprocess_episode import run_episode
from mission_specs.model.kernel import Grid
from mission_specs import SpecError, parse_spec
from tests.support import ROOT

CAMPAIGN = bool(os.environ.get("ETGOA_CAMPAIGN"))
EXAMPLES = 500 if CAMPAIGN else 30
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
MAX_SECONDS = 60.0  # per example: validation plus one small episode
MAX_RSS_MIB = 3072  # the whole test process's peak

SHIPPED = {p.name: p.read_text() for p in sorted((ROOT / "mission_specs").glob("*.toml"))}
PROBLEM = re.compile(r"^\S+?(:\d+)?: \S+: \S")
STATS = {"errors": 0, "runs": 0, "worst_s": 0.0, "worst_rss_mib": 0.0}

HOSTILE = ["0", "1", "-1", "2.5", "0.1", "1e-9", "5e-324", "1e308", "-1e308", "2147483648", "99999999999999999999",
           "nan", "inf", "-inf", "true", '"x"', '""', "[]", "[1]", "[0, 0]", "[1, 2]", "[999, 999]", "[1000, 100]",
           "[3, 3]", "[[1, 2]]", "[[5, 5, 1e308]]", "{}", "{ lat = 89.0, lon = 180.0 }", "1000", "100000", "1000000",
           "10000000", '["A1", "A1"]', '["crater"]', "1979-05-27"]


def rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def straight_policies(spec) -> np.ndarray:
    """(G, C) greedy straight-line actions, vectorized: no Q-learning, whatever the grid."""
    xy = Grid(spec.world.width, spec.world.height).cell_xy()
    out = []
    for g in spec.goals:
        dx, dy = g.x - xy[:, 0], g.y - xy[:, 1]
        out.append(np.where(np.abs(dx) >= np.abs(dy), np.where(dx > 0, 0, 1), np.where(dy > 0, 2, 3)))
    return np.array(out, np.int8)


def small(spec):
    """The spec with small run settings (the fuzzer checks that it runs, not how long a full run takes)."""
    a = dataclasses.replace(spec.assessment, rollouts=min(spec.assessment.rollouts, 16),
                            horizon=min(spec.assessment.horizon, 40))
    e = dataclasses.replace(spec.episode, steps=min(spec.episode.steps, 40))
    events = tuple(ev for ev in spec.events if ev.step <= e.steps)
    return dataclasses.replace(spec, assessment=a, episode=e, events=events)


def check(text: str) -> None:
    """The property: a clean SpecError, or an episode run to its end within bounded time and memory."""
    t0 = time.perf_counter()
    try:
        spec = parse_spec(text, "fuzz.toml")
    except SpecError as e:
        assert e.problems
        for p in e.problems:
            assert PROBLEM.match(p) and "\n" not in p and "Traceback" not in p, p
        STATS["errors"] += 1
        return
    spec = small(spec)
    result = run_episode(spec, straight_policies(spec), spec.assessment.strategy, seed=1)
    assert result.steps <= spec.episode.steps and (result.delivered or result.broken or
                                                   result.steps == spec.episode.steps)
    took, rss = time.perf_counter() - t0, rss_mib()
    STATS["runs"] += 1
    STATS["worst_s"] = max(STATS["worst_s"], took)
    STATS["worst_rss_mib"] = max(STATS["worst_rss_mib"], rss)
    assert took < MAX_SECONDS, f"{took:.1f} s"
    assert rss < MAX_RSS_MIB, f"{rss:.0f} MiB"


# -- mutations of the shipped specs

MUTATION = st.one_of(
    st.tuples(st.just("value"), st.integers(0, 10_000), st.sampled_from(HOSTILE)),
    st.tuples(st.just("delete"), st.integers(0, 10_000), st.just("")),
    st.tuples(st.just("duplicate"), st.integers(0, 10_000), st.just("")),
    st.tuples(st.just("rename"), st.integers(0, 10_000), st.just("")),
)


@FUZZ
@given(st.sampled_from(sorted(SHIPPED)), st.lists(MUTATION, min_size=1, max_size=5))
def test_mutated_shipped_specs_are_a_clean_error_or_run(name, mutations):
    lines = SHIPPED[name].splitlines()
    for op, index, value in mutations:
        i = index % len(lines)
        assignment = "=" in lines[i] and not lines[i].lstrip().startswith(("#", "["))
        if op == "delete":
            lines[i] = ""
        elif op == "duplicate":
            lines.insert(i, lines[i])
        elif assignment:
            key = lines[i].split("=", 1)[0]
            lines[i] = f"{key.strip()}x = 1" if op == "rename" else f"{key}= {value}"
    check("\n".join(lines) + "\n")


# -- specs generated from scratch


RARE = st.integers(0, 15).map(lambda k: k == 5)  # a middle value: hypothesis favours the ends of a range


@st.composite
def num(draw, lo, hi):
    """Mostly inside [lo, hi]; now and then just outside or absurd."""
    if draw(RARE):
        return draw(st.sampled_from([lo - 1, hi * 10, 1e308, -1e308]))
    return draw(st.floats(lo, hi, allow_nan=False))


@st.composite
def pick(draw, usual, rare):
    """One of the usual values; now and then a rare one."""
    return draw(st.sampled_from(rare)) if draw(RARE) else draw(st.sampled_from(usual))


@st.composite
def generated_spec(draw) -> str:
    w, h = draw(pick(list(range(3, 81)), [2, 1000])), draw(st.integers(3, 80))
    cell = lambda: f"[{draw(pick(list(range(w)), [-1, w]))}, {draw(st.integers(0, h - 1))}]"
    out = ["[mission]", f"seed = {draw(st.integers(0, 2**33))}",
           "[world]", f"size = [{w}, {h}]", f"cell_size_m = {draw(num(0.1, 100))!r}", f"start = {cell() if draw(RARE) else '[0, 0]'}",
           f"reach_radius = {draw(num(0, 4))!r}",
           f"origin = {{ lat = {draw(num(-89, 89))!r}, lon = {draw(num(-180, 180))!r} }}"]
    for k in range(draw(st.integers(1, 3))):  # goals on distinct cells far from the start, mostly
        out += ["[[goals]]", f'name = "G{k}"', f"cell = {cell() if draw(RARE) else f'[{w - 1 - k}, {h - 1}]'}"]
    out += ["[vehicle]", f"breaking_hits = {draw(pick([1, 2, 5, 9], [0, 2000]))}", f"dust_slip = {draw(num(0, 1))!r}",
            f"action_noise = {draw(num(0, 1))!r}", f"fov_radius = {draw(num(0, 30))!r}"]
    if draw(st.booleans()):
        out += ["[truth]", f"action_noise = {draw(num(0, 1))!r}", f"dust_slip = {draw(num(0, 1))!r}",
                f"dust_position_noise_m = {draw(num(0, 1000))!r}"]
    craters = ", ".join(f"[{draw(st.integers(0, w))}, {draw(st.integers(0, h))}, {draw(num(0.5, 5))!r}]"
                        for _ in range(draw(st.integers(0, 6))))
    out += ["[hazards]", f"craters = [{craters}]"]
    if draw(st.booleans()):
        kind = draw(st.sampled_from(["clusters", "uniform"]))
        out += ["[[hazards.generate]]", f'kind = "{kind}"', f"craters = {draw(st.integers(0, 300))}",
                f"dust = {draw(st.integers(0, 300))}", f"radius = {draw(num(0.5, 6))!r}"]
        if kind == "clusters":
            out += [f"clusters = {draw(st.integers(1, 3))}", f"centre_jitter = {draw(num(0, 20))!r}"]
    steps = draw(st.integers(1, 60))
    out += ["[episode]", f"steps = {steps}"]
    for _ in range(draw(st.integers(0, 3))):
        action = draw(st.sampled_from(["add", "replace", "remove"]))
        out += ["[[events]]", f"step = {draw(pick(list(range(1, steps + 1)), [0, steps + 1]))}", f'action = "{action}"']
        if action != "remove":
            out += ["[[events.generate]]", 'kind = "uniform"', f"dust = {draw(st.integers(0, 50))}"]
    out += ["[assessment]", f'strategy = "{draw(st.sampled_from(["random", "goa", "etgoa", "periodic"]))}"',
            f"rollouts = {draw(pick([1, 8, 100], [100000, 1000000]))}",
            f"horizon = {draw(pick([1, 30, 250], [100000]))}",
            f'si_method = "{draw(st.sampled_from(["exact", "gaussian"]))}"']
    out += ["[policy]", f"episodes = {draw(pick([1, 10000], [1000000, 10000000]))}"]
    return "\n".join(out) + "\n"


@FUZZ
@given(generated_spec())
def test_generated_specs_are_a_clean_error_or_run(text):
    check(text)


def test_fuzz_summary(capsys):
    """Reports what the fuzzers saw (a campaign reads this line); runs after them, in file order."""
    line = (f"campaign: spec fuzz: {STATS['errors']} clean errors, {STATS['runs']} runs, worst {STATS['worst_s']:.2f} s, "
            f"worst RSS {STATS['worst_rss_mib']:.0f} MiB")
    if CAMPAIGN:
        with capsys.disabled():
            print("\n" + line)
    if not STATS["errors"] + STATS["runs"]:
        pytest.skip("the fuzz tests did not run")
    # a fuzzer whose specs all fail validation (or all pass) explores only half of the property
    assert STATS["errors"] > 0 and STATS["runs"] > 0, line

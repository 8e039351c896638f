"""spec.py beyond the bad-spec files: line location, parsed values, and no exception but SpecError."""
from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mission_specs import Hazard, SpecError, key_lines, load_spec, parse_spec
from tests.support import ROOT

DYNAMIC = (ROOT / "mission_specs" / "experiment1_dynamic.toml").read_text()


def test_key_lines_follow_nested_arrays_of_tables_inline_tables_and_dotted_keys():
    text = """\
[world]
origin = { lat = 1.0, lon = { deg = 2.0 } }
size.w = 3
[[events]]
step = 1
[[events.generate]]
kind = "a"
[[events]]
s = '''multi
line = "not a key"
'''
[[events.generate]]
kind = "b"
[[events.generate]]
craters = [
  [1, 2],  # a comment
  [3, 4],
]
"key.with.dots" = 1
[more]
goals = [
  { name = "A", cell = [1, 2] },
  { name = "B", cell = [3, 4] },
]
"""
    import tomllib
    tomllib.loads(text)  # the scanner only ever sees valid TOML
    lines = key_lines(text)
    assert lines["world"] == 1
    assert lines["world.origin"] == lines["world.origin.lat"] == lines["world.origin.lon.deg"] == 2
    assert lines["world.size"] == 3 and lines["world.size.w"] == 3
    assert lines["events[0]"] == 4 and lines["events[0].step"] == 5
    assert lines["events[0].generate[0]"] == 6 and lines["events[0].generate[0].kind"] == 7
    assert lines["events[1]"] == 8 and lines["events[1].s"] == 9
    assert "events[1].line" not in lines  # inside a multi-line string
    assert lines["events[1].generate[0].kind"] == 13  # counted per parent element
    assert lines["events[1].generate[1]"] == 14
    assert lines["events[1].generate[1].craters[0]"] == 16 and lines["events[1].generate[1].craters[1]"] == 17
    assert lines["events[1].generate[1].key.with.dots"] == 19  # a quoted key is one key
    assert lines["more.goals[0].name"] == 22 and lines["more.goals[1].cell"] == 23
    assert lines["more.goals[1].cell[1]"] == 23


def test_the_shipped_spec_parses_to_the_papers_values():
    s = parse_spec(DYNAMIC, "dyn.toml")
    assert (s.world.width, s.world.height, s.world.start, s.world.reach_radius) == (50, 50, (10, 10), 2.0)
    assert [(g.name, g.x, g.y) for g in s.goals] == [("A1", 45, 20), ("A2", 14, 40), ("A3", 38, 47)]
    assert (s.vehicle.breaking_hits, s.vehicle.dust_slip, s.vehicle.fov_radius) == (5, 0.5, 10.0)
    g = s.hazards.generators[0]
    assert (g.kind, g.clusters, g.craters, g.dust, g.centre_jitter, g.spread) == ("clusters", 2, 30, 30, 7.0,
                                                                                 (2.0, 7.0))
    assert [(e.step, e.action) for e in s.events] == [(10, "replace")]
    assert s.events[0].hazards.generators[0].craters == 25
    assert s.assessment.delta == {"craters": 0.05, "dust": 0.05}
    assert [o.name for o in s.assessment.outcomes] == ["delivered", "crater_hits"]
    assert (s.policy.alpha, s.policy.gamma, s.policy.epsilon, s.policy.episodes) == (0.1, 0.6, 0.5, 10000)


def test_defaults_of_a_minimal_spec():
    s = parse_spec('[world]\nstart = [1, 1]\n[[goals]]\nname = "G"\ncell = [30, 30]\n', "min.toml")
    assert s.name == "min" and s.world.width == 50 and s.episode.delivery_budget == s.episode.steps == 100
    assert s.assessment.strategy == "etgoa" and s.assessment.mapping == "margin" and s.events == ()
    assert s.hazards.explicit == () and s.hazards.generators == ()


def test_a_scalar_delta_sets_every_marginal_and_events_are_sorted_by_step():
    s = parse_spec('[world]\nstart = [1, 1]\n[[goals]]\nname = "G"\ncell = [30, 30]\n'
                   '[[events]]\nstep = 9\naction = "remove"\n[[events]]\nstep = 3\naction = "replace"\n'
                   '[assessment]\ndelta = 0.1\n', "x.toml")
    assert s.assessment.delta == {"craters": 0.1, "dust": 0.1}
    assert [e.step for e in s.events] == [3, 9]


REMOVE_GENERATED = ('[world]\nstart = [1, 1]\n[[goals]]\nname = "G"\ncell = [30, 30]\n'
                    '[[hazards.generate]]\nkind = "uniform"\ncraters = 5\nradius = 1.5\n'
                    '[[events]]\nstep = 4\naction = "remove"\ncraters = [[12, 7, {r}]]\n')


def test_a_remove_of_a_hazard_a_generator_may_have_placed_is_accepted():
    s = parse_spec(REMOVE_GENERATED.format(r=1.5), "x.toml")
    (ev,) = s.events
    assert (ev.step, ev.action, ev.hazards.explicit) == (4, "remove", (Hazard("crater", 12.0, 7.0, 1.5),))
    # the same remove with a radius no generator draws removes nothing, and says so
    with pytest.raises(SpecError) as e:
        parse_spec(REMOVE_GENERATED.format(r=2.5), "x.toml")
    assert e.value.problems == ["x.toml:13: events[0].craters[0]: removes nothing: no crater at (12, 7) with "
                                "radius 2.5 is placed before step 4"]


def test_load_spec_reports_unreadable_files(tmp_path):
    with pytest.raises(SpecError) as e:
        load_spec(tmp_path / "missing.toml")
    assert e.value.problems == [f"{tmp_path / 'missing.toml'}: <file>: no such file"]
    with pytest.raises(SpecError) as e:
        load_spec(tmp_path)
    assert e.value.problems == [f"{tmp_path}: <file>: is a directory, not a spec file"]
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b'# ok\n# ok\nname = "caf\xe9"\n')
    with pytest.raises(SpecError) as e:
        load_spec(bad)
    assert e.value.problems[0].startswith(f"{bad}:3: <file>: not UTF-8 text")


VALUES = ['"text"', "-1", "0", "1", "2.5", "1e9", "-0.0", "inf", "nan", "true", "[]", "[1]", "[1, 2]",
          "[1, 2, 3]", "[[1, 2], [3]]", '["A1", "A9"]', "{}", "{ a = 1 }", "99999999999999999999", "1979-05-27"]


@settings(max_examples=300, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, 200), st.sampled_from(VALUES + ["<delete>", "<rename>"])),
                min_size=1, max_size=4))
def test_mutated_specs_raise_nothing_but_spec_error(mutations):
    lines = DYNAMIC.splitlines()
    for index, value in mutations:
        i = index % len(lines)
        if value == "<delete>":
            lines[i] = ""
        elif "=" in lines[i] and not lines[i].lstrip().startswith(("#", "[")):
            key = lines[i].split("=", 1)[0]
            lines[i] = f"{key.strip()}x = 1" if value == "<rename>" else f"{key}= {value}"
    text = "\n".join(lines)
    try:
        parse_spec(text, "m.toml")
    except SpecError as e:
        assert e.problems
        for p in e.problems:
            assert p.startswith("m.toml") and "\n" not in p

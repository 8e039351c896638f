"""companion.live.episode_state: an Episode changes only through its own transitions, which do what they say."""
import ast
from dataclasses import fields

import pytest

from companion.live.episode_state import Episode
from mission_specs.model.observation import Observation
from tests.support import ROOT

FIELDS = {f.name for f in fields(Episode)}
LISTS = {f.name for f in fields(Episode) if f.default_factory is list}  # the core and frames change by their own methods
MUTATORS = {"append", "extend", "insert", "pop", "clear", "remove", "update", "setdefault"}


def _is_episode(node) -> bool:
    """`ep`, `episode`, or `<anything>.ep`: how the companion's modules name an episode."""
    return (isinstance(node, ast.Name) and node.id in ("ep", "episode")) or \
        (isinstance(node, ast.Attribute) and node.attr == "ep")


def episode_changes(path) -> list[str]:
    where = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and node.attr in FIELDS \
                and _is_episode(node.value):
            found.append(f"{where}:{node.lineno}: assigns {ast.unparse(node)}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr in MUTATORS:
            target = node.func.value
            if isinstance(target, ast.Attribute) and target.attr in LISTS \
                    and _is_episode(target.value):
                found.append(f"{where}:{node.lineno}: changes {ast.unparse(target)}")
    return found


def test_only_episode_state_changes_an_episodes_fields():
    paths = [p for p in sorted((ROOT / "companion").rglob("*.py")) if p.name != "episode_state.py"]
    bad = [line for p in paths for line in episode_changes(p)]
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_direct_assignment(tmp_path):
    f = tmp_path / "probe.py"
    f.write_text("def f(self, ep):\n    ep.goal = 1\n    self.ep.decisions.append(2)\n    self.ep = None\n")
    assert len(episode_changes(f)) == 2  # replacing the episode whole is not changing it


def obs(step=10, reached=False, broken=False, hits=0):
    return Observation(step=step, x=1, y=1, craters=0, dust=0, hits=hits, in_dust=False, crater_hit=False,
                       reached=reached, broken=broken)


@pytest.mark.parametrize("o, recovered, outcome", [
    (obs(reached=True), False, "delivered"),
    (obs(step=60, reached=True), False, "not_delivered"),  # beyond the delivery budget
    (obs(reached=True, broken=True, hits=3), False, "broken"),
    (obs(), False, "not_delivered"),
    (obs(), True, "delivered"),  # the vehicle's mission state says so, in a frame we did not see
])
def test_end_sets_the_outcome_and_the_final_observation(o, recovered, outcome):
    ep = Episode()
    assert ep.end(o, recovered, delivery_budget=50) == outcome
    assert ep.outcome == outcome and ep.final is o


def test_a_failed_resync_in_real_time_also_asks_about_missed_frames():
    ep = Episode()
    ep.resync_needed()
    ep.resync_started()
    ep.resync_failed(realtime=False)
    assert ep.resync_due and not ep.check_due
    ep.resync_failed(realtime=True)
    assert ep.check_due
    ep.missed_checked(None, step=7)
    assert (ep.check_due, ep.checked_step, ep.delivered_goal) == (False, 7, None)


def test_mission_current_without_a_state_keeps_the_last_one():
    ep = Episode()
    ep.note_mission_current(2, 3)
    ep.note_mission_current(1)
    assert (ep.mission_item, ep.mission_state) == (1, 3)

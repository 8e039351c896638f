"""The text view as an operator reads it: fitted to the terminal, SI explained, no placeholder rows,
one final block, an outcome line that says where the rover ended."""
from __future__ import annotations

import io

import pytest

from etgoa.feed_view import FleetView, Message
from etgoa.gcs_output import Output

GOALS = [{"name": "A1", "confidence": 0.02, "label": "highly unlikely"},
         {"name": "A2", "confidence": 0.95, "label": "highly likely"},
         {"name": "A3", "confidence": 0.5, "label": "about even"}]


def fold(view, channel, payload=None, alive=None, t=1000.0):
    view.fold(Message(f"etgoa/rover1/{channel}", "rover1", channel, payload, received=t, alive=alive))


def broken_run(view):
    fold(view, "alive", alive=True)
    fold(view, "event", {"time": 1000.0, "kind": "started", "step": 0,
                         "detail": {"goal": "A2", "resumed": False, "mission_goal": None, "strategy": "etgoa",
                                    "episode": 1, "vehicle_restarts": 0}})
    fold(view, "assessment", {"time": 1001.0, "step": 10, "trigger": "surprise", "chosen": "A1", "goals": GOALS,
                              "si": {"craters": 0.0, "dust": 0.3}, "rollouts": 1000, "compute_ms": 40.0})
    fold(view, "telemetry", {"time": 1002.0, "step": 40, "x": 45, "y": 15, "goal": "A1", "hits": 5,
                             "si": {"craters": 0.02, "dust": 0.9}, "mode": "HOLD", "mission_item": 1})
    fold(view, "event", {"time": 1003.0, "kind": "broken", "step": 40, "detail": {"goal": "A1", "hits": 5}})
    fold(view, "alive", alive=False, t=1004.0)


@pytest.mark.parametrize("width", [40, 60, 80, 100, 160])
def test_the_table_fits_the_width_and_cuts_no_word(width):
    view = FleetView(si_threshold={"craters": 0.05, "dust": 0.05})
    broken_run(view)
    text = view.table(width)
    assert max(len(line) for line in text.splitlines()) <= width, text
    assert "highly unlikely" in text and "highly lik " not in text
    assert '"epi' not in text and "vehicle_restarts=0" in text  # event details wrap, whole


def test_si_is_explained_with_its_threshold():
    view = FleetView(si_threshold={"craters": 0.05, "dust": 0.05})
    broken_run(view)
    text = " ".join(view.table(100).split())
    assert "si craters 0.020, dust 0.900" in text and "low = surprising" in text and "<= 0.05" in text
    fold(view, "mission", {"si_threshold": {"craters": 0.1, "dust": 0.05}})  # the vehicle's own wins
    assert "<= craters 0.1, dust 0.05" in " ".join(view.table(100).split())


def test_a_broken_rover_is_told_where_it_broke():
    view = FleetView()
    broken_run(view)
    for text in (view.table(120), "\n".join(view.lines())):
        assert "outcome: broke at (45,15) at step 40 on the way to A1, 5 crater hits" in " ".join(text.split())
        assert "broken at A1" not in text


def test_no_placeholder_row_before_anything_was_reported():
    view = FleetView()
    fold(view, "alive", alive=True)
    text = view.table(100) + "\n" + "\n".join(view.lines())
    assert "nothing reported yet" in text
    assert "step -" not in text and "goal -" not in text and " - - " not in text


class FakeTerminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("tty", [True, False])
def test_the_final_block_is_drawn_once(tty):
    out = FakeTerminal() if tty else io.StringIO()
    output = Output(out, as_json=False, record=None, refresh=100.0)
    view = FleetView()
    broken_run(view)
    output.tick(view, 10.0)
    output.tick(view, 10.5, final=True)  # nothing new since: not again
    assert out.getvalue().count("outcome: broke") == 1
    fold(view, "telemetry", {"time": 1005.0, "step": 40, "x": 45, "y": 15, "goal": "A1", "hits": 5, "mode": "MANUAL"})
    output.tick(view, 11.0)  # within the refresh period: not yet
    output.tick(view, 11.5, final=True)  # but the last state is shown at the end
    assert out.getvalue().count("outcome: broke") == 2 and "MANUAL" in out.getvalue()


MISSION = {"si_threshold": {"craters": 0.05, "dust": 0.05}}


def evidence_run(view, trigger="evidence", evidence=None):
    """A vehicle whose mission names `trigger` (None: an old companion's mission, which names none)."""
    mission = dict(MISSION, **({} if trigger is None else {"trigger": trigger}))
    fold(view, "mission", mission)
    fold(view, "telemetry", {"time": 1002.0, "step": 40, "x": 45, "y": 15, "goal": "A1", "hits": 0,
                             "si": {"craters": 1.0, "dust": 0.02},
                             "evidence": {"craters": 1.0, "dust": 3.2} if evidence is None else evidence})


def flat(text: str) -> str:
    return " ".join(text.split())


@pytest.mark.parametrize("width", [40, 80, 160])
def test_under_the_evidence_trigger_the_evidence_is_shown_against_its_bound(width):
    view = FleetView()
    evidence_run(view)
    table, lines = view.table(width), "\n".join(view.lines())
    assert max(len(line) for line in table.splitlines()) <= width, table
    for text in (flat(table), lines):
        assert "si craters 1.000, dust 0.020: how expected the hazards in view were" in text
        assert "evidence craters 1.0, dust 3.2 of 20 to re-assess" in text
        assert "<=" not in text and "at or below" not in text  # the paper's rule is not this vehicle's


def test_the_evidence_bound_follows_each_marginals_threshold():
    view = FleetView()
    evidence_run(view)
    fold(view, "mission", {"trigger": "evidence", "si_threshold": {"craters": 0.1, "dust": 0.05}})
    assert "evidence craters 1.0 of 10, dust 3.2 of 20 to re-assess" in flat(view.table(160))
    view = FleetView(si_threshold={"all": 0.01})  # `--si-threshold 0.01`, for a vehicle that announces none
    fold(view, "mission", {"trigger": "evidence"})
    fold(view, "telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.5}, "evidence": {"craters": 2.0}})
    assert "evidence craters 2.0 of 100 to re-assess" in flat(view.table(160))
    fold(view, "telemetry", {"time": 2.0, "step": 2, "si": {"craters": 0.5}})  # no evidence sent: kept
    assert "evidence craters 2.0 of 100" in flat(view.table(160))


@pytest.mark.parametrize("trigger", ["si", None, "cusum", {"evidence": 1}, ["evidence"], 5])
def test_under_the_si_trigger_or_none_named_the_papers_rule_is_told(trigger):
    view = FleetView()
    evidence_run(view, trigger=trigger, evidence={} if trigger == "si" else None)
    text = flat(view.table(160))
    assert "si craters 1.000, dust 0.020" in text and "re-assesses at <= 0.05" in text
    assert "evidence" not in text and "of 20" not in text


def test_with_no_mission_heard_the_evidence_itself_names_the_trigger():
    view = FleetView(si_threshold={"craters": 0.05, "dust": 0.05})
    fold(view, "telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.5, "dust": 1.0},
                             "evidence": {"craters": 1.4, "dust": 0.5}})
    assert "evidence craters 1.4, dust 0.5 of 20 to re-assess" in flat(view.table(160))
    view = FleetView(si_threshold={"craters": 0.05, "dust": 0.05})
    fold(view, "telemetry", {"time": 1.0, "step": 1, "si": {"craters": 0.5, "dust": 1.0}, "evidence": {}})
    assert "re-assesses at <= 0.05" in flat(view.table(160))


def test_an_evidence_trigger_with_no_level_yet_still_says_when_it_re_assesses():
    view = FleetView()
    fold(view, "mission", dict(MISSION, trigger="evidence"))
    fold(view, "assessment", {"time": 1001.0, "step": 0, "trigger": "initial", "chosen": "A1", "goals": GOALS,
                              "si": {"craters": None, "dust": None}})
    text = flat(view.table(160))
    assert "re-assesses when the evidence against the prediction reaches 20" in text and "<=" not in text

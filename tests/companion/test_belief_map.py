"""The belief map's in-situ correction: add what is seen, drop what should be seen but is not, keep the rest."""
from __future__ import annotations

import numpy as np

from companion.certain_belief import BeliefMap
from mission_specs.model.hazards import as_array
from mission_specs.model.kernel import detections
from mission_specs import Hazard

FOV = 3.0
A = Hazard("crater", 5.0, 5.0, 1.0)  # distance 0 from (5, 5): in view
B = Hazard("dust", 8.0, 5.0, 1.0)  # distance 3 <= 1 + 3: in view
FAR = Hazard("crater", 20.0, 20.0, 2.0)  # out of view
EDGE = Hazard("crater", 5.0, 9.0, 1.0)  # distance 4 = r + fov: in view, on the boundary
NEW = Hazard("dust", 4.0, 6.0, 2.0)


def rows(b: BeliefMap):
    return sorted(map(tuple, b.hazards.tolist()))


def test_adds_detections_in_view():
    b = BeliefMap(as_array([FAR]), FOV)
    assert b.update(5, 5, (NEW,))
    assert rows(b) == sorted(map(tuple, as_array([FAR, NEW]).tolist()))
    assert b.version == 1


def test_removes_believed_hazards_in_view_that_are_not_reported():
    b = BeliefMap(as_array([A, B, EDGE, FAR]), FOV)
    assert b.update(5, 5, (B,))  # A and EDGE are in view but not reported
    assert rows(b) == sorted(map(tuple, as_array([B, FAR]).tolist()))


def test_leaves_hazards_out_of_view_untouched():
    b = BeliefMap(as_array([FAR, A]), FOV)
    b.update(5, 5, ())
    assert rows(b) == [tuple(as_array([FAR])[0])]


def test_no_change_returns_false_and_keeps_the_version():
    b = BeliefMap(as_array([A, B, FAR]), FOV)
    assert not b.update(5, 5, (B, A))  # the same hazards, reported in another order
    assert b.version == 0
    assert not b.update(5, 5, as_array([A, B]))  # an array works as well as Hazard objects
    assert b.version == 0
    empty = BeliefMap(np.zeros((0, 4)), FOV)
    assert not empty.update(0, 0, ())
    assert empty.version == 0


def test_after_an_update_the_view_holds_exactly_what_was_reported():
    rng = np.random.default_rng(2)
    truth = np.column_stack([rng.integers(0, 30, 40), rng.integers(0, 30, 40), rng.uniform(0.5, 2.5, 40),
                             rng.integers(0, 2, 40)]).astype(float)
    prior = truth[rng.random(40) < 0.5]  # an out-of-date map
    b = BeliefMap(prior, FOV)
    for x, y in [(3, 3), (10, 12), (25, 7)]:
        seen = detections(truth, x, y, FOV)
        out_before = b.hazards[np.hypot(b.hazards[:, 0] - x, b.hazards[:, 1] - y) > b.hazards[:, 2] + FOV]
        b.update(x, y, seen)
        assert rows(BeliefMap(b.hazards, FOV)) == rows(b)
        in_view = np.hypot(b.hazards[:, 0] - x, b.hazards[:, 1] - y) <= b.hazards[:, 2] + FOV
        assert sorted(map(tuple, b.hazards[in_view].tolist())) == sorted(map(tuple, as_array(seen).tolist()))
        assert sorted(map(tuple, b.hazards[~in_view].tolist())) == sorted(map(tuple, out_before.tolist()))


def test_a_blind_view_adds_what_it_reports_and_refutes_nothing():
    # in dust the sensor may miss hazards: an unreported one is not evidence of absence
    b = BeliefMap(as_array([A, B, FAR]), FOV)
    assert not b.update(5, 5, (B,), blind=True)  # nothing new reported, nothing dropped
    assert rows(b) == sorted(map(tuple, as_array([A, B, FAR]).tolist())) and b.version == 0
    assert b.update(5, 5, (B, NEW), blind=True)
    assert rows(b) == sorted(map(tuple, as_array([A, B, FAR, NEW]).tolist()))
    assert b.update(5, 5, (B, NEW))  # a clear view then refutes A
    assert rows(b) == sorted(map(tuple, as_array([B, FAR, NEW]).tolist()))

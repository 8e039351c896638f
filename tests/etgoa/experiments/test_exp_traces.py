"""Per-step confidence traces and the per-event points."""
from etgoa.experiments.traces import confidence_trace, event_points, point_names


def rec(step, conf):
    return {"step": step, "confidence": conf}


def test_trace_holds_between_assessments_and_stops_at_the_end():
    tr = confidence_trace([rec(0, 0.9), rec(3, 0.2)], end_step=5, length=8)
    assert tr == [0.9, 0.9, 0.9, 0.2, 0.2, 0.2, None, None]


def test_points_are_windowed_by_the_next_event():
    assert point_names(2) == ["initial", "after_first", "after_second"]
    pts = event_points([rec(0, 1.0), rec(12, 0.3), rec(14, 0.4), rec(35, 0.8)], [10, 30])
    assert [pts[k]["step"] for k in ("initial", "after_first", "after_second")] == [0, 12, 35]
    # no assessment between the events: nothing after the first (step 31 answers the second)
    pts = event_points([rec(0, 1.0), rec(31, 0.5)], [10, 30])
    assert pts["after_first"] is None and pts["after_second"]["step"] == 31
    # the rover broke at step 20: nothing after the second event
    assert event_points([rec(0, 1.0), rec(10, 0.1)], [10, 30])["after_second"] is None

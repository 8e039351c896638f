"""The bound on what any agent could have done, on pairs where it received the same information."""
import pytest

from etgoa.experiments.same_information import report_lines, same_information


def rec(spec, episode, at, predicted, delivered, received):
    return {"spec": spec, "episode": episode, "at": at, "predicted": predicted, "delivered": delivered,
            "received": received}


def test_pairs_are_by_what_was_received_not_by_the_answer():
    records = []
    for i in range(100):
        records.append(rec("experiment1_static", i, 15, 0.9, i < 96, f"h{i}"))  # reference delivers 0.96
        records.append(rec("slip", i, 15, 0.9, i < 86, f"h{i}"))  # the same histories, delivers 0.86
    # the same answer, but the agent had seen other things: not a pair of equal information
    records += [rec("experiment1_static", 100, 15, 1.0, True, "a"), rec("slip", 100, 15, 1.0, False, "b")]
    (row,) = same_information(records)
    assert (row["spec"], row["k"], row["pairs"], row["same_information"]) == ("slip", 15, 101, 100)
    assert row["same_answer"] == 101 and row["same_answer_other_information"] == 1
    assert row["observed_reference"] == pytest.approx(0.96) and row["observed"] == pytest.approx(0.86)
    assert row["least_bias"] == pytest.approx(0.05)
    assert row["least_bias_se"] == pytest.approx(0.05 / (0.91 * 0.09 / 100) ** 0.5)
    assert "| slip | 15 | 101 | 100 | 101 (1) |" in "\n".join(report_lines([row]))


def test_no_equal_information_no_bound():
    records = [rec("experiment1_static", 0, 25, 1.0, True, "a"), rec("slip", 0, 25, 1.0, False, "b")]
    (row,) = same_information(records)
    assert row["same_information"] == 0 and "least_bias" not in row
    assert "| slip | 25 | 1 | 0 | 1 (1) |" in "\n".join(report_lines([row]))


def test_nothing_without_the_reference_spec():
    assert same_information([rec("slip", 0, 15, 0.9, True, "a")]) == [] and report_lines([]) == []


def test_equal_received_means_equal_answers_and_the_same_world_starts_equal():
    # real episodes: the matched spec and the dust-slip mismatch share the world; where the hashes of
    # what the agent received agree, the agent (a function of them) answered alike, and at k = 0 they agree
    from etgoa.experiments.in_mission import run
    from mission_specs import load_spec
    from tests.support import ROOT

    static = load_spec(ROOT / "mission_specs" / "experiment1_static.toml")
    slip = load_spec(ROOT / "mission_specs" / "mismatch_truth_slip.toml")
    dynamic = load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")
    equal = 0
    for seed in (1, 2, 3):
        a, b, c = (run(s, "at=0,15", seed)["records"] for s in (static, slip, dynamic))
        assert a[0]["received"] == b[0]["received"] == c[0]["received"]
        for ra, rb in zip(a, b):
            if ra["received"] == rb["received"]:
                equal += 1
                assert ra["predicted"] == rb["predicted"] and ra["goal"] == rb["goal"]
    assert equal >= 3
    # another episode (another chart, another agent seed) is other information
    assert run(static, "at=0", 1)["records"][0]["received"] != run(static, "at=0", 2)["records"][0]["received"]

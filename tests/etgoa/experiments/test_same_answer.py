"""The bound on what any agent could have done where it had the same information on two specs."""
import pytest

from etgoa.experiments.same_answer import report_lines, same_answer


def rec(spec, episode, at, predicted, delivered):
    return {"spec": spec, "episode": episode, "at": at, "predicted": predicted, "delivered": delivered}


def test_only_pairs_with_the_same_answer_count_and_half_the_gap_bounds_one_spec():
    records = []
    for i in range(100):
        records.append(rec("experiment1_static", i, 15, 0.9, i < 96))  # reference delivers 0.96
        records.append(rec("slip", i, 15, 0.9, i < 86))  # the same answers, delivers 0.86
    records += [rec("experiment1_static", 100, 15, 0.5, True), rec("slip", 100, 15, 0.4, False)]  # answers differ
    (row,) = same_answer(records)
    assert (row["spec"], row["k"], row["pairs"], row["same_answer"]) == ("slip", 15, 101, 100)
    assert row["observed_reference"] == pytest.approx(0.96) and row["observed"] == pytest.approx(0.86)
    assert row["least_bias"] == pytest.approx(0.05)
    assert row["least_bias_se"] == pytest.approx(0.05 / (0.91 * 0.09 / 100) ** 0.5)
    assert "| slip | 15 | 101 | 100 |" in "\n".join(report_lines([row]))


def test_nothing_without_the_reference_spec():
    assert same_answer([rec("slip", 0, 15, 0.9, True)]) == [] and report_lines([]) == []

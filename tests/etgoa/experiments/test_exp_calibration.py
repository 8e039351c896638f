"""Reliability table and ECE on toy cases computed by hand."""
import pytest

from etgoa.experiments.calibration import (
    calibration,
    expected_calibration_error,
    reliability_table,
)


def test_perfectly_binned_case_has_zero_ece():
    # 20 episodes at 0.05 with 1 delivered, 20 at 0.95 with 19: every bin's frequency equals its mean
    p = [0.05] * 20 + [0.95] * 20
    y = [1] + [0] * 19 + [1] * 19 + [0]
    c = calibration(p, y)
    assert c["ece"] == pytest.approx(0.0)
    assert [r["n"] for r in c["table"]] == [20] + [0] * 8 + [20]


def test_ece_by_hand():
    # bin [0.2, 0.3): mean 0.25, observed 0.5; bin [0.8, 0.9): mean 0.85, observed 1.0
    p = [0.25] * 4 + [0.85] * 4
    y = [1, 1, 0, 0, 1, 1, 1, 1]
    t = reliability_table(p, y, bins=10)
    assert t[2]["gap"] == pytest.approx(0.25) and t[8]["gap"] == pytest.approx(0.15)
    assert expected_calibration_error(t) == pytest.approx(0.5 * 0.25 + 0.5 * 0.15)


def test_bin_edges():
    t = reliability_table([0.0, 0.1, 0.999, 1.0], [0, 0, 1, 1], bins=10)
    assert [r["n"] for r in t] == [1, 1, 0, 0, 0, 0, 0, 0, 0, 2]  # 0.1 opens bin 1; 1.0 is in the last bin


def test_rejects_bad_input():
    with pytest.raises(ValueError):
        reliability_table([0.5, 1.2], [1, 0])
    with pytest.raises(ValueError):
        reliability_table([0.5], [1, 0])


def test_spiegelhalter_by_hand():
    # numerator: -0.2*0.6 + 0.8*0.6 + 0.2*-0.6 + 0.2*-0.6 = 0.12; variance 4 * 0.36 * 0.16 = 0.2304
    c = calibration([0.2, 0.2, 0.8, 0.8], [0, 1, 1, 1])
    assert c["spiegelhalter_z"] == pytest.approx(0.12 / 0.48)
    assert c["spiegelhalter_p"] == pytest.approx(0.80259, abs=1e-5)
    assert calibration([0.5, 0.5], [1, 0])["spiegelhalter_z"] is None  # no variance to test against


def test_ece_below_the_top_bin():
    c = calibration([0.25] * 4 + [0.95] * 6, [1, 1, 0, 0] + [1] * 6)
    assert c["episodes_below_top_bin"] == 4
    assert c["ece_below_top_bin"] == pytest.approx(0.25)
    assert c["ece"] == pytest.approx(0.4 * 0.25 + 0.6 * 0.05)

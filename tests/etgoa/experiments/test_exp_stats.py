"""The statistics on inputs small enough to compute by hand."""
import math

import pytest
from scipy import special

from etgoa.experiments import stats


def t_two_sided_p(t, df):
    # P(|T| > |t|) = I_{df/(df+t^2)}(df/2, 1/2), independent of scipy.stats' t-test code
    return special.betainc(df / 2, 0.5, df / (df + t * t))


def test_student_t_by_hand():
    # means 2 and 5, both variances 1, pooled sd 1, se sqrt(2/3): t = -3 / sqrt(2/3)
    r = stats.student_t([1, 2, 3], [4, 5, 6])
    assert r["t"] == pytest.approx(-3 / math.sqrt(2 / 3))
    assert r["df"] == 4
    assert r["p"] == pytest.approx(t_two_sided_p(-3 / math.sqrt(2 / 3), 4))
    assert r["p"] == pytest.approx(0.02131, abs=1e-5)  # t-table value for t = 3.674, df = 4
    assert (r["n_a"], r["n_b"], r["mean_a"], r["mean_b"]) == (3, 3, 2.0, 5.0)


def test_welch_t_by_hand_and_missing_values_dropped():
    a, b = [1, 2, 3, 4, None], [2, 2, 2, 8, float("nan")]
    va, vb = 5 / 3, 9.0  # sample variances of the kept values
    se2 = va / 4 + vb / 4
    t = (2.5 - 3.5) / math.sqrt(se2)
    df = se2 ** 2 / ((va / 4) ** 2 / 3 + (vb / 4) ** 2 / 3)  # Welch-Satterthwaite
    r = stats.welch_t(a, b)
    assert (r["n_a"], r["n_b"]) == (4, 4)
    assert r["t"] == pytest.approx(t)
    assert r["df"] == pytest.approx(df)
    assert r["p"] == pytest.approx(t_two_sided_p(t, df))


def test_too_few_values_give_no_test():
    r = stats.welch_t([1.0], [2.0, 3.0])
    assert r["p"] is None and r["n_a"] == 1
    assert not stats.significant(r["p"])


def test_anova_by_hand():
    # grand mean 5; SSB = 3 (9 + 0 + 9) = 54 on 2 df; SSW = 2 + 2 + 2 = 6 on 6 df: F = 27 / 1
    r = stats.anova({"a": [1, 2, 3], "b": [4, 5, 6], "c": [7, 8, 9]})
    assert r["F"] == pytest.approx(27.0)
    assert (r["df_between"], r["df_within"]) == (2, 6)
    assert r["p"] == pytest.approx(special.fdtrc(2, 6, 27.0))


def test_tukey_orientation_and_checks():
    tk = stats.tukey({"random": [0, 1] * 25, "goa": [1] * 48 + [0] * 2, "etgoa": [1] * 47 + [0] * 3})
    assert set(tk) == {"random vs goa", "random vs etgoa", "goa vs etgoa"}
    assert tk["random vs goa"]["diff"] == pytest.approx(0.5 - 0.96)
    flipped = stats.pair(tk, "goa", "random")
    assert flipped["diff"] == pytest.approx(0.46) and flipped["p"] == tk["random vs goa"]["p"]
    assert stats.greater(tk, "goa", "random")["holds"]
    assert not stats.greater(tk, "random", "goa")["holds"]  # significant, but the wrong way
    assert stats.no_difference(tk, "goa", "etgoa")["holds"]


def _deliveries(**rates):
    return {s: [1] * k + [0] * (100 - k) for s, k in rates.items()}


def test_hypotheses_1_and_2_verdicts():
    ok = stats.performance_stats({"static": _deliveries(random=50, goa=95, etgoa=94, periodic=96),
                                  "dynamic": _deliveries(random=50, goa=52, etgoa=85, periodic=80)})
    assert ok["hypotheses"]["H1"]["holds"] and ok["hypotheses"]["H2"]["holds"]
    assert ok["per_environment"]["static"]["anova"]["df_within"] == 297  # the paper's F(2, 297)
    assert ok["environment"]["df"] == 598  # the paper's t(598): three conditions x 2 x 100
    assert ok["environment_all"]["df"] == 798
    bad = stats.performance_stats({"static": _deliveries(random=50, goa=95, etgoa=70),
                                   "dynamic": _deliveries(random=50, goa=80, etgoa=85)})
    h1, h2 = bad["hypotheses"]["H1"], bad["hypotheses"]["H2"]
    assert not h1["holds"] and not h1["checks"]["goa ~ etgoa"]["holds"]
    assert not h2["holds"] and h2["checks"]["etgoa > random"]["holds"] and not h2["checks"]["etgoa > goa"]["holds"]


def test_constant_groups_do_not_crash():
    r = stats.performance_stats({"static": {"random": [1] * 5, "goa": [1] * 5, "etgoa": [1] * 5}})
    assert r["hypotheses"]["H1"]["checks"]["goa ~ etgoa"]["holds"]
    assert not r["hypotheses"]["H1"]["checks"]["goa > random"]["holds"]


def test_difficulty_direction_matters():
    phases = {"easy_hard_easy": ["easy", "hard", "easy"], "hard_easy_hard": ["hard", "easy", "hard"]}
    hi, lo = [0.9, 0.95, 1.0, 0.92] * 5, [0.1, 0.2, 0.15, 0.05] * 5
    right = {"easy_hard_easy": {"initial": hi, "after_first": lo, "after_second": hi + [None]},
             "hard_easy_hard": {"initial": lo, "after_first": hi, "after_second": lo}}
    r = stats.difficulty_stats(right, phases)
    assert r["hypotheses"]["H3"]["holds"]
    assert r["points"]["after_second"]["n_a"] == 20
    assert r["points"]["after_first"]["expected_higher"] == "hard_easy_hard"
    wrong = {"easy_hard_easy": {"initial": hi, "after_first": hi, "after_second": hi},
             "hard_easy_hard": {"initial": lo, "after_first": lo, "after_second": lo}}
    r = stats.difficulty_stats(wrong, phases)
    assert not r["hypotheses"]["H3"]["holds"]
    assert r["points"]["after_first"]["p"] < 1e-6 and not r["points"]["after_first"]["right_direction"]


def test_mcnemar_counts_only_the_pairs_that_differ():
    from etgoa.experiments.stats import mcnemar
    a = [1] * 80 + [1] * 6 + [0] * 9 + [0] * 5
    b = [1] * 80 + [0] * 6 + [1] * 9 + [0] * 5
    m = mcnemar(a, b)
    assert (m["only_a"], m["only_b"], m["n"]) == (6, 9, 100)
    assert m["p"] == pytest.approx(0.6072, abs=1e-4)  # exact binomial, 6 of 15 at 1/2
    assert mcnemar([1, 0], [1, 0])["p"] == 1.0
    assert mcnemar([1] * 12, [0] * 12)["p"] < 0.001

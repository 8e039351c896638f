"""The motion prior as a mixture of Beta pairs (companion/motion_belief.py, a prior file's
[[prior.motion_components]]; docs/experiments.md, candidate F): the components' weights follow the Beta-binomial
likelihood of the counted steps, what was learnt of the slip outside dust moves the expectation in dust, the draws
follow the posterior, and the fit's components are the training truths."""
import math

import numpy as np
import pytest

from companion.motion_belief import MotionBelief, dust_total_slip, shifted
from etgoa.experiments import prior_fit
from mission_specs.priors import PriorError, read_prior

S_SPEC = float(dust_total_slip(0.1, 0.5))


def _logit(p):
    return math.log(p / (1.0 - p))


def _shifts(pa, pd):
    """(shift, dust_shift) that take the [vehicle] 0.1 / 0.5 to a truth (pa, pd)."""
    return _logit(pa) - _logit(0.1), _logit(float(dust_total_slip(pa, pd))) - _logit(S_SPEC)


# the shipped population's four truths (weights 3 / 1 / 1 / 1 of 6), each all but exact
TRUTHS = [(0.5, 0.1, 0.5), (1 / 6, 0.25, 0.5), (1 / 6, 0.1, 0.9), (1 / 6, 0.25, 0.9)]
SHIPPED = tuple((w, *_shifts(pa, pd), 1e4, 1e4) for w, pa, pd in TRUTHS)


def _walk(m, out_slips, out_kept, dust_slips=0, dust_kept=0):
    # commanded cell 1 from cell 0; reaching 2 is a slip
    for n, slipped, dust in ((out_slips, True, False), (out_kept, False, False), (dust_slips, True, True),
                             (dust_kept, False, True)):
        for _ in range(n):
            m.observe(1, 0, 2 if slipped else 1, dust)


def _log_bb(a, b, s, f):
    return math.lgamma(a + s) + math.lgamma(b + f) - math.lgamma(a + s + b + f) \
        - (math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b))


def test_one_component_is_the_one_pair_of_betas():
    comps = ((1.0, 0.4, -0.3, 24.5, 8.0),)
    one = MotionBelief(0.1, 0.5, 24.5, 8.0, 0.4, -0.3)
    mix = MotionBelief(0.1, 0.5, 99.0, 99.0, 0.0, 0.0, comps)  # the pair's own fields are not read
    for m in (one, mix):
        _walk(m, 5, 20, 3, 4)
    assert mix.action_noise == pytest.approx(one.action_noise, rel=1e-12)
    assert mix.dust_slip == pytest.approx(one.dust_slip, rel=1e-12)
    pa, pd = mix.sample(200_000, np.random.default_rng(3))
    qa, qd = one.sample(200_000, np.random.default_rng(4))
    assert pa.mean() == pytest.approx(qa.mean(), abs=1e-3) and pa.std() == pytest.approx(qa.std(), abs=1e-3)
    assert pd.mean() == pytest.approx(qd.mean(), abs=3e-3)


def test_the_weights_follow_the_beta_binomial_likelihood_of_the_counted_steps():
    comps = ((0.7, 0.0, 0.0, 40.0, 10.0), (0.3, 1.2, 1.5, 40.0, 10.0))
    m = MotionBelief(0.1, 0.5, components=comps)
    _walk(m, 6, 18, 4, 1)
    w, _, _ = m.mixture.posterior()
    lw = []
    for weight, d, dd, n, nd in comps:
        pa, sd = shifted(0.1, d), shifted(S_SPEC, dd)
        lw.append(math.log(weight) + _log_bb(n * pa, n * (1 - pa), 6, 18) + _log_bb(nd * sd, nd * (1 - sd), 4, 1))
    want = np.exp(np.array(lw) - max(lw))
    assert w == pytest.approx(want / want.sum(), rel=1e-9)
    assert w[1] > 0.3  # a quarter of the steps slipped and most dust steps: the noisy component gained


def test_what_a_rover_learnt_of_its_slips_moves_what_it_expects_in_dust():
    """The shipped population: a rover whose actions slipped a quarter of the time, never in dust yet, expects the
    dust slip of the truths with that action noise (0.717 at full certainty); two independent Betas cannot."""
    mix = MotionBelief(0.1, 0.5, components=SHIPPED)
    prior_dust = mix.mixture.means()[1]
    assert prior_dust == pytest.approx(sum(w * dust_total_slip(pa, pd) for w, pa, pd in TRUTHS), rel=1e-6)
    _walk(mix, 25, 75)
    w, _, _ = mix.mixture.posterior()
    assert w[1] + w[3] > 0.99 and w[1] == pytest.approx(w[3], rel=1e-6)
    assert mix.mixture.means()[1] == pytest.approx((dust_total_slip(0.25, 0.5) + dust_total_slip(0.25, 0.9)) / 2,
                                                   abs=2e-3)
    calm = MotionBelief(0.1, 0.5, components=SHIPPED)
    _walk(calm, 10, 90)
    assert calm.mixture.means()[1] < prior_dust < mix.mixture.means()[1]
    pair = MotionBelief(0.1, 0.5, 8.85, 8.85, 0.46, 0.5)
    before = pair.dust[0] / sum(pair.dust)
    _walk(pair, 25, 75)
    assert pair.dust[0] / sum(pair.dust) == before


def test_the_draws_follow_the_posterior_weights():
    m = MotionBelief(0.1, 0.5, components=SHIPPED)
    _walk(m, 4, 16, 3, 1)  # 0.2 out of dust, 3 of 4 in it: every component keeps some weight
    w, _, _ = m.mixture.posterior()
    pa, pd = m.sample(100_000, np.random.default_rng(5))
    noisy = pa > 0.175  # the components sit at 0.1 and 0.25, each worth 1e4 steps
    assert noisy.mean() == pytest.approx(w[1] + w[3], abs=0.01)
    sd = 1.0 - ((1.0 - pa) * (1.0 - pd) + pa * pd / 3.0)
    high = sd > 0.72  # total dust slip 0.533 / 0.583 against 0.88 / 0.85
    assert (high & ~noisy).mean() == pytest.approx(w[2], abs=0.01)
    assert (high & noisy).mean() == pytest.approx(w[3], abs=0.01)
    assert pa.mean() == pytest.approx(m.action_noise, abs=2e-3)


def test_the_fit_gives_one_component_per_training_truth_at_the_specs_weights():
    rows = []
    for w, pa, pd in [(1.0, 0.1, 0.5), (1.0, 0.1, 0.5), (1.0, 0.25, 0.5), (1.0, 0.1, 0.9), (1.0, 0.25, 0.9),
                      (1.0, 0.1, 0.5)]:
        rows.append((w, 0.1, pa, S_SPEC, float(dust_total_slip(pa, pd))))
    comps = prior_fit.motion_components(rows)
    assert len(comps) == 4
    got = {(round(d, 6), round(dd, 6)): w for w, d, dd, n, nd in comps}
    want = {(round(d, 6), round(dd, 6)): w for w, d, dd, _, _ in SHIPPED}
    assert got.keys() == want.keys()
    assert [got[k] for k in sorted(got)] == pytest.approx([want[k] for k in sorted(want)], rel=1e-9)
    assert all(n == nd == prior_fit.STRENGTH_CAP for _, _, _, n, nd in comps)
    # a spec saying "never" is not moved: its component sits on it
    assert prior_fit.motion_components([(1.0, 0.0, 0.2, S_SPEC, S_SPEC)])[0][1:3] == (0.0, 0.0)


PROV = """[provenance]
method = "hand-set"
source = "a test"
"""


def test_a_prior_file_gives_its_components_and_a_bad_one_is_one_line(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text("[prior]\n[[prior.motion_components]]\nweight = 2\nshift = 0.5\ndust_shift = -1\nstrength = 30\n"
                    "dust_strength = 5\n[[prior.motion_components]]\nweight = 1\nshift = 0\ndust_shift = 0\n"
                    "strength = 1e4\ndust_strength = 1e4\n" + PROV)
    assert read_prior(good).values["motion_components"] == ((2.0, 0.5, -1.0, 30.0, 5.0), (1.0, 0.0, 0.0, 1e4, 1e4))
    for body, field in [("weight = 0\nshift = 0\ndust_shift = 0\nstrength = 1\ndust_strength = 1\n",
                         r"prior.motion_components\[0\].weight: must be > 0"),
                        ("weight = 1\nshift = 0\ndust_shift = 0\nstrength = 1\n",
                         r"prior.motion_components\[0\].dust_strength: missing"),
                        ("weight = 1\nshift = 0\ndust_shift = 0\nstrength = 1\ndust_strength = 1\nspread = 2\n",
                         r"prior.motion_components\[0\].spread: unknown field")]:
        bad = tmp_path / "bad.toml"
        bad.write_text("[prior]\n[[prior.motion_components]]\n" + body + PROV)
        with pytest.raises(PriorError) as e:
            read_prior(bad)
        msg = str(e.value)
        assert "\n" not in msg and msg.startswith(f"{bad}: ")
        import re
        assert re.search(field, msg), msg


def test_the_agent_s_belief_takes_the_components_from_its_prior_file_and_a_file_without_them_keeps_the_pair(tmp_path):
    from companion.belief import belief_for
    from companion.rollouts import Model
    from mission_specs.priors import with_prior
    from tests.support.specs import small_spec, straight_policies

    spec = small_spec(belief="probabilistic", action_noise=0.1, dust_slip=0.5)

    def motion(text):
        p = tmp_path / "m.toml"
        p.write_text(text)
        sp = with_prior(spec, p)
        return belief_for(sp, Model.for_spec(sp, straight_policies(sp)))(np.zeros((0, 4))).motion

    comps = "".join(f"[[prior.motion_components]]\nweight = {w}\nshift = {d}\ndust_shift = {dd}\nstrength = {n}\n"
                    f"dust_strength = {nd}\n" for w, d, dd, n, nd in SHIPPED)
    m = motion("[prior]\nmotion_strength = 24.5\n" + comps + PROV)
    assert m.mixture is not None and len(m.mixture.log_w) == 4
    _walk(m, 25, 75)
    assert m.mixture.means()[1] > 0.7
    m = motion("[prior]\nmotion_strength = 24.5\n" + PROV)
    assert m.mixture is None and sum(m.out) == pytest.approx(24.5)

"""Prior files (mission_specs/priors.py): one-line errors naming file and field, a spec's [belief] over its
prior file, and the shipped default a fitted prior, never a hand-set placement rule."""
import re

import pytest

from mission_specs import SpecError, load_spec
from mission_specs.priors import PRIORS_DIR, PriorError, read_prior, with_prior
from mission_specs.schema import Belief
from tests.support import DYNAMIC

GOOD = """[prior]
prior_trust = 0.8
prior_trust_strength = 1.5
[prior.placement]
near_goals = 0.2
near_sightings = 0.3
uniform = 0.5
[provenance]
method = "hand-set"
source = "a test"
"""
FIT_PROVENANCE = """[provenance]
method = "fit"
population = "p.toml"
population_sha256 = "00"
split = "training"
seed = 11
episodes = 10
date = "2026-12-23T00:00:00Z"
command = "etgoa prior fit --population p.toml --out x.toml"
"""


def _write(tmp_path, text, name="p.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("text, field", [
    ("[prior\n", "not TOML"),
    ("[provenance]\nmethod = 'fit'\n", r"\[prior\]: missing"),
    ("[prior]\nprior_trust = 0.8\n", r"\[provenance\]: missing"),
    ("[prior]\nprior_trus = 0.8\n" + FIT_PROVENANCE, "prior.prior_trus: unknown field"),
    ("[prior]\nprior_trust = 1.5\n" + FIT_PROVENANCE, "prior.prior_trust: must be"),
    ("[prior]\nunmapped_per_map = 'many'\n" + FIT_PROVENANCE, "prior.unmapped_per_map: expected a number"),
    ("[prior]\n[prior.placement]\nnear_goals = 0\nuniform = 0\n" + FIT_PROVENANCE, "prior.placement: the weights sum to 0"),
    ("[prior]\n[prior.placement]\nnear_goal = 1\n" + FIT_PROVENANCE, "prior.placement.near_goal: unknown field"),
    ("[prior]\n" + FIT_PROVENANCE.replace('split = "training"', 'split = "test"'), "provenance.split: a prior is fitted on the training"),
    ("[prior]\n" + FIT_PROVENANCE.replace('seed = 11\n', ''), "provenance.seed: missing"),
    ("[prior]\n[provenance]\nmethod = 'guess'\n", "provenance.method: expected one of"),
    ("[prior]\nmotion_dust_shift = 25\n" + FIT_PROVENANCE, "prior.motion_dust_shift: must be >= -20"),
])
def test_a_bad_prior_file_is_one_line_naming_the_file_and_the_field(tmp_path, text, field):
    p = _write(tmp_path, text)
    with pytest.raises(PriorError) as e:
        read_prior(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{p}: ") and re.search(field, msg), msg


def test_a_missing_prior_file_is_one_line(tmp_path):
    with pytest.raises(PriorError, match=r"nope\.toml: cannot read"):
        read_prior(tmp_path / "nope.toml")


def _spec(tmp_path, belief: str):
    text = DYNAMIC.read_text() + "\n[belief]\n" + belief
    return load_spec(_write(tmp_path, text, "spec.toml"))


def test_the_spec_names_its_prior_file_and_its_own_values_win(tmp_path):
    _write(tmp_path, GOOD, "mine.toml")
    b = _spec(tmp_path, 'prior = "mine.toml"\nprior_trust = 0.6\n').belief
    assert b.prior_trust == 0.6  # the spec's own value wins
    assert b.prior_trust_strength == 1.5  # the file's where the spec says nothing
    assert (b.place_near_goals, b.place_near_sightings, b.place_uniform) == (0.2, 0.3, 0.5)
    assert b.prior_path == str(tmp_path / "mine.toml")
    # an old spec's relocate_near stands for that component alone
    old = _spec(tmp_path, 'prior = "mine.toml"\nrelocate_near = "sightings"\n').belief
    assert (old.place_near_goals, old.place_near_sightings, old.place_uniform) == (0.0, 1.0, 0.0)
    # another prior file for the same spec (the companion's and the experiments' --prior): its own values stay
    other = with_prior(_spec(tmp_path, 'prior_trust = 0.6\n'), "hand_set").belief
    assert other.prior_trust == 0.6 and other.place_near_goals == 1.0 and other.prior_path.endswith("hand_set.toml")


def test_a_spec_naming_a_bad_prior_file_is_a_spec_problem(tmp_path):
    _write(tmp_path, "[prior]\nprior_trust = 2\n" + FIT_PROVENANCE, "bad.toml")
    with pytest.raises(SpecError) as e:
        _spec(tmp_path, 'prior = "bad.toml"\n')
    assert any("belief.prior" in p and "prior.prior_trust: must be" in p for p in e.value.problems), e.value.problems


def test_the_default_prior_is_the_fitted_shipped_file_not_a_hand_set_rule():
    """Every spec's belief comes from mission_specs/priors/shipped.toml, fitted on the shipped population's
    training split: reverting to a hard-coded placement (near goals alone) or to hand-set values fails here."""
    shipped = read_prior("shipped")
    p = shipped.provenance
    assert shipped.path == PRIORS_DIR / "shipped.toml"
    assert p["method"] == "fit" and p["split"] == "training" and p["population"].endswith("populations/shipped.toml")
    assert p["command"].startswith("etgoa prior fit --population shipped")
    b = load_spec(DYNAMIC).belief
    assert b.prior_path == str(PRIORS_DIR / "shipped.toml") and not b.explicit
    weights = (b.place_near_goals, b.place_near_sightings, b.place_uniform)
    assert weights == tuple(shipped.values[k] for k in ("place_near_goals", "place_near_sightings", "place_uniform"))
    assert max(weights) < 1.0  # a mixture, not one rule
    hand = read_prior("hand_set").values
    assert any(getattr(b, k) != v for k, v in hand.items())
    # the schema's own fallback assumes nothing of where hazards land
    assert (Belief().place_near_goals, Belief().place_uniform, Belief().relocate_near) == (0.0, 1.0, "")


def test_the_motion_centres_come_from_the_prior_file_and_a_file_without_them_keeps_vehicle(tmp_path):
    """A prior's log-odds shifts move the motion belief's prior means off [vehicle]'s values; a prior file
    written before the centres were fitted (no shift fields) gives the belief it gave then."""
    import math

    import numpy as np

    from companion.belief import belief_for
    from companion.motion_belief import dust_total_slip
    from companion.rollouts import Model
    from tests.support.specs import small_spec, straight_policies

    spec = small_spec(belief="probabilistic", action_noise=0.1, dust_slip=0.5)
    s0 = float(dust_total_slip(0.1, 0.5))

    def motion(prior_text):
        p = _write(tmp_path, prior_text, "motion.toml")
        sp = with_prior(spec, p)
        return sp.belief, belief_for(sp, Model.for_spec(sp, straight_policies(sp)))(np.zeros((0, 4))).motion

    def expit(x):
        return 1.0 / (1.0 + math.exp(-x))

    b, m = motion("[prior]\nmotion_strength = 10\nmotion_dust_strength = 4\nmotion_shift = 0.5\n"
                  "motion_dust_shift = 1.0\n" + FIT_PROVENANCE)
    assert (b.motion_shift, b.motion_dust_shift) == (0.5, 1.0)
    assert m.action_noise == pytest.approx(expit(math.log(0.1 / 0.9) + 0.5), rel=1e-12)
    assert m.dust[0] / sum(m.dust) == pytest.approx(expit(math.log(s0 / (1 - s0)) + 1.0), rel=1e-12)
    assert sum(m.out) == pytest.approx(10) and sum(m.dust) == pytest.approx(4)
    b, m = motion("[prior]\nmotion_strength = 10\nmotion_dust_strength = 4\n" + FIT_PROVENANCE)
    assert (b.motion_shift, b.motion_dust_shift) == (0.0, 0.0)
    assert m.out == [1.0, 9.0] and m.dust[0] / sum(m.dust) == pytest.approx(s0, rel=1e-12)

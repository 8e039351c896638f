"""`etgoa prior fit` recovers what the truth is known to do on populations built for it, reads the training
split only, and writes a prior file the loader takes back with its provenance."""
import math

import numpy as np
import pytest

from etgoa.experiments import prior_fit
from etgoa.experiments.population import read_population
from mission_specs.priors import read_prior
from sitl_sim.world import DeliveryWorld

EPISODES = 15  # per spec: about 200 landings each, seconds in all


def _population(tmp_path, specs: dict, train_seed=11, test_seed=7001):
    body = "".join(f'[[specs]]\nspec = "{name}"\nweight = {w}\n\n' for name, w in specs.items())
    p = tmp_path / "pop.toml"
    p.write_text(f"[training]\nseed = {train_seed}\nepisodes = 100\n[test]\nseed = {test_seed}\nepisodes = 100\n\n"
                 + body)
    return read_population(p)


def test_uniform_placement_is_learnt_from_a_world_that_places_uniformly(tmp_path):
    values, stale, _ = prior_fit.fit(_population(tmp_path, {"experiment1_dynamic_uniform": 1}), EPISODES, False)
    assert values["place_uniform"] > 0.9, values
    assert stale["rate"] == 1.0 and stale["step_quantiles"] == [10, 10, 10]


def test_near_goal_placement_is_learnt_from_a_world_that_anchors_clusters_on_goals(tmp_path):
    values, _, _ = prior_fit.fit(_population(tmp_path, {"experiment1_dynamic": 1}), EPISODES, False)
    assert values["place_near_goals"] > 0.6 and values["place_near_goals"] > 2 * values["place_uniform"], values
    assert values["relocate"] > 0.5  # the clusters a change removes come back elsewhere


def test_the_stale_rate_is_the_population_share_of_changing_worlds_and_motion_follows_the_truth(tmp_path):
    pop = _population(tmp_path, {"experiment1_static": 1, "experiment1_dynamic": 3})
    values, stale, _ = prior_fit.fit(pop, 5, False)
    assert stale["rate"] == pytest.approx(0.75)
    assert values["prior_trust"] < 0.5  # three worlds in four lose their chart at step 10 of 100
    # the chart's two states: the same worlds, the loss's step, and the changed chart's share (a replaced map
    # keeps few of the chart's hazards); the changed worlds find more hazards no chart had than the static one
    assert values["change_rate"] == pytest.approx(0.75)
    assert (values["change_step_lo"], values["change_step_hi"]) == (10, 10)
    assert values["changed_trust"] < 0.2
    assert values["changed_new_per_cell"] > 5 * values["unchanged_new_per_cell"] > 0.0
    assert values["motion_strength"] == prior_fit.STRENGTH_CAP  # every truth's slip is its spec's own
    assert values["motion_shift"] == 0.0 and values["motion_dust_shift"] == 0.0
    mism = prior_fit.fit(_population(tmp_path, {"experiment1_static": 1, "mismatch_truth_noise": 1}), 2, False)[0]
    # truth 0.25 against the model's 0.1 in half the specs: the centre moves to their mean 0.175, and the
    # strength is the moments' about it, E[c(1-c)] / E[(p - c)^2] - 1 = 0.144375 / 0.005625 - 1
    assert mism["motion_shift"] == pytest.approx(math.log(0.175 / 0.825) - math.log(0.1 / 0.9), rel=1e-9)
    assert mism["motion_strength"] == pytest.approx(0.144375 / 0.005625 - 1.0, rel=1e-6)
    assert mism["motion_dust_shift"] > 0.0  # more actuation slip is more total slip in dust too


def test_the_motion_fit_recovers_a_known_shift_of_the_centres():
    """Specs whose truths are drawn around their [vehicle] values moved by a known log-odds shift: the fit
    gives the shift back, and the strength of the draws, not the bias counted as spread (what the fit did
    before it fitted centres: no shift, and strengths of 7.4 and 1.8 for these draws' 30 and 10)."""
    rng = np.random.default_rng(7)
    t = prior_fit.Tally()
    for _ in range(4000):
        p0 = rng.uniform(0.05, 0.3)
        s0 = rng.uniform(0.4, 0.6)
        c, cd = (1.0 / (1.0 + math.exp(-(math.log(p / (1 - p)) + d))) for p, d in ((p0, 0.6), (s0, 1.2)))
        t.motion.append((1.0, p0, rng.beta(30 * c, 30 * (1 - c)), s0, rng.beta(10 * cd, 10 * (1 - cd))))
    t.trust, t.cells, t.unmapped = [(1.0, 0.9)], [(1.0, 900)], [(1.0, 0)]
    values, _ = prior_fit.estimate(t)
    assert values["motion_shift"] == pytest.approx(0.6, abs=0.03)
    assert values["motion_dust_shift"] == pytest.approx(1.2, abs=0.05)
    assert values["motion_strength"] == pytest.approx(30, rel=0.1)
    assert values["motion_dust_strength"] == pytest.approx(10, rel=0.1)


def test_the_motion_centre_leaves_never_and_always_in_place():
    # a spec saying "never slips" is not moved by a shift (motion_belief.shifted): the rest carry the mean
    d, _ = prior_fit.motion_centre(np.ones(2), np.array([0.0, 0.1]), np.array([0.0, 0.2]))
    assert d == pytest.approx(math.log(0.2 / 0.8) - math.log(0.1 / 0.9))
    assert prior_fit.motion_centre(np.ones(2), np.array([0.0, 1.0]), np.array([0.1, 0.9]))[0] == 0.0


def test_the_fit_reads_the_training_seeds_only(tmp_path, monkeypatch):
    pop = _population(tmp_path, {"experiment1_dynamic": 1})
    read = []
    real = DeliveryWorld.reset

    def recording(self, seed=0, noise_seed=None):
        read.append(seed)
        return real(self, seed, noise_seed)
    monkeypatch.setattr(DeliveryWorld, "reset", recording)
    prior_fit.fit(pop, 4, False)
    assert read == pop.training.episode_seeds[:4] and not set(read) & set(pop.test.episode_seeds)


def test_the_written_file_loads_with_its_provenance(tmp_path):
    pop = _population(tmp_path, {"experiment1_dynamic": 1})
    values, stale, n = prior_fit.fit(pop, 3, False)
    out = tmp_path / "fitted.toml"
    prior_fit.write(out, pop, values, stale, n, "etgoa prior fit --population pop.toml --out fitted.toml")
    prior = read_prior(out)
    assert prior.provenance["split"] == "training" and prior.provenance["seed"] == 11
    assert prior.provenance["episodes"] == 3 and len(prior.provenance["population_sha256"]) == 64
    assert prior.values["place_near_goals"] == pytest.approx(values["place_near_goals"], rel=1e-5)
    assert "fitted on" in prior.describe()


def test_the_unmapped_rate_fit_recovers_a_known_gamma_poisson():
    import numpy as np
    from etgoa.experiments.gamma_poisson import fit_counts
    rng = np.random.default_rng(2024)
    cells = 900
    lam = rng.gamma(0.5, 1.0 / 40.0, 3000)  # per cell: alpha0 0.5, beta0 40 cells (seeds 0-5 land within 6 %)
    pairs = [(1.0, int(n)) for n in rng.poisson(lam * cells)]
    alpha0, beta0, mean = fit_counts(pairs, cells)
    assert alpha0 == pytest.approx(0.5, rel=0.15) and beta0 == pytest.approx(40.0, rel=0.2)
    assert mean == pytest.approx(0.5 * cells / 40.0, rel=0.1)


def test_the_unmapped_prior_predicts_the_empty_worlds_of_a_population_that_is_mostly_empty():
    # five worlds in six bring no unmapped hazard and one brings 30: the prior the belief gets must say
    # "most likely none" about as often as the population does (moments said 0.51 for 0.83)
    from etgoa.experiments.gamma_poisson import p_zero
    t = prior_fit.Tally()
    t.unmapped = [(1.0, 0)] * 500 + [(1.0, 30)] * 100
    t.cells = [(1.0, 900)] * 300
    values, _ = prior_fit.estimate(t)
    beta0 = values["unmapped_strength"]
    alpha0 = values["unmapped_per_map"] / 900 * beta0  # as companion.map_belief reads them
    assert values["unmapped_per_map"] == pytest.approx(5.0)
    assert p_zero(alpha0, beta0, 900) == pytest.approx(5 / 6, abs=0.05)
    assert beta0 < 20  # worth fewer cells than one view: the first sightings or empty views overrule it


def test_the_refutation_weight_is_what_the_missions_shares_moved_say():
    """Missions whose share moved falls with the chart hazards lost as 2 r0 / (2 + w n) give w back; missions
    that bring back as much however much they lost give 0 (a refutation says nothing of moving there)."""
    r0 = 0.8
    n = np.arange(1, 121, dtype=float)
    falling = [(1.0, k, 2.0 * r0 / (2.0 + 0.05 * k)) for k in n]
    assert prior_fit.refutation_weight(falling, r0) == pytest.approx(0.05, rel=1e-3)
    flat = [(1.0, k, 0.9 if i % 2 else 0.8) for i, k in enumerate(n)]
    assert prior_fit.refutation_weight(flat, 0.85) == 0.0


def test_the_shipped_fit_writes_what_was_adopted_and_no_candidate_that_was_not(tmp_path):
    """`etgoa prior fit` leaves out the values of candidates that were not adopted (prior_fit.NOT_ADOPTED) and
    writes the structure a rule adopted (prior_fit.STRUCTURE) and the refutation weight, so the shipped file's
    own command gives it back; `--candidate NAME` writes a candidate's values."""
    from etgoa import cli

    pop = tmp_path / "pop.toml"
    pop.write_text('[training]\nseed = 11\nepisodes = 100\n[test]\nseed = 7001\nepisodes = 100\n\n'
                   '[[specs]]\nspec = "experiment1_dynamic"\nweight = 1\n')
    plain, cand = tmp_path / "plain.toml", tmp_path / "cand.toml"
    assert cli.main(["prior", "fit", "--population", str(pop), "--out", str(plain), "--episodes", "2",
                     "--no-progress"]) == 0
    assert cli.main(["prior", "fit", "--population", str(pop), "--out", str(cand), "--episodes", "2",
                     "--no-progress", "--candidate", "chart-states"]) == 0
    off = {f for names in prior_fit.NOT_ADOPTED.values() for f in names}
    written = read_prior(plain).values
    assert not off & set(written)
    assert {k: written[k] for k in prior_fit.STRUCTURE} == prior_fit.STRUCTURE == {"relocate_jointly": 1,
                                                                                   "unmapped_explained": 1}
    assert "relocate_refutation_weight" in written
    extra = set(read_prior(cand).values) - set(written)
    assert extra and extra <= off


def test_the_motion_mixture_is_written_only_as_a_candidate_and_reads_back(tmp_path):
    """`--candidate motion-mixture` writes the training truths as [[prior.motion_components]] (docs/experiments.md,
    candidate F), which read back as the belief's components; without it the file has none."""
    from etgoa import cli

    pop = tmp_path / "pop.toml"
    pop.write_text('[training]\nseed = 11\nepisodes = 100\n[test]\nseed = 7001\nepisodes = 100\n\n'
                   '[[specs]]\nspec = "experiment1_static"\nweight = 3\n\n'
                   '[[specs]]\nspec = "mismatch_truth_both"\nweight = 1\n')
    plain, cand = tmp_path / "plain.toml", tmp_path / "cand.toml"
    for out, extra in ((plain, []), (cand, ["--candidate", "motion-mixture"])):
        assert cli.main(["prior", "fit", "--population", str(pop), "--out", str(out), "--episodes", "2",
                         "--no-progress", *extra]) == 0
    assert "motion_components" not in read_prior(plain).values
    comps = read_prior(cand).values["motion_components"]
    assert [c[0] for c in comps] == pytest.approx([0.75, 0.25], abs=1e-6)
    assert comps[0][1:3] == (0.0, 0.0)
    assert comps[1][1] == pytest.approx(math.log(0.25 / 0.75) - math.log(0.1 / 0.9), rel=1e-5)

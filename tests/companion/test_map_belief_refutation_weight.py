"""`relocate_refutation_weight`: what a refutation counts against "moved rather than gone". Absent from a prior
file it is 1, the belief as before the field existed; 0 leaves P(moved) to the hazards found and the unseen share."""
import numpy as np
import pytest

from companion import rollout_kernel
from companion.map_belief import MapBelief, MapPrior
from mission_specs.model.hazards import CRATER, DUST
from mission_specs.priors import apply_prior, read_prior
from mission_specs.schema import Belief

FOV = 3.0
SIZE = (30, 30)
CLUSTER = [[x, y, 2.0, CRATER] for x in (4, 6, 8) for y in (4, 6)]  # one group of six, 2 cells apart


def _stale(**prior) -> MapBelief:
    """The cluster refuted where the map has it (6 refutations), two dust zones no map had found far away."""
    b = MapBelief(np.array(CLUSTER, float), FOV, SIZE, MapPrior(relocate=0.5, **prior))
    b.update(6, 5, [])
    b.update(25, 25, [np.array([25.0, 27.0, 2.0, DUST])] * 2)
    assert len(b.refuted_ids) == 6 and b.out_of_date
    return b


def _moved(r0: float, found: float, refutations: float, unseen_share: float) -> float:
    r = (2.0 * r0 + found) / (2.0 + found + refutations)
    return r * unseen_share / (r * unseen_share + 1.0 - r)


def test_a_prior_file_without_the_field_counts_each_refutation_once(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[prior]\nrelocate = 0.5\n[provenance]\nmethod = "hand-set"\nsource = "test"\n')
    belief = apply_prior(Belief(), read_prior(f))
    assert belief.relocate_refutation_weight == 1.0
    b = MapBelief(np.array(CLUSTER, float), FOV, SIZE, MapPrior.of(belief))
    b.update(6, 5, [])
    b.update(25, 25, [np.array([25.0, 27.0, 2.0, DUST])] * 2)
    U = float((~b.viewed).mean())
    # the rule before the field: r ~ Beta(2 r0 + S, 2 (1 - r0) + R), every refutation one observation
    assert b._relocation_inputs()[1] == _moved(0.5, 2.0, 6.0, U)
    same = _stale(relocate_refutation_weight=1.0)
    for compiled in (False, True) if rollout_kernel.AVAILABLE else (False,):
        s, t = b.sample(50, np.random.default_rng(3), compiled), same.sample(50, np.random.default_rng(3), compiled)
        assert all(np.array_equal(s.unmapped[k], t.unmapped[k]) for k in s.unmapped)


@pytest.mark.parametrize("compiled", [False, True])
def test_weight_zero_leaves_p_moved_to_the_hazards_found(compiled):
    if compiled and not rollout_kernel.AVAILABLE:
        pytest.skip("numba not installed")
    counted, neutral = _stale(), _stale(relocate_refutation_weight=0.0)
    U = float((~neutral.viewed).mean())
    assert neutral._relocation_inputs()[1] == pytest.approx(_moved(0.5, 2.0, 0.0, U), rel=1e-12)
    share = []
    for b in (counted, neutral):
        unmapped = {k: np.zeros((4000, *SIZE), np.int32) for k in (CRATER, DUST)}
        b._relocate(np.ones((4000, 0), bool), unmapped, np.random.default_rng(5), compiled)
        share.append((unmapped[CRATER].sum(axis=(1, 2)) > 0).mean())
    # P(moved) x (1 - 2 / 6): counted r = 3/10, about 0.17 of the maps; neutral r = 3/4, about 0.49
    # (4000 maps: sd of each share below 0.008)
    expect = [_moved(0.5, 2.0, R, U) * (1.0 - 2.0 / 6.0) for R in (6.0, 0.0)]
    assert share[0] == pytest.approx(expect[0], abs=0.04) and share[1] == pytest.approx(expect[1], abs=0.04)

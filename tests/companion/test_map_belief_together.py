"""`relocate_together`: one moved-or-gone draw per sample for all its lost groups (an event moves the clusters
it moves at once) instead of one per group, each group's marginal probability the same. Absent from a prior
file it is 0, the belief as before the field existed."""
import numpy as np
import pytest

from companion import rollout_kernel
from companion.map_belief import MapBelief, MapPrior
from mission_specs.model.hazards import CRATER, DUST
from mission_specs.priors import PriorError, apply_prior, read_prior
from mission_specs.schema import Belief

FOV = 2.0
SIZE = (40, 40)
# five single-hazard groups far apart: a moved one lands whole on its unseen target cell, so a sample's
# relocated count is the number of its groups that moved
LONERS = [[x, y, 1.0, CRATER] for x, y in ((5, 5), (20, 5), (35, 5), (5, 35), (35, 35))]
GROUPS = len(LONERS)
PATHS = [False, True] if rollout_kernel.AVAILABLE else [False]


def _stale(**prior) -> MapBelief:
    """The first loner refuted where the map has it, nothing found that no map had: P(moved) is the same for
    every group (no sightings to discount it)."""
    b = MapBelief(np.array(LONERS, float), FOV, SIZE, MapPrior(relocate=0.5, relocate_refutation_weight=0.0, **prior))
    b.update(5, 5, [])
    assert b.refuted_ids == [0] and b.out_of_date
    return b


def _moved_per_sample(b: MapBelief, compiled: bool, n: int = 4000, seed: int = 7) -> np.ndarray:
    """(n,) groups moved in each of n samples that drop every unseen loner (all five are lost)."""
    unmapped = {k: np.zeros((n, *SIZE), np.int32) for k in (CRATER, DUST)}
    b._relocate(np.zeros((n, len(b.prior_hazards)), bool), unmapped, np.random.default_rng(seed), compiled)
    return (unmapped[CRATER] + unmapped[DUST]).sum(axis=(1, 2))


@pytest.mark.parametrize("compiled", PATHS)
def test_together_a_sample_moves_all_its_lost_groups_or_none(compiled):
    apart, together = _moved_per_sample(_stale(), compiled), _moved_per_sample(_stale(relocate_together=1), compiled)
    p = _stale()._relocation_inputs()[1]  # P(moved | not found yet), about 0.49 here
    assert 0.4 < p < 0.6
    # apart: a sample with some but not all moved has probability 1 - p^5 - (1 - p)^5, about 0.94
    assert ((apart > 0) & (apart < GROUPS)).mean() > 0.85
    assert set(np.unique(together)) == {0, GROUPS}
    # the same marginal per group either way (4000 samples: sd of the share moved below 0.008)
    for share in (apart.mean() / GROUPS, together.mean() / GROUPS):
        assert share == pytest.approx(p, abs=0.04)


def test_a_prior_file_without_the_field_moves_each_group_on_its_own_draw(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[prior]\nrelocate = 0.5\nrelocate_refutation_weight = 0\n'
                 '[provenance]\nmethod = "hand-set"\nsource = "test"\n')
    belief = apply_prior(Belief(), read_prior(f))
    assert belief.relocate_together == 0
    absent = MapBelief(np.array(LONERS, float), FOV, SIZE, MapPrior.of(belief))
    absent.update(5, 5, [])
    for compiled in PATHS:  # the very draws of a belief that never heard of the field
        assert np.array_equal(_moved_per_sample(absent, compiled), _moved_per_sample(_stale(), compiled))
    f.write_text(f.read_text().replace("[provenance]", "relocate_together = 1\n[provenance]"))
    assert MapPrior.of(apply_prior(Belief(), read_prior(f))).relocate_together == 1


@pytest.mark.parametrize("field, value, message", [("relocate_together", "0.5", "expected a whole number"),
                                                    ("relocate_jointly", "2", ""),
                                                    ("unmapped_explained", "-1", "")])
def test_a_setting_other_than_0_or_1_is_one_line_naming_the_field(tmp_path, field, value, message):
    """The prior file's 0-or-1 switches of the relocation (this file's, test_map_belief_jointly.py's and
    test_map_belief_explained.py's)."""
    f = tmp_path / "p.toml"
    f.write_text(f'[prior]\n{field} = {value}\n[provenance]\nmethod = "hand-set"\nsource = "test"\n')
    with pytest.raises(PriorError, match=rf"p\.toml: prior\.{field}: {message}"):
        read_prior(f)

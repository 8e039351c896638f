"""`relocate_jointly`: a sample's lost groups that the a-priori map holds by one goal move as one rigid unit
(one moved-or-gone draw, one placement), a unit with a large group by a goal no other large group holds.
Absent from a prior file it is 0, the belief as before the field existed."""
import numpy as np
import pytest

from companion import rollout_kernel
from companion.map_belief import MapBelief, MapPrior
from mission_specs.model.hazards import CRATER, DUST
from mission_specs.priors import apply_prior, read_prior
from mission_specs.schema import Belief

FOV = 2.0
SIZE = (40, 40)
GOALS = np.array([[10.0, 10.0], [30.0, 30.0]])
# two clusters of five, one by each goal, and a dust stray of the first cluster further out (beyond group_link,
# nearer its goal than the other): integer centroids (cluster A alone, B alone, A with its stray), so a moved
# shape's shift is a whole number of cells and its hazards keep their offsets exactly after rounding
CLUSTER_A = [(9, 12), (10, 12), (11, 12), (10, 11), (10, 13)]
STRAY_A = (10, 18)
CLUSTER_B = [(29, 28), (30, 28), (31, 28), (30, 27), (30, 29)]
MAP = [[x, y, 1.0, CRATER] for x, y in CLUSTER_A] + [[*STRAY_A, 1.0, DUST]] + \
      [[x, y, 1.0, CRATER] for x, y in CLUSTER_B]
OFFSETS = np.array(CLUSTER_A) - np.array(STRAY_A)  # where cluster A's craters lie from its stray
PATHS = [False, True] if rollout_kernel.AVAILABLE else [False]


FOUND = (38.0, 2.0)  # a hazard no map had, in a far corner: the map is out of date, no landing cell is seen


def _stale(goals=GOALS, **prior) -> MapBelief:
    """A hazard found that no map had, far from the goals: every group may move, each with the same P(moved),
    by the goals."""
    b = MapBelief(np.array(MAP, float), FOV, SIZE, MapPrior(relocate=0.5, place_near_goals=1.0, place_uniform=0.0,
                                                            **prior), goals)
    b.update(*FOUND, np.array([[*FOUND, 1.0, CRATER]]))
    assert b.out_of_date and not b.refuted_ids
    return b


def _relocated(b: MapBelief, compiled: bool, n: int = 3000, seed: int = 7) -> dict:
    """Per kind, (n, W, H) moved hazards in n samples that drop every unseen group (all are lost)."""
    unmapped = {k: np.zeros((n, *SIZE), np.int32) for k in (CRATER, DUST)}
    b._relocate(np.zeros((n, len(b.prior_hazards)), bool), unmapped, np.random.default_rng(seed), compiled)
    return unmapped


def _stray_with_its_cluster(moved: dict, viewed: np.ndarray) -> tuple[float, float, int]:
    """(share of samples whose stray moved, share of those, among the ones whose cluster cells all lie on the
    grid unseen, with a crater on every cell of cluster A's shape at its offsets from the stray, how many)."""
    W, H = SIZE
    dust, craters = moved[DUST], moved[CRATER]
    n_with, n_checked = 0, 0
    for m in range(len(dust)):
        xs, ys = np.nonzero(dust[m])
        if len(xs) != 1:
            continue
        cells = OFFSETS + [xs[0], ys[0]]
        if ((cells < 0) | (cells >= [W, H])).any() or viewed[cells[:, 0], cells[:, 1]].any():
            continue
        n_checked += 1
        n_with += bool((craters[m][cells[:, 0], cells[:, 1]] > 0).all())
    return float((dust.sum(axis=(1, 2)) > 0).mean()), n_with / max(n_checked, 1), n_checked


@pytest.mark.parametrize("compiled", PATHS)
def test_jointly_a_stray_lands_at_its_offset_from_its_moved_cluster(compiled):
    apart, jointly = _stale(), _stale(relocate_jointly=1)
    # P(moved | not found yet), less the share the one sighting may already be: about 0.6 here
    p = apart._relocation_inputs()[1] * (1.0 - 1.0 / len(MAP))
    assert 0.5 < p < 0.7
    moved_apart, share_apart, n_apart = _stray_with_its_cluster(_relocated(apart, compiled), apart.viewed)
    moved_jointly, share_jointly, n_jointly = _stray_with_its_cluster(_relocated(jointly, compiled), jointly.viewed)
    assert n_apart > 300 and n_jointly > 300  # there is something to compare
    assert share_jointly == 1.0  # every moved stray came with its cluster, in the map's shape
    assert share_apart < 0.2  # on its own draw it seldom lands there
    # one draw per unit: each group still moves with the sample's P(moved) (3000 samples: sd below 0.01)
    for share in (moved_apart, moved_jointly):
        assert share == pytest.approx(p, abs=0.04)


@pytest.mark.parametrize("compiled", PATHS)
def test_jointly_moved_clusters_land_by_goals_of_their_own(compiled):
    """Both clusters moved: the unit of A (with its stray) and B lie by different goals in every sample."""
    moved = _relocated(_stale(relocate_jointly=1), compiled)
    xy = np.stack(np.meshgrid(np.arange(SIZE[0]), np.arange(SIZE[1]), indexing="ij"), -1).reshape(-1, 2)
    nearest = ((xy[:, None, :] - GOALS[None]) ** 2).sum(-1).argmin(axis=1)
    craters = moved[CRATER].reshape(len(moved[CRATER]), -1)
    both = craters.sum(axis=1) >= 9  # both clusters moved (a hazard or two may fall on seen cells or off the grid)
    assert both.sum() > 300
    by_goal = np.stack([craters[:, nearest == a].sum(axis=1) for a in range(len(GOALS))], 1)[both]
    # near-goals placement at the map's spread puts most of a cluster in its goal's half; both halves hold craters
    assert (by_goal.min(axis=1) > 0).mean() > 0.9


@pytest.mark.parametrize("compiled", PATHS)
def test_without_goals_jointly_moves_each_group_on_its_own(compiled):
    """No anchors: nothing ties the groups together, so the draws are those of the setting off."""
    none = np.zeros((0, 2))
    a = _relocated(_stale(none), compiled)
    b = _relocated(_stale(none, relocate_jointly=1), compiled)
    assert all(np.array_equal(a[k], b[k]) for k in (CRATER, DUST))


def test_a_prior_file_without_the_field_places_each_group_on_its_own(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[prior]\nrelocate = 0.5\nrelocate_refutation_weight = 0\n'
                 '[provenance]\nmethod = "hand-set"\nsource = "test"\n')
    belief = apply_prior(Belief(), read_prior(f))
    assert belief.relocate_jointly == 0 and MapPrior.of(belief).relocate_jointly == 0
    f.write_text(f.read_text().replace("[provenance]", "relocate_jointly = 1\n[provenance]"))
    assert MapPrior.of(apply_prior(Belief(), read_prior(f))).relocate_jointly == 1


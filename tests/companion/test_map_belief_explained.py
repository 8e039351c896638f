"""`unmapped_explained`: while the belief relocates, the sightings no map had that the a-priori hazards missing in
every sample account for are left out of the unmapped-hazard rate (N(c), the whole view's g and the kinds' shares
count each sighting at the share 1 - min(S, L) / S, L the refuted hazards plus the unseen rest of the groups found
changed). Absent from a prior file it is 0, the rate as before the field existed; both paths read the one rate."""
import numpy as np
import pytest

from companion import rollout_kernel
from companion.map_belief import KINDS, MapBelief, MapPrior
from mission_specs.model.hazards import CRATER, DUST
from mission_specs.priors import apply_prior, read_prior
from mission_specs.schema import Belief

FOV = 2.0
SIZE = (40, 40)
GOALS = np.array([[10.0, 10.0], [30.0, 30.0]])
CLUSTER_A = [(9, 12), (10, 12), (11, 12), (10, 11), (10, 13)]
CLUSTER_B = [(29, 28), (30, 28), (31, 28), (30, 27), (30, 29)]
MAP = [[x, y, 1.0, CRATER] for x, y in CLUSTER_A + CLUSTER_B]
# from (10, 9) two of cluster A's craters are in view ((10, 11), (10, 12): reach r + fov = 3) and none reported:
# two refuted, the other three of the group unseen and lost in every sample, so L = 5
REFUTE_FROM = (10.0, 9.0)
L_MISSING = 5
# hazards no map had, in a far corner: 6 craters and 2 dust zones, all within `unmapped_radius` of (35, 4)
FOUND = [(33, 3, CRATER), (34, 3, CRATER), (35, 3, CRATER), (36, 3, CRATER), (33, 5, CRATER), (34, 5, CRATER),
         (36, 5, DUST), (37, 5, DUST)]


def _belief(explained: int, refute: bool = True, found=FOUND, **prior) -> MapBelief:
    prior = dict(dict(relocate=0.5, unmapped_per_map=2.0, place_near_goals=1.0, place_uniform=0.0), **prior)
    b = MapBelief(np.array(MAP, float), FOV, SIZE, MapPrior(unmapped_explained=explained, **prior), GOALS)
    if refute:
        b.update(*REFUTE_FROM, [])
    b.update(35.0, 4.0, np.array([[x, y, 1.0, k] for x, y, k in found], float).reshape(-1, 4))
    return b


def _formula(b: MapBelief, f: float, kind: int) -> tuple:
    """`MapBelief.rate`'s Gamma (shape, rate) with every sighting counted at the share f, from the raw sightings:
    N(c) within `unmapped_radius` (7) of each cell and g = S / cells seen, counted here cell by cell."""
    W, H = SIZE
    xs, ys = np.meshgrid(np.arange(W), np.arange(H), indexing="ij")
    seen = {k: b.unmapped_seen[k] for k in KINDS}
    both = seen[CRATER] + seen[DUST]
    n, v = np.zeros(SIZE), np.zeros(SIZE)
    for x in range(W):
        for y in range(H):
            near = np.hypot(xs - x, ys - y) <= 7.0
            n[x, y], v[x, y] = both[near].sum(), b.viewed[near].sum()
    kappa = min(b.global_weight, float(b.viewed.sum()))
    g = both.sum() / b.viewed.sum()
    share = (1.0 + f * seen[kind].sum()) / (2.0 + f * both.sum())
    return share * (2.0 * b.alpha0 + f * n + kappa * f * g), b.beta0 + v + kappa


def _same_rates(a: MapBelief, b: MapBelief) -> bool:
    return all(np.array_equal(a.rate(k)[0], b.rate(k)[0]) and np.array_equal(a.rate(k)[1], b.rate(k)[1])
               for k in KINDS)


def test_with_the_field_the_rate_counts_the_sightings_the_missing_hazards_do_not_explain():
    b = _belief(1)
    assert len(b.refuted_ids) == 2 and int(b._groups()[2].sum()) == L_MISSING - 2 and b._relocating
    S = len(FOUND)
    assert b._unexplained() == pytest.approx(1.0 - L_MISSING / S)  # 3 of the 8 sightings still count
    for k in KINDS:
        shape, rate = b.rate(k)
        want_shape, want_rate = _formula(b, 3.0 / 8.0, k)
        assert np.allclose(shape, want_shape, rtol=1e-12, atol=0) and np.allclose(rate, want_rate, rtol=1e-12, atol=0)
    # where the sightings are: all eight within the radius, counted as three
    n, _, g = b._smoothed()
    assert n[35, 4] == pytest.approx(3.0) and g == pytest.approx(3.0 / b.viewed.sum())
    # the evidence of moving is the sightings', all of them: P(moved) as without the field
    assert b._relocation_inputs()[1:3] == _belief(0)._relocation_inputs()[1:3]


def test_without_the_field_every_sighting_counts_as_before():
    b = _belief(0)
    assert b._unexplained() == 1.0
    for k in KINDS:
        shape, rate = b.rate(k)
        want_shape, want_rate = _formula(b, 1.0, k)
        assert np.allclose(shape, want_shape, rtol=1e-12, atol=0) and np.array_equal(rate, want_rate)


def test_sightings_the_missing_hazards_can_all_be_leave_the_prior_rate():
    """S <= L: every sighting may be a moved hazard found; the rate is the prior's, less the cells seen empty."""
    b = _belief(1, found=FOUND[:4])
    assert b._unexplained() == 0.0
    for k in KINDS:
        shape, rate = b.rate(k)
        assert np.all(shape == b.alpha0)  # pi_k = 1/2 of 2 alpha0: Gamma(alpha0, ...) per kind
        assert np.array_equal(rate, _belief(0, found=FOUND[:4]).rate(k)[1])


@pytest.mark.parametrize("case", ["nothing of the map missing", "never relocates"])
def test_with_nothing_to_explain_them_the_rate_is_todays_to_the_bit(case):
    """Sightings alone (nothing refuted: random_spawns' case) or `relocate` 0 (no group ever moves)."""
    kw = dict(refute=False) if case == "nothing of the map missing" else dict(relocate=0.0)
    one, zero = _belief(1, **kw), _belief(0, **kw)
    assert one._unexplained() == 1.0 and _same_rates(one, zero)


def test_in_hazard_units_only_the_refuted_hazards_are_missing_in_every_sample():
    b = _belief(1, change_unit="hazard")
    assert b._unexplained() == pytest.approx(1.0 - 2.0 / len(FOUND))


def test_the_share_follows_the_version():
    b = _belief(1)
    assert b._unexplained() == pytest.approx(3.0 / 8.0)
    b.update(20.0, 37.0, np.array([[20.0, 37.0, 1.0, CRATER], [21.0, 37.0, 1.0, CRATER]]))
    assert b._unexplained() == pytest.approx(1.0 - 5.0 / 10.0)
    n, _, _ = b._smoothed()
    assert n[20, 37] == pytest.approx(0.5 * 2) and n[35, 4] == pytest.approx(0.5 * 8)


@pytest.mark.skipif(not rollout_kernel.AVAILABLE, reason="numba missing")
@pytest.mark.parametrize("explained", [0, 1])
def test_the_compiled_plan_reads_the_same_rate(explained):
    """`belief_kernel.rate_tables` (the compiled path's rates) gives `MapBelief.rate`'s doubles (the numpy path's)
    at the unseen cells, with the share strictly between 0 and 1 (test_belief_kernel.py: at 0)."""
    b = _belief(explained)
    assert b._unexplained() == pytest.approx(3.0 / 8.0 if explained else 1.0)
    p = b._table_plan()
    cells = np.flatnonzero(~b.viewed.reshape(-1))
    for k in KINDS:
        shape, rate = (a.reshape(-1)[cells] for a in b.rate(k))
        assert np.array_equal(p.shape[k], shape) and np.array_equal(p.rate[k], rate), k


def test_a_prior_file_without_the_field_counts_every_sighting(tmp_path):
    f = tmp_path / "p.toml"
    f.write_text('[prior]\nrelocate = 0.5\n[provenance]\nmethod = "hand-set"\nsource = "test"\n')
    belief = apply_prior(Belief(), read_prior(f))
    assert belief.unmapped_explained == 0 and MapPrior.of(belief).unmapped_explained == 0
    f.write_text(f.read_text().replace("[provenance]", "unmapped_explained = 1\n[provenance]"))
    assert MapPrior.of(apply_prior(Belief(), read_prior(f))).unmapped_explained == 1

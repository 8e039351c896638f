"""The compiled relocation (companion.map_kernel.relocated) moves the same groups to the same places, in
distribution, as MapBelief._relocate's numpy loop: many samples of one out-of-date belief, both paths
on the same kept/missing draws, their moved-hazard counts and where they land compared. The same
comparison tells the goals placement from the sightings one, so it would see a changed rule."""
import dataclasses

import numpy as np
import pytest

from companion import rollout_kernel
from companion.map_belief import MapBelief, MapPrior
from mission_specs import load_spec
from mission_specs.model.chart import a_priori_map
from mission_specs.model.agent_view import AgentView
from tests.support import ROOT

pytestmark = pytest.mark.skipif(not rollout_kernel.AVAILABLE, reason="numba not installed")
M = 12000  # samples per path
BLOCK = 10  # cells a side of the blocks where landings are counted
Z_MAX = 4.5  # equal distributions: P(any of 26 |z| > 4.5) < 1e-3; the draws are seeded, so no flake


PLACEMENTS = {"goals": (1.0, 0.0, 0.0), "sightings": (0.0, 1.0, 0.0), "uniform": (0.0, 0.0, 1.0),
              "mixture": (0.5, 0.3, 0.2)}


def _stale_belief(placement: str, together: int = 0, jointly: int = 0) -> MapBelief:
    """experiment1_dynamic's map for one seed, a cluster refuted where it should be and a hazard no map
    had found elsewhere: every sample has groups to move."""
    spec = load_spec(ROOT / "mission_specs" / "experiment1_dynamic.toml")
    view = AgentView.of(spec)
    w = PLACEMENTS[placement]
    spec_belief = dataclasses.replace(view.belief, place_near_goals=w[0], place_near_sightings=w[1], place_uniform=w[2],
                                      relocate_together=together, relocate_jointly=jointly)
    b = MapBelief(a_priori_map(spec, 3), view.vehicle.fov_radius, (view.world.width, view.world.height),
                  MapPrior.of(spec_belief), view.goal_table.xy)
    hx, hy = b.prior_hazards[0, :2]
    b.update(hx, hy, [])
    b.update(5.0, 5.0, np.array([[6.0, 5.0, 2.0, 0.0]]))
    assert b.out_of_date and b.refuted_ids
    return b


def _landings(b: MapBelief, compiled: bool, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(moved hazards per sample (M,), landings per sample and block (M, blocks)) over M samples of one
    set of kept/missing draws. Hazards move a group at a time, so the sample, not the hazard, is the
    independent unit every comparison below counts in."""
    prior_in = np.random.default_rng(11).random((M, len(b.prior_hazards))) < 0.5
    W, H = b.size
    unmapped = {k: np.zeros((M, W, H), np.int32) for k in (0, 1)}
    b._relocate(prior_in, unmapped, np.random.default_rng(seed), compiled)
    total = unmapped[0] + unmapped[1]
    blocks = total.reshape(M, W // BLOCK, BLOCK, H // BLOCK, BLOCK).sum(axis=(2, 4)).reshape(M, -1)
    return total.sum(axis=(1, 2)), blocks


def _z(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per column, the two-sample z of the means (samples independent); 0 where neither varies."""
    se = np.sqrt(a.var(axis=0) / len(a) + b.var(axis=0) / len(b))
    return np.where(se > 0, (a.mean(axis=0) - b.mean(axis=0)) / np.where(se > 0, se, 1.0), 0.0)


@pytest.mark.parametrize("near", sorted(PLACEMENTS))
def test_compiled_relocation_moves_as_many_to_the_same_places(near):
    b = _stale_belief(near)
    n_np, where_np = _landings(b, False, 1)
    n_c, where_c = _landings(b, True, 2)
    assert n_np.mean() > 0.5 and (n_np > 0).mean() > 0.1  # there is something to compare
    assert abs(_z(n_np[:, None], n_c[:, None])[0]) < Z_MAX
    z = _z(where_np, where_c)  # per block of the grid
    assert np.abs(z).max() < Z_MAX, np.round(z.reshape(5, 5), 1)


def _reversed_placement(args):
    for i in (8, 9, 10):  # cdf_anchor (per goal), cdf_goals, cdf_sight: the unseen cells' weights in reverse order
        inc = np.diff(np.asarray(args[i], float), prepend=0.0, axis=-1)
        args[i] = np.cumsum(inc[..., ::-1], axis=-1)


def _moves_more_often(args):
    args[15] = min(1.0, 1.5 * args[15])  # P(moved | not found yet)


def _other_weights(args):
    args[11] = np.array([0.0, 0.3, 0.7])  # the near-goals component's weight given to the uniform one


@pytest.mark.parametrize("near, alter", [("goals", _reversed_placement), ("goals", _moves_more_often),
                                         ("sightings", _moves_more_often), ("mixture", _other_weights)])
def test_the_comparison_fails_when_the_compiled_rule_is_altered(near, alter, monkeypatch):
    """The compiled kernel fed a placement turned around, or moving groups half again as often: the
    same comparisons must see it (the sightings placement is too even for reversing to show)."""
    from companion import map_kernel

    real = map_kernel.relocated

    def altered(*args):
        args = list(args)
        alter(args)
        return real(*args)
    b = _stale_belief(near)
    n_np, where_np = _landings(b, False, 1)
    monkeypatch.setattr(map_kernel, "relocated", altered)
    n_c, where_c = _landings(b, True, 2)
    # the test above would fail
    assert max(abs(_z(n_np[:, None], n_c[:, None])[0]), np.abs(_z(where_np, where_c)).max()) > Z_MAX


def _together_z(b: MapBelief, alter=None, monkeypatch=None) -> float:
    """The largest |z| between the paths over: moved hazards per sample, the share of samples moving none
    (where one draw per sample and one per group differ at equal means), landings per block."""
    from companion import map_kernel

    n_np, where_np = _landings(b, False, 1)
    if alter is not None:
        real = map_kernel.relocated
        monkeypatch.setattr(map_kernel, "relocated", lambda *args: real(*alter(list(args))))
    n_c, where_c = _landings(b, True, 2)
    assert (n_np > 0).mean() > 0.02  # there is something to compare (P(moved) is low on this map)
    counts = _z(np.stack([n_np, n_np == 0], 1).astype(float), np.stack([n_c, n_c == 0], 1).astype(float))
    return float(max(np.abs(counts).max(), np.abs(_z(where_np, where_c)).max()))


@pytest.mark.parametrize("near", ["goals", "mixture"])
def test_compiled_relocation_moves_the_groups_together_as_the_numpy_one(near):
    assert _together_z(_stale_belief(near, together=1)) < Z_MAX


def _apart(args):
    args[18] = False  # `relocate_together` ignored: a draw per group
    return args


def test_the_together_comparison_fails_when_the_compiled_path_ignores_the_setting(monkeypatch):
    assert _together_z(_stale_belief("mixture", together=1), _apart, monkeypatch) > Z_MAX


@pytest.mark.parametrize("placement", ["goals", "mixture"])
def test_the_compiled_placement_sums_are_numpys_doubles(placement):
    """`_relocation_inputs` on the compiled path (its sums from `map_kernel.placement_cdfs`, the rates from the
    table plan) gives every array numpy's expressions give, to the bit: the draws bisect these sums."""
    b = _stale_belief(placement)
    ref = b._relocation_inputs()
    b._reloc_key = None
    fast = b._relocation_inputs(b._table_plan())
    assert len(ref) == len(fast)
    for i, (x, y) in enumerate(zip(ref, fast)):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y), i
        else:
            assert x == y, i


@pytest.mark.parametrize("anchors", [1, 2, 3, 4])
def test_placement_sums_follow_numpys_order_for_any_number_of_anchors(anchors):
    """numpy sums one anchor's gathered row pairwise and several anchors' (a column-major gather) in order:
    the kernel follows both, so on random masses every sum is the same double."""
    from companion.map_kernel import placement_cdfs

    rng = np.random.default_rng(anchors)
    for _ in range(40):
        C = int(rng.integers(1, 3000))
        U = int(rng.integers(1, C + 1))
        pa = rng.random((anchors, C)) * rng.random() ** 3
        unseen = np.sort(rng.choice(C, U, replace=False))
        shape, rate = rng.random((2, U)) * 3.0, rng.random((2, U)) + 0.1
        mass, cdf_goals, cdf_anchor, cdf_sight = placement_cdfs(pa, unseen, shape, rate)
        p = pa[:, unseen]
        assert np.array_equal(mass, p.sum(axis=1))
        assert np.array_equal(cdf_goals, np.cumsum(p.sum(axis=0)))
        assert np.array_equal(cdf_anchor, np.cumsum(p, axis=1))
        assert np.array_equal(cdf_sight, np.cumsum(shape[0] / rate[0] + shape[1] / rate[1]))


def _jointly_z(b: MapBelief, alter=None, monkeypatch=None) -> float:
    """The largest |z| between the paths over: moved hazards per sample, the share moving none, the blocks a
    sample's moved hazards fall in (fewer when the groups by one goal move as one shape), landings per block."""
    from companion import map_kernel

    n_np, where_np = _landings(b, False, 1)
    if alter is not None:
        real = map_kernel.relocated
        monkeypatch.setattr(map_kernel, "relocated", lambda *args: real(*alter(list(args))))
    n_c, where_c = _landings(b, True, 2)
    assert (n_np > 0).mean() > 0.02
    stats = [np.stack([n, n == 0, (w > 0).sum(axis=1)], 1).astype(float) for n, w in ((n_np, where_np), (n_c, where_c))]
    return float(max(np.abs(_z(*stats)).max(), np.abs(_z(where_np, where_c)).max()))


@pytest.mark.parametrize("near", ["goals", "mixture"])
def test_compiled_relocation_moves_the_groups_by_one_goal_jointly_as_the_numpy_one(near):
    assert _jointly_z(_stale_belief(near, jointly=1)) < Z_MAX


def _each_on_its_own(args):
    args[19] = np.arange(len(args[19]))  # `relocate_jointly` ignored: every group its own unit
    return args


def test_the_jointly_comparison_fails_when_the_compiled_path_ignores_the_setting(monkeypatch):
    assert _jointly_z(_stale_belief("goals", jointly=1), _each_on_its_own, monkeypatch) > Z_MAX

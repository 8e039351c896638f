"""The map belief's counts near each cell (sightings no map had, cells seen), kept up step by step, equal the
whole convolution made afresh at every version, exactly, over a walk that views a few cells a step, jumps,
reports hazards the map lacks (some twice on one cell), and goes blind in dust."""
import numpy as np

from companion import map_belief
from companion.map_belief import MapBelief, MapPrior, _convolve_same

from mission_specs.model.hazards import CRATER, DUST


def _afresh(b: MapBelief):
    seen = b.unmapped_seen[CRATER] + b.unmapped_seen[DUST]
    n = np.maximum(np.rint(_convolve_same(seen, b.kernel)), 0)
    v = np.maximum(np.rint(_convolve_same(b.viewed.astype(float), b.kernel)), 0)
    return n, v


def _walk(seed: int, size=(40, 30)):
    """The belief after a random walk, each version's counts checked against the whole convolution."""
    rng = np.random.default_rng(seed)
    prior = np.array([[8.0, 8.0, 2.0, 0.0], [30.0, 20.0, 3.0, 1.0]])
    b = MapBelief(prior, 3.0, size, MapPrior(unmapped_radius=5.0))
    x, y = 2.0, 2.0
    for step in range(120):
        if step % 40 == 39:  # a jump: many new cells at once
            x, y = rng.uniform(0, size[0]), rng.uniform(0, size[1])
        else:
            x = float(np.clip(x + rng.integers(-1, 2), 0, size[0] - 1))
            y = float(np.clip(y + rng.integers(-1, 2), 0, size[1] - 1))
        det = []
        if rng.random() < 0.3:  # hazards no map had, near the rover, now and then two on one cell
            cx, cy = np.clip(np.rint([x + rng.integers(-3, 4), y + rng.integers(-3, 4)]), 0, [size[0] - 1, size[1] - 1])
            det = [[cx, cy, 2.0, float(rng.integers(0, 2))]] * int(rng.integers(1, 3))
        if b.update(x, y, np.array(det).reshape(-1, 4), blind=bool(rng.random() < 0.1)):
            n, v, g = b._smoothed()
            n_ref, v_ref = _afresh(b)
            assert np.array_equal(n, n_ref) and np.array_equal(v, v_ref), step
    return b


def test_the_counts_kept_up_are_the_convolution_afresh(monkeypatch):
    calls = []
    real = map_belief._convolve_same
    monkeypatch.setattr(map_belief, "_convolve_same", lambda *a: calls.append(1) or real(*a))
    for seed in range(3):
        calls.clear()
        b = _walk(seed)
        assert b.unmapped_seen[CRATER].sum() + b.unmapped_seen[DUST].sum() > 0
        # most versions were kept up, not convolved afresh: the test would not see a wrong increment otherwise
        assert len(calls) < 0.25 * 2 * b.version, (len(calls), b.version)

"""The reported probability's recalibration (mission_specs/recalibration.py, etgoa/experiments/recalibration_fit.py):
the fit recovers a known bias, every map is strictly increasing, absent it reports the raw probability to the bit,
and with it every decision and delivery of an episode is the same (only the reported probability differs)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import mission_specs
from etgoa.experiments import in_mission, inprocess_transport, recalibration_fit as rf
from mission_specs import load_spec
from mission_specs.recalibration import CellMap, Recalibration, Seen, apply_map, reported_probability

SEEDS = range(2000, 2004)  # episode seeds of no reported run


def _synthetic(n, shift, slope, seed, refuted=True, at=15):
    """Records whose raw p are biased: the truth is sigmoid(shift + slope logit p)."""
    rng = np.random.default_rng(seed)
    x = rng.normal(1.5, 1.2, n)
    p = 1 / (1 + np.exp(-x))
    truth = 1 / (1 + np.exp(-(shift + slope * x)))
    y = rng.random(n) < truth
    return [{"spec": "s", "episode": i, "at": at, "predicted": float(pi), "delivered": bool(yi), "refuted": refuted,
             "unmapped_seen": False, "dust_steps": 0} for i, (pi, yi) in enumerate(zip(p, y))]


def test_the_fit_recovers_a_known_bias():
    recs = _synthetic(20000, -0.6, 0.7, 1)
    recal = rf.fit(recs, np.ones(len(recs)))
    (c,) = recal.cells
    assert (c.refuted, c.unmapped_seen, c.dust_seen, c.step_from, c.n) == (True, False, False, 10, 20000)
    assert abs(c.shift + 0.6) < 0.08 and abs(c.slope - 0.7) < 0.05, (c.shift, c.slope)


def test_the_fit_stays_near_identity_on_calibrated_records():
    recs = _synthetic(20000, 0.0, 1.0, 2)
    (c,) = rf.fit(recs, np.ones(len(recs))).cells
    assert abs(c.shift) < 0.06 and abs(c.slope - 1) < 0.04, (c.shift, c.slope)


def test_a_few_records_keep_nearly_the_raw_probability():
    """The shrinkage toward identity: on 20 records the map moves well short of their own maximum likelihood."""
    few = _synthetic(20, -1.5, 0.5, 3)
    (shrunk,) = rf.fit(few, np.ones(20)).cells
    (free,) = rf.fit(few, np.ones(20), sigma_shift=1e6, sigma_log_slope=1e6).cells
    moved = lambda c: np.mean([abs(apply_map(c, r["predicted"], 0.0005) - r["predicted"]) for r in few])
    assert 0 < moved(shrunk) < 0.7 * moved(free), (shrunk, free)


def test_every_map_is_strictly_increasing():
    recs = _synthetic(3000, -2.0, 0.2, 4) + _synthetic(3000, 1.0, 3.0, 5, refuted=False, at=35)
    recal = rf.fit(recs, np.ones(len(recs)))
    p = np.concatenate([[0.0, 1e-6], np.linspace(0.0005, 0.9995, 999), [1 - 1e-6, 1.0]])
    for c in recal.cells:
        assert c.slope > 0
        q = [apply_map(c, v, recal.eps) for v in p[2:-2]]  # inside the clip: strictly increasing
        assert all(b > a for a, b in zip(q, q[1:])), c
        q_all = [apply_map(c, v, recal.eps) for v in p]  # outside it: constant, never decreasing
        assert all(b >= a for a, b in zip(q_all, q_all[1:])), c


def test_absent_or_unknown_cell_reports_the_raw_probability():
    seen = Seen(True, False, False, 15)
    for p in (0.0, 0.3141592653589793, 1.0):
        assert reported_probability(None, p, seen) == p
        empty = Recalibration(0.0005, (10, 20, 30), ())
        assert reported_probability(empty, p, seen) == p
        other = Recalibration(0.0005, (10, 20, 30), (CellMap(False, False, False, 10, -1.0, 0.5),))
        assert reported_probability(other, p, seen) == p
        assert reported_probability(other, p, Seen(None, None, False, 15)) == p  # a belief with no such account


def _all_cells(shift=-0.8, slope=0.6) -> Recalibration:
    """A strong map in every cell: whatever the agent saw, what it reports moves."""
    cells = tuple(CellMap(r, u, d, s, shift, slope) for r in (False, True) for u in (False, True)
                  for d in (False, True) for s in (0, 10, 20, 30))
    return Recalibration(0.0005, (10, 20, 30), cells, (("split", "training"),))


@pytest.mark.parametrize("name", ["experiment1_dynamic", "mismatch_truth_both", "random_spawns"])
@pytest.mark.parametrize("shift, slope", [(-0.8, 0.6), (2.0, 0.5)])  # down, and up: the outlook's alternative rises
def test_decisions_and_deliveries_are_unchanged_by_the_map(name, shift, slope):
    shipped = load_spec(mission_specs.resolve(name))
    spec = replace(shipped, belief=replace(shipped.belief, recalibration=None))  # the raw probabilities
    mapped = replace(spec, belief=replace(spec.belief, recalibration=_all_cells(shift, slope)))
    moved = 0
    for seed in SEEDS:
        a = in_mission.run(spec, "at=0,15,25,35", seed)
        b = in_mission.run(mapped, "at=0,15,25,35", seed)
        assert a["ended_before"] == b["ended_before"]
        assert len(a["records"]) == len(b["records"])
        # rc: the offline map of the raw run's records (what the cross-fit reports) equals the run with the map;
        # `received` differs, the view carrying the map
        for ra, rb, rc in zip(a["records"], b["records"], rf.applied(a["records"], mapped.belief.recalibration)):
            keep = {k: v for k, v in ra.items() if k not in ("predicted", "received")}
            assert keep == {k: v for k, v in rb.items() if k not in ("predicted", "received")}
            assert rb["raw_predicted"] == ra["predicted"] and rc["predicted"] == rb["predicted"]
            moved += rb["predicted"] != ra["predicted"]
        ea, eb = inprocess_transport.run(spec, "etgoa", seed), inprocess_transport.run(mapped, "etgoa", seed)
        strip = lambda e: {k: v for k, v in e.items()  # timings aside
                           if k not in ("records", "initial_success_probability") and not k.endswith("_ms")}
        assert strip(ea) == strip(eb)
        assert [(r["step"], r["trigger"], r["goal"], r["confidence"]) for r in ea["records"]] == \
               [(r["step"], r["trigger"], r["goal"], r["confidence"]) for r in eb["records"]]
    assert moved > 0  # the map did act on what was reported


def _results(tmp_path, split="training"):
    import json
    recs = _synthetic(3000, -0.6, 0.7, 6) + _synthetic(3000, 0.3, 1.2, 7, refuted=False, at=35)
    res = {"population": "mission_specs/populations/shipped.toml", "split": split, "seed": 11, "episodes": 3000,
           "at": [15, 35], "weights": {"s": 1.0}, "records": recs, "command": "etgoa experiment calibration ..."}
    p = tmp_path / "results.json"
    p.write_text(json.dumps(res))
    return p, recs


def test_the_command_writes_the_fit_into_the_prior_file(tmp_path):
    from etgoa import cli
    from mission_specs.priors import read_prior
    src, recs = _results(tmp_path)
    out = tmp_path / "p.toml"
    assert cli.main(["prior", "recalibrate", "--records", str(src), "--prior", "shipped", "--out", str(out)]) == 0
    recal = read_prior(out).values["recalibration"]
    assert [(c.refuted, c.step_from) for c in recal.cells] == \
        [(False, 30), (True, 10)]
    assert recal.cells == rf.fit(recs, np.full(len(recs), 1.0 / 3000)).cells  # the run's weights: pi_s / N_s
    prov = dict(recal.provenance)
    assert prov["split"] == "training" and prov["seed"] == 11 and prov["command"].startswith("etgoa prior recalibrate")


def test_the_command_refuses_a_test_split(tmp_path, capsys):
    from etgoa import cli
    src, _ = _results(tmp_path, "test")
    assert cli.main(["prior", "recalibrate", "--records", str(src), "--out", str(tmp_path / "p.toml")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"{src}: split: a recalibration is fitted on the training split" in err

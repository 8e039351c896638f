"""A prior file's [prior.recalibration] (mission_specs/priors.py): written by the fit, read back equal, carried to
the spec's belief; absent, the belief holds none; every problem one line naming the file and the field."""
import re

import numpy as np
import pytest

from etgoa.experiments import recalibration_fit as rf
from mission_specs import load_spec
from mission_specs.priors import PRIORS_DIR, PriorError, read_prior, with_prior
from tests.support import DYNAMIC

PROV = {"population": "mission_specs/populations/shipped.toml", "split": "training", "seed": 11, "episodes": 8,
        "date": "2026-12-24T00:00:00Z", "command": "etgoa prior recalibrate --records r.json --out x.toml",
        "at": [0, 15, 25, 35]}


def _recal():
    rng = np.random.default_rng(0)
    recs = [{"spec": "s", "episode": i, "at": int(rng.choice([0, 15, 25, 35])), "predicted": float(rng.random()),
             "delivered": bool(rng.random() < 0.7), "refuted": bool(rng.random() < 0.3),
             "unmapped_seen": bool(rng.random() < 0.5), "dust_steps": int(rng.integers(0, 3))} for i in range(400)]
    return rf.fit(recs, np.ones(len(recs)), provenance=PROV)


def test_the_table_round_trips_through_the_prior_file(tmp_path):
    recal = _recal()
    assert len(recal.cells) > 8
    text = rf.with_table((PRIORS_DIR / "shipped.toml").read_text(), recal)
    p = tmp_path / "p.toml"
    p.write_text(text)
    assert read_prior(p).values["recalibration"] == recal
    # written again over itself: one table, the new one
    again = rf.with_table(text, rf.fit([], np.ones(0), provenance=PROV))
    assert again.count("[prior.recalibration]") == 1 and "[[prior.recalibration.cells]]" not in again
    spec = with_prior(load_spec(DYNAMIC), p)
    assert spec.belief.recalibration == recal
    # the rest of the prior is the shipped file's
    rest = lambda prior: {k: v for k, v in prior.values.items() if k != "recalibration"}
    assert rest(read_prior(p)) == rest(read_prior("shipped"))


def test_absent_the_belief_holds_none():
    assert "recalibration" not in read_prior("hand_set").values
    assert with_prior(load_spec(DYNAMIC), "hand_set").belief.recalibration is None
    assert load_spec(DYNAMIC).belief.recalibration == read_prior("shipped").values.get("recalibration")


HEAD = '[prior]\nprior_trust = 0.8\n[provenance]\nmethod = "hand-set"\nsource = "a test"\n'
TABLE = """[prior.recalibration]
eps = 0.0005
step_edges = [10, 20, 30]
[[prior.recalibration.cells]]
refuted = true
unmapped_seen = false
dust_seen = false
step_from = 10
shift = -0.3
slope = 0.8
[prior.recalibration.provenance]
population = "p.toml"
split = "training"
seed = 11
episodes = 10
date = "2026-12-24T00:00:00Z"
command = "etgoa prior recalibrate"
"""


def test_a_good_table_reads(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text(HEAD + TABLE)
    (c,) = read_prior(p).values["recalibration"].cells
    assert (c.refuted, c.step_from, c.shift, c.slope) == (True, 10, -0.3, 0.8)


@pytest.mark.parametrize("old, new, field", [
    ("slope = 0.8", "slope = 0", r"prior.recalibration.cells\[0\].slope: must be > 0"),
    ("slope = 0.8", "slope = -1", r"prior.recalibration.cells\[0\].slope: must be > 0"),
    ("slope = 0.8\n", "", r"prior.recalibration.cells\[0\].slope: missing"),
    ("refuted = true", "refuted = 1", r"prior.recalibration.cells\[0\].refuted: expected true or false"),
    ("step_from = 10", "step_from = 15", r"prior.recalibration.cells\[0\].step_from: expected 0 or one of"),
    ("shift = -0.3", "shift = 'x'", r"prior.recalibration.cells\[0\].shift: expected a number"),
    ("shift = -0.3", "shift = -0.3\nsheft = 1", r"prior.recalibration.cells\[0\].sheft: unknown field"),
    ("eps = 0.0005", "eps = 0.5", r"prior.recalibration.eps: must be < 0.5"),
    ("eps = 0.0005", "eps = 0", r"prior.recalibration.eps: must be > 0"),
    ("step_edges = [10, 20, 30]", "step_edges = [10, 30, 20]", r"prior.recalibration.step_edges: must increase"),
    ("step_edges = [10, 20, 30]", "step_edges = 10", r"prior.recalibration.step_edges: expected a list"),
    ('split = "training"', 'split = "test"', r"prior.recalibration.provenance.split: a recalibration is fitted on"),
    ("seed = 11\n", "", r"prior.recalibration.provenance.seed: missing"),
    ("[prior.recalibration.provenance]", "[prior.recalibration.provenanc]", r"prior.recalibration.provenanc: unknown"),
    ("dust_seen = false\nstep_from = 10\nshift = -0.3\nslope = 0.8\n",
     "dust_seen = false\nstep_from = 10\nshift = -0.3\nslope = 0.8\n[[prior.recalibration.cells]]\nrefuted = true\n"
     "unmapped_seen = false\ndust_seen = false\nstep_from = 10\nshift = 0\nslope = 1\n",
     r"prior.recalibration.cells\[1\]: a second map for the cell"),
])
def test_a_bad_table_is_one_line_naming_the_file_and_the_field(tmp_path, old, new, field):
    assert old in TABLE
    p = tmp_path / "p.toml"
    p.write_text(HEAD + TABLE.replace(old, new, 1))
    with pytest.raises(PriorError) as e:
        read_prior(p)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{p}: ") and re.search(field, msg), msg

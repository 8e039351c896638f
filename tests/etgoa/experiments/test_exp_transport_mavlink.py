"""`--transport mavlink` Experiment 1 equals the in-process run episode by episode.

Every episode of the MAVLink run goes through a real SITL process in lockstep and the
companion's MAVLink path; the records must match the in-process ones on every decision.
"""
import csv

import pytest

from etgoa.cli import main as etgoa

pytestmark = pytest.mark.integration
DECISION_COLUMNS = ("group", "strategy", "episode", "seed", "delivered", "broken", "steps", "hits", "goal",
                    "assessments", "trigger_steps", "triggers")


def run(tmp_path, transport):
    out = tmp_path / transport
    rc = etgoa(["experiment", "performance", "--episodes", "3", "--seed", "11", "--rollouts", "200",
                "--calibration-episodes", "0", "--jobs", "2", "--transport", transport, "--out", str(out),
                "--no-progress"])
    assert rc == 0
    return [{k: r[k] for k in DECISION_COLUMNS} for r in csv.DictReader(open(out / "episodes.csv"))]


def test_mavlink_transport_equals_inprocess_episode_by_episode(tmp_path):
    over_mavlink = run(tmp_path, "mavlink")
    in_process = run(tmp_path, "inprocess")
    assert len(over_mavlink) == 2 * 4 * 3
    assert any(int(r["assessments"]) > 1 for r in in_process)  # some episodes re-assess: the test has teeth
    for m, i in zip(over_mavlink, in_process):
        assert m == i

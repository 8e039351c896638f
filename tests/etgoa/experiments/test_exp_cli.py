"""`etgoa experiment ...` end to end at low rollouts: exit codes, files, documented keys, counts."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from etgoa.cli import main as etgoa
from tests.support import ROOT

STRATEGIES = {"random", "goa", "etgoa", "periodic"}


def strict_json(path):
    def no_nan(name):
        raise AssertionError(f"{path} holds {name}")
    return json.loads(Path(path).read_text(), parse_constant=no_nan)


@pytest.fixture(scope="module")
def performance(tmp_path_factory):
    out = tmp_path_factory.mktemp("perf")
    rc = etgoa(["experiment", "performance", "--episodes", "4", "--seed", "3", "--rollouts", "40",
                "--calibration-episodes", "7", "--out", str(out), "--no-progress"])
    return rc, out


def test_performance_writes_documented_results(performance):
    rc, out = performance
    assert rc == 0
    for f in ("results.json", "episodes.csv", "report.md", "deliveries.png", "map.png", "reliability.png"):
        assert (out / f).stat().st_size > 0, f
    res = strict_json(out / "results.json")
    assert (res["experiment"], res["episodes"], res["seed"]) == ("performance", 4, 3)
    assert set(res["environments"]) == {"static", "dynamic"}
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    assert len(rows) == 2 * 4 * 4
    for env, by_s in res["environments"].items():
        assert set(by_s) == STRATEGIES
        for s, v in by_s.items():
            mine = [r for r in rows if r["group"] == env and r["strategy"] == s]
            assert v["episodes"] == len(mine) == 4
            assert v["deliveries"] == sum(int(r["delivered"]) for r in mine) == sum(v["delivered"])
            assert [int(r["seed"]) for r in mine] == res["episode_seeds"]  # paired: same seeds everywhere
            assert v["assessments_mean"] == pytest.approx(sum(int(r["assessments"]) for r in mine) / 4)
        assert by_s["random"]["assessments_mean"] == 0 and by_s["goa"]["assessments_mean"] == 1
    st = res["stats"]
    assert {"H1", "H2"} == set(st["hypotheses"])
    # each verdict follows from its own checks, and each check from its p-value and direction
    for h in st["hypotheses"].values():
        checks = h["checks"].values()
        assert h["holds"] is all(c["holds"] for c in checks)
        for name, c in h["checks"].items():
            significant = c["p"] < st["alpha"]
            assert c["holds"] is ((not significant) if "~" in name else (significant and c["diff"] > 0))
    assert st["per_environment"]["static"]["anova"]["df_within"] == 3 * 4 - 3
    cal = res["calibration"]
    assert cal["episodes"] == 7 and sum(r["n"] for r in cal["table"]) == 7 and len(cal["table"]) == 10
    assert res["timing"]["calibration_extra_episodes"] == 3  # the first 4 are the main run's GOA episodes
    for env, c in res["against_periodic"].items():  # the compute claim, from the same episodes
        e, q = res["environments"][env]["etgoa"], res["environments"][env]["periodic"]
        assert c["deliveries"] == [e["deliveries"], q["deliveries"]]
        only_e = sum(a and not b for a, b in zip(e["delivered"], q["delivered"]))
        assert c["mcnemar"]["only_a"] == only_e and c["mcnemar"]["n"] == 4
        assert c["ratio"] == pytest.approx(e["assessments_mean"] / q["assessments_mean"])
    report = (out / "report.md").read_text()
    assert "ECE" in report and "H1" in report and "Tukey" in report and "McNemar" in report
    # the report starts with its summary: one verdict per hypothesis and target, each miss with its noise
    head, _, rest = report.partition("## Setup")
    assert head.startswith("# Experiment 1: improvements to performance\n\n## Summary\n\n") and rest
    verdict_lines = [line for line in head.splitlines() if line.startswith("- **")]
    names = ["H1", "H2", "ET-GOA vs periodic, static", "ET-GOA vs periodic, dynamic", "calibration (GOA, static, t = 0)"]
    assert [line[4:].split(" held")[0].split(" missed")[0].split(" MISSED")[0] for line in verdict_lines] == names
    assert all((" held" in line) or ("noise" in line) or ("not testable" in line) for line in verdict_lines)


@pytest.fixture(scope="module")
def difficulty(tmp_path_factory):
    out = tmp_path_factory.mktemp("diff")
    # the real entry point, in a subprocess, with two spawned workers
    proc = subprocess.run([sys.executable, "-m", "etgoa.cli", "experiment", "difficulty", "--episodes", "4",
                           "--seed", "2", "--rollouts", "40", "--jobs", "2", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    return proc, out


def test_difficulty_writes_documented_results(difficulty):
    proc, out = difficulty
    assert proc.returncode == 0, proc.stderr
    assert "H3" in proc.stdout and "experiment 2" in proc.stderr  # summary on stdout, progress on stderr
    for f in ("results.json", "episodes.csv", "report.md", "confidence.png", "map.png"):
        assert (out / f).stat().st_size > 0, f
    res = strict_json(out / "results.json")
    assert (res["experiment"], res["episodes"], res["seed"]) == ("difficulty", 4, 2)
    assert res["events"] == [10, 30]
    assert set(res["arms"]) == {"easy_hard_easy", "hard_easy_hard"}
    rows = list(csv.DictReader(open(out / "episodes.csv")))
    for arm, v in res["arms"].items():
        conf = v["confidence"]
        assert set(conf) == {"initial", "after_first", "after_second"}
        assert all(len(x) == 4 for x in conf.values())
        assert all(c is not None for c in conf["initial"])
        for p, xs in conf.items():
            assert v["n"][p] == sum(x is not None for x in xs) == res["stats"]["points"][p][
                "n_a" if arm == "easy_hard_easy" else "n_b"]
            steps = v["assessment_steps"][p]
            assert all((s is None) == (x is None) for s, x in zip(steps, xs))
            m = v["missing"][p]
            assert m["ended_before_event"] + m["no_assessment_in_window"] == 4 - v["n"][p]
            settled = v["confidence_settled"][p]
            assert all(s == x for s, x in zip(settled, xs) if x is not None)  # only gaps are filled
            assert sum(s is not None for s in settled) == v["n"][p] + m["ended_before_event"]
        assert all(s is None or 10 <= s < 30 for s in v["assessment_steps"]["after_first"])
        assert len(v["trace"]["mean"]) == 36 and v["trace"]["n"][0] == 4
        assert v["trace"]["mean"][0] == pytest.approx(sum(conf["initial"]) / 4)
        mine = [r for r in rows if r["group"] == arm]
        assert [float(r["confidence_initial"]) for r in mine] == pytest.approx(conf["initial"], abs=1e-6)
    st = res["stats"]
    points = st["points"]
    assert st["hypotheses"]["H3"]["checks"] == {p: points[p]["holds"] for p in points}
    report = (out / "report.md").read_text()
    assert report.startswith("# Experiment 2: detecting changes in difficulty\n\n## Summary\n\n")
    h3 = next(line for line in report.splitlines() if line.startswith("- **H3"))
    assert all(f"{p}: " in h3 for p in points) and report.index(h3) < report.index("## Setup")
    assert st["hypotheses"]["H3"]["holds"] is all(points[p]["holds"] for p in points)
    for p, v in points.items():
        if v["p"] is not None:
            higher_a = v["mean_a"] > v["mean_b"]
            assert v["right_direction"] is (higher_a == (v["expected_higher"] == st["arms"][0]))
            assert v["holds"] is bool(v["right_direction"] and v["p"] < st["alpha"])


def test_bad_spec_exits_2_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((ROOT / "mission_specs" / "experiment1_static.toml").read_text().replace("rollouts = 1000",
                                                                                            "rollouts = -5"))
    rc = etgoa(["experiment", "performance", "--specs", str(bad), "--episodes", "2", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "bad.toml" in err and "Traceback" not in err
    assert etgoa(["experiment", "difficulty", "--specs", str(tmp_path / "missing.toml"), "--out",
                  str(tmp_path / "o")]) == 2


def test_difficulty_needs_two_arms(tmp_path, capsys):
    spec = ROOT / "mission_specs" / "experiment2_easy_hard_easy.toml"
    rc = etgoa(["experiment", "difficulty", "--specs", str(spec), "--episodes", "2", "--rollouts", "20",
                "--out", str(tmp_path), "--no-progress"])
    assert rc == 2 and "two" in capsys.readouterr().err


def test_calibration_writes_documented_results_with_what_the_agent_had_seen(tmp_path):
    out = tmp_path / "cal"
    rc = etgoa(["experiment", "calibration", "--specs", "experiment1_dynamic", "--episodes", "6", "--seed", "3",
                "--rollouts", "40", "--at", "0,12", "--out", str(out), "--no-progress"])
    assert rc == 0
    res = strict_json(out / "results.json")
    assert (res["experiment"], res["seed"], res["episodes"]) == ("calibration", 3, 6)
    recs = res["records"]
    assert recs and all({"spec", "episode", "at", "goal", "predicted", "delivered", "dust_steps",
                         "map_contradicted"} <= r.keys() for r in recs)
    assert all(r["dust_steps"] == 0 and r["map_contradicted"] is False for r in recs if r["at"] == 0)
    for k, s in res["summary"]["experiment1_dynamic"].items():
        mine = [r for r in recs if r["at"] == int(k)]
        assert s["n"] == len(mine) and s["n"] + s["ended_before"] == 6
        ev = s["by_evidence"]
        assert ev["map contradicted"]["n"] + ev["map not contradicted"]["n"] == s["n"]
        assert ev["dust seen"]["n"] + ev["no dust yet"]["n"] == s["n"]
        assert ev["map contradicted"]["n"] == sum(r["map_contradicted"] for r in mine)
    assert (out / "reliability-experiment1_dynamic.png").stat().st_size > 0
    report = (out / "report.md").read_text()
    assert "What the agent had seen when asked" in report
    assert report.startswith("# Calibration in mission: seed 3, 6 episodes per spec\n\n## Summary\n\n")
    assert "- **experiment1_dynamic**: " in report.split("## Setup")[0]

"""The compute frontier: CPU measured as process CPU inside the episode, the sweep's records, the command."""
import csv
import json
import time
from dataclasses import replace

import pytest

from etgoa.cli import main as etgoa
from etgoa.experiments import frontier
from etgoa.experiments.common import SHIPPED, load_specs
from etgoa.experiments.inprocess_episode import TIMING_KEYS, SensedWorld, agent_for, run_episode
from etgoa.experiments.inprocess_transport import policies_for
from etgoa.experiments.runner import episode_seed
from sitl_sim.world import DeliveryWorld

SLEEP_S = 0.05


@pytest.fixture(scope="module")
def dynamic():
    spec = load_specs([SHIPPED["experiment1_dynamic"]], rollouts=200)[0]
    return spec, policies_for(spec)


def test_cpu_is_measured_and_grows_with_the_assessments(dynamic):
    spec, policies = dynamic
    cpu, count = {}, {}
    for period in (5, 40):
        sp = replace(spec, assessment=replace(spec.assessment, period=period))
        runs = [run_episode(sp, policies, "periodic", episode_seed(3, i)).summary() for i in range(2)]
        assert all(r["assess_cpu_ms"] > 0 and r["watch_cpu_ms"] > 0 for r in runs)
        assert all(r["core_cpu_ms"] >= r["assess_cpu_ms"] + r["watch_cpu_ms"] for r in runs)
        cpu[period] = sum(r["assess_cpu_ms"] for r in runs)
        count[period] = sum(r["assessments"] for r in runs)
    assert count[5] >= 2 * count[40]
    assert cpu[5] > 1.5 * cpu[40]


def test_cpu_leaves_out_time_the_process_waits(dynamic):
    """A sleep inside the assessment and inside the trigger's update costs wall time, not CPU: a clock
    that read wall time (or that measured nothing) fails here."""
    spec, policies = dynamic
    seed = episode_seed(3, 0)
    core, chart = agent_for(spec, policies, "etgoa", seed)
    world = SensedWorld(DeliveryWorld(spec, policies), core.view)
    simulate, fires, calls = core.simulate, core.trigger.fires, []

    def slow_simulate(*a, **k):
        time.sleep(SLEEP_S)
        return simulate(*a, **k)

    def slow_fires(si):
        calls.append(si)
        time.sleep(SLEEP_S)
        return fires(si)

    core.simulate, core.trigger.fires = slow_simulate, slow_fires
    obs = world.reset(seed)
    dec = core.reset(obs, chart)
    rec = dec.assessment
    assert rec.compute_ms >= 1e3 * SLEEP_S  # the wall clock saw the sleep
    assert 0 < rec.cpu_ms < rec.compute_ms - 0.8e3 * SLEEP_S
    for _ in range(4):
        dec = core.update(world.step(dec.goal))
    assert len(calls) >= 2
    assert 0 < core.watch_cpu_ms < 0.2e3 * SLEEP_S * len(calls)


def test_points_set_the_swept_field_on_every_marginal(dynamic):
    spec, _ = dynamic
    pts = {p.name: p for p in frontier.points()}
    ev, si, per = pts["evidence 0.2"].apply(spec), pts["si 0.01"].apply(spec), pts["periodic 40"].apply(spec)
    assert ev.assessment.trigger == "evidence" and set(ev.assessment.delta.values()) == {0.2}
    assert si.assessment.trigger == "si" and set(si.assessment.delta.values()) == {0.01}
    assert per.assessment.period == 40 and per.assessment.delta == spec.assessment.delta
    assert pts["goa"].apply(spec) is spec and frontier.REFERENCE in pts
    assert ev.assessment.outlook == spec.assessment.outlook == "choice"  # outlook as shipped


def test_pareto_keeps_the_points_no_other_beats():
    stats = {"a": {"cpu_ms_mean": 1.0, "delivery_rate": 0.5}, "b": {"cpu_ms_mean": 2.0, "delivery_rate": 0.7},
             "c": {"cpu_ms_mean": 3.0, "delivery_rate": 0.6}, "d": {"cpu_ms_mean": 2.0, "delivery_rate": 0.7}}
    assert frontier.pareto(list(stats), stats) == ["a", "b", "d"]  # c: b has less CPU and more deliveries


def _strip(rows):
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS + ("cpu_ms",)} for r in rows]


def test_sweep_records_are_the_same_on_one_or_two_workers():
    spec = load_specs([SHIPPED["experiment1_dynamic"]], rollouts=40)[0]
    pts = frontier.points([frontier.SHIPPED_DELTA], [], [10], False)
    one, rows1 = frontier.run([spec], frontier.Settings(episodes=2, jobs=1, progress=False, points=pts))
    two, rows2 = frontier.run([spec], frontier.Settings(episodes=2, jobs=2, progress=False, points=pts))
    assert _strip(rows1) == _strip(rows2) and len(rows1) == 4
    seeds = [episode_seed(frontier.DEFAULT_SEED, i) for i in range(2)]
    assert [(r["point"], r["seed"]) for r in rows1] == [(p.name, s) for p in pts for s in seeds]
    assert all(("periodic" in r["triggers"]) == (r["point"] == "periodic 10") for r in rows1)
    for name in one["points"]:
        a, b = one["points"][name], two["points"][name]
        same = ("deliveries", "assessments_mean", "triggers", "delivery_ci")
        assert [a[k] for k in same] == [b[k] for k in same]
    assert one["seed"] == frontier.DEFAULT_SEED and one["episode_seeds"] == [episode_seed(7001, i) for i in range(2)]
    c = one["points"]["periodic 10"]["against_reference"]
    assert c["cpu_ratio"] == pytest.approx(one["points"]["periodic 10"]["cpu_ms_mean"]
                                           / one["points"][frontier.REFERENCE]["cpu_ms_mean"])


def test_command_writes_the_documented_files(tmp_path):
    out = tmp_path / "f"
    rc = etgoa(["experiment", "frontier", "--episodes", "2", "--rollouts", "30", "--si-deltas", "0.05",
                "--periods", "10", "--evidence-deltas", "0.05,0.5", "--out", str(out), "--no-progress"])
    assert rc == 0
    res = json.loads((out / "results.json").read_text())
    assert list(res["points"]) == ["evidence 0.05", "evidence 0.5", "si 0.05", "periodic 10", "goa"]
    assert res["seed"] == 7001 and res["cpu_clock"] == "time.process_time"
    rows = list(csv.DictReader((out / "episodes.csv").open()))
    assert len(rows) == 10 and all(float(r["cpu_ms"]) > 0 for r in rows)
    report = (out / "report.md").read_text()
    assert "## Summary" in report and "| **ET-GOA evidence, delta 0.05** |" in report
    assert (out / "frontier.png").stat().st_size > 0 and (out / "frontier.svg").exists()


@pytest.mark.parametrize("extra,word", [
    (["--evidence-deltas", "0.05,x"], "--evidence-deltas"),
    (["--evidence-deltas", "0.05,1.5"], "--evidence-deltas"),
    (["--evidence-deltas", "0.1"], "shipped 0.05"),
    (["--periods", "0"], "--periods"),
    (["--si-deltas", "0.05,0.05"], "twice"),
    (["--trigger", "si"], "--trigger"),
    (["--paper"], "--paper"),
    (["--transport", "mavlink"], "in-process"),
    (["--population", "shipped", "--specs", "experiment1_static"], "--population"),
    (["--population", "no-such-population"], "no-such-population"),
])
def test_bad_arguments_are_one_line(tmp_path, capsys, extra, word):
    rc = etgoa(["experiment", "frontier", "--episodes", "1", "--out", str(tmp_path), "--no-progress"] + extra)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and word in err and "\n" not in err and "Traceback" not in err


def test_the_settings_of_an_episode_run_back_to_back():
    tasks = frontier.interleaved([(0, "etgoa"), (1, "periodic")], [11, 12])
    assert [(t.spec, t.episode, t.seed) for t in tasks] == [(0, 0, 11), (1, 0, 11), (0, 1, 12), (1, 1, 12)]

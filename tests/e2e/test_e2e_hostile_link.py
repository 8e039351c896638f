"""No single frame decides, and link health does not cry wolf: real SITL and companion processes
with a seeded fault-injecting proxy between them and a hostile sender on the companion's port.

Each lockstep episode must end as the in-process episode of its seed, with its decisions, in one
episode: forged REACHED / BROKEN / restart frames (spoofing the vehicle's system and component)
and thousands of random datagrams change nothing, and 30 % loss (with duplication, reordering
and delay) gives no `link_lost`. `ETGOA_CAMPAIGN=1` sends 20k hostile datagrams instead of 3k.
"""
import os
import re

import pytest

from etgoa.experiments.inprocess_episode import run_episode
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.policies import spec_policies
from mission_specs import load_spec
from tests.support.e2e import DEMO, free_port
from tests.support.hostile import AckDropper, CountForger, Hostile
from tests.support.udp_proxy import Faults, UdpProxy

pytestmark = pytest.mark.integration
SPEC = load_spec(DEMO)
SEED = 8  # demo.toml: goal changes, assessments after step 20 (the outcome is whatever in-process says)
NOISE = 20_000 if os.environ.get("ETGOA_CAMPAIGN") == "1" else 3_000


@pytest.fixture(scope="module")
def reference():
    r = run_episode(SPEC, spec_policies(SPEC), "etgoa", SEED)
    s = r.summary()
    outcome = "delivered" if s["delivered"] else "broken" if s["broken"] else "not_delivered"  # as the companion says
    return {"triples": [(a.step, a.trigger, SPEC.goals[a.chosen].name) for a in r.assessments],
            "line": f"outcome: {outcome} at {s['goal']} after step {s['steps']},"}


NO_FAULTS = Faults()


def _episode(procs, tmp_path, faults=NO_FAULTS, hostile=None, seed=0, speedup=0, rewrite=None):
    """One lockstep episode SITL -> proxy -> companion; returns (companion output, logged triples, proxy)."""
    onboard = free_port()
    attacker = Hostile(onboard, seed=seed, goals=SPEC.goal_table.xy) if hostile else None
    proxy = UdpProxy(onboard, faults, seed=seed, tap=attacker.observe if attacker else None, rewrite=rewrite)
    log = tmp_path / "assessments.jsonl"
    try:
        # command authority said outright: under forged traffic the spec handshake that grants it to the
        # project's SITL by default can fail (seen in CI), and who may drive is not what this file tests
        companion = procs.companion(DEMO, onboard, "rover1", "--no-feed", "--authority", "command", "--arm",
                                    seed=SEED, log=log)
        procs.start("sitl", "sitl", DEMO, "--companion", f"udpout:127.0.0.1:{proxy.port}", "--gcs",
                    f"udpout:127.0.0.1:{free_port()}", "--seed", SEED, "--lockstep", "--speedup", speedup)
        if attacker:
            hostile(attacker)
        assert companion.wait(240) == 0, companion.output()[-3000:]
        import json
        triples = [(r["step"], r["trigger"], r["chosen"]) for r in map(json.loads, log.read_text().splitlines())]
        return companion.output(), triples, proxy, attacker
    finally:
        proxy.close()
        if attacker:
            attacker.close()


def _check_same_episode(out, triples, reference):
    assert reference["line"] in out, out[-3000:]
    assert triples == reference["triples"]
    assert "vehicle restarted" not in out and len(re.findall(r"event started ", out)) == 1
    assert "event link_lost" not in out


def test_forged_reached_broken_and_restart_frames_do_not_change_the_episode(procs, tmp_path, reference):
    out, triples, _, attacker = _episode(procs, tmp_path, hostile=lambda a: a.start(a.forge, 400, 40.0))
    assert attacker.sent["forged"] > 100  # the forgeries were sent while the episode ran
    _check_same_episode(out, triples, reference)
    assert "not believed" in out  # and were seen and refused, not merely missed


def test_thousands_of_hostile_datagrams_change_neither_outcome_nor_episodes(procs, tmp_path, reference):
    # all of them within the first 3.3 s of a ~5 s episode (10 steps/s, still lockstep: 3k at 900/s, 20k at 6k/s)
    out, triples, _, attacker = _episode(procs, tmp_path, hostile=lambda a: a.start(a.noise, NOISE, NOISE / 3), seed=3,
                                         speedup=10)
    assert attacker.sent["messages"] + attacker.sent["bytes"] == NOISE  # every one went out during the episode
    assert attacker.sent["messages"] > NOISE * 0.2 and attacker.sent["bytes"] > NOISE * 0.5
    _check_same_episode(out, triples, reference)
    print(f"\ncampaign: {NOISE} hostile datagrams ({attacker.sent['messages']} valid-CRC messages, "
          f"{attacker.sent['bytes']} random byte strings): outcome and episode count unchanged")


def test_thirty_percent_loss_gives_no_link_lost_and_the_in_process_decisions(procs, tmp_path, reference):
    faults = Faults(loss=0.3, duplicate=0.05, reorder=0.05, delay_s=0.002)
    out, triples, proxy, _ = _episode(procs, tmp_path, faults=faults, seed=5)
    assert proxy.counts["lost"] > 0.2 * proxy.counts["in"]  # the proxy did drop about 30 %
    _check_same_episode(out, triples, reference)
    print(f"\ncampaign: 30 % loss proxy: {proxy.counts['lost']} of {proxy.counts['in']} datagrams dropped, "
          "0 link_lost, the in-process decisions")


def test_forged_hazard_counts_are_refused_and_change_no_decision(procs, tmp_path, reference):
    # before the counts had ranges, 65,535 craters and dust zones in every third frame made the
    # companion re-assess at them: 13 assessments instead of 2 on this episode, delivered instead of broken
    forger = CountForger()
    out, triples, _, _ = _episode(procs, tmp_path, rewrite=forger)
    assert forger.forged > 10
    print(f"\ncampaign: {forger.forged} of {forger.seen} sensor frames forged to 65,535 craters + dust: "
          f"{len(triples)} assessments (in-process {len(reference['triples'])})")
    _check_same_episode(out, triples, reference)
    assert "dust zones in view" in out


def test_a_retarget_whose_make_current_went_unanswered_is_still_ours(procs, tmp_path, reference):
    # the vehicle accepted the re-target's upload, but every ack of its make-current was lost (seen in CI
    # at 30 % loss): the retried step reads back our own new mission, and once took it for an operator's
    assert len(reference["triples"]) > 1 and reference["triples"][1][2] != reference["triples"][0][2]
    dropper = AckDropper(mav.MAV_CMD_DO_SET_MISSION_CURRENT, first=2, n=4)  # the first is the start's
    out, triples, _, _ = _episode(procs, tmp_path, rewrite=dropper)
    assert dropper.dropped == 4 and "set mission current 1: no answer" in out, out[-3000:]
    _check_same_episode(out, triples, reference)
    assert "standing down" not in out

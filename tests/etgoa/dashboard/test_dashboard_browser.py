"""`etgoa dashboard` in a real headless Chromium, against real SITLs and companions on loopback.

Two vehicles (two SITLs with their own system ids, two companions with their own vehicle ids)
are clients of a zenoh router in its own process; the dashboard joins late (so the page is
filled from the status queryable) and a test subscriber on the same router holds what the
feed said, which the page must show.
"""
from __future__ import annotations

import json
import math

import pytest

from tests.etgoa.dashboard.conftest import dashboard_url
from tests.support import DEMO, ROOT
from tests.support.e2e import client_of, free_port, free_tcp_endpoint, tcp_open, wait_for, watch_client

pytestmark = [pytest.mark.integration, pytest.mark.slow]
VEHICLES = {"rover1": (1, 8), "rover2": (2, 0)}  # vehicle id -> (MAVLink system id, episode seed)

READ_PAGE = """
return Array.from(document.querySelectorAll('section.card')).map(c => ({
  vehicle: c.dataset.vehicle,
  step: c.dataset.step === '' ? null : Number(c.dataset.step),
  pos: c.querySelector('[data-field=pos]').textContent,
  confs: Object.fromEntries(Array.from(c.querySelectorAll('table.goals tr[data-goal]')).map(
      r => [r.dataset.goal, r.querySelector('.conf').dataset.conf])),
  map_goals: Array.from(c.querySelectorAll('svg.map g.goal')).map(g => g.dataset.goal),
  path: (c.querySelector('svg.map polyline.path') || {getAttribute: () => ''}).getAttribute('points')
           .split(' ').filter(Boolean).length,
  rover: c.querySelectorAll('svg.map circle.rover').length,
  fov: c.querySelectorAll('svg.map circle.fov').length,
  assessments: c.querySelectorAll('svg.chart line.assess').length,
  si: c.querySelectorAll('.si-row').length,
  trigger: (c.querySelector('.panel.si') || {dataset: {}}).dataset.trigger,
  evidence: c.querySelectorAll('.si-row.evidence').length,
  events: c.querySelectorAll('ol.events li').length,
  text: c.innerText}));
"""


def page(browser) -> dict:
    return {card["vehicle"]: card for card in browser.execute_script(READ_PAGE)}


def feed_confs(watch, vehicle) -> dict | None:
    assessments = watch.of(vehicle, "assessment")
    if not assessments:
        return None
    return {g["name"]: g["confidence"] for g in assessments[-1]["goals"]}


def page_confs(browser, vehicle) -> dict | None:
    card = page(browser).get(vehicle)
    if not card or not card["confs"]:
        return None
    return {name: (float(v) if v not in ("", None) else None) for name, v in card["confs"].items()}


def save_screenshot(browser, path) -> None:
    for _ in range(2):  # the window's outer size includes a frame: measure again after the resize
        height = browser.execute_script("return document.documentElement.scrollHeight")
        inner = browser.execute_script("return window.innerHeight")
        outer = browser.get_window_size()["height"]
        browser.set_window_size(1400, max(900, min(int(height) + (outer - inner) + 10, 4000)))
    path.parent.mkdir(parents=True, exist_ok=True)
    assert browser.save_screenshot(str(path))


def test_two_vehicles_live_in_a_browser_match_the_feed(procs, browser):
    ep = free_tcp_endpoint()
    procs.router(ep)
    wait_for(lambda: tcp_open(ep), 30, "the router")
    watch = watch_client(ep)
    try:
        for vid, (sysid, seed) in VEHICLES.items():
            onboard, gcs_port = free_port(), free_port()
            procs.companion(DEMO, onboard, vid, seed=seed, zenoh=client_of(ep), name=f"companion-{vid}")
            procs.sitl(DEMO, onboard, gcs_port, "--lockstep", "--speedup", 4, sysid=sysid, seed=seed,
                       name=f"sitl-{vid}")
        wait_for(lambda: all(watch.of(v, "assessment") for v in VEHICLES), 60, "assessments from both vehicles")

        # a late joiner: the vehicles are already on their way when the dashboard starts
        dash = procs.start("dashboard", "dashboard", "--zenoh-connect", ep, "--http", "127.0.0.1:0",
                           "--spec", DEMO)
        browser.get(dashboard_url(dash))
        wait_for(lambda: set(page(browser)) == set(VEHICLES), 30, "both vehicles on the page")

        # the confidences shown are the feed's latest assessment's, to the last digit
        for vid in VEHICLES:
            wait_for(lambda vid=vid: page_confs(browser, vid) == feed_confs(watch, vid), 20,
                     f"{vid}'s confidences on the page equal to the feed's")
        cards = page(browser)
        for vid, card in cards.items():
            assert card["map_goals"] == ["A1", "A2", "A3"], card  # placed from --spec
            assert card["rover"] == 1 and card["fov"] == 1 and card["si"] == 2, card
            # the demo's trigger is the default, evidence: its levels beside the SIs, against 1/δ = 20
            assert card["trigger"] == "evidence" and card["evidence"] == 2, card
            assert "of 20" in card["text"] or "≥ 20" in card["text"], card["text"]
            assert "falls to" not in card["text"] and "≤ δ" not in card["text"]
            assert card["assessments"] >= 1 and card["events"] >= 1, card
            assert vid in card["text"] and "online" in card["text"]

        # it follows the rovers: the step and the path grow, and the step is the feed's
        first = page(browser)

        def moved():
            now = page(browser)
            return all(now[v]["step"] is not None and first[v]["step"] is not None
                       and now[v]["step"] >= first[v]["step"] + 3 and now[v]["path"] > first[v]["path"]
                       for v in VEHICLES)
        wait_for(moved, 30, "both rovers moving on the page")

        def tracks_feed():
            now = page(browser)
            for vid in VEHICLES:
                telemetry = watch.of(vid, "telemetry")
                if not telemetry or now[vid]["step"] is None or abs(now[vid]["step"] - telemetry[-1]["step"]) > 1:
                    return False
            return True
        wait_for(tracks_feed, 15, "the page's steps within one of the feed's")
        last = {vid: watch.of(vid, "telemetry")[-1] for vid in VEHICLES}
        assert all(math.isfinite(t["x"]) for t in last.values())

        # a screenshot a person can read: a few assessments in (not a failure if the episode is short)
        try:
            wait_for(lambda: all((page(browser)[v]["step"] or 0) >= 40 for v in VEHICLES), 30, "step 40")
        except AssertionError:
            pass
        latency = browser.execute_script("return window.etgoaLatency")
        assert latency and max(latency) < 5.0, latency[-20:]
        save_screenshot(browser, ROOT / "out" / "dashboard.png")
        assert dash.alive()
    finally:
        watch.close()
    assert dash.stop() == 0, dash.output()


def test_map_channels_drawn_and_garbage_survived(procs, browser, sessions):
    """A feed that publishes its `mission` and `belief` (the companion's new calls) is drawn with
    no --spec; payloads that are not what they claim do not stop the dashboard. A second vehicle
    under the evidence trigger has its evidence drawn against 1/δ, where the first (a mission that
    names no trigger: the paper's si) has the SI against δ."""
    from etgoa_msgs import feed_schema as fs
    from companion.feed import Feed
    from etgoa_msgs.zenoh_config import make_config

    ep = free_tcp_endpoint()
    dash = procs.start("dashboard", "dashboard", "--zenoh-listen", ep, "--http", "127.0.0.1:0")
    url = dashboard_url(dash)
    wait_for(lambda: tcp_open(ep), 30, "the dashboard's zenoh router")
    junk = sessions(make_config("client", connect=[ep]))
    feed = Feed(make_config("client", connect=[ep]), "probe")
    evidence_feed = Feed(make_config("client", connect=[ep]), "probe2")
    try:
        for key, data in (("etgoa/probe/telemetry", b"\xff\x00"), ("etgoa/probe/mission", b'{"size": "big", "goals": 7}'),
                          ("etgoa/probe/belief", b'{"hazards": [[1, "x"], {"kind": 3}]}'),
                          ("etgoa/probe/assessment", b'{"goals": [null, {"name": {"a": 1}}], "step": "z"}'),
                          ("etgoa/probe2/mission", b'{"trigger": {"evidence": 1}, "si_threshold": [0.05]}'),
                          ("etgoa/probe2/telemetry", b'{"time": 1, "step": 1, "si": 5, "evidence": '
                                                     b'{"craters": "25", "dust": [1, 2], "x": {"y": NaN}}}')):
            junk.put(key, data)
        mission = {"size": [30, 20], "start": [2, 2], "reach_radius": 2.0, "fov_radius": 6.0, "breaking_hits": 5,
                   "goals": [{"name": "G1", "x": 25, "y": 15}, {"name": "G2", "x": 5, "y": 17}],
                   "si_threshold": {"craters": 0.05, "dust": 0.05}}
        hazards = [[10, 5, 2, 0], [12, 9, 2, 1], [20, 14, 1.5, 0]]
        assert feed.publish_mission(mission) or True  # the link may still be coming up: status repairs it
        feed.publish_belief(fs.belief_payload(3, hazards))
        feed.publish_telemetry({"step": 3, "x": 8, "y": 6, "craters": 1, "dust": 1, "hits": 0,
                                "si": {"craters": 0.01, "dust": 0.4}, "goal": "G1", "confidence": None,
                                "seen": fs.hazard_list(hazards[:2])})
        evidence_feed.publish_mission(dict(mission, trigger="evidence"))
        evidence_feed.publish_telemetry({"step": 3, "x": 8, "y": 6, "si": {"craters": 0.01, "dust": 0.4},
                                         "evidence": {"craters": 25.0, "dust": 3.2}})
        browser.get(url)

        def drawn():
            return browser.execute_script("""
              const c = document.querySelector('section.card[data-vehicle=probe]');
              if (!c) return null;
              return {size: c.querySelector('svg.map').dataset.size,
                      goals: Array.from(c.querySelectorAll('svg.map g.goal')).map(g => g.dataset.goal),
                      belief: c.querySelectorAll('svg.map circle.belief').length,
                      craters: c.querySelectorAll('svg.map circle.belief.crater').length,
                      seen: c.querySelectorAll('svg.map circle.seen').length,
                      surprising: c.querySelectorAll('.si-row .verdict.surprising').length};""")
        want = {"size": "30x20", "goals": ["G1", "G2"], "belief": 3, "craters": 2, "seen": 2, "surprising": 1}
        wait_for(lambda: drawn() == want, 20, f"the probe's map drawn from its feed ({drawn()})")
        assert dash.alive() and json.loads(json.dumps(drawn())) == want

        def evidence():
            return browser.execute_script("""
              const out = {};
              for (const v of ['probe', 'probe2']) {
                const c = document.querySelector(`section.card[data-vehicle=${v}]`);
                if (!c) return null;
                out[v] = {trigger: c.querySelector('.panel.si').dataset.trigger,
                          heading: c.querySelector('.panel.si h3').textContent,
                          rows: Array.from(c.querySelectorAll('.si-row.evidence .verdict')).map(e => e.textContent),
                          fired: c.querySelectorAll('.si-row.evidence .verdict.surprising').length};
              }
              return out;""")
        wait_for(lambda: (evidence() or {}).get("probe2", {}).get("rows") == ["evidence 25.0 ≥ 20 re-assess",
                                                                             "evidence 3.2 of 20"],
                 20, f"probe2's evidence drawn ({evidence()})")
        got = evidence()
        assert got["probe2"]["trigger"] == "evidence" and got["probe2"]["fired"] == 1
        assert "trigger evidence" in got["probe2"]["heading"] and "re-assesses at evidence 20" in got["probe2"]["heading"]
        assert got["probe"]["trigger"] == "si" and got["probe"]["rows"] == []
        assert "trigger si" in got["probe"]["heading"] and "threshold δ" in got["probe"]["heading"]
        save_screenshot(browser, ROOT / "out" / "dashboard_evidence.png")
    finally:
        feed.close()
        evidence_feed.close()
    assert dash.stop() == 0, dash.output()

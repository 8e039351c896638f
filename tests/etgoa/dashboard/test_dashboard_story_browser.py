"""The mission's story on the page, in headless Chromium: a scripted feed (a real `Feed` on a real
zenoh link to a real `etgoa dashboard` process) re-targets from A3 to A2 and is delivered; the
page must mark the change at its step, draw the chosen goal as it was chosen, keep the SI history
step by step, end in a clear state; and a recorded run (a real MCAP file) is scrubbed on the page.
Screenshots: out/dashboard_story.png, out/dashboard_replay.png (docs/img/ has the ones in the docs).
"""
from __future__ import annotations

import pytest

from etgoa_msgs import feed_schema as fs
from tests.etgoa.dashboard.conftest import dashboard_url
from tests.etgoa.dashboard.story_episode import END, RETARGET, script
from tests.etgoa.dashboard.test_dashboard_browser import save_screenshot
from tests.etgoa.dashboard.test_dashboard_story import write_record
from tests.support import ROOT
from tests.support.e2e import free_tcp_endpoint, tcp_open, wait_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]

READ_STORY = """
const c = document.querySelector(`section.card[data-vehicle="${arguments[0]}"]`);
if (!c) return null;
const all = sel => Array.from(c.querySelectorAll(sel));
return {step: c.dataset.step === '' ? null : Number(c.dataset.step),
        changes: all('svg.confidence-chart g.goal-change').map(g => [Number(g.dataset.step), g.dataset.from, g.dataset.to]),
        chosen: all('svg.confidence-chart polyline.chosen').map(p => [p.dataset.goal, Number(p.dataset.from), Number(p.dataset.to)]),
        si: Object.fromEntries(all('svg.si-history g.si-line').map(g => [g.dataset.marginal, Number(g.dataset.n)])),
        evidence: Object.fromEntries(all('svg.evidence-history g.evidence-line').map(g => [g.dataset.marginal, Number(g.dataset.n)])),
        thresholds: all('svg.evidence-history line.threshold').map(l => Number(l.dataset.value)),
        fans: all('svg.fan-chart g.fan').map(g => [Number(g.dataset.step), g.dataset.goal]),
        arrivals: all('svg.arrivals g.arrival').map(g => [Number(g.dataset.step), Number(g.dataset.median)]),
        modes: all('svg.timeline g.tl-mode').map(g => [Number(g.dataset.from), g.dataset.value]),
        end: (c.querySelector('.end-banner') || {}).textContent || null,
        badges: all('h2 .badge').map(b => b.textContent)};
"""


def story(browser, vehicle):
    return browser.execute_script(READ_STORY, vehicle)


def publish(feed, channel, payload):
    if channel == "event":
        return feed.publish_event(payload["kind"], {"step": payload["step"], "detail": payload["detail"]})
    return getattr(feed, f"publish_{channel}")(payload)


def test_the_story_of_a_retarget_on_the_page(procs, browser):
    from companion.feed import Feed
    from etgoa_msgs.zenoh_config import make_config

    ep = free_tcp_endpoint()
    dash = procs.start("dashboard", "dashboard", "--zenoh-listen", ep, "--http", "127.0.0.1:0")
    url = dashboard_url(dash)
    wait_for(lambda: tcp_open(ep), 30, "the dashboard's zenoh router")
    feed = Feed(make_config("client", connect=[ep]), "story1")
    try:
        browser.get(url)
        wait_for(lambda: browser.execute_script("return document.getElementById('conn').textContent") == "live",
                 30, "the page's stream")
        steps = script()
        # the feed's link comes up in the background: the story starts once the page has the vehicle
        # (else the first steps are lost on the way and the page starts late, from the status reply)
        wait_for(lambda: publish(feed, *steps[0]) and browser.execute_script(
            "return !!document.querySelector('section.card[data-vehicle=story1] svg.map[data-size=\"50x50\"]')"),
            30, "the vehicle's card", step=0.5)
        upto = next(i for i, (c, p) in enumerate(steps) if c == "telemetry" and p["step"] == RETARGET)
        for channel, payload in steps[1:upto + 1]:
            publish(feed, channel, payload)
        # right after the re-target: the change at its step, A3 chosen until it, A2 from it
        wait_for(lambda: (story(browser, "story1") or {}).get("step") == RETARGET, 30,
                 f"step {RETARGET} on the page ({story(browser, 'story1')})")
        got = story(browser, "story1")
        assert got["changes"] == [[RETARGET, "A3", "A2"]]
        assert got["chosen"] == [["A3", 0, RETARGET], ["A2", RETARGET, RETARGET]]
        assert got["si"] == {"craters": RETARGET + 1, "dust": RETARGET + 1}
        assert got["evidence"] == {"craters": RETARGET + 1, "dust": RETARGET + 1} and got["thresholds"] == [20]
        assert got["fans"] == [[0, "A3"], [11, "A3"], [RETARGET, "A2"]]
        assert got["arrivals"][-1] == [RETARGET, RETARGET + 12]
        assert got["modes"] == [[0, "HOLD"], [1, "AUTO"]] and got["end"] is None
        for channel, payload in steps[upto + 1:]:
            publish(feed, channel, payload)
        wait_for(lambda: (story(browser, "story1") or {}).get("step") == END, 30, f"step {END} on the page")
        got = story(browser, "story1")
        assert got["chosen"] == [["A3", 0, RETARGET], ["A2", RETARGET, END]]
        assert got["si"] == {"craters": END + 1, "dust": END + 1}
        assert got["end"].startswith(f"Mission over: delivered at A2, step {END}")
        save_screenshot(browser, ROOT / "out" / "dashboard_story.png")
    finally:
        feed.close()
    # the companion closes its feed after the delivery: an expected end, not a red "gone"
    wait_for(lambda: "companion done" in (story(browser, "story1") or {}).get("badges", []), 30,
             f"the closed feed after the end ({story(browser, 'story1')})")
    assert "gone" not in story(browser, "story1")["badges"]
    assert dash.stop() == 0, dash.output()


def test_a_recorded_run_is_scrubbed_on_the_page(procs, browser, tmp_path):
    record = write_record(tmp_path / "run.mcap")
    dash = procs.start("dashboard", "dashboard", "--replay", str(record), "--http", "127.0.0.1:0")
    browser.get(dashboard_url(dash))
    shown = lambda: browser.execute_script("return window.etgoaReplay && window.etgoaReplay.shown")  # noqa: E731
    wait_for(lambda: shown() == END, 30, "the replay at its last step")
    assert story(browser, "r1")["step"] == END and story(browser, "r1")["end"] is not None

    def scrub(step):
        browser.execute_script("const s = document.querySelector('#replay input'); s.value = arguments[0];"
                               "s.dispatchEvent(new Event('input'));", step)
        wait_for(lambda: shown() == step, 20, f"the replay at step {step} ({shown()})")
        return story(browser, "r1")

    before = scrub(RETARGET - 5)
    assert before["step"] == RETARGET - 5 and before["changes"] == [] and before["end"] is None
    assert before["chosen"] == [["A3", 0, RETARGET - 5]] and before["si"]["craters"] == RETARGET - 4
    at = scrub(RETARGET)
    assert at["changes"] == [[RETARGET, "A3", "A2"]] and at["chosen"][-1] == ["A2", RETARGET, RETARGET]
    browser.find_element("css selector", "#replay button[data-act=next]").click()
    wait_for(lambda: shown() == RETARGET + 1, 20, "the next step")
    assert story(browser, "r1")["step"] == RETARGET + 1
    browser.find_element("css selector", "#replay button[data-act=prev]").click()
    browser.find_element("css selector", "#replay button[data-act=prev]").click()
    wait_for(lambda: shown() == RETARGET - 1, 20, "two steps back")
    assert story(browser, "r1")["changes"] == []  # scrubbed back before the change: it is not drawn
    assert "recorded" in story(browser, "r1")["badges"]
    save_screenshot(browser, ROOT / "out" / "dashboard_replay.png")
    assert dash.stop() == 0, dash.output()

"""The dashboard's fleet overview in a real headless Chromium, over a real `etgoa fleet` of six rovers.

Six is past what the page details whole (server.py AUTO_ALL = 4): the page must show one line
per rover (goal, confidence, label, link, last assessment, messages missed), pick the first
rover for its map and timeline, and on a click on another line show that one instead, while
the stream it reads carries whole states of the selected rover only.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import urllib.request

import pytest

from tests.etgoa.dashboard.test_dashboard_browser import save_screenshot
from tests.support import DEMO, PYTHON, ROOT
from tests.support.e2e import wait_for

pytestmark = [pytest.mark.integration, pytest.mark.slow]
ROVERS = 6

READ_OVERVIEW = """
return {
  shown: !document.getElementById('overview').hidden,
  head: document.getElementById('overview-head').innerText,
  hash: location.hash,
  rows: Array.from(document.querySelectorAll('#overview tbody tr')).map(r => ({
    vehicle: r.dataset.vehicle, selected: r.classList.contains('selected'),
    step: r.querySelector('[data-field=step]').textContent, goal: r.querySelector('[data-field=goal]').textContent,
    conf: r.querySelector('.conf').dataset.conf, last: r.querySelector('[data-field=last]').textContent,
    missed: r.querySelector('[data-field=missed]').textContent, text: r.innerText})),
  cards: Array.from(document.querySelectorAll('section.card')).map(c => c.dataset.vehicle),
  map: document.querySelectorAll('section.card svg.map circle.rover').length,
};
"""


def test_six_rovers_one_line_each_and_the_selected_rovers_map(tmp_path, browser):
    env = dict(os.environ, MAVLINK20="1", PYTHONUNBUFFERED="1")
    env.pop("ZENOH_CONFIG", None)
    log = open(tmp_path / "fleet.out", "w")
    fleet = subprocess.Popen([PYTHON, "-m", "etgoa.cli", "fleet", str(DEMO), "--rovers", str(ROVERS), "--seed", "3",
                              "--speedup", "2", "--http", "127.0.0.1:0", "--no-view", "--out", str(tmp_path / "rec")],
                             cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                             start_new_session=True)
    try:
        url = wait_for(lambda: re.search(r"dashboard (http://\S+/)", (tmp_path / "fleet.out").read_text()), 90,
                       "the dashboard's URL").group(1)
        browser.get(url)
        names = [f"rover{k}" for k in range(1, ROVERS + 1)]

        def overview():
            return browser.execute_script(READ_OVERVIEW)
        wait_for(lambda: [r["vehicle"] for r in overview()["rows"]] == names and
                 all(r["goal"] not in ("", "-") and r["conf"] for r in overview()["rows"]), 120,
                 "six lines in rover order, each with a goal and a confidence")
        # the fleet is too big to detail whole: the first rover is picked, its map drawn, the others listed
        # up to 90 s: under load a rover can be between two episodes (no path drawn yet) when the page looks
        try:
            wait_for(lambda: overview()["cards"] == ["rover1"] and overview()["map"] == 1, 90, "rover1's card alone")
        except AssertionError as e:
            seen = overview()
            raise AssertionError(f"{e}: cards {seen['cards']}, rover marks {seen['map']}") from None
        seen = overview()
        assert seen["shown"] and seen["hash"] == "#rover1" and "6 vehicles" in seen["head"]
        assert [r["selected"] for r in seen["rows"]] == [True] + [False] * 5
        assert all(r["missed"] == "0" for r in seen["rows"]), seen["rows"]
        assert all(re.search(r"step \d+ \w+ \d+ s ago", r["last"]) for r in seen["rows"]), seen["rows"]
        assert all("online" in r["text"] and "ok" in r["text"] for r in seen["rows"]), seen["rows"]

        # what the stream of a page that selected one rover carries: whole states of that one only
        api = json.loads(urllib.request.urlopen(url + "api/fleet?detail=rover4", timeout=10).read())
        assert [v["vehicle"] for v in api["vehicles"]] == ["rover4"] and len(api["summaries"]) == ROVERS

        browser.find_element("css selector", '#overview tbody tr[data-vehicle="rover4"]').click()
        wait_for(lambda: overview()["cards"] == ["rover4"] and overview()["map"] == 1, 30, "rover4's card instead")
        assert [r["selected"] for r in overview()["rows"]] == [False, False, False, True, False, False]
        try:  # a screenshot a person can read: a few assessments in (not a failure if it does not come)
            wait_for(lambda: all(int(r["step"]) >= 25 for r in overview()["rows"] if r["step"].isdigit()), 60,
                     "step 25")
        except AssertionError:
            pass
        latency = browser.execute_script("return window.etgoaLatency")
        assert latency and max(latency) < 5.0, latency[-20:]
        save_screenshot(browser, ROOT / "out" / "dashboard-fleet.png")
    finally:
        if fleet.poll() is None:
            fleet.send_signal(signal.SIGTERM)
        try:
            fleet.wait(30)
        except subprocess.TimeoutExpired:
            os.killpg(fleet.pid, signal.SIGKILL)
            fleet.wait(10)
        log.close()

"""No future-dated, forged-seq or stepped-back message freezes either view (etgoa.feed_order).

A rover's real feed (seq 1, 2, 3..., its own clock) is interleaved with messages dated 2100,
messages with a seq far ahead, a clock that steps back an hour and a companion that restarts;
after every real message both folds (the gcs's FleetView, the dashboard's Fleet) must show that
message's step. Before feed_order, one message dated 2100 froze both views at its step for
good. ETGOA_CAMPAIGN=1 runs 2000 random streams instead of 60.
"""
from __future__ import annotations

import os
import random

from etgoa_msgs import feed_schema as fs
from etgoa.dashboard.fleet import Fleet
from etgoa.feed_order import MAX_SKEW_S, Mark, Missed, stale
from etgoa.feed_view import FleetView, Message
from tests.support.feed import peer_connecting, peer_listening, wait_until

STREAMS = 2000 if os.environ.get("ETGOA_CAMPAIGN") == "1" else 60
T0 = 1_718_000_000.0
FUTURE = 4102444800.0  # 2100-01-01, the time of the message that froze both views


def telemetry(step, when, seq=None, goal="A1"):
    payload = {"step": step, "x": step % 50, "y": 3, "goal": goal, "confidence": 0.9, "time": when}
    if seq is not None:
        payload["seq"] = seq
    return fs.envelope("rover1", payload)


def assessment(step, when, seq=None, chosen="A1", confidence=0.9):
    payload = {"step": step, "time": when, "chosen": chosen, "trigger": "surprise",
               "goals": [{"name": chosen, "confidence": confidence, "label": "likely"}]}
    if seq is not None:
        payload["seq"] = seq
    return fs.envelope("rover1", payload)


class Both:
    """The two folds side by side, fed the same messages at the receiver's clock `now`."""

    def __init__(self):
        self.view, self.fleet, self.state = FleetView(), Fleet(), None

    def fold(self, channel, payload, now):
        message = Message(f"etgoa/rover1/{channel}", "rover1", channel, payload, received=now)
        self.view.fold(message)
        self.state = self.fleet.fold(message) or self.state

    def steps(self):
        return self.view.vehicles["rover1"].step, self.fleet.vehicles["rover1"].telemetry.get("step")


def test_one_message_dated_2100_does_not_freeze_either_view():
    both = Both()
    for step in range(1, 50):
        now = T0 + step
        if step == 10:  # the forgery of issue 18: step 9999, A2 at 0.01, dated 2100
            both.fold("telemetry", telemetry(9999, FUTURE, goal="A2"), now)
            both.fold("assessment", assessment(9999, FUTURE, chosen="A2", confidence=0.01), now)
        both.fold("telemetry", telemetry(step, now, seq=step), now)
        if step % 7 == 0:
            both.fold("assessment", assessment(step, now, seq=step // 7), now)
    rover = both.view.vehicles["rover1"]
    assert both.steps() == (49, 49)
    assert (rover.goal, rover.confidence) == ("A1", 0.9)
    assert both.fleet.vehicles["rover1"].summary["goal"] == "A1"
    assert both.fleet.vehicles["rover1"].assessment["step"] == 49


def test_a_clock_that_steps_back_an_hour_still_updates_both_views():
    both = Both()
    for step in range(1, 50):
        now = T0 + step
        sent = now - (3600.0 if step > 12 else 0.0)  # the companion's clock steps back at step 13
        both.fold("telemetry", telemetry(step, sent, seq=step), now)
    assert both.steps() == (49, 49)
    # a sender without seq (another publisher): the step back is taken for a clock step too
    plain = Both()
    for step in range(1, 50):
        plain.fold("telemetry", telemetry(step, T0 + step - (3600.0 if step > 12 else 0.0)), T0 + step)
    assert plain.steps() == (49, 49)


def test_racing_status_replies_and_duplicates_are_still_dropped():
    both = Both()
    both.fold("telemetry", telemetry(7, T0 + 7, seq=7), T0 + 7)
    status = {"schema": 1, "vehicle": "rover1", "telemetry": telemetry(5, T0 + 5, seq=5)}
    both.fold("status", status, T0 + 8)
    both.fold("telemetry", telemetry(7, T0 + 7, seq=7), T0 + 8)  # the same message twice
    assert both.steps() == (7, 7)
    assert both.view.vehicles["rover1"].stale == 2 and both.fleet.vehicles["rover1"].stale == 2
    # without seq, a few seconds back is a racing reply, as before
    assert stale(Mark(None, T0 + 5), Mark(None, T0 + 7))
    # a restarted companion counts from 1 again, dated later: taken at once
    both.fold("telemetry", telemetry(0, T0 + 9, seq=1), T0 + 9)
    assert both.steps() == (0, 0)


def _stream(rng: random.Random):
    """(channel, payload, now, real) for a real rover with forgeries and clock trouble mixed in."""
    seq, skew, out = 0, 0.0, []
    for step in range(1, rng.randint(20, 120)):
        now = T0 + step
        roll = rng.random()
        if roll < 0.05:
            skew -= rng.choice([3600.0, 86400.0, 40.0])  # the companion's clock steps back
        elif roll < 0.08:
            seq = 0  # the companion restarts
            skew += rng.choice([0.0, 5.0])
        elif roll < 0.2:
            forged_time = rng.choice([FUTURE, now + MAX_SKEW_S * 10, 1e300, None])
            forged_seq = rng.choice([None, 10 ** 17, seq + 10 ** 6])
            payload = telemetry(9999, forged_time, seq=forged_seq, goal="A2")
            out.append(("telemetry", payload, now, False))
        seq += 1
        out.append(("telemetry", telemetry(step, now + skew, seq=seq), now, True))
    return out


def test_random_streams_with_forgeries_clock_steps_and_restarts():
    rng = random.Random(18)
    missed = 0
    for _ in range(STREAMS):
        both = Both()
        for channel, payload, now, real in _stream(rng):
            both.fold(channel, payload, now)
            if real and both.steps() != (payload["step"],) * 2:
                missed += 1
    print(f"\ncampaign: feed order: {STREAMS} streams with forged/stepped/restarted messages, "
          f"{missed} real messages not shown")
    assert missed == 0


def test_a_future_dated_forgery_over_zenoh_does_not_freeze_the_gcs_view(endpoint, sessions):
    """The companion's real Feed and a forger on the same key, through zenoh to a GroundStation."""
    from companion.feed import Feed
    from etgoa.ground_station import GroundStation

    with Feed(peer_listening(endpoint), "rover1") as feed:
        watcher = sessions(peer_connecting(endpoint))
        forger = watcher  # peers do not route between other peers: the forger shares the watcher's session
        view, fleet = FleetView(), Fleet()
        with GroundStation(watcher, "etgoa", "*", warn=lambda _t: None) as station:
            def pump(until=30):
                while (message := station.get(0.05)) is not None:
                    view.fold(message)
                    fleet.fold(message)
                rover = view.vehicles.get("rover1")
                return rover is not None and rover.step == until

            def first():
                feed.publish_telemetry({"step": 0, "x": 0, "y": 1, "goal": "A1", "confidence": 0.9})
                return pump(0)

            assert wait_until(first, timeout=10)
            for step in range(1, 31):
                if step == 5:  # until it has reached the station: then the views do hold it
                    def forged():
                        forger.put("etgoa/rover1/telemetry", fs.encode(telemetry(9999, FUTURE, goal="A2")))
                        return pump(9999)
                    assert wait_until(forged, timeout=10)
                feed.publish_telemetry({"step": step, "x": step, "y": 1, "goal": "A1", "confidence": 0.9})
                pump()
            assert wait_until(pump, timeout=10)
    assert fleet.vehicles["rover1"].telemetry["step"] == 30 and view.vehicles["rover1"].goal == "A1"


def test_missed_counts_seq_jumps_per_vehicle_not_late_joins_or_restarts():
    missed = Missed(limit=8)
    assert missed.see("r1", "telemetry", 41) == 0  # joined late: 1..40 were before us
    assert missed.see("r1", "telemetry", 42) == 0
    assert missed.see("r1", "telemetry", 45) == 2  # 43, 44 lost
    assert missed.see("r1", "event", 3) == 0 and missed.see("r1", "event", 5) == 1  # per channel
    assert missed.see("r1", "telemetry", 1) == 0  # the companion restarted: counts from 1 again
    assert missed.see("r1", "telemetry", 3) == 1
    assert missed.see("r2", "telemetry", 7) == 0
    for bad in (None, "9", 2.5, True, -4):
        assert missed.see("r2", "telemetry", bad) == 0
    assert missed.see("r2", "telemetry", 8) == 0
    assert (missed.of("r1"), missed.of("r2"), missed.of("nobody"), missed.total) == (4, 0, 0, 4)
    for n in range(100):  # endless forged vehicle ids stay within the bound
        missed.see(f"x{n}", "telemetry", 1)
    assert len(missed.by_vehicle) <= 8 and len(missed._last) <= 8

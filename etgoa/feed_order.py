"""Which of two feed messages is the newer: by the feed's `seq`, a sender's clock only as a fallback.

Both views (`etgoa.feed_view`, the dashboard's `Fleet`) keep the newest telemetry and assessment
of a vehicle and must drop a `status` reply that races the live feed with an older copy. Ordering
by the message's `time` alone let one message dated 2100 freeze a view for ever, and a companion
whose clock stepped back an hour freeze it for that hour: `time` is the sender's wall clock,
which neither machine controls and anyone on an open feed can forge.

So a message is *stale* (dropped) only when it is a little behind what is held:
- both carry `seq` (every companion sends one, per channel, from 1): stale when its seq is at
  most SEQ_WINDOW behind the held one and not dated later (a duplicate or a racing status
  reply, not a companion that restarted); further behind is
  a restarted companion, or a forged seq far ahead that must not hold back the real ones;
- otherwise by `time`, but only a time within MAX_SKEW_S of the receiver's clock is read at all
  (a future-dated message holds nothing back), and only a regression of at most TIME_WINDOW_S is
  stale: further back is a clock that stepped, and the vehicle is still talking.
"""
from __future__ import annotations

from typing import Any, Mapping, NamedTuple

from etgoa.feed_values import read_number

SEQ_WINDOW = 64  # messages: a status reply is a few behind the live feed, a restart starts again at 1
MAX_SKEW_S = 300.0  # a sender's clock this far ahead of ours is not believed
TIME_WINDOW_S = 30.0  # seconds back that are a racing reply; more is a clock step


class Mark(NamedTuple):
    seq: int | None
    time: float | None  # the sender's time, None when absent or implausibly far ahead


def mark(msg: Mapping, received: Any) -> Mark:
    """What orders `msg`, received at the receiver's unix time `received`."""
    seq = msg.get("seq")
    seq = seq if isinstance(seq, int) and not isinstance(seq, bool) and seq >= 0 else None
    when, now = read_number(msg.get("time")), read_number(received)
    if when is not None and now is not None and when > now + MAX_SKEW_S:
        when = None
    return Mark(seq, when)


def stale(new: Mark, held: Mark | None) -> bool:
    """True when the message marked `new` is an older copy of what `held` marks."""
    if held is None:
        return False
    if new.seq is not None and held.seq is not None:
        if not 0 <= held.seq - new.seq <= SEQ_WINDOW:
            return False
        # a companion restarted within SEQ_WINDOW messages counts from 1 again, but later
        return not (new.time is not None and held.time is not None and new.time > held.time)
    if new.time is not None and held.time is not None:
        return 0 < held.time - new.time <= TIME_WINDOW_S
    return False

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


class Missed:
    """Feed messages a receiver never got, per vehicle, counted from each channel's seq.

    A companion numbers each channel 1, 2, 3...; a jump from 5 to 9 is 3 messages lost
    (dropped on congestion, or by a consumer queue that overflowed). A seq at or below the last
    one is a companion that restarted (it counts from 1 again): nothing is counted, the count
    goes on from there. What came before the first message seen (a late joiner) is not a loss.
    The tables are bounded (`limit` entries, the oldest forgotten): vehicle ids are endless on an
    open feed.
    """

    def __init__(self, limit: int = 256):
        self.limit = limit
        self._last: dict[tuple[str, str], int] = {}
        self.by_vehicle: dict[str, int] = {}

    def see(self, vehicle: str, channel: str, seq) -> int:
        """Note `seq` on the vehicle's `channel`; the number of messages this jump says were lost."""
        if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
            return 0
        key = (vehicle, channel)
        last = self._last.pop(key, None)
        self._last[key] = seq
        _bound(self._last, self.limit)
        gap = seq - last - 1 if last is not None and seq > last + 1 else 0
        if gap or vehicle not in self.by_vehicle:
            self.by_vehicle[vehicle] = self.by_vehicle.pop(vehicle, 0) + gap
            _bound(self.by_vehicle, self.limit)
        return gap

    def of(self, vehicle: str) -> int:
        return self.by_vehicle.get(vehicle, 0)

    @property
    def total(self) -> int:
        return sum(self.by_vehicle.values())


def _bound(table: dict, limit: int) -> None:
    while len(table) > limit:
        del table[next(iter(table))]

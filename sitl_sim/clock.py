"""When the next grid step happens: real time scaled by a speedup, or lockstep with the companion.

Real time: one step every 1 / (BASE_RATE_HZ * speedup) seconds while the episode runs;
speedup 0 means as fast as the loop can go. Lockstep adds a condition: the next step
waits until the step just published has been acknowledged (ETGOA_STEP_ACK with its step
number), so a run over MAVLink is a function of the spec, the seed and the companion's
decisions, not of timing. While an acknowledgement is outstanding the step's frame is
published again every RESEND_S, so one lost datagram cannot stall the episode; when
nothing has been published for IDLE_RESEND_S (parked, disarmed) it is published again so
late joiners see the state. Pure logic: the caller passes the time in.
"""
from __future__ import annotations

import math

BASE_RATE_HZ = 1.0  # grid steps per second at speedup 1: one cell per second, 2 m/s with 2 m cells
RESEND_S = 0.2  # lockstep: republish the unacknowledged step's frame after this long
IDLE_RESEND_S = 1.0  # otherwise: republish the last frame when nothing was published this long


class StepClock:
    def __init__(self, speedup: float = 1.0, lockstep: bool = False):
        self.lockstep = lockstep
        self.set_speedup(speedup)
        self.reset(0)

    def set_speedup(self, speedup: float) -> None:
        self.speedup = speedup
        self.period = 0.0 if speedup <= 0 else 1.0 / (BASE_RATE_HZ * speedup)

    def reset(self, step: int) -> None:
        """A new episode starts at `step` (0): nothing acknowledged, nothing scheduled."""
        self.step = step  # the step whose frame is the latest published
        self.acked = -1  # the latest step acknowledged by the companion
        self.last_step_at = -math.inf
        self.last_publish_at = -math.inf

    def start(self, now: float) -> None:
        """The episode clock (re)starts running, e.g. on arming: first step one period from now."""
        self.last_step_at = now

    # -- stepping
    def next_step_at(self, running: bool) -> float:
        if not running or (self.lockstep and self.acked < self.step):
            return math.inf
        return self.last_step_at + self.period

    def step_due(self, now: float, running: bool) -> bool:
        return now >= self.next_step_at(running)

    def on_step(self, now: float, step: int) -> None:
        planned = self.last_step_at + self.period
        # keep a steady cadence, but never try to catch up a backlog after a stall
        self.last_step_at = planned if now - planned < self.period else now
        self.step = step

    def on_ack(self, step: int) -> bool:
        """Record an acknowledgement; True if it releases the next step."""
        if step == self.step and self.acked < step:
            self.acked = step
            return True
        return False

    # -- republishing
    def next_publish_at(self) -> float:
        if self.lockstep and self.acked < self.step:
            return self.last_publish_at + RESEND_S
        return self.last_publish_at + IDLE_RESEND_S

    def on_publish(self, now: float) -> None:
        self.last_publish_at = now

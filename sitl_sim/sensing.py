"""The per-step sensing bundle, and the acknowledgement that lets lockstep take the next step.

After every step the vehicle publishes ETGOA_SENSOR, its ETGOA_DETECTIONS and the
NAMED_VALUE_INT counts to every link (docs/mavlink.md, *Sensing*). The StepClock decides
when a bundle is due again and when the next step may come; this module only builds,
sends and records, so the handshake's timing stays in one pure, tested place.
"""
from __future__ import annotations

from etgoa_msgs.mavlink import etgoa as dialect
from sitl_sim.services import telemetry as tm

S = dialect


class Sensing:
    MESSAGES = ("ETGOA_STEP_ACK",)

    def __init__(self, autopilot, clock, outbox, now, t0: float):
        self.ap = autopilot
        self.clock = clock
        self.outbox = outbox
        self.now = now
        self.t0 = t0

    def flags(self) -> int:
        o = self.ap.rover.obs
        f = 0
        f |= S.ETGOA_SENSOR_FLAGS_IN_DUST if o.in_dust else 0
        f |= S.ETGOA_SENSOR_FLAGS_CRATER_HIT if o.crater_hit else 0
        f |= S.ETGOA_SENSOR_FLAGS_REACHED if o.reached else 0
        f |= S.ETGOA_SENSOR_FLAGS_BROKEN if o.broken else 0
        f |= S.ETGOA_SENSOR_FLAGS_EPISODE_OVER if self.ap.episode_over else 0
        f |= S.ETGOA_SENSOR_FLAGS_LOCKSTEP if self.clock.lockstep else 0
        f |= S.ETGOA_SENSOR_FLAGS_ARMED if self.ap.armed else 0
        return f

    def bundle(self) -> list:
        r = self.ap.rover
        return tm.sensing_bundle(tm.time_boot_ms(self.now(), self.t0), r.obs, r.mx, r.my, self.flags(), r.goal)

    def publish(self, now: float) -> None:
        for m in self.bundle():
            self.outbox.send(m)
        self.clock.on_publish(now)

    def on_ack(self, msg, peer) -> list:
        self.clock.on_ack(msg.step)  # a stale or duplicate step is ignored by the clock
        return []

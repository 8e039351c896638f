"""The per-step sensing bundle, and the acknowledgement that lets lockstep take the next step.

After every step the vehicle publishes ETGOA_SENSOR, its ETGOA_DETECTIONS and the
NAMED_VALUE_INT counts to every link (docs/mavlink.md, *Sensing*). With `obstacles` (the
`--obstacle-distance` flag) the bundle starts with the standard pair a lidar-carrying rover
sends: ATTITUDE (the heading the sweep is taken at) and OBSTACLE_DISTANCE (sitl_sim/rangefinder.py),
in that order, so a companion has the heading before the sweep that needs it. The StepClock decides
when a bundle is due again and when the next step may come; this module only builds,
sends and records, so the handshake's timing stays in one pure, tested place.
"""
from __future__ import annotations

import math

from etgoa_msgs.mavlink import etgoa as dialect
from sitl_sim import rangefinder
from sitl_sim.services import telemetry as tm

S = dialect


def sweep_messages(spec, hazards, x: int, y: int, heading_deg: float, ms: int) -> list:
    """ATTITUDE + OBSTACLE_DISTANCE from the true cell and the truth's craters, the FOV radius as range."""
    fov = spec.truth_vehicle.fov_radius
    t = rangefinder.ranges(hazards, x, y, heading_deg, fov)
    yaw = math.radians(heading_deg)
    yaw = yaw - 2 * math.pi if yaw > math.pi else yaw
    return [dialect.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, 0.0),
            tm.obstacle_distance(ms * 1000, t, spec.world.cell_size_m, fov, rangefinder.INCREMENT_DEG)]


class Sensing:
    MESSAGES = ("ETGOA_STEP_ACK",)

    def __init__(self, autopilot, clock, outbox, now, t0: float, obstacles: bool = False):
        self.ap = autopilot
        self.obstacles = obstacles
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
        """The dialect's messages, ETGOA_SENSOR first."""
        r = self.ap.rover
        return tm.sensing_bundle(tm.time_boot_ms(self.now(), self.t0), r.obs, r.mx, r.my, self.flags(), r.goal)

    def sweep(self, ms: int) -> list:
        r = self.ap.rover
        return sweep_messages(r.world.spec, r.world.hazards, r.obs.x, r.obs.y, r.facing(), ms)

    def publish(self, now: float) -> None:
        bundle = self.bundle()
        if self.obstacles:
            bundle = self.sweep(bundle[0].time_boot_ms) + bundle
        for m in bundle:
            self.outbox.send(m)
        self.clock.on_publish(now)

    def on_ack(self, msg, peer) -> list:
        self.clock.on_ack(msg.step)  # a stale or duplicate step is ignored by the clock
        return []

"""The sensing seam of the live loop: where a step's frame comes from and what its Observation says.

Two questions, answered here so the loop stays one loop for every vehicle:

- *Who says a step happened?* A vehicle that speaks the ETGOA dialect (this project's SITL) does,
  with ETGOA_SENSOR. One that does not gets the companion's own steps (own_steps.py) from its
  standard telemetry: own steps begin when the vehicle has been heard for GRACE_S without any
  ETGOA_SENSOR (the SITL republishes its frame every 0.2 s, so it is never mistaken).
- *What does the sensor report?* The chosen sensing source (companion.sensing), read at the
  position estimate (filterpy, companion/position.py) of the step. With the `etgoa` source on a
  dialect frame the Observation is built exactly as before sources were pluggable.
"""
from __future__ import annotations

from companion.live.own_steps import OwnSteps
from companion.position import PositionEstimator
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.observation import Observation

F = mav
GRACE_S = 1.5  # heard this long with no ETGOA_SENSOR: the vehicle does not publish steps
POSITION_TYPES = ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED")


class StepSource:
    def __init__(self, view, grid, sensing, step_timeout_s: float, clock):
        self.view = view
        self.sensing = sensing
        self.clock = clock
        self.own = OwnSteps(view, grid, sensing, step_timeout_s, clock)
        self.dialect_seen = False
        self.heard_since: float | None = None  # clock() when the vehicle was first heard
        self.position_source: str | None = None  # the first position message type used: one source only

    @property
    def frame_detections(self) -> bool:
        return self.sensing.frame_detections

    def own_mode(self) -> bool:
        if self.dialect_seen:
            return False
        if self.heard_since is None:
            self.heard_since = self.clock()
        return self.clock() - self.heard_since >= GRACE_S

    def own_frame(self, m, goal, armed: bool, sysid: int):
        """The own-step frame a position report makes, or None (dialect vehicle, not yet decided,
        not a usable position, or a second position source that would double the reports)."""
        if not self.own_mode():
            return None
        t = m.get_type()
        if self.position_source is None:
            self.position_source = t
        elif t != self.position_source:
            return None
        return self.own.on_position(m, goal, armed, sysid)

    def observation(self, fr, ep) -> Observation:
        s = fr.sensor
        position = ep.position_estimator(lambda: PositionEstimator.for_view(self.view, s.x, s.y))
        in_dust = bool(s.flags & F.ETGOA_SENSOR_FLAGS_IN_DUST)
        x, y = position.update(s.x, s.y, in_dust)
        reached, broken = bool(s.flags & F.ETGOA_SENSOR_FLAGS_REACHED), bool(s.flags & F.ETGOA_SENSOR_FLAGS_BROKEN)
        if getattr(s, "own", False):
            r = s.reading  # read when the step was made, at its cell
        elif self.sensing.observes_frame:
            # the dialect frame as it always was: counts and flags from ETGOA_SENSOR
            return Observation(step=s.step, x=x, y=y, craters=s.craters, dust=s.dust, hits=s.hits, in_dust=in_dust,
                               crater_hit=bool(s.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT), detections=fr.hazards(),
                               reached=reached, broken=broken)
        else:
            r = self.sensing.read(s.step, x, y, fr)
        return Observation(step=s.step, x=x, y=y, craters=r.craters, dust=r.dust, hits=s.hits, in_dust=r.in_dust,
                           crater_hit=bool(s.flags & F.ETGOA_SENSOR_FLAGS_CRATER_HIT) if not getattr(s, "own", False)
                           else r.crater_hit and s.step > 0, detections=r.detections, reached=reached, broken=broken)

"""Sensing from standard range messages: OBSTACLE_DISTANCE and DISTANCE_SENSOR (`--sensing obstacle`).

What a rover with a lidar or sonar already sends, turned into the crater counts the Surprise
Index compares with its predictions (docs/vehicles.md, "How to feed it obstacle sensors"):

    pose       position: the step's position estimate (cells, companion/position.py);
               heading: the latest ATTITUDE.yaw or GLOBAL_POSITION_INT.hdg of the autopilot,
               taken when a body-frame sweep arrives (ranges.py)
    rays       compass bearing + range in cells per element (ranges.py)
    map        the rays folded into a crater map that starts as the a-priori map and keeps what
               the rays cannot see (obstacle_map.py)
    reading    the map's hazards in view (distance <= r + FOV), counted by kind

Kinds: a range carries none. Every obstacle is a crater of the a-priori map's crater radius
(2 cells in the shipped specs). Dust is no obstacle a rangefinder sees, so it comes from
elsewhere (`dust`):

    auto   the vehicle's ETGOA frame when it sends one (this project's SITL: its dust detections,
           dust count and IN_DUST flag), else as `prior`
    prior  the a-priori map's dust zones, never contradicted: the dust marginal cannot surprise
           and a dust event goes unseen (what a vehicle with only standard messages gets)

Each sweep is folded in once, at the first step read after it arrived (the pose it was taken
from); one sweep per source is kept (the latest), and one older than `max_age_s` is not used.
Bad messages are dropped and counted by reason (`dropped`), never raised.
"""
from __future__ import annotations

import logging
import time
from collections import Counter

import numpy as np

from companion.sensing import Reading, Sensing, counts
from companion.sensing.obstacle_map import ObstacleMap
from companion.sensing.ranges import heading_of, parse_distance_sensor, parse_obstacle_distance
from etgoa_msgs.mavlink import etgoa as mav
from mission_specs.model.hazards import CRATER
from mission_specs.model.kernel import detections

log = logging.getLogger("etgoa.companion")
HEADING_TYPES = ("ATTITUDE", "GLOBAL_POSITION_INT")
RANGE_TYPES = ("OBSTACLE_DISTANCE", "DISTANCE_SENSOR")
MAX_SOURCES = 32  # (component, sensor id) pairs kept: a flood of made-up ids cannot grow the table
DEFAULT_CRATER_R = 2.0


def crater_radius(prior: np.ndarray) -> float:
    """The radius new craters are given: the a-priori map's (median), else DEFAULT_CRATER_R."""
    r = prior[prior[:, 3].astype(int) == CRATER, 2]
    return float(np.median(r)) if len(r) else DEFAULT_CRATER_R


DUST_SOURCES = ("auto", "prior")


class ObstacleSensing(Sensing):
    name = "obstacle"
    frame_detections = True  # a dialect frame waits for its ETGOA_DETECTIONS: dust may come from them
    messages = HEADING_TYPES + RANGE_TYPES  # what the loop hands to on_message
    # the heading comes at a steady rate too (companion/streams.py asks for it)
    streams = {"ATTITUDE": (0.1, "the heading that turns body-frame obstacle sweeps", mav.MAV_DATA_STREAM_EXTRA1)}

    def __init__(self, view, chart, dust: str = "auto", max_age_s: float = 1.0, clock=time.monotonic):
        if dust not in DUST_SOURCES:
            raise ValueError(f"--obstacle-dust {dust!r}: choose one of {', '.join(DUST_SOURCES)}")
        self.dust = dust
        prior = np.asarray(chart, float).reshape(-1, 4)  # the episode's a-priori map: where the crater map starts
        self.map = ObstacleMap(prior, crater_radius(prior))
        self.fov = float(view.vehicle.fov_radius)
        self.cell_m = float(view.world.cell_size_m)
        self.max_age_s = max_age_s
        self.clock = clock
        self.heading: float | None = None
        self.sweeps: dict[tuple, tuple[float, object]] = {}  # source -> (arrived, Sweep)
        self.received = self.used = self.empty_reads = 0
        self.dropped: Counter = Counter()  # by message type
        self._last_step = -1

    def on_message(self, m) -> None:
        t = m.get_type()
        try:
            if t in HEADING_TYPES:
                if m.get_srcComponent() == mav.MAV_COMP_ID_AUTOPILOT1:
                    h = heading_of(m)
                    self.heading = self.heading if h is None else h
                return
            if t == "OBSTACLE_DISTANCE":
                sweep, key = parse_obstacle_distance(m, self.heading, self.cell_m), (t, m.get_srcComponent())
            elif t == "DISTANCE_SENSOR":
                sweep, key = parse_distance_sensor(m, self.heading, self.cell_m), (t, m.get_srcComponent(), m.id)
            else:
                return
            if key not in self.sweeps and len(self.sweeps) >= MAX_SOURCES:
                raise ValueError(f"more than {MAX_SOURCES} range sources")
        except (ValueError, TypeError, AttributeError, OverflowError) as e:
            self.dropped[t] += 1
            n = sum(self.dropped.values())
            if n <= 3 or n % 100 == 0:  # a flood of garbage must not flood the log too
                log.warning("%s dropped (%d so far): %s", t, n, e)
            return
        self.sweeps[key] = (self.clock(), sweep)
        self.received += 1

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        if step < self._last_step:
            self.map.reset()  # a new episode: its map starts from the a-priori map again
            self.sweeps.clear()
        self._last_step = step
        now = self.clock()
        fresh = [s for at, s in self.sweeps.values() if now - at <= self.max_age_s]
        self.sweeps.clear()  # a sweep is evidence from one pose: used once
        if fresh:
            self.used += len(fresh)
            self.map.update(x, y, np.concatenate([s.bearings for s in fresh]),
                            np.concatenate([s.ranges for s in fresh]),
                            np.concatenate([np.full(len(s.ranges), s.max_cells) for s in fresh]))
        else:
            self.empty_reads += 1  # no new evidence: the map stands
        seen = detections(self.map.hazards, x, y, self.fov)
        s = getattr(frame, "sensor", None)
        if self.dust == "prior" or s is None or not hasattr(s, "n_detections") or getattr(s, "own", False):
            return counts(seen, x, y)
        # dust as the vehicle's own frame reports it; craters from the ranges
        dust = tuple(h for h in frame.hazards() if h.kind == "dust")
        r = counts(tuple(h for h in seen if h.kind == "crater") + dust, x, y)
        return Reading(r.detections, r.craters, s.dust, bool(s.flags & mav.ETGOA_SENSOR_FLAGS_IN_DUST), r.crater_hit)

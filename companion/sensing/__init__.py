"""Where the companion's hazard detections come from: one small interface, one module per source.

A source answers one question per step: given the vehicle's position estimate (cells) at that
step, what does the sensor report? (`Sensing.read` -> `Reading`). Sources:

| name | module | what it reads |
|---|---|---|
| `etgoa` | `dialect.py` | the vehicle's own ETGOA_SENSOR + ETGOA_DETECTIONS (this project's SITL; the default) |
| `virtual` | `virtual.py` | a hazard map (the spec's a-priori map for the seed, or a map file) at the reported position |
| `zenoh` | `perception.py` | the latest detections a perception process published on `<prefix>/<vehicle>/detections` |
| `obstacle` | `obstacle.py` | the vehicle's standard OBSTACLE_DISTANCE / DISTANCE_SENSOR ranges, folded into a crater map |

`make_sensing` builds one from the command line's choice. A source never raises on bad input:
what it cannot believe it drops and counts (`dropped`). A source that reads MAVLink names the
message types in `messages`; the loop hands it each of them from the vehicle (`on_message`),
and asks for the streams in `streams` beside its own (companion/streams.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from mission_specs import Hazard

SOURCES = ("etgoa", "virtual", "zenoh", "obstacle")


def hazard_entry(i: int, h, width: int, height: int, default_r: float | None = None) -> tuple[str, float, float, float]:
    """(kind, x, y, r) of entry i of a `hazards` list (a map file, a perception payload); ValueError if bad.

    x, y, r must be finite numbers (not booleans), r in (0, grid diagonal], the circle touching
    the grid. `default_r` stands in for a missing r (map files); without it r is required.
    """
    if not isinstance(h, dict) or h.get("kind") not in ("crater", "dust"):
        raise ValueError(f"hazards[{i}]: needs kind \"crater\" or \"dust\"")
    vals = [h.get("x"), h.get("y"), h.get("r", default_r)]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in vals):
        raise ValueError(f"hazards[{i}]: x, y{'' if default_r is None else ' (and r)'} must be finite numbers")
    x, y, r = (float(v) for v in vals)
    diag = math.hypot(width, height)
    if not 0 < r <= diag:
        raise ValueError(f"hazards[{i}]: r must be finite and in (0, {diag:.0f}] cells")
    if not (-r <= x <= width - 1 + r and -r <= y <= height - 1 + r):
        raise ValueError(f"hazards[{i}]: ({x:g}, {y:g}) is off the {width}x{height} grid")
    return h["kind"], x, y, r


@dataclass(frozen=True)
class Reading:
    """What the sensor reports at one step."""

    detections: tuple[Hazard, ...]
    craters: int  # craters in view
    dust: int  # dust zones in view
    in_dust: bool  # the vehicle stands in a dust zone
    crater_hit: bool  # the vehicle stands in a crater (a hit, when a step ends there)


def counts(detections, x: float, y: float) -> Reading:
    """A Reading from hazards in view: counts by kind, and whether (x, y) lies inside a dust zone or a
    crater (distance < r, the kernel's rule)."""
    craters = dust = 0
    in_dust = in_crater = False
    for h in detections:
        inside = (h.x - x) ** 2 + (h.y - y) ** 2 < h.r * h.r
        if h.kind == "dust":
            dust += 1
            in_dust = in_dust or inside
        else:
            craters += 1
            in_crater = in_crater or inside
    return Reading(tuple(detections), craters, dust, in_dust, in_crater)


class Sensing:
    """The interface. `frame_detections`: the dialect's ETGOA_DETECTIONS are needed to complete a
    frame; `observes_frame`: the frame's own counts and flags are the observation (the `etgoa`
    source: the loop builds it from the frame as it always did)."""

    name = "none"
    frame_detections = False
    observes_frame = False
    messages: tuple[str, ...] = ()  # MAVLink message types this source reads (on_message)
    streams: dict = {}  # message -> (interval s, why, legacy data stream), as companion.streams.NEEDED

    def on_message(self, m) -> None:
        pass

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        raise NotImplementedError

    def close(self) -> None:
        pass


def make_sensing(name: str, view, chart, map_file: str | None = None, zenoh_config=None,
                 vehicle_id: str = "", prefix: str = "etgoa", obstacle_dust: str = "auto") -> Sensing:
    """The source called `name` (`chart`: the episode's a-priori map, which the virtual sensor
    reports and the obstacle map starts from); raises ValueError for a bad choice or map file."""
    if name == "etgoa":
        from companion.sensing.dialect import DialectSensing

        return DialectSensing()
    if name == "virtual":
        from companion.sensing.virtual import VirtualSensing, load_map

        hazards = load_map(map_file, view) if map_file else chart
        return VirtualSensing(hazards, view.vehicle.fov_radius)
    if name == "zenoh":
        from companion.sensing.perception import PerceptionSensing

        if zenoh_config is None:
            raise ValueError("--sensing zenoh needs a zenoh session (not with --no-feed)")
        return PerceptionSensing(zenoh_config, view, vehicle_id, prefix)
    if name == "obstacle":
        from companion.sensing.obstacle import ObstacleSensing

        return ObstacleSensing(view, chart, dust=obstacle_dust)
    raise ValueError(f"--sensing {name!r}: choose one of {', '.join(SOURCES)}")

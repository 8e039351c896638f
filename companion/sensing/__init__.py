"""Where the companion's hazard detections come from: one small interface, one module per source.

A source answers one question per step: given the vehicle's position estimate (cells) at that
step, what does the sensor report? (`Sensing.read` -> `Reading`). Sources:

| name | module | what it reads |
|---|---|---|
| `etgoa` | `dialect.py` | the vehicle's own ETGOA_SENSOR + ETGOA_DETECTIONS (this project's SITL; the default) |
| `virtual` | `virtual.py` | a hazard map (the spec's a-priori map for the seed, or a map file) at the reported position |
| `zenoh` | `perception.py` | the latest detections a perception process published on `<prefix>/<vehicle>/detections` |

`make_sensing` builds one from the command line's choice. A source never raises on bad input:
what it cannot believe it drops and counts (`dropped`).
"""
from __future__ import annotations

from dataclasses import dataclass

from etgoa.model.spec import Hazard

SOURCES = ("etgoa", "virtual", "zenoh")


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
    frame (only the `etgoa` source)."""

    name = "none"
    frame_detections = False

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        raise NotImplementedError

    def close(self) -> None:
        pass


def make_sensing(name: str, view, seed: int, map_file: str | None = None, zenoh_config=None,
                 vehicle_id: str = "", prefix: str = "etgoa") -> Sensing:
    """The source called `name`; raises ValueError for a bad choice or map file."""
    if name == "etgoa":
        from companion.sensing.dialect import DialectSensing

        return DialectSensing()
    if name == "virtual":
        from companion.sensing.virtual import VirtualSensing, load_map

        hazards = load_map(map_file, view) if map_file else view.known_map(seed)
        return VirtualSensing(hazards, view.vehicle.fov_radius)
    if name == "zenoh":
        from companion.sensing.perception import PerceptionSensing

        if zenoh_config is None:
            raise ValueError("--sensing zenoh needs a zenoh session (not with --no-feed)")
        return PerceptionSensing(zenoh_config, view, vehicle_id, prefix)
    raise ValueError(f"--sensing {name!r}: choose one of {', '.join(SOURCES)}")

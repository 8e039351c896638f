"""Grid cells <-> local NED metres <-> WGS-84 latitude/longitude, at a spec's origin.

Cell (x, y) has its centre x * cell_size_m east and y * cell_size_m north of the origin
(cell (0, 0) sits on the origin). Latitude/longitude use the local tangent plane of a sphere
of the WGS-84 equatorial radius (the flat-earth approximation ArduPilot and PX4 use for
short offsets): across a 1000-cell grid of 2 m cells the error is far below a cell.
Pure functions of the frame, no I/O, so the vehicle and the companion share one mapping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6378137.0


@dataclass(frozen=True)
class GridFrame:
    origin_lat: float  # degrees, latitude of cell (0, 0)
    origin_lon: float  # degrees, longitude of cell (0, 0)
    origin_alt_m: float  # metres above mean sea level of the (flat) ground
    cell_size_m: float  # edge of one cell, metres
    width: int = 0  # cells east (0 = unbounded, no clipping)
    height: int = 0  # cells north

    @classmethod
    def from_spec(cls, spec) -> "GridFrame":
        w = spec.world
        return cls(w.origin_lat, w.origin_lon, w.origin_alt_m, w.cell_size_m, w.width, w.height)

    # -- cells and local NED (north, east, down) in metres
    def cell_to_ned(self, x: float, y: float) -> tuple[float, float, float]:
        return y * self.cell_size_m, x * self.cell_size_m, 0.0

    def ned_to_cell(self, north: float, east: float) -> tuple[float, float]:
        return east / self.cell_size_m, north / self.cell_size_m

    # -- local NED and latitude/longitude
    def ned_to_latlon(self, north: float, east: float) -> tuple[float, float]:
        lat = self.origin_lat + math.degrees(north / EARTH_RADIUS_M)
        lon = self.origin_lon + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(self.origin_lat))))
        return lat, lon

    def latlon_to_ned(self, lat: float, lon: float) -> tuple[float, float]:
        north = math.radians(lat - self.origin_lat) * EARTH_RADIUS_M
        east = math.radians(lon - self.origin_lon) * EARTH_RADIUS_M * math.cos(math.radians(self.origin_lat))
        return north, east

    # -- cells and latitude/longitude
    def cell_to_latlon(self, x: float, y: float) -> tuple[float, float]:
        n, e, _ = self.cell_to_ned(x, y)
        return self.ned_to_latlon(n, e)

    def latlon_to_cell(self, lat: float, lon: float) -> tuple[float, float]:
        """Fractional cell coordinates of a position (not rounded, not clipped)."""
        return self.ned_to_cell(*self.latlon_to_ned(lat, lon))

    def nearest_cell(self, lat: float, lon: float) -> tuple[int, int]:
        """The grid cell nearest to a position, clipped to the grid when its size is known."""
        fx, fy = self.latlon_to_cell(lat, lon)
        return self.clip(round(fx), round(fy))

    def clip(self, x: int, y: int) -> tuple[int, int]:
        if self.width > 0:
            x = min(max(int(x), 0), self.width - 1)
        if self.height > 0:
            y = min(max(int(y), 0), self.height - 1)
        return int(x), int(y)

    # -- MAVLink integer encodings (degrees * 1e7); round(), never int(), or cells drift
    def cell_to_e7(self, x: float, y: float) -> tuple[int, int]:
        lat, lon = self.cell_to_latlon(x, y)
        return round(lat * 1e7), round(lon * 1e7)

    def e7_to_cell(self, lat_e7: int, lon_e7: int) -> tuple[float, float]:
        return self.latlon_to_cell(lat_e7 / 1e7, lon_e7 / 1e7)

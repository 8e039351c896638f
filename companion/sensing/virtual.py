"""Virtual sensing: detections computed from a surveyed hazard map at the vehicle's reported position.

For any vehicle without a hazard sensor: a SITL that knows nothing of hazards, or a test field
whose hazards were surveyed. The sensor rule is the model's own (`mission_specs.model.kernel.detections`:
every hazard with distance <= r + FOV), so with the map the truth uses, the readings equal the
dialect's (the lockstep test checks it decision for decision).

The map is the spec's a-priori map for the seed, or a map file (`--sensing-map FILE`):

    JSON  {"schema": "etgoa.hazard_map/1", "hazards": [{"kind": "crater", "x": 12, "y": 20, "r": 2.0}, ...]}
    TOML  schema = "etgoa.hazard_map/1"
          [[hazards]]
          kind = "crater"   # or "dust"
          x = 12            # cells east of the spec's origin
          y = 20            # cells north
          r = 2.0           # cells; optional, default 2.0

At most MAX_HAZARDS entries; a bad entry fails the load with its index (a map is written by
hand: refusing is better than guessing).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from companion.sensing import Reading, Sensing, hazard_entry
from mission_specs.model.hazards import CRATER, KIND_CODE
from mission_specs.model.kernel import detections

MAP_SCHEMA = "etgoa.hazard_map/1"
MAX_HAZARDS = 100_000
MAX_FILE_BYTES = 16 << 20
DEFAULT_R = 2.0


def parse_map(doc, width: int, height: int) -> np.ndarray:
    """A map document (dict) -> (K, 4) hazard array; raises ValueError saying what is wrong."""
    if not isinstance(doc, dict):
        raise ValueError("a hazard map is an object with a `hazards` list")
    schema = doc.get("schema", MAP_SCHEMA)
    if schema != MAP_SCHEMA:
        raise ValueError(f"schema {schema!r}: this companion reads {MAP_SCHEMA!r}")
    items = doc.get("hazards")
    if not isinstance(items, list) or len(items) > MAX_HAZARDS:
        raise ValueError(f"`hazards` must be a list of at most {MAX_HAZARDS} entries")
    rows = []
    for i, h in enumerate(items):
        kind, x, y, r = hazard_entry(i, h, width, height, default_r=DEFAULT_R)
        rows.append((x, y, r, KIND_CODE[kind]))
    return np.array(rows, dtype=float).reshape(-1, 4)


def load_map(path: str, view) -> np.ndarray:
    """Read a map file (.json or .toml) for the view's grid; raises ValueError."""
    p = Path(path)
    try:
        if p.stat().st_size > MAX_FILE_BYTES:
            raise ValueError(f"{path}: larger than {MAX_FILE_BYTES >> 20} MiB")
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ValueError(f"{path}: {e.strerror or e}") from None
    try:
        if p.suffix.lower() == ".toml":
            import tomllib

            doc = tomllib.loads(text)
        else:
            doc = json.loads(text)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    try:
        return parse_map(doc, view.world.width, view.world.height)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None


class VirtualSensing(Sensing):
    name = "virtual"

    def __init__(self, hazards: np.ndarray, fov_radius: float):
        self.hazards = np.asarray(hazards, dtype=float).reshape(-1, 4)
        self.fov = float(fov_radius)

    def read(self, step: int, x: float, y: float, frame=None) -> Reading:
        seen = detections(self.hazards, x, y, self.fov)  # the hazards themselves: the truth's ETGOA_DETECTIONS rule
        h = self.hazards
        if not len(h):
            return Reading((), 0, 0, False, False)
        # counts and inside-tests as MapTables computes the truth's ETGOA_SENSOR (same formula, same bits)
        d = np.sqrt(((np.array([[x, y]], float) - h[:, :2]) ** 2).sum(axis=1))
        crater = h[:, 3].astype(int) == CRATER
        view = d <= h[:, 2] + self.fov
        inside = d < h[:, 2]
        return Reading(seen, int(view[crater].sum()), int(view[~crater].sum()), bool(inside[~crater].any()),
                       bool(inside[crater].any()))

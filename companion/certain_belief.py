"""The agent's belief map of hazards, corrected in situ from what the sensor reports.

Hazards reported in the field of view are added; believed hazards that would be in view
(distance <= r + fov) but were not reported are removed; nothing outside the view changes.
So after an update the believed hazards in view are exactly the reported ones. The rollouts
drive this one map with the motion noise the [vehicle] table gives: nothing about motion is learnt.
"""
from __future__ import annotations

import numpy as np

from mission_specs.model.hazards import as_array, hazard_keys

from companion.rollouts import Model


class BeliefMap:
    def __init__(self, hazards: np.ndarray, fov_radius: float):
        self.hazards = np.asarray(hazards, float).reshape(-1, 4).copy()  # (K, 4): x, y, r, kind
        self.fov_radius = fov_radius
        self.version = 0  # bumped on every change, so the model rebuilds its tables lazily
        self._loaded = -1  # the version the model's tables were last built from
        self.motion = None

    @property
    def out_of_date(self) -> bool:
        """Whether a view has contradicted the a-priori map: every change to this map is one."""
        return self.version > 0

    def load(self, model: Model, rng: np.random.Generator | None = None) -> None:
        """Give the rollouts this map, rebuilding the model's tables only if it changed since the last time."""
        if self._loaded != self.version:
            model.set_map(self.hazards)
            self._loaded = self.version

    def update(self, x: float, y: float, detections, blind: bool = False, step: int | None = None) -> bool:
        """Fold one step's detections (Hazard objects or a (D, 4) array) in; True if the map changed.

        `blind`: the sensor may have missed hazards this step (in dust), so believed hazards in view
        that were not reported stay; reported ones are added. `step` is not read: this map has no time."""
        det = (detections if isinstance(detections, np.ndarray) else as_array(detections)).reshape(-1, 4)
        h = self.hazards
        in_view = np.hypot(h[:, 0] - x, h[:, 1] - y) <= h[:, 2] + self.fov_radius
        seen = h[in_view]
        if blind:
            known = set(hazard_keys(seen))
            new = np.array([key not in known for key in hazard_keys(det)], bool)
            if not new.any():
                return False
            det = np.vstack([seen, det[new]])
        if len(seen) == len(det) and _same_rows(seen, det):
            return False
        self.hazards = np.vstack([h[~in_view], det])
        self.version += 1
        return True


def _same_rows(a: np.ndarray, b: np.ndarray) -> bool:
    if not len(a):
        return True
    order_a = np.lexsort(a.T[::-1])
    order_b = np.lexsort(b.T[::-1])
    return bool(np.array_equal(a[order_a], b[order_b]))


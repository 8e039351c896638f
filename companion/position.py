"""Position estimate from the vehicle's reported (possibly dust-degraded) position: a Kalman filter.

State: the vehicle's (x, y) in cells. Between reports the rover moves at most one cell, so
the prior is a random walk (F = I, Q = q I); the report's noise R is the sensor's sigma
inside dust and zero outside. With R = 0 the gain is I and the estimate is the report
itself, so on the paper's specs (no position noise) decisions are exactly those of the
in-process run.
"""
from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

MOVE_VAR = 1.0  # cells^2 per step: one grid move


class PositionEstimator:
    def __init__(self, x: float, y: float, dust_sigma_cells: float, width: int, height: int):
        self.kf = KalmanFilter(dim_x=2, dim_z=2)
        self.kf.x = np.array([float(x), float(y)])  # state: position in cells
        self.kf.F = np.eye(2)  # x' = x (+ process noise)
        self.kf.H = np.eye(2)  # z = x (+ measurement noise)
        self.kf.P = np.eye(2) * 1e-9  # the start cell is known
        self.kf.Q = np.eye(2) * MOVE_VAR  # Q: one move per step
        self.dust_var = float(dust_sigma_cells) ** 2
        self.width, self.height = width, height

    @classmethod
    def for_view(cls, view, x: float, y: float) -> "PositionEstimator":
        """The estimator of the agent's model (its [vehicle] noise, not the truth's), started at (x, y)."""
        w = view.world
        return cls(x, y, view.vehicle.dust_position_noise_m / w.cell_size_m, w.width, w.height)

    def update(self, x: float, y: float, in_dust: bool) -> tuple[int, int]:
        """Fold one report in; returns the estimated cell."""
        r = self.dust_var if in_dust else 0.0
        if r == 0.0:
            # exact report: the posterior is the measurement whatever the prior (K = I), so the
            # predict step is skipped too (it would only be overwritten); no 0/0 of a 0-variance update
            self.kf.x = np.array([float(x), float(y)])
            self.kf.P = np.eye(2) * 1e-9
            ex, ey = float(x), float(y)
        else:
            self.kf.predict()  # P = FPF' + Q
            self.kf.update(np.array([x, y], float), R=np.eye(2) * r)  # x = x + K(z - Hx)
            ex, ey = float(self.kf.x[0]), float(self.kf.x[1])
        cx = min(max(int(round(ex)), 0), self.width - 1)  # round half to even, as np.rint
        cy = min(max(int(round(ey)), 0), self.height - 1)
        return cx, cy

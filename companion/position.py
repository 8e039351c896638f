"""Position estimate from the vehicle's reported (possibly dust-degraded) position: a Kalman filter.

State: the vehicle's (x, y) in cells. Between reports the rover moves at most one cell, so
the prior is a random walk (F = I, Q = q I); the report's noise R is the sensor's sigma
inside dust and zero outside. With R = 0 the gain is I and the estimate is the report
itself, so on the paper's specs (no position noise) decisions are exactly those of the
in-process run.

The filter is filterpy's `KalmanFilter` (predict; update with the Joseph form) written out with the
same numpy operations in the same order, so its estimates are those filterpy gave, bit for bit
(tests/companion/test_lean_install.py), without filterpy's scipy and matplotlib onboard.
"""
from __future__ import annotations

import numpy as np

MOVE_VAR = 1.0  # cells^2 per step: one grid move
# the covariance of a position known exactly: copied, never handed out (eye() a step cost 3 us)
_KNOWN_P = np.eye(2) * 1e-9


class KalmanFilter:
    """filterpy.kalman.KalmanFilter's predict and update for a 1-d state, as filterpy computes them."""

    def __init__(self, dim_x: int, dim_z: int):
        self.x = np.zeros(dim_x)
        self.P = np.eye(dim_x)
        self.F = np.eye(dim_x)
        self.H = np.zeros((dim_z, dim_x))
        self.Q = np.eye(dim_x)
        self._I = np.eye(dim_x)

    def predict(self) -> None:
        self.x = np.dot(self.F, self.x)  # x = Fx
        self.P = 1.0 * np.dot(np.dot(self.F, self.P), self.F.T) + self.Q  # P = FPF' + Q (filterpy's alpha^2 = 1)

    def update(self, z: np.ndarray, R: np.ndarray) -> None:
        y = z - np.dot(self.H, self.x)  # innovation
        PHT = np.dot(self.P, self.H.T)
        S = np.dot(self.H, PHT) + R  # S = HPH' + R
        K = np.dot(PHT, np.linalg.inv(S))  # K = PH'S^-1
        self.x = self.x + np.dot(K, y)
        I_KH = self._I - np.dot(K, self.H)
        self.P = np.dot(np.dot(I_KH, self.P), I_KH.T) + np.dot(np.dot(K, R), K.T)  # Joseph form


class PositionEstimator:
    def __init__(self, x: float, y: float, dust_sigma_cells: float, width: int, height: int):
        self.kf = KalmanFilter(dim_x=2, dim_z=2)
        self.kf.x = np.array([float(x), float(y)])  # state: position in cells
        self.kf.F = np.eye(2)  # x' = x (+ process noise)
        self.kf.H = np.eye(2)  # z = x (+ measurement noise)
        self.kf.P = _KNOWN_P.copy()  # the start cell is known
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
            self.kf.P = _KNOWN_P.copy()
            ex, ey = float(x), float(y)
        else:
            self.kf.predict()  # P = FPF' + Q
            self.kf.update(np.array([x, y], float), R=np.eye(2) * r)  # x = x + K(z - Hx)
            ex, ey = float(self.kf.x[0]), float(self.kf.x[1])
        cx = min(max(int(round(ex)), 0), self.width - 1)  # round half to even, as np.rint
        cy = min(max(int(round(ey)), 0), self.height - 1)
        return cx, cy

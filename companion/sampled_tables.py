"""Per-cell lookups for M sampled maps at once, so rollouts can each drive through their own map.

`MapTables` answers, for one map, "is cell c in a crater / in dust, how many hazards are in
view from c". Here the same four tables are built for every sample of a `MapSamples`, as
(M, C) arrays flattened to (M * C,), so a rollout on map m looks cell c up at m * C + c.

Hazards centred on whole cells (all generated ones, and every unmapped one the belief draws)
are counted on a grid per sample; a hazard's footprint and its field of view are then the
same stamp wherever it lies, so each table is the count grid convolved with a stamp (one FFT
per kind, two products). Hazards off whole cells, or of another radius, take the direct path:
their (K, C) indicator rows, summed per sample by a 0/1 matrix product.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mission_specs.model.hazards import CRATER, DUST
from mission_specs.model.kernel import Grid

from companion.map_samples import MapSamples


@dataclass
class SampledTables:
    n_maps: int
    n_cells: int
    in_crater: np.ndarray  # (M * C,) bool
    in_dust: np.ndarray  # (M * C,) bool
    craters_fov: np.ndarray  # (M * C,) int32
    dust_fov: np.ndarray  # (M * C,) int32

    @classmethod
    def build(cls, grid: Grid, samples: MapSamples, fov_radius: float) -> "SampledTables":
        M, W, H = samples.n_maps, grid.width, grid.height
        C = W * H
        out = {}
        for kind in (CRATER, DUST):
            inside = np.zeros((M, C), bool)
            view = np.zeros((M, C), np.int32)
            # every hazard of this kind, with the samples it is in: (K, 4) rows and (M, K) membership
            base = samples.base[samples.base[:, 3] == kind]
            pcols = samples.prior[:, 3] == kind
            rows = np.vstack([base, samples.prior[pcols]])
            member = np.hstack([np.ones((M, len(base)), bool), samples.prior_in[:, pcols]])
            on_grid = _on_cells(rows, samples.unmapped_r, W, H)
            counts = np.zeros((M, W, H), np.float32)
            if on_grid.any():  # each sample's cell-centred hazards counted on its grid
                cells = (rows[on_grid, 0] * H + rows[on_grid, 1]).astype(np.int64)
                flat = counts.reshape(M, C)
                for m in range(M):
                    flat[m] += np.bincount(cells, weights=member[m, on_grid], minlength=C)
            unmapped = samples.unmapped.get(kind)
            if unmapped is not None:
                counts += unmapped
            if counts.any():
                stamp_in, stamp_view = _stamps(samples.unmapped_r, fov_radius)
                conv_in, conv_view = _convolve(counts, (stamp_in, stamp_view))
                inside |= (conv_in > 0.5).reshape(M, C)
                view += np.rint(conv_view).astype(np.int32).reshape(M, C)
            off = ~on_grid
            if off.any():
                f_in, f_view = _footprints(rows[off], grid.cell_xy(), fov_radius)
                z = member[:, off].astype(np.float32)
                inside |= (z @ f_in) > 0.5
                view += np.rint(z @ f_view).astype(np.int32)
            out[kind] = (inside.reshape(-1), view.reshape(-1))
        return cls(M, C, out[CRATER][0], out[DUST][0], out[CRATER][1], out[DUST][1])


def _on_cells(rows: np.ndarray, r: float, W: int, H: int) -> np.ndarray:
    """Rows the stamp path can take: centred on a cell of the grid, with the stamp's radius."""
    if not len(rows):
        return np.zeros(0, bool)
    x, y = rows[:, 0], rows[:, 1]
    return (x == np.round(x)) & (y == np.round(y)) & (x >= 0) & (x < W) & (y >= 0) & (y < H) & (rows[:, 2] == r)


def _stamps(r: float, fov_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A hazard on a cell: the cells inside it (d < r) and the cells that see it (d <= r + fov)."""
    k = int(np.ceil(r + fov_radius))
    dx, dy = np.meshgrid(np.arange(-k, k + 1, dtype=float), np.arange(-k, k + 1, dtype=float), indexing="ij")
    d = np.sqrt(dx ** 2 + dy ** 2)  # as MapTables computes it, so the two paths agree at the boundary
    return (d < r).astype(np.float32), (d <= r + fov_radius).astype(np.float32)


def _convolve(counts: np.ndarray, stamps) -> list[np.ndarray]:
    """counts (M, W, H) convolved with each (2k+1, 2k+1) stamp, cropped to the grid ('same').

    In single precision: the results are small integer sums (rounded by the caller), and the
    error of a float32 FFT of this size is orders of magnitude below 0.5.
    """
    M, W, H = counts.shape
    k = stamps[0].shape[0] // 2
    shape = (W + 2 * k, H + 2 * k)  # numpy's FFT (no scipy onboard) takes any length
    F = np.fft.rfft2(counts, s=shape, axes=(1, 2))
    res = []
    for s in stamps:
        full = np.fft.irfft2(F * np.fft.rfft2(s, s=shape), s=shape, axes=(1, 2))
        res.append(full[:, k:k + W, k:k + H])
    return res


def _footprints(hazards: np.ndarray, xy: np.ndarray, fov_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(K, C) float32 indicators: cell inside hazard k (d < r); hazard k in view from the cell (d <= r + fov)."""
    d = np.sqrt(((xy[None, :, :] - hazards[:, None, :2]) ** 2).sum(axis=2))
    r = hazards[:, 2:3]
    return (d < r).astype(np.float32), (d <= r + fov_radius).astype(np.float32)

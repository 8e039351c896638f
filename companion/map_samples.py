"""Sampled maps, and what the belief draws them by.

`MapSamples` is what the rollouts drive through: M maps stored as the hazards they share plus
each sample's own ones (`companion.sampled_tables` turns them into per-cell lookups). The rest is
the a-priori map's structure a sample is drawn from: its groups (clusters), where such a group
lies relative to the mission's goals, and so where a group that moved is likely to be now.
How the map belief uses them: `companion.map_belief`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MapSamples:
    """M sampled maps, stored as the hazards they share plus each sample's own ones."""

    n_maps: int
    base: np.ndarray  # (B, 4) hazards in every sample (the seen ones)
    prior: np.ndarray  # (P, 4) a-priori hazards not yet seen
    prior_in: np.ndarray  # (M, P) bool: sample m keeps prior hazard p
    unmapped: dict  # kind -> (M, W, H) int: unmapped hazards drawn per sample and cell
    unmapped_r: float  # their radius

    def hazards(self, m: int) -> np.ndarray:
        """Sample m's map as one (K, 4) array (for tests and pictures; rollouts use the tables)."""
        rows = [self.base, self.prior[self.prior_in[m]]]
        for k, counts in self.unmapped.items():
            xs, ys = np.nonzero(counts[m])
            n = counts[m][xs, ys]
            rows.append(np.column_stack([np.repeat(xs, n), np.repeat(ys, n), np.full(n.sum(), self.unmapped_r),
                                         np.full(n.sum(), k)]).astype(float))
        return np.vstack(rows)


def draw(cdf: np.ndarray, rng: np.random.Generator) -> int:
    """An index drawn in proportion to the increments of a cumulative sum."""
    return min(int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right")), len(cdf) - 1)


def group_placement(h: np.ndarray, group: np.ndarray, anchors: np.ndarray, cell_xy: np.ndarray):
    """Where a group of hazards lies, learnt from the a-priori map: (per-anchor cell densities (A, C),
    each group's anchor, each group's size), or None without hazards or goals.

    The map is one draw of how this world places its hazards; what it shows of that placement is
    how far its groups' centroids lie from the nearest goal. A moved group is taken to be placed
    the same way: near a goal, at an isotropic Gaussian offset whose per-axis scale s matches the
    map's groups, s^2 = mean(d^2) / 2 over the groups' centroid distances d, each group weighted by
    its size (at least one cell). A map of scattered hazards (many small groups, far from goals)
    gives a large s and so a nearly uniform placement; one whose clusters sit on the goals a tight one."""
    if not len(h) or not len(anchors):
        return None
    ids, size = np.unique(group, return_counts=True)
    centroids = np.array([h[group == g, :2].mean(axis=0) for g in ids])
    d2_all = ((centroids[:, None, :] - anchors[None]) ** 2).sum(-1)
    d2 = d2_all.min(axis=1)
    # weighted by group size: a stray hazard or two far from the clusters says little of where clusters lie
    s2 = max(float((size * d2).sum() / size.sum()) / 2.0, 1.0)
    cd2 = ((cell_xy[None, :, :] - anchors[:, None, :]) ** 2).sum(-1)
    w = np.exp(-cd2 / (2.0 * s2))
    w += 1e-12 * w.max()  # never zero: a cell far from every goal stays possible
    anchor_of = np.full(group.max() + 1, -1)
    anchor_of[ids] = d2_all.argmin(axis=1)
    size_of = np.zeros(group.max() + 1, int)
    size_of[ids] = size
    return w, anchor_of, size_of


def hazard_groups(h: np.ndarray, link: float) -> np.ndarray:
    """Group label per hazard: connected components of hazards within `link` cells of each other, labelled
    in the order of each component's first hazard (as scipy's connected_components labels them)."""
    if not len(h):
        return np.zeros(0, int)
    xy = h[:, :2]
    near = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(-1) <= link * link  # (K, K): a map has hundreds at most
    label = np.full(len(h), -1)
    n = 0
    for i in range(len(h)):
        if label[i] >= 0:
            continue
        label[i], todo = n, [i]
        while todo:
            j = todo.pop()
            new = np.flatnonzero(near[j] & (label < 0))
            label[new] = n
            todo.extend(new.tolist())
        n += 1
    return label

"""The probabilistic map belief: how far the a-priori map is still trusted, how dense unmapped hazards are.

The certain belief (`companion.certain_belief.BeliefMap`) keeps the a-priori map with full confidence
wherever the sensor has not looked, which is exactly wrong after the world has changed. This
belief keeps, per hazard kind k (crater, dust):

    seen        hazards the sensor has reported; certain until a later view contradicts them
    prior       a-priori hazards not yet seen; each is still there with probability rho_k
    rho_k    ~  Beta(a_k, b_k)          a_k += 1 per prior hazard confirmed in view,
                                        b_k += 1 per prior (or seen) hazard refuted in view
    lambda(c)   ~ Gamma(2 alpha0 + N(c) + kappa g, beta0 + V(c) + kappa)   unmapped hazards (both
                kinds) per cell c, where N(c) counts the hazards reported that no map had and V(c)
                the cells seen, both within `radius` cells of c (a kernel-smoothed Poisson rate:
                hazards come in clusters, so new ones are likelier where new ones were seen), shrunk
                toward g = N / V over the whole view with a weight of kappa cells;
                lambda_k(c) = pi_k lambda(c), pi_k = (1 + n_k) / (2 + n) the kind's share so far

A refuted prior hazard in view so lowers the trust in the prior out of view, and new hazards
in view raise the expected density where the sensor has not looked. A map sample (what the
rollouts drive through) is the seen hazards, each group (cluster) of prior hazards kept whole
with probability rho (one trust for both kinds, as an event moves a cluster's craters and dust
together; `change_unit = "hazard"`: each prior hazard of kind k with probability rho_k), and
Poisson(lambda_k x unseen cells) new hazards on uniformly drawn unseen cells, with rho_k and
lambda_k themselves drawn from their posteriors per sample, so the predicted counts and the
success probability carry the map's uncertainty. Conjugate counts keep each update O(hazards
+ cells). The priors and why: docs/architecture.md ("The map belief").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from mission_specs.model.hazards import CRATER, DUST, as_array, hazard_keys

from companion.map_samples import MapSamples, draw, group_placement, hazard_groups

KINDS = (CRATER, DUST)
BIG_GROUP = 5  # hazards: a group this large is a cluster (smaller ones are strays at its edge)


@dataclass(frozen=True)
class MapPrior:
    """Prior pseudo-counts: trust in the a-priori map, and the density of hazards it lacks."""

    prior_trust: float = 0.9  # prior mean of rho: the a-priori map is mostly right
    prior_trust_strength: float = 2.0  # a + b: how many confirmations the prior is worth
    unmapped_per_map: float = 0.5  # prior mean of unmapped hazards per kind over the whole grid
    unmapped_strength: float = 20.0  # beta0: the prior rate is worth this many seen cells
    unmapped_radius: float = 7.0  # cells: how far a sighting (or an empty view) informs the rate
    unmapped_global_weight: float = 20.0  # cells: the weight of the rate over all cells seen, everywhere
    relocate: float = 0.5  # once the map is known to be out of date: prior P(a missing group lies elsewhere)
    group_link: float = 4.0  # cells: a-priori hazards this close belong to one group (a cluster)
    relocate_near: str = "goals"  # where a moved group lands: "goals" (as the map's groups lie), "sightings"
    change_unit: str = "group"  # what an out-of-date map loses or moves: whole groups, or hazards one by one

    @classmethod
    def of(cls, belief) -> "MapPrior":
        """The prior a spec's [belief] section declares: each field here carries that section's name."""
        return cls(**{f.name: getattr(belief, f.name) for f in fields(cls)})


class MapBelief:
    def __init__(self, hazards: np.ndarray, fov_radius: float, size: tuple[int, int], prior: MapPrior = MapPrior(),
                 anchors: np.ndarray | None = None):
        h = np.asarray(hazards, float).reshape(-1, 4).copy()
        self.fov_radius = fov_radius
        self.size = size
        W, H = size
        self.cell_xy = np.stack(np.meshgrid(np.arange(W), np.arange(H), indexing="ij"), -1).reshape(-1, 2)
        self.prior_hazards = h  # (P, 4) not yet seen
        self.origin = h.copy()  # the a-priori map as given, and each hazard's group in it
        self.prior_ids = np.arange(len(h))  # row of origin each unseen prior hazard is
        self.group = hazard_groups(h, prior.group_link)
        self.refuted_ids: list[int] = []  # a-priori hazards a view showed are not where the map says
        self.confirmed_ids: list[int] = []  # a-priori hazards a view showed where the map says
        self.change_unit = prior.change_unit
        self.vanished = 0  # seen hazards a later view did not find
        self.relocate = prior.relocate
        self.relocate_near = prior.relocate_near
        anchors = np.zeros((0, 2)) if anchors is None else np.asarray(anchors, float).reshape(-1, 2)
        self._placement = group_placement(h, self.group, anchors, self.cell_xy)
        self.seen = np.zeros((0, 4))
        # a bound no world reaches (hazards are at least a cell wide) but a sensor reporting hazards that
        # are not there would pass by thousands: past it the oldest sightings are forgotten, counted
        self.max_seen, self.forgotten = 2 * W * H, 0
        # a hazard centred on a cell is "in view" within r + fov; the radius of the hazards we
        # know stands for the radius of those we do not
        self.typical_r = float(np.median(h[:, 2])) if len(h) else 2.0
        self.viewed = np.zeros(size, bool)
        self.unmapped_seen = {k: np.zeros(size) for k in KINDS}  # sightings no map had, by centre cell
        n0 = prior.prior_trust_strength
        self.a0, self.b0 = prior.prior_trust * n0, (1.0 - prior.prior_trust) * n0
        self.a = {k: self.a0 for k in KINDS}
        self.b = {k: self.b0 for k in KINDS}
        self.beta0 = prior.unmapped_strength
        self.global_weight = prior.unmapped_global_weight
        self.alpha0 = prior.unmapped_per_map / (W * H) * self.beta0
        r = int(np.floor(prior.unmapped_radius))
        dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1), indexing="ij")
        self.kernel = (np.hypot(dx, dy) <= prior.unmapped_radius).astype(float)
        self.version = 0
        self._rate, self._rate_key = {}, {}

    # -- what the rest of the core reads
    @property
    def hazards(self) -> np.ndarray:
        """The most likely map: seen hazards and every prior hazard still unseen."""
        return np.vstack([self.seen, self.prior_hazards])

    def trust(self, kind: int) -> float:
        """E[rho_k]: probability that an unseen a-priori hazard of this kind is still there."""
        return self.a[kind] / (self.a[kind] + self.b[kind])

    def rate(self, kind: int) -> tuple[np.ndarray, np.ndarray]:
        """The Gamma posterior (shape, rate) of lambda_k per cell, each (W, H); cached per version."""
        key = (kind, self.version)
        if self._rate_key.get(kind) != key:
            # sightings of either kind count toward both: craters and dust zones come together
            # (a cluster's dust surrounds its craters), so one kind's sightings foretell the other's;
            # the kind's share pi_k = (1 + n_k) / (2 + n) then splits the rate
            seen = self.unmapped_seen[CRATER] + self.unmapped_seen[DUST]
            total = {k: self.unmapped_seen[k].sum() for k in KINDS}
            share = (1.0 + total[kind]) / (2.0 + total[CRATER] + total[DUST])
            n = np.maximum(np.rint(_convolve_same(seen, self.kernel)), 0)
            v = np.maximum(np.rint(_convolve_same(self.viewed.astype(float), self.kernel)), 0)
            # shrink toward the rate seen over the whole view, worth `unmapped_global_weight` cells: a world
            # that has shown many hazards no map had probably holds more where nobody has looked
            g = seen.sum() / max(float(self.viewed.sum()), 1.0)
            kappa = self.global_weight
            # lambda_k(c) = pi_k lambda(c): a Gamma scaled by pi_k is a Gamma with rate / pi_k
            self._rate[kind] = (2.0 * self.alpha0 + n + kappa * g, (self.beta0 + v + kappa) / (2.0 * share))
            self._rate_key[kind] = key
        return self._rate[kind]

    def expected_unmapped(self, kind: int) -> float:
        """E[number of unmapped hazards of this kind in the cells not yet seen]."""
        shape, rate = self.rate(kind)
        return float((shape / rate)[~self.viewed].sum())

    # -- in-situ update
    def update(self, x: float, y: float, detections, blind: bool = False) -> bool:
        """Fold one step's detections in; True if anything the samples depend on changed.

        `blind`: the sensor may have missed hazards this step (the rover is in dust and the model
        says dust hides some), so only what it reported counts: nothing in view is refuted and no
        cell counts as seen empty."""
        if len(detections) and hasattr(detections[0], "kind"):  # Hazard objects, as an Observation has them
            detections = as_array(detections)
        det = np.asarray(detections, float).reshape(-1, 4)
        fov = self.fov_radius
        changed = False
        # cells whose centre would be in view: their emptiness is evidence about the density
        newly = self._in_view(x, y, self.typical_r + fov) & ~self.viewed & (not blind)
        if newly.any():
            self.viewed |= newly
            changed = True
        used = np.zeros(len(det), bool)
        pool = _Pool(det, used)
        # a-priori hazards in view: confirmed if reported, refuted if not
        p = self.prior_hazards
        confirmed = []
        if len(p):
            in_view = np.hypot(p[:, 0] - x, p[:, 1] - y) <= p[:, 2] + fov
            if in_view.any():
                rows, ids = p[in_view], self.prior_ids[in_view]
                unseen = np.zeros(len(rows), bool)
                for i, (row, j) in enumerate(zip(rows, pool.take_all(rows))):
                    self.a[int(row[3])] += j >= 0
                    self.b[int(row[3])] += j < 0 and not blind
                    if j >= 0:
                        confirmed.append(det[j])
                        self.confirmed_ids.append(int(ids[i]))
                    elif not blind:
                        self.refuted_ids.append(int(ids[i]))
                    unseen[i] = j < 0 and blind  # missed, perhaps: it stays a prior hazard
                self.prior_hazards = np.vstack([p[~in_view], rows[unseen]])
                self.prior_ids = np.concatenate([self.prior_ids[~in_view], ids[unseen]])
                changed = True
        # seen hazards in view must be reported again; one that is not has gone
        s = self.seen
        keep = np.ones(len(s), bool)
        if len(s):
            in_view = np.flatnonzero(np.hypot(s[:, 0] - x, s[:, 1] - y) <= s[:, 2] + fov)
            for i, j in zip(in_view, pool.take_all(s[in_view])):
                if j < 0 and not blind:
                    keep[i] = False
                    self.vanished += 1
                    self.b[int(s[i, 3])] += 1.0  # the world changes: remembered maps are worth less
        unmapped = det[~used]
        W, H = self.size
        if len(unmapped):  # rint rounds half to even, as round() did per row
            cx = np.clip(np.rint(unmapped[:, 0]), 0, W - 1).astype(int)
            cy = np.clip(np.rint(unmapped[:, 1]), 0, H - 1).astype(int)
            kinds = unmapped[:, 3].astype(int)
            for k in KINDS:
                of_k = kinds == k
                if of_k.any():
                    np.add.at(self.unmapped_seen[k], (cx[of_k], cy[of_k]), 1.0)
                    # a hazard the map lacks shows it out of date as one it wrongly has
                    self.b[k] += float(of_k.sum())
        if len(unmapped) or not keep.all():
            changed = True
        self.seen = np.vstack([s[keep], np.array(confirmed).reshape(-1, 4), unmapped])
        if len(self.seen) > self.max_seen:
            self.forgotten += len(self.seen) - self.max_seen
            self.seen = self.seen[-self.max_seen:]
        if changed:
            self.version += 1
        return changed

    def _in_view(self, x: float, y: float, reach: float) -> np.ndarray:
        """(W, H): cells whose centre is within `reach` of (x, y). Only the box around it is measured
        (a cell outside it is more than a cell farther): the same floats as measuring every cell,
        for a tenth of the work on a 50 x 50 map."""
        W, H = self.size
        out = np.zeros(self.size, bool)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(reach)):
            return out
        x0, x1 = max(0, math.floor(x - reach) - 1), min(W, math.ceil(x + reach) + 2)
        y0, y1 = max(0, math.floor(y - reach) - 1), min(H, math.ceil(y + reach) + 2)
        if x0 < x1 and y0 < y1:
            dx, dy = np.arange(x0, x1)[:, None] - x, np.arange(y0, y1)[None, :] - y
            out[x0:x1, y0:y1] = np.hypot(dx, dy) <= reach
        return out

    # -- sampling maps for the rollouts
    def sample(self, n_maps: int, rng: np.random.Generator, compiled: bool = False) -> MapSamples:
        """n_maps maps drawn from the belief (`compiled`: the unmapped hazards by `companion.map_kernel`, the
        same distribution from other draws)."""
        P = len(self.prior_hazards)
        kinds = self.prior_hazards[:, 3].astype(int) if P else np.zeros(0, int)
        prior_in = np.zeros((n_maps, P), bool)
        if self.change_unit == "group":
            if P:
                # a map-changing event moves or removes clusters, not single hazards: a group is kept or
                # lost as a whole (one uniform per sample and group, against the sample's rho), and a
                # group the sensor found changed (a hazard refuted, none confirmed) is lost in every sample
                groups, col = np.unique(self.group[self.prior_ids], return_inverse=True)
                u = rng.random((n_maps, len(groups)))[:, col]
                # one trust for both kinds: an event moves a cluster's craters and its dust together
                a0, b0 = self.a0, self.b0
                rho = rng.beta(a0 + sum(self.a[k] - a0 for k in KINDS), b0 + sum(self.b[k] - b0 for k in KINDS),
                               n_maps)
                prior_in[:] = u < rho[:, None]
                changed = np.setdiff1d(self.group[self.refuted_ids], self.group[self.confirmed_ids])
                prior_in[:, np.isin(groups[col], changed)] = False
        else:
            for k in KINDS:
                cols = kinds == k
                if cols.any():
                    rho = rng.beta(self.a[k], self.b[k], n_maps)
                    prior_in[:, cols] = rng.random((n_maps, int(cols.sum()))) < rho[:, None]
        unseen = ~self.viewed
        unmapped = {}
        for k in KINDS:
            shape, rate = self.rate(k)
            counts = np.zeros((n_maps, *self.size), np.int32)
            if compiled:
                from companion.map_kernel import unmapped_counts
                counts[:, unseen] = unmapped_counts(shape[unseen], rate[unseen], n_maps, rng)
            else:
                lam = rng.gamma(shape[unseen], 1.0 / rate[unseen], (n_maps, int(unseen.sum())))
                counts[:, unseen] = rng.poisson(lam)
            unmapped[k] = counts
        if self.out_of_date:
            self._relocate(prior_in, unmapped, rng, compiled)
        return MapSamples(n_maps, self.seen.copy(), self.prior_hazards.copy(), prior_in, unmapped, self.typical_r)

    @property
    def out_of_date(self) -> bool:
        """Whether a view has shown the map wrong: an a-priori hazard refuted, a seen one gone, or one
        found that no map had."""
        return bool(self.refuted_ids) or self.vanished > 0 or any(v.any() for v in self.unmapped_seen.values())

    def _relocate(self, prior_in: np.ndarray, unmapped: dict, rng: np.random.Generator, compiled: bool = False) -> None:
        """Put each sample's missing a-priori hazards elsewhere, a group (cluster) at a time.

        A world whose map went out of date has seldom lost its hazards: they lie somewhere else
        (the paper's map-changing events move clusters). In sample m the missing hazards are the
        refuted ones and the unseen ones the sample dropped (prob. 1 - rho); each group of them
        keeps its shape and moves so that its centroid lands on an unseen cell drawn near the goals as
        the map's groups lie (`group_placement`; a cluster by a goal no other cluster holds), or, with
        `relocate_near = "sightings"`, by the unmapped-hazard rate; a hazard landing on a cell
        already seen is dropped (it would have been reported). Hazards the
        sensor found that no map had may be moved ones already, so each group moves with probability
        P(moved | not found yet) x max(0, 1 - sightings / missing). P(moved | not found yet) =
        r U / (r U + 1 - r), U the share of the grid not yet seen (the more of the world seen without
        finding them, the likelier they are gone), and r the posterior mean of "this world moves
        hazards rather than loses them", Beta(2 r0 + sightings, 2 (1 - r0) + refutations) with r0 =
        `relocate`: hazards found that no map had are evidence of moving, refutations of losing."""
        W, H = self.size
        unseen = np.flatnonzero(~self.viewed.reshape(-1))
        if not len(unseen) or self.relocate <= 0.0:
            return
        near_goals = self.relocate_near == "goals" and self._placement is not None
        if near_goals:
            # where the a-priori map keeps its groups, relative to the mission's goals
            per_anchor, anchor_of, size_of = self._placement
            per_anchor = per_anchor[:, unseen]
            mass = per_anchor.sum(axis=1)
            where = per_anchor.sum(axis=0)
            # the map's clusters keep apart: a large group lands by a goal no other large group holds
            # (in this sample), as the map's large groups each hold a goal of their own
            big = size_of >= BIG_GROUP
            holders = np.bincount(anchor_of[np.flatnonzero(big)], minlength=len(mass))
            exclusive = bool(len(holders)) and holders.max() <= 1
        else:
            # in proportion to the unmapped-hazard rate, so near hazards found that no map had (the
            # edge of a moved cluster) rather than anywhere
            where = sum(shape / r for shape, r in (self.rate(k) for k in KINDS)).reshape(-1)[unseen]
            exclusive = False
        where = where / where.sum()
        # cumulative sums drawn from by bisection: one rng.choice(p=...) per moved group re-sums U cells
        cdf_where = np.cumsum(where)
        cdf_anchor = np.cumsum(per_anchor, axis=1) if near_goals else None
        sightings = float(sum(v.sum() for v in self.unmapped_seen.values()))
        # Moved or gone? Hazards found that no map had say the world moves (or grows) hazards;
        # refutations with none found say it loses them: r ~ Beta(2 r0 + S, 2 (1 - r0) + R). Then
        # P(a group moved | not found yet): a moved group lands on a cell not yet seen with
        # probability U (the unseen share of the grid), and a gone one is never found.
        refutations = len(self.refuted_ids) + self.vanished
        r = (2.0 * self.relocate + sightings) / (2.0 + sightings + refutations)
        U = len(unseen) / (W * H)
        moved = r * U / (r * U + 1.0 - r) if r < 1.0 else 1.0
        refuted = np.array(self.refuted_ids, int)
        if compiled:
            self._relocate_compiled(prior_in, unmapped, rng, refuted, unseen, moved, sightings, exclusive,
                                    cdf_where, cdf_anchor, mass if near_goals else None,
                                    anchor_of if near_goals else None, big if near_goals else None)
            return
        for m in range(prior_in.shape[0]):
            missing = np.concatenate([refuted, self.prior_ids[~prior_in[m]]])
            if not len(missing):
                continue
            p_move = moved * max(0.0, 1.0 - sightings / len(missing))
            if exclusive:
                present = np.setdiff1d(self.group[self.prior_ids[prior_in[m]]], self.group[missing])
                present = np.union1d(present, self.group[self.confirmed_ids])
                held = set(anchor_of[present[big[present]]].tolist())
            for g in np.unique(self.group[missing]):
                if rng.random() >= p_move:
                    continue
                rows = self.origin[missing[self.group[missing] == g]]
                if exclusive and big[g]:
                    free = np.array([a for a in range(len(mass)) if a not in held]) if len(held) < len(mass) \
                        else np.arange(len(mass))
                    a = free[rng.choice(len(free), p=mass[free] / mass[free].sum())]
                    held.add(int(a))
                    target = unseen[draw(cdf_anchor[a], rng)]
                else:
                    target = unseen[draw(cdf_where, rng)]
                shift = np.array([target // H, target % H], float) - rows[:, :2].mean(axis=0)
                xy = np.rint(rows[:, :2] + shift).astype(int)
                ok = (xy[:, 0] >= 0) & (xy[:, 0] < W) & (xy[:, 1] >= 0) & (xy[:, 1] < H)
                xy, kinds = xy[ok], rows[ok, 3].astype(int)
                ok = ~self.viewed[xy[:, 0], xy[:, 1]]
                for k in KINDS:
                    sel = ok & (kinds == k)
                    np.add.at(unmapped[k][m], (xy[sel, 0], xy[sel, 1]), 1)


    def _relocate_compiled(self, prior_in, unmapped, rng, refuted, unseen, moved, sightings, exclusive, cdf_where,
                           cdf_anchor, mass, anchor_of, big) -> None:
        """The per-sample loop of `_relocate` by `companion.map_kernel.relocate`: its inputs as masks."""
        from companion.map_kernel import relocate

        M, N = prior_in.shape[0], len(self.origin)
        G = int(self.group.max()) + 1 if N else 1
        miss = np.zeros((M, N), bool)
        miss[:, refuted] = True
        miss[:, self.prior_ids] |= ~prior_in
        present = np.zeros((M, G), bool)  # groups with an a-priori hazard the sample keeps
        kept_m, kept_col = np.nonzero(prior_in)
        present[kept_m, self.group[self.prior_ids[kept_col]]] = True
        confirmed = np.zeros(G, bool)
        confirmed[self.group[np.array(self.confirmed_ids, int)]] = True
        if mass is None:  # placement by the sightings: no goals, no exclusive clusters
            mass, anchor_of, big, cdf_anchor = np.ones(1), np.zeros(G, int), np.zeros(G, bool), np.ones((1, 1))
        relocate(miss, self.group, present, confirmed, self.origin, big, anchor_of, mass, cdf_anchor, cdf_where,
                 unseen, self.viewed, self.size, moved, sightings, exclusive, rng, unmapped)


def _convolve_same(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """a convolved with an odd kernel, cropped to a's shape (scipy's fftconvolve 'same', in numpy: the
    onboard install has no scipy). The sums are counts, which the callers round."""
    (W, H), (kw, kh) = a.shape, kernel.shape
    s = (W + kw - 1, H + kh - 1)
    full = np.fft.irfft2(np.fft.rfft2(a, s) * np.fft.rfft2(kernel, s), s)
    return full[(kw - 1) // 2:(kw - 1) // 2 + W, (kh - 1) // 2:(kh - 1) // 2 + H]


class _Pool:
    """One step's detections, taken one to one by equal hazards (same centre, radius and kind).

    Equal hazards can stand on one cell (generated centres are rounded), so detections are
    matched one to one, not by lookup. Rows are keyed on a 1/1000 grid, the precision MAVLink
    and the truth share, so a match is a dictionary lookup rather than a scan per row.
    """

    def __init__(self, det: np.ndarray, used: np.ndarray):
        self.used = used
        self.free: dict[tuple, list[int]] = {}
        for j, key in enumerate(hazard_keys(det)):
            self.free.setdefault(key, []).append(j)
        for v in self.free.values():
            v.reverse()  # pop() takes the lowest index first

    def take_all(self, rows: np.ndarray) -> list[int]:
        """For each row in order, the index of a free equal detection (now used), or -1."""
        out = []
        for key in hazard_keys(rows):
            js = self.free.get(key)
            j = js.pop() if js else -1
            if j >= 0:
                self.used[j] = True
            out.append(j)
        return out

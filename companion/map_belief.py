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
                toward g = N / V over the whole view with a weight of kappa = min(kappa0, V) cells;
                lambda_k(c) ~ Gamma(pi_k (2 alpha0 + N(c) + kappa g), beta0 + V(c) + kappa), the kind's
                part, pi_k = (1 + n_k) / (2 + n) its share so far: Gamma(alpha0, beta0) with nothing seen;
                with `unmapped_explained`, while moved a-priori hazards may explain sightings, the sightings
                count at the share they do not explain (`_unexplained`)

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
from collections import OrderedDict
from dataclasses import dataclass, fields

import numpy as np

from mission_specs.model.hazards import CRATER, DUST, as_array, hazard_keys

from companion.chart_state import ChartState
from companion.map_samples import MapSamples, draw, group_placement, hazard_groups

KINDS = (CRATER, DUST)
BIG_GROUP = 5  # hazards: a group this large is a cluster (smaller ones are strays at its edge)
# new cells (seen, or with sightings) up to which `_near_counts` adds their footprints rather than convolving
# afresh: a footprint is ~150 cells of a bincount, the two FFTs ~0.1 ms
NEAR_INCREMENT_MAX = 64


@dataclass(frozen=True)
class MapPrior:
    """Prior pseudo-counts: trust in the a-priori map, and the density of hazards it lacks."""

    prior_trust: float = 0.9  # prior mean of rho: the a-priori map is mostly right
    prior_trust_strength: float = 2.0  # a + b: how many confirmations the prior is worth
    unmapped_per_map: float = 0.5  # prior mean of unmapped hazards per kind over the whole grid
    unmapped_strength: float = 20.0  # beta0: the prior rate is worth this many seen cells
    unmapped_radius: float = 7.0  # cells: how far a sighting (or an empty view) informs the rate
    unmapped_global_weight: float = 20.0  # cells: the weight of the rate over all cells seen (at most those), everywhere
    relocate: float = 0.5  # once the map is known to be out of date: prior P(a missing group lies elsewhere)
    # what a refutation weighs against "moved rather than gone" (`_relocation_inputs`); 1: one observation each
    relocate_refutation_weight: float = 1.0
    # 1: one draw per sample decides moved-or-gone for all its lost groups (an event moves the clusters it moves
    # at once), each group still moved with the same probability; 0: each group on its own draw
    relocate_together: int = 0
    # 1: a sample's lost groups that the map holds by one goal (`group_placement`'s anchor) move as one unit,
    # keeping their offsets, a unit with a large group by a goal no other large group holds (the map shows its
    # strays by their cluster and its clusters apart); 0: each group placed on its own draw
    relocate_jointly: int = 0
    # 1: while the belief relocates, the sightings no map had that the a-priori hazards missing in every sample
    # account for (`_unexplained`) are left out of the unmapped-hazard rate: a moved hazard found is not evidence
    # of hazards no map had; 0: every sighting feeds the rate, as before the field existed
    unmapped_explained: int = 0
    group_link: float = 4.0  # cells: a-priori hazards this close belong to one group (a cluster)
    # where a moved group lands, a mixture (weights normalised): near the goals as the map's groups lie from
    # them, near the hazards seen that no map had, anywhere unseen. The spec's prior file sets them
    # (mission_specs.priors); uniform alone assumes nothing of how the world places hazards.
    place_near_goals: float = 0.0
    place_near_sightings: float = 0.0
    place_uniform: float = 1.0
    change_unit: str = "group"  # what an out-of-date map loses or moves: whole groups, or hazards one by one
    # the chart's two states (`ChartState`): 0 keeps one time-invariant trust, Beta(prior_trust, ...)
    change_rate: float = 0.0
    change_step_lo: int = 0
    change_step_hi: int = 0
    changed_trust: float = 0.5
    changed_trust_strength: float = 2.0
    changed_new_per_cell: float = 0.0  # hazards no map had per cell, with the chart changed and not
    unchanged_new_per_cell: float = 0.0

    @classmethod
    def of(cls, belief) -> "MapPrior":
        """The prior a spec's [belief] section declares: each field here carries that section's name."""
        return cls(**{f.name: getattr(belief, f.name) for f in fields(cls)})


class MapBelief:
    def __init__(self, hazards: np.ndarray, fov_radius: float, size: tuple[int, int], prior: MapPrior = MapPrior(),
                 anchors: np.ndarray | None = None, compiled: bool = False):
        h = np.asarray(hazards, float).reshape(-1, 4).copy()
        # the compiled path folds a step's detections in by `companion.sighting_kernel` (the same answers)
        self.compiled = compiled
        self.fov_radius = fov_radius
        self.size = size
        W, H = size
        self.prior_hazards = h  # (P, 4) not yet seen
        self.origin = h.copy()  # the a-priori map as given, and each hazard's group in it
        self.prior_ids = np.arange(len(h))  # row of origin each unseen prior hazard is
        anchors = np.zeros((0, 2)) if anchors is None else np.asarray(anchors, float).reshape(-1, 2)
        # _origin_keys: the matching keys of origin's rows (a prior row's key never changes)
        self.cell_xy, self.group, self._placement, self._origin_keys = _map_structure(h, prior.group_link, anchors,
                                                                                      size)
        self.refuted_ids: list[int] = []  # a-priori hazards a view showed are not where the map says
        self.confirmed_ids: list[int] = []  # a-priori hazards a view showed where the map says
        self.change_unit = prior.change_unit
        self.vanished = 0  # seen hazards a later view did not find
        self.relocate = prior.relocate
        self.refutation_weight = prior.relocate_refutation_weight
        self.together = bool(prior.relocate_together)
        self.jointly = bool(prior.relocate_jointly)
        self.explained = bool(prior.unmapped_explained)
        self._unexplained_key, self._unexplained_value = None, 1.0
        self.placement_weights = np.array([prior.place_near_goals, prior.place_near_sightings, prior.place_uniform],
                                          float)
        self.seen = np.zeros((0, 4))
        self.seen_origin = np.zeros(0, int)  # each seen row's row of origin, -1 for hazards no map had
        # the chart's two states (companion.chart_state), or None: one time-invariant trust
        self.chart_state = ChartState(len(h), prior.change_rate, prior.change_step_lo, prior.change_step_hi,
                                      prior.changed_trust, prior.changed_trust_strength, prior.changed_new_per_cell,
                                      prior.unchanged_new_per_cell) \
            if prior.change_rate > 0.0 else None
        self.step = -1  # the last step folded in
        self._seen_keys = (self.seen, [])  # (the seen array, its rows' keys): re-keyed when `seen` is replaced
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
        self._groups_key = self._plan_key = self._reloc_key = self._masks_key = self._smoothed_key = None
        self._groups_version = None
        self._near = None  # (sightings, cells seen, how many, their counts near each cell) at the last version
        self._kernel_at = None  # the kernel's cells as offsets on the padded grid, and their weights
        self._buffers = None  # the compiled path's last tables, changed in place by the next draw (`belief_kernel`)
        self._ood_key, self._ood = None, False  # version, whether a sighting no map had was made by then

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
            n, v, g = self._smoothed()
            pooled, rate = self._pooled(n, v, g)
            self._rate[kind] = (self._shares()[kind] * pooled, rate)
            self._rate_key[kind] = key
        return self._rate[kind]

    def _shares(self) -> dict:
        # sightings of either kind count toward both: craters and dust zones come together
        # (a cluster's dust surrounds its craters), so one kind's sightings foretell the other's;
        # the kind's share pi_k = (1 + n_k) / (2 + n) then splits the rate
        total = {k: self.unmapped_seen[k].sum() for k in KINDS}
        f = self._unexplained()
        if f < 1.0:  # the share of the sightings the rate counts (`unmapped_explained`), each kind alike
            total = {k: f * total[k] for k in KINDS}
        return {k: (1.0 + total[k]) / (2.0 + total[CRATER] + total[DUST]) for k in KINDS}

    def _pooled(self, n, v, g) -> tuple:
        """(A, B) of the pooled rate's Gamma at the cells n, v are of (`rate` has the kind's shape pi_k A)."""
        # the rate over the whole view was measured on the cells seen: it is worth no more cells than
        # those, so with nothing seen it adds nothing and the prior is the fitted Gamma(alpha0, beta0)
        kappa = min(self.global_weight, float(self.viewed.sum()))
        # the pooled lambda ~ Gamma(A, B), A = 2 alpha0 + N + kappa g, B = beta0 + V + kappa; the kind's part
        # is Gamma(pi_k A, B), the law of s lambda for a share s ~ Beta(pi_k A, (1 - pi_k) A) drawn apart from
        # lambda (beta-gamma algebra): with nothing seen Gamma(alpha0, beta0) per kind, the prior
        # etgoa prior fit assumes, and once sightings dominate a mean near the kind's own N_k / V
        return 2.0 * self.alpha0 + n + kappa * g, self.beta0 + v + kappa

    def _smoothed(self) -> tuple:
        """(sightings within `unmapped_radius` of each cell, cells seen within it, sightings per cell seen), the
        same for both kinds: worked out once per version."""
        if self._smoothed_key != self.version:
            seen = self.unmapped_seen[CRATER] + self.unmapped_seen[DUST]
            n, v = self._near_counts(seen)
            # shrink toward the rate seen over the whole view, worth `unmapped_global_weight` cells: a world
            # that has shown many hazards no map had probably holds more where nobody has looked
            g = seen.sum() / max(float(self.viewed.sum()), 1.0)
            f = self._unexplained()
            if f < 1.0:  # after the counts: `_near_counts` adds whole sightings to the last version's
                n, g = f * n, f * g
            self._smoothed_key, self._smoothed_value = self.version, (n, v, g)
        return self._smoothed_value

    def _unexplained(self) -> float:
        """The share of the sightings no map had that the unmapped-hazard rate counts (N(c), g and the kinds'
        shares alike): 1, or with `unmapped_explained` while the belief relocates 1 - min(S, L) / S, S the
        sightings, L the a-priori hazards missing in every sample (the refuted ones, and with `change_unit` "group"
        the unseen rest of a group found changed, which `_draw_prior_in` drops from every sample).

        `_relocate` already counts the sightings as moved hazards found: a sample missing `missing` a-priori hazards
        moves each group with P(moved) (1 - S / missing), the S sightings standing for that many of them. L is the
        part of `missing` no sample goes without, so no sighting is left out of the rate that some sample's
        relocation does not take for a moved hazard; which sightings are those is not known, so each counts for the
        same share (the rate's shape is linear in the counts). Unchanged: the sightings' part in P(moved), in the
        factor 1 - S / missing and in the trust."""
        if not self.explained or self.relocate <= 0.0:
            return 1.0
        if self._unexplained_key != self.version:
            f = 1.0
            if self._relocating:
                S = float(sum(v.sum() for v in self.unmapped_seen.values()))
                L = len(self.refuted_ids)
                if self.change_unit == "group" and len(self.prior_hazards):
                    L += int(self._groups()[2].sum())
                if S > 0.0 and L > 0:
                    f = 1.0 - min(S, float(L)) / S
            self._unexplained_key, self._unexplained_value = self.version, f
        return self._unexplained_value

    def _near_counts(self, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sightings and the cells seen within `unmapped_radius` of each cell, (W, H) whole numbers in floats.

        Cells seen and sightings only accumulate, and a step in flight views a crescent of a few dozen new cells:
        then the last version's counts plus each new cell's kernel footprint (`_footprints`), the same integers
        as convolving everything afresh (tests/companion/test_map_belief_near_counts.py). Many new cells (the
        first view, a jump) or anything taken away: the whole convolution again."""
        last = self._near
        viewed = int(self.viewed.sum())
        if last is not None:
            seen0, viewed0, count0, n0, v0 = last
            new_view = np.flatnonzero(self.viewed & ~viewed0)
            # cells seen only accumulate (update sets them), so none was lost when the new ones make up the count
            if len(new_view) == viewed - count0:
                if seen.sum() == seen0.sum():  # sightings only accumulate, each 1: none new
                    cells_s = np.zeros(0, np.int64)
                else:
                    new_seen = seen - seen0
                    cells_s = np.flatnonzero(new_seen) if new_seen.min() >= 0.0 else None
                if cells_s is not None and len(cells_s) + len(new_view) <= NEAR_INCREMENT_MAX:
                    n = n0 + self._footprints(cells_s, new_seen.reshape(-1)[cells_s]) if len(cells_s) else n0
                    v = v0 + self._footprints(new_view, None) if len(new_view) else v0
                    self._near = (seen, self.viewed.copy(), viewed, n, v)
                    return n, v
        # no sightings: the convolution is zero everywhere (a third of an assessment's cost at a new version)
        n = np.maximum(np.rint(_convolve_same(seen, self.kernel)), 0) if seen.any() else np.zeros(seen.shape)
        v = np.maximum(np.rint(_convolve_same(self.viewed.astype(float), self.kernel)), 0)
        self._near = (seen, self.viewed.copy(), viewed, n, v)
        return n, v

    def _footprints(self, cells: np.ndarray, weights: np.ndarray | None) -> np.ndarray:
        """(W, H): the kernel centred on each of `cells` (flat indices), times its weight, summed (the 'same'
        convolution of those cells alone), by one bincount on the grid padded by the kernel's reach."""
        W, H = self.size
        kw, kh = self.kernel.shape
        Hp = H + kh - 1
        if self._kernel_at is None:
            # cell (x, y) adds kernel[dx, dy] at (x + dx - rx, y + dy - ry): padded by (rx, ry), at (x + dx, y + dy)
            dx, dy = np.nonzero(self.kernel)
            self._kernel_at = dx * Hp + dy, self.kernel[dx, dy]
        offsets, kv = self._kernel_at
        at = (((cells // H) * Hp + cells % H)[:, None] + offsets).reshape(-1)
        if weights is None and (kv == 1.0).all():  # the kernel is 0/1: counting is enough (faster than weighing)
            padded = np.bincount(at, minlength=(W + kw - 1) * Hp)
        else:
            w = np.tile(kv, len(cells)) if weights is None else (weights[:, None] * kv).reshape(-1)
            padded = np.bincount(at, w, minlength=(W + kw - 1) * Hp)
        padded = padded.reshape(W + kw - 1, Hp)
        rx, ry = (kw - 1) // 2, (kh - 1) // 2
        return padded[rx:rx + W, ry:ry + H]

    def expected_unmapped(self, kind: int) -> float:
        """E[number of unmapped hazards of this kind in the cells not yet seen]."""
        shape, rate = self.rate(kind)
        return float((shape / rate)[~self.viewed].sum())

    # -- in-situ update
    def update(self, x: float, y: float, detections, blind: bool = False, step: int | None = None) -> bool:
        """Fold one step's detections in; True if anything the samples depend on changed.

        `step`: the mission's step (None: the one after the last), which the chart's two states read.

        `blind`: the sensor may have missed hazards this step (the rover is in dust and the model
        says dust hides some), so only what it reported counts: nothing in view is refuted and no
        cell counts as seen empty."""
        if len(detections) and hasattr(detections[0], "kind"):  # Hazard objects, as an Observation has them
            detections = as_array(detections)
        det = np.asarray(detections, float).reshape(-1, 4)
        self.step = self.step + 1 if step is None else int(step)
        seen_again, refutations = [], 0  # of the chart, for the chart's two states
        if self.compiled:
            changed, prior_in, prior_js, seen_in, seen_js, unmapped = self._matched_compiled(x, y, det, blind)
        else:
            changed, prior_in, prior_js, seen_in, seen_js, unmapped = self._matched(x, y, det, blind)
        # a-priori hazards in view: confirmed if reported, refuted if not
        p = self.prior_hazards
        confirmed = []
        n_confirmed = len(self.confirmed_ids)
        if prior_in is not None:
            rows, ids = p[prior_in], self.prior_ids[prior_in]
            unseen = np.zeros(len(rows), bool)
            for i, (kind, j) in enumerate(zip(rows[:, 3].astype(int).tolist(), prior_js)):
                self.a[kind] += j >= 0
                self.b[kind] += j < 0 and not blind
                if j >= 0:
                    confirmed.append(det[j])
                    self.confirmed_ids.append(int(ids[i]))
                elif not blind:
                    self.refuted_ids.append(int(ids[i]))
                    refutations += 1
                unseen[i] = j < 0 and blind  # missed, perhaps: it stays a prior hazard
            self.prior_hazards = np.vstack([p[~prior_in], rows[unseen]])
            self.prior_ids = np.concatenate([self.prior_ids[~prior_in], ids[unseen]])
            changed = True
        # seen hazards in view must be reported again; one that is not has gone
        s = self.seen
        keep = None
        if seen_in:
            origins = self.seen_origin[seen_in].tolist()
            for i, j, origin in zip(seen_in, seen_js, origins):
                if j >= 0 and origin >= 0:
                    seen_again.append(origin)
                if j < 0 and not blind:
                    refutations += 1
                    if keep is None:
                        keep = np.ones(len(s), bool)
                    keep[i] = False
                    self.vanished += 1
                    self.b[int(s[i, 3])] += 1.0  # the world changes: remembered maps are worth less
        new_ids = np.array(self.confirmed_ids[n_confirmed:], int) if len(self.confirmed_ids) > n_confirmed else _NO_IDS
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
        if len(unmapped) or keep is not None:
            changed = True
        if keep is not None or confirmed or len(unmapped):  # else the seen hazards stand as they were
            self.seen = np.vstack([s if keep is None else s[keep], np.array(confirmed).reshape(-1, 4), unmapped])
            o = self.seen_origin
            self.seen_origin = np.concatenate([o if keep is None else o[keep], new_ids, np.full(len(unmapped), -1)])
            if len(self.seen) > self.max_seen:
                self.forgotten += len(self.seen) - self.max_seen
                self.seen = self.seen[-self.max_seen:]
                self.seen_origin = self.seen_origin[-self.max_seen:]
        if self.chart_state is not None:
            self.chart_state.see(self.step, new_ids.tolist() + seen_again, refutations, len(unmapped))
        if changed:
            self.version += 1
        return changed

    def _matched(self, x: float, y: float, det: np.ndarray, blind: bool) -> tuple:
        """The step's view and matches: (whether a cell was newly viewed, the a-priori rows in view (a mask, None
        when none is), the detection each takes (-1: none), the seen rows in view (their indices), theirs, the
        detections no believed hazard took: the unmapped ones). `viewed` is marked here."""
        fov = self.fov_radius
        changed = False
        # cells whose centre would be in view: their emptiness is evidence about the density. Only the box
        # around the rover can be in view, so only it is read and written (a step's cost was whole-grid masks)
        if not blind:
            box = self._view_box(x, y, self.typical_r + fov)
            if box is not None:
                sx, sy, near = box
                newly = near & ~self.viewed[sx, sy]
                if newly.any():
                    self.viewed[sx, sy] |= newly
                    changed = True
        used = np.zeros(len(det), bool)
        pool = _Pool(det, used)
        p = self.prior_hazards
        prior_in, prior_js = None, []
        if len(p):
            px, py, reach = _columns(self.__dict__, "_prior_columns", p, fov)
            in_view = np.hypot(px - x, py - y) <= reach
            if in_view.any():
                prior_in = in_view
                prior_js = pool.take_all([self._origin_keys[i] for i in self.prior_ids[in_view].tolist()])
        s = self.seen
        seen_in, seen_js = [], []
        if len(s):
            sx_, sy_, reach = _columns(self.__dict__, "_seen_columns", s, fov)
            in_view = np.flatnonzero(np.hypot(sx_ - x, sy_ - y) <= reach)
            if len(in_view):
                if self._seen_keys[0] is not s:
                    self._seen_keys = (s, hazard_keys(s))
                keys = self._seen_keys[1]
                seen_in = in_view.tolist()
                seen_js = pool.take_all([keys[i] for i in seen_in])
        return changed, prior_in, prior_js, seen_in, seen_js, det[~used] if len(det) else det

    def _matched_compiled(self, x: float, y: float, det: np.ndarray, blind: bool) -> tuple:
        """`_matched` by `companion.sighting_kernel` (the same answers): the seen rows in view are listed only
        when one went unreported or the chart's two states count the reported ones, as nothing else reads them."""
        from companion import sighting_kernel

        reach = self.typical_r + self.fov_radius
        disk, K = self._disk(reach)
        newly, prior_j, n_prior, seen_j, missed, used, unused = sighting_kernel.fold(
            x, y, np.ascontiguousarray(det, np.float64), np.ascontiguousarray(self.prior_hazards, np.float64),
            np.ascontiguousarray(self.seen, np.float64), self.fov_radius, blind, reach, self.viewed, disk, K)
        prior_in, prior_js = None, []
        if n_prior:
            prior_in = prior_j != sighting_kernel.NOT_IN_VIEW
            prior_js = prior_j[prior_in].tolist()
        seen_in, seen_js = [], []
        if missed or self.chart_state is not None:
            seen_in = np.flatnonzero(seen_j != sighting_kernel.NOT_IN_VIEW).tolist()
            seen_js = seen_j[seen_in].tolist()
        return newly, prior_in, prior_js, seen_in, seen_js, det[~used] if unused else det[:0]

    def _view_box(self, x: float, y: float, reach: float):
        """(x slice, y slice, mask) of the cells whose centre is within `reach` of (x, y), over the box around
        it (a cell outside the box is more than a cell farther), or None when the box is empty: the same floats
        as measuring every cell."""
        W, H = self.size
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(reach)):
            return None
        x0, x1 = max(0, math.floor(x - reach) - 1), min(W, math.ceil(x + reach) + 2)
        y0, y1 = max(0, math.floor(y - reach) - 1), min(H, math.ceil(y + reach) + 2)
        if not (x0 < x1 and y0 < y1):
            return None
        if float(x).is_integer() and float(y).is_integer():
            # from a cell's centre the offsets are whole numbers: one disk of them, cut to the box, holds the
            # same comparisons of the same floats as measuring the box afresh
            disk, K = self._disk(reach)
            ix, iy = int(x), int(y)
            if x0 - ix >= -K and x1 - ix <= K + 1 and y0 - iy >= -K and y1 - iy <= K + 1:
                return slice(x0, x1), slice(y0, y1), disk[x0 - ix + K:x1 - ix + K, y0 - iy + K:y1 - iy + K]
        dx, dy = np.arange(x0, x1)[:, None] - x, np.arange(y0, y1)[None, :] - y
        return slice(x0, x1), slice(y0, y1), np.hypot(dx, dy) <= reach

    def _disk(self, reach: float) -> tuple[np.ndarray, int]:
        """(mask over whole-number offsets -K..K per axis: |offset| <= reach, K): kept per reach."""
        cache = self.__dict__.setdefault("_disks", {})
        if reach not in cache:
            K = math.ceil(reach) + 2
            d = np.arange(-K, K + 1)
            cache[reach] = (np.hypot(d[:, None], d[None, :]) <= reach, K)
        return cache[reach]

    def _in_view(self, x: float, y: float, reach: float) -> np.ndarray:
        """(W, H): cells whose centre is within `reach` of (x, y), measured over `_view_box` only."""
        out = np.zeros(self.size, bool)
        box = self._view_box(x, y, reach)
        if box is not None:
            out[box[0], box[1]] = box[2]
        return out

    # -- sampling maps for the rollouts
    def sample(self, n_maps: int, rng: np.random.Generator, compiled: bool = False) -> MapSamples:
        """n_maps maps drawn from the belief (the numpy path's; the compiled one tabulates straight from the
        belief's statistics, `sampled_tables`). `compiled`: the missing groups relocated by
        `companion.map_kernel`, the same distribution from other draws."""
        prior_in = self._draw_prior_in(n_maps, rng)
        unseen = ~self.viewed
        unmapped = {}
        for k in KINDS:
            shape, rate = self.rate(k)
            counts = np.zeros((n_maps, *self.size), np.int32)
            lam = rng.gamma(shape[unseen], 1.0 / rate[unseen], (n_maps, int(unseen.sum())))
            counts[:, unseen] = rng.poisson(lam)
            unmapped[k] = counts
        if self._relocating:
            self._relocate(prior_in, unmapped, rng, compiled)
        return MapSamples(n_maps, self.seen.copy(), self.prior_hazards.copy(), prior_in, unmapped, self.typical_r)

    def _draw_prior_in(self, n_maps: int, rng: np.random.Generator) -> np.ndarray:
        """(n_maps, P) which unseen prior hazards each sample keeps."""
        P = len(self.prior_hazards)
        prior_in = np.zeros((n_maps, P), bool)
        if self.change_unit == "group":
            if P:
                # a map-changing event moves or removes clusters, not single hazards: a group is kept or
                # lost as a whole (one uniform per sample and group, against the sample's rho), and a
                # group the sensor found changed (a hazard refuted, none confirmed) is lost in every sample
                n_groups, col, lost = self._groups()
                u = rng.random((n_maps, n_groups))[:, col]
                # one trust for both kinds: an event moves a cluster's craters and its dust together
                if self.chart_state is not None:
                    rho = self.chart_state.draw_rho(n_maps, rng)
                else:
                    a0, b0 = self.a0, self.b0
                    rho = rng.beta(a0 + sum(self.a[k] - a0 for k in KINDS), b0 + sum(self.b[k] - b0 for k in KINDS),
                                   n_maps)
                np.less(u, rho[:, None], out=prior_in)
                if self._groups_lost:  # a boolean mask assignment costs as much as the draw
                    prior_in[:, lost] = False
        else:
            kinds = self.prior_hazards[:, 3].astype(int) if P else np.zeros(0, int)
            shared = self.chart_state.draw_rho(n_maps, rng) if self.chart_state is not None else None
            for k in KINDS:
                cols = kinds == k
                if cols.any():
                    rho = rng.beta(self.a[k], self.b[k], n_maps) if shared is None else shared
                    prior_in[:, cols] = rng.random((n_maps, int(cols.sum()))) < rho[:, None]
        return prior_in

    def _groups(self):
        """(groups of the unseen prior hazards, each hazard's group among them, the hazards lost in every sample);
        cached while the unseen prior hazards and the lists of refuted and confirmed ones (which only grow) stay
        the same: most steps in flight only view new cells."""
        if self._groups_version == self.version:
            return self._groups_cache
        key = (self.prior_ids.tobytes(), len(self.refuted_ids), len(self.confirmed_ids))
        self._groups_version = self.version
        if self._groups_key != key:
            groups, col = np.unique(self.group[self.prior_ids], return_inverse=True)
            changed = np.setdiff1d(self.group[self.refuted_ids], self.group[self.confirmed_ids])
            self._groups_cache = (len(groups), col, np.isin(groups[col], changed))
            self._groups_lost = bool(self._groups_cache[2].any())
            self._groups_key = key
        return self._groups_cache

    def sampled_tables(self, n_maps: int, rng: np.random.Generator):
        """The compiled path's `SampledTables` of n_maps maps drawn from the belief, straight from its statistics
        (`companion.belief_kernel`): the same distribution as `sample` and then tabulating, other draws."""
        from companion import belief_kernel, map_kernel

        prior_in = self._draw_prior_in(n_maps, rng)
        relocated = belief_kernel.NO_RELOCATION
        plan = self._table_plan()
        if self._relocating:
            inputs = self._relocation_inputs(plan)
            if inputs is not None:
                relocated = map_kernel.relocated(*self._relocation_masks(prior_in, inputs), rng)
        if self._buffers is None:
            self._buffers = belief_kernel.TableBuffers()
        return belief_kernel.sampled_tables(plan, prior_in, relocated, rng, buffers=self._buffers)

    def _table_plan(self):
        if self._plan_key != self.version:
            from companion import belief_kernel

            unseen = ~self.viewed
            lost, unit_of = np.zeros(len(self.prior_hazards), bool), None
            if self.change_unit == "group" and len(self.prior_hazards):
                _, unit_of, lost = self._groups()  # a group is kept or dropped whole
            cells = np.flatnonzero(unseen.reshape(-1))
            n, v, g = self._smoothed()
            kappa = min(self.global_weight, float(self.viewed.sum()))
            shares = self._shares()
            rates = belief_kernel.rate_tables(n.reshape(-1), v.reshape(-1), cells, self.alpha0, self.beta0, kappa, g,
                                              (shares[CRATER], shares[DUST]))
            self._plan = belief_kernel.plan(self.seen, self.prior_hazards, lost, self.size, self.typical_r,
                                            self.fov_radius, rates, cells, unit_of,
                                            self._plan if self._plan_key is not None else None)
            self._plan_key = self.version
        return self._plan

    @property
    def out_of_date(self) -> bool:
        """Whether a view has shown the map wrong: an a-priori hazard refuted, a seen one gone, or one
        found that no map had."""
        if bool(self.refuted_ids) or self.vanished > 0:
            return True
        # the sightings change only with the version (as the rates, cached by it too): scanning them is the cost
        if self._ood_key != self.version:
            self._ood_key, self._ood = self.version, any(v.any() for v in self.unmapped_seen.values())
        return self._ood

    @property
    def _relocating(self) -> bool:
        """Whether a sample's missing groups may lie elsewhere: once a view showed the map out of date, or, with
        the chart's two states, in any sample whose chart has changed (the fit saw changes move groups before
        any view showed them: a map dropped without moving them would be easier than any world)."""
        return self.chart_state is not None or self.out_of_date

    def _relocate(self, prior_in: np.ndarray, unmapped: dict, rng: np.random.Generator, compiled: bool = False) -> None:
        """Put each sample's missing a-priori hazards elsewhere, a group (cluster) at a time.

        A world whose map went out of date has seldom lost its hazards: they lie somewhere else
        (the paper's map-changing events move clusters). In sample m the missing hazards are the
        refuted ones and the unseen ones the sample dropped (prob. 1 - rho); each group of them
        keeps its shape and moves so that its centroid lands on an unseen cell drawn from a mixture
        (weights from the prior file, `placement_weights`) of three components that name no generator:
        near the goals as the map's groups lie from them (`group_placement`; where each of the map's
        large groups holds a goal of its own, a large group by a goal no other holds), near the
        hazards seen that no map had (the unmapped-hazard rate), and uniform over the unseen cells;
        a hazard landing on a cell already seen is dropped (it would have been reported). Hazards the
        sensor found that no map had may be moved ones already, so each group moves with probability
        P(moved | not found yet) x max(0, 1 - sightings / missing). P(moved | not found yet) =
        r U / (r U + 1 - r), U the share of the grid not yet seen (the more of the world seen without
        finding them, the likelier they are gone), and r the posterior mean of "this world moves
        hazards rather than loses them", Beta(2 r0 + sightings, 2 (1 - r0) + w refutations) with r0 =
        `relocate` and w = `relocate_refutation_weight` (1 unless the prior sets it): hazards found that no map
        had are evidence of moving, refutations (at weight w) of losing. Each group draws moved-or-gone on its
        own, or (`relocate_together`) one draw per sample decides for all its lost groups: in the worlds an
        event moves the clusters together, so by a goal the hazard is all or nothing; each group's marginal
        probability is the same either way. With `relocate_jointly` the unit that moves is not the group but a
        sample's lost groups the map holds by one goal (`_units`): they move on one draw, by one placement, as
        one rigid shape (its centroid on the drawn cell, each hazard at its offset from it), a unit with a large
        group in it by a goal no other large group holds: the map shows its strays by their cluster and its
        clusters by goals of their own, so a moved cluster takes its strays with it."""
        inputs = self._relocation_inputs()
        if inputs is None:
            return
        if compiled:
            from companion.map_kernel import relocated, scatter

            scatter(relocated(*self._relocation_masks(prior_in, inputs), rng), unmapped)
            return
        W, H = self.size
        (unseen, moved, sightings, exclusive, weights, cdf_goals, cdf_sight, cdf_anchor, mass, anchor_of, big,
         refuted) = inputs
        c_goals, c_sight = weights[0], weights[0] + weights[1]
        unit_of = self._units()
        for m in range(prior_in.shape[0]):
            missing = np.concatenate([refuted, self.prior_ids[~prior_in[m]]])
            if not len(missing):
                continue
            p_move = moved * max(0.0, 1.0 - sightings / len(missing))
            if exclusive:
                present = np.setdiff1d(self.group[self.prior_ids[prior_in[m]]], self.group[missing])
                present = np.union1d(present, self.group[self.confirmed_ids])
                held = set(anchor_of[present[big[present]]].tolist())
            if self.together and rng.random() >= p_move:
                continue  # the sample's event moved none of its lost groups
            units = unit_of[self.group[missing]]
            for g in np.unique(units):
                if not self.together and rng.random() >= p_move:
                    continue
                in_unit = units == g
                rows = self.origin[missing[in_unit]]
                u = rng.random()  # which component places this unit
                if u < c_goals:
                    if exclusive and big[self.group[missing[in_unit]]].any():
                        free = np.array([a for a in range(len(mass)) if a not in held]) if len(held) < len(mass) \
                            else np.arange(len(mass))
                        a = free[rng.choice(len(free), p=mass[free] / mass[free].sum())]
                        held.add(int(a))
                        target = unseen[draw(cdf_anchor[a], rng)]
                    else:
                        target = unseen[draw(cdf_goals, rng)]
                elif u < c_sight:
                    target = unseen[draw(cdf_sight, rng)]
                else:
                    target = unseen[min(int(rng.random() * len(unseen)), len(unseen) - 1)]
                shift = np.array([target // H, target % H], float) - rows[:, :2].mean(axis=0)
                xy = np.rint(rows[:, :2] + shift).astype(int)
                ok = (xy[:, 0] >= 0) & (xy[:, 0] < W) & (xy[:, 1] >= 0) & (xy[:, 1] < H)
                xy, kinds = xy[ok], rows[ok, 3].astype(int)
                ok = ~self.viewed[xy[:, 0], xy[:, 1]]
                for k in KINDS:
                    sel = ok & (kinds == k)
                    np.add.at(unmapped[k][m], (xy[sel, 0], xy[sel, 1]), 1)


    def _units(self) -> np.ndarray:
        """Each group's unit of relocation: its own (one per group), or with `relocate_jointly` the goal the
        a-priori map holds it by (`group_placement`'s anchor), so a sample's lost groups by one goal move as one."""
        G = int(self.group.max()) + 1 if len(self.origin) else 1
        if self.jointly and self._placement is not None:
            return self._placement[1]
        return np.arange(G)

    def _relocation_inputs(self, plan=None):
        """What `_relocate` draws from, the same for every sample of a belief version (cached): (unseen cells,
        P(moved | not found yet), sightings, exclusive, placement weights, cdf_goals, cdf_sight, cdf_anchor,
        mass, anchor_of, big, refuted), or None when nothing can move. `plan`: this version's
        `belief_kernel.TablePlan` (the compiled path), whose rates at the unseen cells give the same sums in one
        compiled pass (`map_kernel.placement_cdfs`): numpy's were most of a new view's cost on a stale map."""
        if self._reloc_key == self.version:
            return self._reloc
        self._reloc_key, self._reloc = self.version, None
        W, H = self.size
        unseen = np.flatnonzero(~self.viewed.reshape(-1)) if plan is None else plan.unseen
        if not len(unseen) or self.relocate <= 0.0:
            return None
        weights = self.placement_weights.copy()
        if self._placement is None:  # no goals or no map: the near-goals component is not defined
            weights[0] = 0.0
        if weights.sum() <= 0.0:
            weights[:] = (0.0, 0.0, 1.0)
        weights /= weights.sum()
        exclusive, big, anchor_of, mass, cdf_anchor, cdf_goals = False, None, None, None, None, None
        # in proportion to the unmapped-hazard rate, so near hazards found that no map had (the edge of a
        # moved cluster) rather than anywhere
        if plan is not None and self._placement is not None:
            from companion.map_kernel import placement_cdfs

            mass, cdf_goals, cdf_anchor, cdf_sight = placement_cdfs(self._placement[0], unseen, plan.shape, plan.rate)
        else:
            cdf_sight = np.cumsum(sum(shape / r for shape, r in (self.rate(k) for k in KINDS)).reshape(-1)[unseen])
        if self._placement is not None:
            # where the a-priori map keeps its groups, relative to the mission's goals
            per_anchor, anchor_of, size_of = self._placement
            if mass is None:
                per_anchor = per_anchor[:, unseen]
                mass = per_anchor.sum(axis=1)
                cdf_goals = np.cumsum(per_anchor.sum(axis=0))
                # cumulative sums drawn from by bisection: one rng.choice(p=...) per moved group re-sums U cells
                cdf_anchor = np.cumsum(per_anchor, axis=1)
            # where the map's large groups each hold a goal of their own, a large group lands by a goal
            # no other large group holds (in this sample): the map shows its clusters keep apart
            big = size_of >= BIG_GROUP
            holders = np.bincount(anchor_of[np.flatnonzero(big)], minlength=len(mass))
            exclusive = bool(len(holders)) and holders.max() <= 1
        if cdf_goals is None:
            cdf_goals = cdf_sight  # weight 0: never drawn from
        sightings = float(sum(v.sum() for v in self.unmapped_seen.values()))
        # Moved or gone? Hazards found that no map had say the world moves (or grows) hazards;
        # refutations with none found say it loses them: r ~ Beta(2 r0 + S, 2 (1 - r0) + R). Then
        # P(a group moved | not found yet): a moved group lands on a cell not yet seen with
        # probability U (the unseen share of the grid), and a gone one is never found.
        # A refutation shows a group missing, which it is whether it moved or is gone; the fitted `relocate`
        # is already the share moved of the groups lost, so the prior fit may give refutations weight 0
        refutations = (len(self.refuted_ids) + self.vanished) * self.refutation_weight
        r = (2.0 * self.relocate + sightings) / (2.0 + sightings + refutations)
        U = len(unseen) / (W * H)
        moved = r * U / (r * U + 1.0 - r) if r < 1.0 else 1.0
        refuted = np.array(self.refuted_ids, int)
        self._reloc = (unseen, moved, sightings, exclusive, weights, cdf_goals, cdf_sight, cdf_anchor, mass,
                       anchor_of, big, refuted)
        return self._reloc

    def _relocation_masks(self, prior_in, inputs) -> tuple:
        """`companion.map_kernel.relocated`'s arguments but the generator: `_relocate`'s inputs as masks."""
        from companion.map_kernel import miss_present

        (unseen, moved, sightings, exclusive, weights, cdf_goals, cdf_sight, cdf_anchor, mass, anchor_of, big,
         refuted) = inputs
        N = len(self.origin)
        G = int(self.group.max()) + 1 if N else 1
        if self._masks_key != self.version:
            refuted_mask = np.zeros(N, bool)
            refuted_mask[refuted] = True
            confirmed = np.zeros(G, bool)
            confirmed[self.group[np.array(self.confirmed_ids, int)]] = True
            self._masks_key, self._masks = self.version, (refuted_mask, confirmed)
        refuted_mask, confirmed = self._masks
        miss, present = miss_present(prior_in, self.prior_ids, refuted_mask, self.group, G)
        if mass is None:  # no goals: no anchors, no exclusive clusters (the near-goals weight is 0)
            mass, anchor_of, big, cdf_anchor = np.ones(1), np.zeros(G, int), np.zeros(G, bool), np.ones((1, 1))
        return (miss, self.group, present, confirmed, self.origin, big, anchor_of, mass, cdf_anchor, cdf_goals,
                cdf_sight, weights, unseen, self.viewed, self.size, moved, sightings, exclusive, self.together,
                self._units())


_STRUCTURE: "OrderedDict[tuple, tuple]" = OrderedDict()  # `_map_structure`'s, least recently used first
STRUCTURE_MAPS = 64


def _map_structure(h: np.ndarray, link: float, anchors: np.ndarray, size: tuple[int, int]) -> tuple:
    """(every cell's (x, y), each hazard's group, `group_placement`, its rows' `hazard_keys`) of an a-priori map:
    what a belief learns of
    the map before any step, a function of the map alone. Kept for the maps met lately: every strategy of an
    experiment starts episode i from the same chart. Each belief gets its own copies."""
    key = (h.shape, h.tobytes(), float(link), anchors.shape, anchors.tobytes(), tuple(size))
    hit = _STRUCTURE.get(key)
    if hit is None:
        W, H = size
        cell_xy = np.stack(np.meshgrid(np.arange(W), np.arange(H), indexing="ij"), -1).reshape(-1, 2)
        group = hazard_groups(h, link)
        hit = _STRUCTURE[key] = (cell_xy, group, group_placement(h, group, anchors, cell_xy), hazard_keys(h))
        if len(_STRUCTURE) > STRUCTURE_MAPS:
            _STRUCTURE.popitem(last=False)
    else:
        _STRUCTURE.move_to_end(key)
    cell_xy, group, placement, keys = hit  # the keys are tuples in a list no belief changes: shared
    return cell_xy.copy(), group.copy(), None if placement is None else tuple(a.copy() for a in placement), keys


def _convolve_same(a: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """a convolved with an odd kernel, cropped to a's shape (scipy's fftconvolve 'same', in numpy: the
    onboard install has no scipy). The sums are counts, which the callers round."""
    (W, H), (kw, kh) = a.shape, kernel.shape
    s = (W + kw - 1, H + kh - 1)
    full = np.fft.irfft2(np.fft.rfft2(a, s) * np.fft.rfft2(kernel, s), s)
    return full[(kw - 1) // 2:(kw - 1) // 2 + W, (kh - 1) // 2:(kh - 1) // 2 + H]


_NO_IDS = np.zeros(0, int)  # read only: concatenated and listed, never written


def _columns(cache: dict, slot: str, rows: np.ndarray, fov: float) -> tuple:
    """(x, y, r + fov) of hazard rows as contiguous arrays, kept in `cache[slot]` while `rows` is the same array
    (the belief replaces its arrays, never writes them) and the view radius the same: a step measured every
    row's distance from strided columns and added the radius afresh. The same doubles as computing them."""
    c = cache.get(slot)
    if c is None or c[0] is not rows or c[1] != fov:
        c = cache[slot] = (rows, fov, np.ascontiguousarray(rows[:, 0]), np.ascontiguousarray(rows[:, 1]),
                           rows[:, 2] + fov)
    return c[2:]


class _Pool:
    """One step's detections, taken one to one by equal hazards (same centre, radius and kind).

    Equal hazards can stand on one cell (generated centres are rounded), so detections are
    matched one to one, not by lookup. Rows are keyed on a 1/1000 grid, the precision MAVLink
    and the truth share, so a match is a dictionary lookup rather than a scan per row.
    """

    def __init__(self, det: np.ndarray, used: np.ndarray):
        self.used = used
        self.free: dict[tuple, list[int]] = {}
        for j, key in enumerate(hazard_keys(det) if len(det) else ()):
            self.free.setdefault(key, []).append(j)
        for v in self.free.values():
            v.reverse()  # pop() takes the lowest index first

    def take_all(self, keys: list[tuple]) -> list[int]:
        """For each row's key (`hazard_keys`) in order, the index of a free equal detection (now used), or -1."""
        if not self.free:
            return [-1] * len(keys)
        out = []
        for key in keys:
            js = self.free.get(key)
            j = js.pop() if js else -1
            if j >= 0:
                self.used[j] = True
            out.append(j)
        return out

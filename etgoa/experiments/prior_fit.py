"""The belief's priors fitted by empirical Bayes on a population's training missions (`etgoa prior fit`).

Every quantity is a property of the truth world, so no agent is flown: each training episode's truth
(`sitl_sim.world.DeliveryWorld.reset`: the chart, the events and spawns drawn from the truth's map
stream) is read for

    stale     whether the map changes within the episode, and the step of the first change
    trust     rho_i, the share of the chart's hazards still in the truth, averaged over the episode's
              steps; Beta(a, b) over missions by moments (prior_trust = mean, strength = a + b)
    change    the chart's two states (companion/chart_state.py): the share of missions whose chart loses
              hazards (change_rate), the 10 % and 90 % quantiles of the step of the first loss
              (change_step_lo, _hi), and the chart's share still there from that step on, averaged over
              those steps; Beta over the changed missions by moments (changed_trust, _strength); the
              hazards no chart had (events' and spawns' together) per cell, changed missions and not
              (changed_new_per_cell, unchanged_new_per_cell: the latter with half a hazard in one
              pseudo-mission, so never 0)
    relocate  of the chart's groups a change removes, the share for which new groups appear; and
              relocate_refutation_weight, what a refutation counts against moving: the weight at which the
              belief's P(moved) with nothing found, 2 r0 / (2 + w n), best fits the missions' shares moved
              given the n chart hazards each lost (`refutation_weight`)
    placement where each new group (hazards no chart had, grouped as the belief groups them) lands:
              the mixture weights of the belief's three components fitted by EM on the landing cells'
              likelihoods (near goals: `group_placement` of the chart; near sightings: the episode's
              other new hazards, smoothed over `unmapped_radius`; uniform: 1 / cells)
    unmapped  hazards that appear beyond those that replace lost ones, per kind and mission: the
              belief's per-cell Gamma(alpha0, beta0) by maximum marginal likelihood of the counts, each
              negative binomial over the mission's cells (etgoa/experiments/gamma_poisson.py; moments
              gave beta0 = 100 cells where the likelihood gives 20 on the shipped population)
    motion    the truth's slip against the spec's [vehicle] value across the training specs, outside dust
              and (total slip) in it: the centre, a shift d of the spec's value on the log-odds scale
              such that the prior means c = expit(logit(p_spec) + d) average to the truths' mean, then
              the Beta pseudo-counts by moments about it, n0 = E[c (1 - c)] / E[(p_truth - c)^2] - 1
              (`motion_centre`; before the centres were fitted, c = p_spec and a bias counted as spread);
              and the population's own mixture (`motion_components`): one component per distinct pair of
              shifts of the specs' truths, at the specs' weights, each worth STRENGTH_CAP (a spec's truth does
              not vary between its missions: the fit sees no spread within a component)

Each mission counts with its spec's population weight over the episodes run of it. Only the training
split's seeds are read (asserted against the test split's).
"""
from __future__ import annotations

import datetime as _dt
import math
import hashlib
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.map_samples import group_placement, hazard_groups
from companion.motion_belief import dust_total_slip
from mission_specs import load_spec
from mission_specs.priors import MOTION_COMPONENT
from mission_specs.model.hazards import CRATER, DUST, apply_event, hazard_keys
from mission_specs.schema import Belief, MissionSpec
from sitl_sim.world import DeliveryWorld

from etgoa.experiments.files import shown_path
from etgoa.experiments.gamma_poisson import fit_counts
from etgoa.experiments.population import Population
from etgoa.experiments.progress import Progress

COMPONENTS = ("near_goals", "near_sightings", "uniform")
STRENGTH_FLOOR = 0.5  # pseudo-observations: a Beta needs both counts above zero (as MotionBelief floors them)
# fitted, but not written by `etgoa prior fit` unless asked (`--candidate NAME`): candidates measured on the
# training seeds and not adopted (docs/experiments.md), so the shipped file's own command refits it as it is
NOT_ADOPTED = {"chart-states": ("change_rate", "change_step_lo", "change_step_hi", "changed_trust",
                                "changed_trust_strength", "changed_new_per_cell", "unchanged_new_per_cell"),
               "motion-mixture": ("motion_components",)}
# the belief's structure, not fitted: candidate E of docs/experiments.md ("Sightings a moved group explains")
# passed its rule on the training split, with the fitted refutation weight (written since then too)
STRUCTURE = {"relocate_jointly": 1, "unmapped_explained": 1}
WEIGHT_CAP = 1e3  # relocate_refutation_weight: a refutation worth more than this many missions' moves is no weight
STRENGTH_CAP = 1e4  # a population that never varies (every spec's truth = its model) gives no finite moment
SHIFT_CAP = 20.0  # log-odds: [belief] motion_shift's bound
SIGHT_UNIFORM = 0.01  # the sightings component's share spread over every cell: none is impossible


@dataclass
class Tally:
    """What the training missions showed, each with its weight."""

    stale: list = field(default_factory=list)  # (weight, stale?, first change step or None)
    trust: list = field(default_factory=list)  # (weight, rho_i)
    change: list = field(default_factory=list)  # (weight, step of the chart's first loss or None, share after it,
    #                                              hazards no chart had per cell)
    lost_groups: float = 0.0  # weighted
    moved_groups: float = 0.0
    relocations: list = field(default_factory=list)  # (weight, chart hazards lost, share of lost groups moved)
    landings: list = field(default_factory=list)  # (weight, likelihoods (3,))
    unmapped: list = field(default_factory=list)  # (weight, count) per mission and kind
    cells: list = field(default_factory=list)  # (weight, cells of the grid) per mission
    motion: list = field(default_factory=list)  # (weight, p_spec, p_truth, s_spec, s_truth) per spec


def _count(rows) -> dict:
    out: dict = {}
    for k in hazard_keys(rows):
        out[k] = out.get(k, 0) + 1
    return out


def _kept(chart: dict, now: dict) -> int:
    return sum(min(n, now.get(k, 0)) for k, n in chart.items())


def _rows(counts: dict) -> np.ndarray:
    return np.array([list(np.array(k) / 1000.0) for k, n in counts.items() for _ in range(n)]).reshape(-1, 4)


def _events(world: DeliveryWorld, spec: MissionSpec):
    """(step, map after it) for each event within the episode, in order (spawns only add: apart)."""
    current, out = world.initial_hazards, []
    for ev, drawn in sorted(world.event_maps, key=lambda e: e[0].step):
        if ev.step <= spec.episode.steps:
            current = apply_event(current, ev.action, drawn, ev.kinds)
            out.append((ev.step, current))
    return out


def tally_mission(t: Tally, spec: MissionSpec, world: DeliveryWorld, weight: float, belief: Belief) -> None:
    W, H = spec.world.width, spec.world.height
    chart = world.initial_hazards
    chart_n = _count(chart)
    changes = [(s, _count(hz)) for s, hz in _events(world, spec)]
    spawned = {s: v for s, v in world.spawned.items() if len(v)}
    steps = spec.episode.steps
    # trust: the chart's share still there, step by step (a change at step s holds from s on); spawns
    # only add, so only events count here
    share, last, prev = 0.0, 0, 1.0
    loss, after = None, 0.0  # the first step the chart lost hazards, its share summed over the steps since
    for step, now in changes:
        share += prev * (step - last)
        if loss is not None:
            after += prev * (step - last)
        last, prev = step, (_kept(chart_n, now) / len(chart)) if len(chart) else 1.0
        if loss is None and prev < 1.0:
            loss = step
    share += prev * (steps - last)
    if loss is not None:
        after += prev * (steps - last)
    if len(chart):
        t.change.append((weight, loss, after / max(steps - loss, 1) if loss is not None else None, None))
    firsts = [s for s, now in changes if now != chart_n] + ([min(spawned)] if spawned else [])
    first = min(firsts) if firsts else None
    t.stale.append((weight, first is not None, first))
    if len(chart):
        t.trust.append((weight, share / steps))
    # what the events removed of the chart, and brought that no chart had (each hazard once, however
    # many maps it stayed in); spawns are hazards no chart had too, but replace nothing
    brought: dict = {}
    for _, now in changes:
        for k, n in now.items():
            brought[k] = max(brought.get(k, 0), n - chart_n.get(k, 0))
    new_rows = _rows({k: n for k, n in brought.items() if n > 0})
    final_n = changes[-1][1] if changes else chart_n
    lost_rows = _rows({k: n - min(n, final_n.get(k, 0)) for k, n in chart_n.items()})
    spawn_rows = np.vstack(list(spawned.values())) if spawned else np.zeros((0, 4))
    if len(chart):  # the hazards no chart had per cell, as the belief's two states count them
        t.change[-1] = t.change[-1][:3] + ((len(new_rows) + len(spawn_rows)) / (W * H),)
    chart_groups = hazard_groups(chart, belief.group_link)
    lost_keys = set(hazard_keys(lost_rows))
    lost_g = {int(g) for g, key in zip(chart_groups, hazard_keys(chart)) if key in lost_keys}
    new_groups = hazard_groups(new_rows, belief.group_link)
    n_new_groups = int(new_groups.max()) + 1 if len(new_rows) else 0
    if lost_g:
        t.lost_groups += weight * len(lost_g)
        t.moved_groups += weight * min(len(lost_g), n_new_groups)
        t.relocations.append((weight, len(lost_rows), min(len(lost_g), n_new_groups) / len(lost_g)))
    # unmapped: per kind, hazards that appeared beyond those replacing lost ones
    for k in (CRATER, DUST):
        extra = int((new_rows[:, 3] == k).sum()) - int((lost_rows[:, 3] == k).sum())
        t.unmapped.append((weight, max(extra, 0) + int((spawn_rows[:, 3] == k).sum())))
    t.cells.append((weight, W * H))
    if not n_new_groups or not lost_g:  # nothing moved: hazards that only appear are unmapped ones
        return
    # placement: each new group's landing cell under each component
    cell_xy = np.stack(np.meshgrid(np.arange(W), np.arange(H), indexing="ij"), -1).reshape(-1, 2)
    goals = np.array([(g.x, g.y) for g in spec.goals], float)
    placed = group_placement(chart, chart_groups, goals, cell_xy) if len(chart) else None
    goal_density = None
    if placed is not None:
        d = placed[0].sum(axis=0)
        goal_density = d / d.sum()
    # the sightings component: the other new hazards' disks of `unmapped_radius` cells, plus a little uniform
    centres = np.rint(new_rows[:, :2])
    disk = np.hypot(cell_xy[None, :, 0] - centres[:, None, 0], cell_xy[None, :, 1] - centres[:, None, 1]) \
        <= belief.unmapped_radius
    every, mass = disk.sum(axis=0), disk.sum(axis=1)
    C = W * H
    for g in range(n_new_groups):
        rows = new_groups == g
        cx, cy = (int(np.clip(np.rint(v), 0, n - 1)) for v, n in zip(new_rows[rows, :2].mean(axis=0), (W, H)))
        c = cx * H + cy
        others, total = every[c] - disk[rows, c].sum(), mass.sum() - mass[rows].sum()
        sight = (1.0 - SIGHT_UNIFORM) * others / total + SIGHT_UNIFORM / C if total > 0 else 1.0 / C
        like = np.array([goal_density[c] if goal_density is not None else 1.0 / C, sight, 1.0 / C])
        # weighted by its hazards: what a prediction counts is hazards, and a stray or two at a cluster's
        # edge says little of where clusters land (as group_placement weights the chart's groups)
        t.landings.append((weight * rows.sum() / len(new_rows), like))


def em_weights(landings, iterations: int = 500, tol: float = 1e-10) -> np.ndarray:
    """Mixture weights maximising sum_j w_j log sum_c pi_c L_jc (EM from equal weights)."""
    if not landings:
        return np.array([0.0, 0.0, 1.0])
    w = np.array([x for x, _ in landings])
    L = np.array([l for _, l in landings])
    pi = np.full(L.shape[1], 1.0 / L.shape[1])
    for _ in range(iterations):
        r = L * pi
        r /= r.sum(axis=1, keepdims=True)
        new = (w[:, None] * r).sum(axis=0) / w.sum()
        if np.abs(new - pi).max() < tol:
            pi = new
            break
        pi = new
    return pi


def _moments(pairs) -> tuple[float, float]:
    w = np.array([a for a, _ in pairs], float)
    x = np.array([b for _, b in pairs], float)
    m = float((w * x).sum() / w.sum())
    return m, float((w * (x - m) ** 2).sum() / w.sum())


def _expit(x):
    return 1.0 / (1.0 + np.exp(-x))


def motion_centre(w: np.ndarray, p_spec: np.ndarray, p_truth: np.ndarray) -> tuple[float, float]:
    """(shift, n0): the log-odds shift d of the specs' values whose prior means c = expit(logit(p_spec) + d)
    average (at weights w) to the truths' mean, and the Beta strength by moments about c.

    Specs at 0 or 1 ("never", "always") are not moved by a shift (`motion_belief.shifted`); with every spec
    there, or the truths' mean out of the moved specs' reach, d is 0."""
    w = np.asarray(w, float) / np.sum(w)
    p0, pt = np.asarray(p_spec, float), np.asarray(p_truth, float)
    inner = (p0 > 0.0) & (p0 < 1.0)
    target = float((w * pt).sum())

    def centres(d):
        c = p0.copy()
        c[inner] = _expit(np.log(p0[inner] / (1.0 - p0[inner])) + d)
        return c
    d = 0.0
    lo, hi = -SHIFT_CAP, SHIFT_CAP
    if inner.any() and float((w * centres(lo)).sum()) <= target <= float((w * centres(hi)).sum()):
        for _ in range(200):  # the weighted mean of the centres rises with d: bisection
            mid = 0.5 * (lo + hi)
            if float((w * centres(mid)).sum()) < target:
                lo = mid
            else:
                hi = mid
        d = 0.5 * (lo + hi)
        if abs(d) < 1e-12:  # truths on their specs: bisection's rounding, not a shift
            d = 0.0
    c = centres(d)
    spread = float((w * (pt - c) ** 2).sum())
    within = float((w * c * (1.0 - c)).sum())
    n0 = within / spread - 1.0 if spread > 0 else STRENGTH_CAP
    return float(d), float(np.clip(n0, 1.0, STRENGTH_CAP))


def _logit_shift(p_spec: float, p_truth: float) -> float:
    """The log-odds shift that takes the spec's value to the truth's (`motion_belief.shifted`'s inverse): 0 for a
    spec at 0 or 1, which no shift moves; a truth at 0 or 1 at the shift's bound."""
    if not 0.0 < p_spec < 1.0:
        return 0.0
    q = min(max(p_truth, 1e-12), 1.0 - 1e-12)
    d = math.log(q / (1.0 - q)) - math.log(p_spec / (1.0 - p_spec))
    return float(np.clip(d, -SHIFT_CAP, SHIFT_CAP))


def motion_components(motion) -> list[tuple]:
    """(weight, shift, dust_shift, strength, dust_strength) per distinct truth of the training specs, from `Tally.motion`
    rows (weight, p_spec, p_truth, s_spec, s_truth): the empirical distribution of the truths, which is the maximum
    likelihood mixing distribution when the fit reads each truth exactly; equal shifts (to 1e-9) are merged."""
    total = sum(r[0] for r in motion)
    merged: dict = {}
    for w, p0, pt, s0, st in motion:
        key = (round(_logit_shift(p0, pt), 9), round(_logit_shift(s0, st), 9))
        merged[key] = merged.get(key, 0.0) + w / total
    return [(float(w), d, dd, STRENGTH_CAP, STRENGTH_CAP) for (d, dd), w in sorted(merged.items())]


def refutation_weight(relocations, r0: float) -> float:
    """w >= 0 such that the belief's P(moved rather than gone) with nothing found, 2 r0 / (2 + w n), best fits
    (weighted least squares) the share of lost groups that moved in the training missions that lost n chart
    hazards: whether missions that lose more of the chart bring less of it back, as counting each refutation
    against moving assumes. A population whose share moved does not fall with the hazards lost gives 0."""
    w = np.array([r[0] for r in relocations], float)
    n = np.array([r[1] for r in relocations], float)
    share = np.array([r[2] for r in relocations], float)

    def loss(x):
        return float((w * (share - 2.0 * r0 / (2.0 + x * n)) ** 2).sum())
    # the prediction falls with x, so the loss is unimodal in x >= 0: a bracketing search on log(1 + x)
    lo, hi = 0.0, math.log1p(WEIGHT_CAP)
    for _ in range(100):
        a, b = lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0
        if loss(math.expm1(a)) <= loss(math.expm1(b)):
            hi = b
        else:
            lo = a
    x = math.expm1(0.5 * (lo + hi))
    return 0.0 if x < 1e-9 or loss(0.0) <= loss(x) else float(x)  # below 1e-9: the search's rounding, not a weight


def estimate(t: Tally) -> tuple[dict, dict]:
    """([prior] values by [belief] name, [prior.stale]) from the tally."""
    values: dict = {}
    m, v = _moments(t.trust) if t.trust else (0.9, 0.0)
    strength = m * (1.0 - m) / v - 1.0 if v > 0 else STRENGTH_CAP
    values["prior_trust"] = float(np.clip(m, 1e-3, 0.999))
    values["prior_trust_strength"] = float(np.clip(strength, STRENGTH_FLOOR, STRENGTH_CAP))
    if t.lost_groups > 0:
        values["relocate"] = float(np.clip(t.moved_groups / t.lost_groups, 0.0, 1.0))
        values["relocate_refutation_weight"] = refutation_weight(t.relocations, values["relocate"])
    # unmapped hazards per map and kind: the belief's per-cell Gamma(alpha0, beta0) by maximum marginal
    # likelihood of the per-mission counts (etgoa/experiments/gamma_poisson.py says why not by moments);
    # the belief takes alpha0 = unmapped_per_map / cells * beta0, so unmapped_per_map is the mean count
    cells = _moments(t.cells)[0]
    alpha0, beta0, mu = fit_counts(t.unmapped, cells)
    values["unmapped_per_map"] = float(max(mu, 1e-3))
    values["unmapped_strength"] = float(np.clip(beta0, 1e-3, 1e9))
    if t.motion:
        for strength, shift, cols in (("motion_strength", "motion_shift", (1, 2)),
                                      ("motion_dust_strength", "motion_dust_shift", (3, 4))):
            w = np.array([r[0] for r in t.motion])
            d, n0 = motion_centre(w, np.array([r[cols[0]] for r in t.motion]), np.array([r[cols[1]] for r in t.motion]))
            values[strength], values[shift] = n0, d
        values["motion_components"] = motion_components(t.motion)
    if t.change:
        w_all = sum(w for w, _, _, _ in t.change)
        lost = [(w, s, a) for w, s, a, _ in t.change if s is not None]
        values["change_rate"] = float(sum(w for w, _, _ in lost) / w_all)
        kept = [(w, g) for w, s, _, g in t.change if s is None]
        if lost and kept:
            values["changed_new_per_cell"] = float(sum(w * g for w, s, _, g in t.change if s is not None)
                                                   / sum(w for w, _, _ in lost))
            w_bar = sum(w for w, _ in kept) / len(kept)
            cells = t.cells[-1][1]
            values["unchanged_new_per_cell"] = float((sum(w * g for w, g in kept) + 0.5 / cells * w_bar)
                                                     / (sum(w for w, _ in kept) + w_bar))
        if lost:
            values["change_step_lo"], values["change_step_hi"] = _quantiles([(w, s) for w, s, _ in lost], (0.1, 0.9))
            m, v = _moments([(w, a) for w, _, a in lost])
            values["changed_trust"] = float(np.clip(m, 1e-3, 0.999))
            values["changed_trust_strength"] = float(np.clip(m * (1.0 - m) / v - 1.0 if v > 0 else STRENGTH_CAP,
                                                             STRENGTH_FLOOR, STRENGTH_CAP))
    pi = em_weights(t.landings)
    for c, p in zip(COMPONENTS, pi):
        values[f"place_{c}"] = float(p)
    w_all = sum(w for w, _, _ in t.stale)
    steps = [(w, s) for w, st, s in t.stale if st]
    stale = {"rate": float(sum(w for w, _ in steps) / w_all) if w_all else 0.0, "landings": len(t.landings)}
    if steps:
        stale["step_quantiles"] = _quantiles(steps, (0.1, 0.5, 0.9))
    return values, stale


def _quantiles(pairs, qs) -> list[int]:
    """The weighted quantiles qs of (weight, step) pairs, each a step of them."""
    order = sorted(pairs, key=lambda p: p[1])
    cum = np.cumsum([w for w, _ in order]) / sum(w for w, _ in order)
    return [int(order[min(int(np.searchsorted(cum, q)), len(order) - 1)][1]) for q in qs]


def fit(pop: Population, episodes: int | None = None, progress: bool = True) -> tuple[dict, dict, int]:
    """([prior] values, [prior.stale], episodes per spec) from the training split of `pop`."""
    seeds = pop.seeds("training")
    n = min(episodes or seeds.episodes, seeds.episodes)
    train = seeds.episode_seeds[:n]
    # the fit must never read a test episode: a figure on the test seeds is then one nothing was fitted on
    assert not set(train) & set(pop.test.episode_seeds), "a training seed is a test seed"
    t = Tally()
    bar = Progress(n * len(pop.members), "prior fit", enabled=progress)
    for member in pop.members:
        spec = load_spec(member.path)
        world = DeliveryWorld(spec, None)
        for s in train:
            world.reset(s)
            tally_mission(t, spec, world, member.weight / n, spec.belief)
            bar.update()
        v, tv = spec.vehicle, spec.truth_vehicle
        t.motion.append((member.weight, v.action_noise, tv.action_noise,
                         float(dust_total_slip(v.action_noise, v.dust_slip)),
                         float(dust_total_slip(tv.action_noise, tv.dust_slip))))
    bar.close()
    values, stale = estimate(t)
    return values, stale, n


def _commit() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                             timeout=5)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None if out.returncode == 0 else None


def _dirty() -> bool:
    try:
        out = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return False
    return out.returncode == 0 and bool(out.stdout.strip())


def _version() -> str:
    try:
        from importlib.metadata import version
        return version("etgoa")
    except Exception:  # not installed: a checkout run from its folder
        return "unknown"


def _toml_value(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.6g}" if "e" not in f"{v:.6g}" else repr(v)
    return str(v)


def write(out: Path, pop: Population, values: dict, stale: dict, episodes: int, command: str) -> str:
    """The prior file's text (also written to `out`)."""
    lines = [f"# Fitted by `{command}`: the belief's priors, by empirical Bayes on the training split of",
             f"# {shown_path(pop.path)} (etgoa/experiments/prior_fit.py says how each is estimated).", "[prior]"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in values.items()
              if not k.startswith("place_") and k != "motion_components"]
    lines += ["# not fitted: the structure a rule adopted (prior_fit.STRUCTURE, docs/experiments.md)"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in STRUCTURE.items()]
    lines += ["", "[prior.placement]"]
    lines += [f"{c} = {_toml_value(values[f'place_{c}'])}" for c in COMPONENTS]
    for comp in values.get("motion_components", ()):  # the motion prior as the population's mixture
        lines += ["", "[[prior.motion_components]]"]
        lines += [f"{k} = {_toml_value(float(v))}" for k, v in zip(MOTION_COMPONENT, comp)]
    lines += ["", "[prior.stale]  # what the fit saw of any change, spawns included; the belief reads change_*"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in stale.items()]
    seeds = pop.seeds("training")
    prov = {"method": "fit", "population": shown_path(pop.path),
            "population_sha256": hashlib.sha256(pop.path.read_bytes()).hexdigest(), "split": "training",
            "seed": seeds.seed, "episodes": episodes, "specs": [m.name for m in pop.members],
            "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"), "command": command,
            "version": _version()}
    commit = _commit()
    if commit:
        prov["commit"] = commit
        if _dirty():  # the code fitted with was not all committed
            prov["commit_dirty"] = True
    lines += ["", "[provenance]"] + [f"{k} = {_toml_value(v)}" for k, v in prov.items()]
    text = "\n".join(lines) + "\n"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    return text

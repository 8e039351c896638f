"""Prior files: the belief's hyperparameters, fitted on a population's training missions, with where they came from.

    [prior]                          # any numeric [belief] field (bounds as there)
    prior_trust = 0.85
    prior_trust_strength = 1.2
    unmapped_per_map = 3.1
    ...
    [prior.placement]                # where a moved group lands: mixture weights (normalised on use)
    near_goals = 0.8                 # near the goals, at the distances the map's groups lie from them
    near_sightings = 0.1             # near the hazards seen that no map had
    uniform = 0.1                    # anywhere not yet seen
    [[prior.motion_components]]      # optional: the motion prior as a mixture, one table a component
    weight = 0.5                     #   (normalised on use), > 0
    shift = 0.0                      #   log-odds on [vehicle] action_noise, as motion_shift
    dust_shift = 0.0                 #   log-odds on the total slip in dust, as motion_dust_shift
    strength = 1e4                   #   pseudo-observations, as motion_strength
    dust_strength = 1e4              #   as motion_dust_strength
    [prior.recalibration]            # optional: the reported probability's monotone map per cell (etgoa prior recalibrate)
    eps = 0.0005                     #   raw p clipped to [eps, 1 - eps] before the logit, 0 < eps < 0.5
    step_edges = [10, 20, 30]        #   step buckets: [0, 10), [10, 20), [20, 30), [30, ...)
    [[prior.recalibration.cells]]    #   one a cell; a cell not listed reports the raw p
    refuted = true                   #   an a-priori hazard refuted (or a seen one gone) by then
    unmapped_seen = false            #   a hazard no map had seen by then
    dust_seen = false                #   dust seen by then
    step_from = 10                   #   the bucket: 0 or one of step_edges
    shift = -0.31                    #   q = sigmoid(shift + slope logit(p)); slope > 0
    slope = 0.82
    n = 412                          #   training records behind it (optional, descriptive)
    [prior.recalibration.provenance] #   what it was fitted on: population, split = "training", seed, episodes, date, command
    [prior.stale]                    # what the fit saw of stale maps (descriptive; the belief reads trust)
    rate = 0.17                      # share of missions whose map changes within the episode
    step_quantiles = [10, 10, 10]    # 10 %, 50 %, 90 % of the first change's step
    [provenance]
    method = "fit"                   # "fit" (etgoa prior fit) or "hand-set"
    population = "mission_specs/populations/shipped.toml"
    population_sha256 = "..."
    split = "training"               # a fit reads the training split only
    seed = 11
    episodes = 200
    date = "2026-12-23T19:30:00Z"
    command = "etgoa prior fit --population shipped --out mission_specs/priors/shipped.toml"
    version = "0.1.0"                # optional, as is commit
    commit = "abc123"

A spec's [belief] names its prior file (`prior = "shipped"`, the default: mission_specs/priors/shipped.toml;
or a path relative to the spec); a value the spec's [belief] sets itself wins over the file's. Every
problem is one line naming the file and the field (`PriorError`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from functools import lru_cache
from pathlib import Path

from mission_specs import toml_file
from mission_specs.recalibration import CellMap, Recalibration
from mission_specs.schema import Belief, Num, declared

PRIORS_DIR = Path(__file__).parent / "priors"
DEFAULT_PRIOR = "shipped"
# a [[prior.motion_components]] table's keys, in the order of a [belief] motion_components tuple, and their bounds
MOTION_COMPONENT = {"weight": Num(0, 1e9, lo_open=True), "shift": Num(-20, 20), "dust_shift": Num(-20, 20),
                    "strength": Num(0, 1e9, lo_open=True), "dust_strength": Num(0, 1e9, lo_open=True)}
# [prior.placement] key -> the [belief] field it sets
PLACEMENT = {"near_goals": "place_near_goals", "near_sightings": "place_near_sightings", "uniform": "place_uniform"}
# relocate_near = "X" in a spec (kept for old specs): the pure mixture it stands for
RELOCATE_NEAR_WEIGHTS = {"goals": (1.0, 0.0, 0.0), "sightings": (0.0, 1.0, 0.0), "uniform": (0.0, 0.0, 1.0)}
METHODS = ("fit", "hand-set")
_FIT_REQUIRED = ("population", "population_sha256", "split", "seed", "episodes", "date", "command")
_RECAL_REQUIRED = ("population", "split", "seed", "episodes", "date", "command")
RECAL_FLAGS = ("refuted", "unmapped_seen", "dust_seen")


class PriorError(ValueError):
    """A prior file's problem: one line, naming the file and the field."""


@dataclass(frozen=True)
class Prior:
    path: Path
    values: dict  # [belief] field name -> value (placement weights included, by their [belief] names)
    stale: dict
    provenance: dict

    def describe(self) -> str:
        """One line: which file, fitted on what."""
        p = self.provenance
        if p.get("method") == "fit":
            text = (f"prior {self.path} (fitted on {p['population']} {p['split']} seed {p['seed']}, "
                    f"{p['episodes']} episodes per spec, {p['date']})")
        else:
            text = f"prior {self.path} ({p.get('method')}: {p.get('source', '')})"
        recal = self.values.get("recalibration")
        if recal is not None:
            r = dict(recal.provenance)
            text += (f"; reported P(delivered) recalibrated in {len(recal.cells)} cells (fitted on {r['population']} "
                     f"{r['split']} seed {r['seed']}, {r['date']})")
        return text


def _numeric_fields() -> dict:
    return {f.name: f.metadata["check"] for f in declared(Belief) if isinstance(f.metadata["check"], Num)}


def _number(path, where: str, v, check: Num | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise PriorError(f"{path}: {where}: expected a number, got {v!r}")
    if check is not None:
        low_ok = v > check.lo if check.lo_open else v >= check.lo
        if not low_ok or v > check.hi:
            lo = f"> {check.lo:g}" if check.lo_open else f">= {check.lo:g}"
            raise PriorError(f"{path}: {where}: must be {lo} and <= {check.hi:g}, got {v!r}")
        if check.integer and v != int(v):
            raise PriorError(f"{path}: {where}: expected a whole number, got {v!r}")
    return float(v)


def _table(path, where: str, value) -> dict:
    return toml_file.table(path, where, value, PriorError)


def _unknown(path, where: str, table: dict, allowed) -> None:
    toml_file.no_unknown(path, where, table, allowed, PriorError)


def resolve_prior(name: str | Path, beside: str | Path | None = None) -> Path:
    """A prior's file: a shipped one by name (`shipped`), else a path (relative to `beside`'s folder)."""
    p = Path(name)
    if len(p.parts) == 1 and not p.suffix:
        return PRIORS_DIR / f"{p}.toml"
    if not p.is_absolute() and beside is not None:
        return Path(beside).parent / p
    return p


def read_prior(path: str | Path) -> Prior:
    """The prior in `path` (or the shipped one of that name); PriorError (one line) for any problem."""
    path = resolve_prior(path)
    try:
        stat = path.stat()
    except OSError as e:
        raise PriorError(f"{path}: cannot read: {e.strerror or e}") from None
    return _read_cached(str(path), stat.st_mtime_ns, stat.st_size)


@lru_cache(maxsize=32)  # every spec parse names one: the file is read once per change
def _read_cached(name: str, _mtime: int, _size: int) -> Prior:
    path = Path(name)
    doc = toml_file.read_toml(path, PriorError)
    _unknown(path, "<top>", doc, {"prior", "provenance"})
    if "prior" not in doc:
        raise PriorError(f"{path}: [prior]: missing")
    t = _table(path, "[prior]", doc["prior"])
    checks = _numeric_fields()
    placement_fields = set(PLACEMENT.values())
    values_allowed = {k for k in checks if k not in placement_fields and k != "map_samples"}
    _unknown(path, "prior", t, values_allowed | {"placement", "stale", "motion_components", "recalibration"})
    values = {k: _number(path, f"prior.{k}", v, checks[k]) for k, v in t.items() if k in values_allowed}
    if "placement" in t:
        pl = _table(path, "[prior.placement]", t["placement"])
        _unknown(path, "prior.placement", pl, PLACEMENT)
        for k, v in pl.items():
            values[PLACEMENT[k]] = _number(path, f"prior.placement.{k}", v, Num(0, 1))
        if sum(values[PLACEMENT[k]] for k in pl) <= 0:
            raise PriorError(f"{path}: prior.placement: the weights sum to 0; give one a weight > 0")
    if "motion_components" in t:
        values["motion_components"] = _motion_components(path, t["motion_components"])
    if "recalibration" in t:
        values["recalibration"] = _recalibration(path, t["recalibration"])
    stale = dict(_table(path, "[prior.stale]", t.get("stale", {})))
    prov = _table(path, "[provenance]", doc.get("provenance")) if "provenance" in doc else None
    if prov is None:
        raise PriorError(f"{path}: [provenance]: missing (a prior says what it was fitted on)")
    method = prov.get("method")
    if method not in METHODS:
        raise PriorError(f"{path}: provenance.method: expected one of {', '.join(METHODS)}, got {method!r}")
    if method == "fit":
        for key in _FIT_REQUIRED:
            if key not in prov:
                raise PriorError(f"{path}: provenance.{key}: missing")
        if prov["split"] != "training":
            raise PriorError(f"{path}: provenance.split: a prior is fitted on the training split, got {prov['split']!r}")
    return Prior(path, values, stale, dict(prov))


def _motion_components(path, value) -> tuple:
    """[[prior.motion_components]] as (weight, shift, dust_shift, strength, dust_strength) tuples."""
    if not isinstance(value, list) or not value:
        raise PriorError(f"{path}: prior.motion_components: expected one or more [[prior.motion_components]] tables")
    out = []
    for i, c in enumerate(value):
        where = f"prior.motion_components[{i}]"
        c = _table(path, f"[{where}]", c)
        _unknown(path, where, c, MOTION_COMPONENT)
        for k in MOTION_COMPONENT:
            if k not in c:
                raise PriorError(f"{path}: {where}.{k}: missing")
        out.append(tuple(_number(path, f"{where}.{k}", c[k], check) for k, check in MOTION_COMPONENT.items()))
    return tuple(out)


def _recalibration(path, value) -> Recalibration:
    """[prior.recalibration] as a Recalibration; every problem one line naming the field."""
    where = "prior.recalibration"
    t = _table(path, f"[{where}]", value)
    _unknown(path, where, t, {"eps", "step_edges", "cells", "provenance"})
    for k in ("eps", "step_edges", "cells", "provenance"):
        if k not in t:
            raise PriorError(f"{path}: {where}.{k}: missing")
    eps = _number(path, f"{where}.eps", t["eps"], Num(0, 0.5, lo_open=True))
    if eps >= 0.5:
        raise PriorError(f"{path}: {where}.eps: must be < 0.5, got {eps!r}")
    edges = t["step_edges"]
    if not isinstance(edges, list):
        raise PriorError(f"{path}: {where}.step_edges: expected a list of whole numbers, got {edges!r}")
    edges = tuple(int(_number(path, f"{where}.step_edges[{i}]", e, Num(1, 1e9, integer=True)))
                  for i, e in enumerate(edges))
    if any(b <= a for a, b in zip(edges, edges[1:])):
        raise PriorError(f"{path}: {where}.step_edges: must increase, got {list(edges)}")
    cells_in = t["cells"]
    if not isinstance(cells_in, list):
        raise PriorError(f"{path}: {where}.cells: expected [[{where}.cells]] tables")
    cells, keys = [], set()
    for i, c in enumerate(cells_in):
        w = f"{where}.cells[{i}]"
        c = _table(path, f"[{w}]", c)
        _unknown(path, w, c, {*RECAL_FLAGS, "step_from", "shift", "slope", "n"})
        for k in (*RECAL_FLAGS, "step_from", "shift", "slope"):
            if k not in c:
                raise PriorError(f"{path}: {w}.{k}: missing")
        for k in RECAL_FLAGS:
            if not isinstance(c[k], bool):
                raise PriorError(f"{path}: {w}.{k}: expected true or false, got {c[k]!r}")
        step_from = int(_number(path, f"{w}.step_from", c["step_from"], Num(0, 1e9, integer=True)))
        if step_from != 0 and step_from not in edges:
            raise PriorError(f"{path}: {w}.step_from: expected 0 or one of step_edges {list(edges)}, got {step_from}")
        shift = _number(path, f"{w}.shift", c["shift"], Num(-50, 50))
        slope = _number(path, f"{w}.slope", c["slope"], Num(0, 50, lo_open=True))
        n = int(_number(path, f"{w}.n", c.get("n", 0), Num(0, 1e12, integer=True)))
        key = (c["refuted"], c["unmapped_seen"], c["dust_seen"], step_from)
        if key in keys:
            raise PriorError(f"{path}: {w}: a second map for the cell {key}")
        keys.add(key)
        cells.append(CellMap(*key, shift, slope, n))
    prov = _table(path, f"[{where}.provenance]", t["provenance"])
    for k in _RECAL_REQUIRED:
        if k not in prov:
            raise PriorError(f"{path}: {where}.provenance.{k}: missing")
    if prov["split"] != "training":
        raise PriorError(f"{path}: {where}.provenance.split: a recalibration is fitted on the training split, "
                         f"got {prov['split']!r}")
    return Recalibration(eps, edges, tuple(cells), tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in prov.items())))


def apply_prior(belief: Belief, prior: Prior, explicit=frozenset()) -> Belief:
    """`belief` with the prior's values, except those its spec set itself (`explicit`, [belief] field
    names); an explicit `relocate_near` sets the placement to that pure component."""
    values = {k: v for k, v in prior.values.items() if k not in explicit}
    placement = set(PLACEMENT.values())
    if "relocate_near" in explicit and belief.relocate_near and not placement & set(explicit):
        values.update(zip(("place_near_goals", "place_near_sightings", "place_uniform"),
                          RELOCATE_NEAR_WEIGHTS[belief.relocate_near]))
    return replace(belief, **values, prior_path=str(prior.path), explicit=frozenset(explicit))


def with_prior(spec, prior: str | Path | None):
    """The spec with its belief re-resolved on another prior file (None: as it is); PriorError if unreadable."""
    if prior is None:
        return spec
    base = Belief()
    kept = {f.name: getattr(spec.belief, f.name) for f in fields(Belief) if f.name in spec.belief.explicit}
    fresh = replace(base, **kept)
    return replace(spec, belief=apply_prior(replace(fresh, prior=str(prior)), read_prior(prior), spec.belief.explicit))

"""A mission population: which specs an operator flies, how often each, and the seeds to fit and to test on.

    [population]
    description = "..."            # optional
    [training]                     # episodes a prior may be fitted or a setting chosen on
    seed = 11                      # run seed: episode i has seed episode_seed(seed, i) (runner.py)
    episodes = 1000
    [test]                         # episodes only ever measured on
    seed = 7001
    episodes = 1000
    [[specs]]
    spec = "experiment1_static"    # a shipped spec's name, or a path relative to this file
    weight = 1.0                   # how often this kind of mission is flown (normalised over the specs)

Every problem is one line naming the file and the field (`PopulationError`). The training and test
episode seeds must not meet: a figure on the test seeds is then one nothing was fitted on.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import mission_specs
from mission_specs import toml_file
from etgoa.experiments.runner import episode_seeds

SPLITS = ("training", "test")
_TOP = {"population", "training", "test", "specs"}


class PopulationError(ValueError):
    """A population file's problem: one line, naming the file and the field."""


@dataclass(frozen=True)
class Seeds:
    seed: int  # the run seed
    episodes: int

    @property
    def episode_seeds(self) -> list[int]:
        return episode_seeds(self.seed, self.episodes)


@dataclass(frozen=True)
class Member:
    name: str  # as written in the file
    path: Path  # the spec file
    weight: float  # normalised: the members' weights sum to 1


@dataclass(frozen=True)
class Population:
    path: Path
    description: str
    members: tuple[Member, ...]
    training: Seeds
    test: Seeds

    def seeds(self, split: str) -> Seeds:
        if split not in SPLITS:
            raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {split!r}")
        return self.training if split == "training" else self.test


def _int(path, where: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise PopulationError(f"{path}: {where}: expected a whole number, got {value!r}")
    if value < low:
        raise PopulationError(f"{path}: {where}: must be >= {low}, got {value}")
    return value


def _table(path, where: str, value) -> dict:
    return toml_file.table(path, where, value, PopulationError)


def _unknown(path, where: str, table: dict, allowed) -> None:
    toml_file.no_unknown(path, where, table, allowed, PopulationError)


def _seeds(path, split: str, doc: dict) -> Seeds:
    if split not in doc:
        raise PopulationError(f"{path}: [{split}]: missing (seed and episodes)")
    t = _table(path, f"[{split}]", doc[split])
    _unknown(path, split, t, {"seed", "episodes"})
    for key in ("seed", "episodes"):
        if key not in t:
            raise PopulationError(f"{path}: {split}.{key}: missing")
    return Seeds(_int(path, f"{split}.seed", t["seed"], 0), _int(path, f"{split}.episodes", t["episodes"], 1))


def _member(path: Path, i: int, entry) -> tuple[str, Path, float]:
    where = f"specs[{i}]"
    t = _table(path, where, entry)
    _unknown(path, where, t, {"spec", "weight"})
    if not isinstance(t.get("spec"), str) or not t["spec"]:
        raise PopulationError(f"{path}: {where}.spec: expected a spec name or path, got {t.get('spec')!r}")
    w = t.get("weight", 1.0)
    if isinstance(w, bool) or not isinstance(w, (int, float)) or not math.isfinite(w) or w <= 0:
        raise PopulationError(f"{path}: {where}.weight: expected a number > 0, got {w!r}")
    name = t["spec"]
    beside = path.parent / name
    spec_path = beside if beside.suffix == ".toml" and beside.exists() else mission_specs.resolve(name)
    if not Path(spec_path).exists():
        raise PopulationError(f"{path}: {where}.spec: {name!r} is neither a shipped spec nor a file beside "
                              f"the population")
    return name, Path(spec_path), float(w)


def read_population(path: str | Path) -> Population:
    """The population in `path` (or the shipped one of that name: `shipped`); PopulationError (one line)
    for any problem."""
    path = Path(path)
    if not path.exists() and len(path.parts) == 1 and not path.suffix:
        path = Path(mission_specs.__file__).parent / "populations" / f"{path}.toml"
    doc = toml_file.read_toml(path, PopulationError)
    _unknown(path, "", doc, _TOP)
    head = _table(path, "[population]", doc.get("population", {}))
    _unknown(path, "population", head, {"description"})
    description = head.get("description", "")
    if not isinstance(description, str):
        raise PopulationError(f"{path}: population.description: expected text")
    specs = doc.get("specs")
    if not isinstance(specs, list) or not specs:
        raise PopulationError(f"{path}: specs: expected one or more [[specs]] tables")
    entries = [_member(path, i, e) for i, e in enumerate(specs)]
    seen = {}
    for i, (_, p, _) in enumerate(entries):
        key = p.resolve()
        if key in seen:
            raise PopulationError(f"{path}: specs[{i}].spec: the same spec as specs[{seen[key]}]")
        seen[key] = i
    total = sum(w for _, _, w in entries)
    members = tuple(Member(n, p, w / total) for n, p, w in entries)
    training, test = _seeds(path, "training", doc), _seeds(path, "test", doc)
    shared = set(training.episode_seeds) & set(test.episode_seeds)
    if shared:
        raise PopulationError(f"{path}: test.seed: its episode seeds meet the training's ({len(shared)} shared, "
                              f"e.g. {min(shared)}): choose seeds apart")
    return Population(path, description, members, training, test)


REPORTED_SEED = 42  # the run seed Experiments 1 and 2 report (README, docs/experiments.md)


def shipped_populations() -> list[Population]:
    return [read_population(p) for p in sorted((Path(mission_specs.__file__).parent / "populations").glob("*.toml"))]


def held_out_seeds() -> dict[int, str]:
    """Run seeds nothing may be chosen on, each with where it is declared: every shipped population's
    test seed and the seed the experiments report. A tool that chooses or tunes refuses them."""
    out = {REPORTED_SEED: "the seed Experiments 1 and 2 report"}
    for p in shipped_populations():
        out.setdefault(p.test.seed, f"{p.path.name} test.seed")
    return out

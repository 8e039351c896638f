"""What identifies a vehicle's world over MAVLink: the parameters ETGOA_SEED and ETGOA_SPEC_FP.

The companion's a-priori map and rollouts follow from the spec and the episode seed, so it
must assess the world the vehicle simulates. The SITL publishes both as parameters; the
companion reads them at connect (companion/world_check.py) and refuses a mismatch.

The fingerprint covers what both sides share: the spec's seed, world geometry, goals, the
a-priori hazards and their generators, the episode budget and the goal-policy training. It
leaves out the agent's own settings (assessment, belief, its vehicle model), which the
vehicle never uses, and what only the truth knows (events, spawns, [truth]), which the
companion's AgentView cannot see (nor the seed: the companion process reads it from the spec). 24 bits, so the value is exact in a float32 PARAM_VALUE.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json

SEED_PARAM = "ETGOA_SEED"
FP_PARAM = "ETGOA_SPEC_FP"
FP_BITS = 24
SEED_MAX = 2 ** 24  # float32 carries integers exactly up to here


def _plain(x):
    if hasattr(x, "tolist"):  # numpy arrays and scalars
        return x.tolist()
    return repr(x)


def spec_fingerprint(spec) -> int:
    """A 24-bit hash of the canonical shared content of a MissionSpec (the agent's view has no seed)."""
    x = spec
    prior = x.hazards
    content = {"seed": x.seed, "world": dataclasses.asdict(x.world), "goals": [dataclasses.asdict(g) for g in x.goals],
               "prior": dataclasses.asdict(prior), "episode": dataclasses.asdict(x.episode),
               "policy": dataclasses.asdict(x.policy)}
    blob = json.dumps(content, sort_keys=True, default=_plain, separators=(",", ":"))
    return int.from_bytes(hashlib.sha256(blob.encode()).digest()[:FP_BITS // 8], "big")

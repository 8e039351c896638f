"""At connect: is the vehicle simulating the world this companion assesses? (ETGOA_SEED, ETGOA_SPEC_FP)

The a-priori map follows from the spec and the episode seed (mission_specs.model.chart), so a
companion started with another seed or spec would silently assess a different world. The
SITL publishes both (etgoa_msgs.mavlink.world_id); a vehicle without them (a real autopilot, or
ArduPilot/PX4 SITL) cannot be checked, which is said once and is no error.

The same answer says who the vehicle is: only the project's own SITL simulates this spec's
world (its ETGOA_SPEC_FP is this spec's), so only there is `command` the default authority
(companion/live/authority.py); any other vehicle belongs to an operator first.
"""
from __future__ import annotations

from dataclasses import dataclass

from etgoa_msgs.mavlink.world_id import FP_PARAM, SEED_PARAM, spec_fingerprint


READ_TIMEOUT_S, READ_RETRIES = 0.25, 11  # 12 tries: at 30 % loss each way one fails 3 times in 10 000


@dataclass(frozen=True)
class World:
    seed: int  # the episode seed to assess with
    project_sitl: bool  # the vehicle is the project's SITL running this spec (it said ETGOA_SPEC_FP)


class WorldMismatch(Exception):
    """The vehicle's world is not the companion's: one line saying which and how to fix it."""


def check_world(link, spec, seed: int | None, say) -> World:
    """The episode seed to assess with, and whether the vehicle is the project's SITL; WorldMismatch
    when the vehicle's world differs.

    `seed` None means `--seed auto`: adopt the vehicle's. `say(text)` gets the notices.
    """
    # asked often and briefly: a lossy link must not make the project's SITL look like a stranger's
    # vehicle (the authority would silently drop to advise); a vehicle without them costs 3 s once
    got = link.read_params((SEED_PARAM, FP_PARAM), timeout=READ_TIMEOUT_S, retries=READ_RETRIES)
    fp = spec_fingerprint(spec)
    if FP_PARAM in got and int(got[FP_PARAM]) != fp:
        raise WorldMismatch(f"the vehicle simulates another spec ({FP_PARAM} {int(got[FP_PARAM])}, "
                            f"this spec's is {fp}): start both with the same mission-spec file")
    if SEED_PARAM not in got:
        if seed is None:
            raise WorldMismatch(f"--seed auto: the vehicle has no {SEED_PARAM} parameter; give --seed N")
        say(f"the vehicle does not publish {SEED_PARAM}/{FP_PARAM}: assuming it runs this spec with seed {seed}")
        return World(seed, False)
    theirs = int(got[SEED_PARAM])
    sitl = FP_PARAM in got
    if seed is None:
        say(f"--seed auto: adopting the vehicle's episode seed {theirs}")
        return World(theirs, sitl)
    if theirs != seed:
        raise WorldMismatch(f"the vehicle runs episode seed {theirs}, this companion --seed {seed}: "
                            f"its a-priori map would differ (use --seed {theirs} or --seed auto)")
    return World(seed, sitl)

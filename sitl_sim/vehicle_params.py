"""The vehicle's parameters (what PARAM_* reads and writes) and how a change reaches the simulation.

ArduPilot names where ArduPilot has the thing (SYSID_THISMAV, WP_RADIUS), ETGOA_* for what
identifies the world to a companion, SIM_* for the simulator and the truth's vehicle (`spec.truth_vehicle`: `[vehicle]` with `[truth]`'s overrides;
the agent's model is never changed from here). docs/mavlink.md lists them.
"""
from __future__ import annotations

import dataclasses

from etgoa_msgs.mavlink.world_id import FP_PARAM, SEED_MAX, SEED_PARAM, spec_fingerprint
from sitl_sim.clock import BASE_RATE_HZ
from sitl_sim.services.params import INT, REAL, ParamDef, ParamTable


def definitions(spec, sysid: int, speedup: float, lockstep: bool, seed: int) -> list[ParamDef]:
    v, w = spec.truth_vehicle, spec.world
    return [
        ParamDef("SYSID_THISMAV", sysid, INT, 1, 255, readonly=True, doc="MAVLink system id (set with --sysid)"),
        ParamDef("WP_RADIUS", w.reach_radius * w.cell_size_m, REAL, 0, 1e4,
                 doc="waypoint/goal reach radius, metres (spec world.reach_radius x cell size)"),
        ParamDef("SIM_SPEEDUP", speedup, REAL, 0, 1e4, doc=f"steps/s = {BASE_RATE_HZ:g} x this; 0 = unlimited"),
        ParamDef("SIM_LOCKSTEP", int(lockstep), INT, 0, 1, doc="1: each step waits for ETGOA_STEP_ACK"),
        ParamDef("SIM_SEED", seed, INT, 0, 2 ** 24, doc="episode seed; used by the next reboot (new episode)"),
        ParamDef("SIM_EP_STEPS", spec.episode.steps, INT, 1, 10_000_000, doc="episode length in steps"),
        ParamDef("SIM_STEP", 0, INT, 0, 2 ** 31, readonly=True, doc="current grid step"),
        ParamDef("SIM_FOV_RADIUS", v.fov_radius, REAL, 0, 1000, doc="sensor field of view, cells"),
        ParamDef("SIM_BREAK_HITS", v.breaking_hits, INT, 1, 1_000_000, doc="crater hits that break the vehicle"),
        ParamDef("SIM_DUST_SLIP", v.dust_slip, REAL, 0, 1, doc="P(action slips) inside dust"),
        ParamDef("SIM_ACT_NOISE", v.action_noise, REAL, 0, 1, doc="P(action replaced) anywhere"),
        ParamDef("SIM_DUST_POS_NS", v.dust_position_noise_m, REAL, 0, 1000,
                 doc="sigma of reported-position noise inside dust, metres"),
        ParamDef("SIM_CELL_SIZE", w.cell_size_m, REAL, readonly=True, doc="grid cell edge, metres"),
        ParamDef("SIM_GRID_W", w.width, INT, readonly=True, doc="grid width, cells"),
        ParamDef("SIM_GRID_H", w.height, INT, readonly=True, doc="grid height, cells"),
        # what identifies this world to a companion (etgoa_msgs.mavlink.world_id): read at its connect
        ParamDef(SEED_PARAM, seed, INT, 0, SEED_MAX, readonly=True, doc="seed of the current episode (SIM_SEED at its start)"),
        ParamDef(FP_PARAM, spec_fingerprint(spec), INT, 0, 2 ** 24 - 1, readonly=True,
                 doc="24-bit fingerprint of the spec's shared content (world, goals, a-priori map, episode, policy)"),
        ParamDef("SIM_SIG_REJECT", 0, INT, 0, 2 ** 31, readonly=True, doc="messages rejected by signing since start"),
    ]


def apply(p: ParamTable, name: str, world, clock) -> None:
    """A client changed `name`: push it into the clock or into the spec the world steps with."""
    if name == "SIM_SPEEDUP":
        clock.set_speedup(p[name])
        return
    if name == "SIM_LOCKSTEP":
        clock.lockstep = bool(p[name])
        return
    if name == "SIM_SEED":
        return  # read at the next reboot
    spec = world.spec
    truth = dataclasses.replace(
        spec.truth_vehicle, breaking_hits=p.get_int("SIM_BREAK_HITS"), dust_slip=p["SIM_DUST_SLIP"],
        action_noise=p["SIM_ACT_NOISE"], fov_radius=p["SIM_FOV_RADIUS"], dust_position_noise_m=p["SIM_DUST_POS_NS"])
    grid = dataclasses.replace(spec.world, reach_radius=p["WP_RADIUS"] / spec.world.cell_size_m)
    episode = dataclasses.replace(spec.episode, steps=p.get_int("SIM_EP_STEPS"))
    # DeliveryWorld reads its spec at every step; only the field-of-view tables are precomputed
    world.respec(dataclasses.replace(spec, truth=truth, world=grid, episode=episode))

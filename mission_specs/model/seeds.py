"""The seeded random streams of one episode: the truth's, and the agent's own, which share none.

The truth's streams are keyed by (spec seed, episode seed): its map stream draws the a-priori map,
the events and the spawns; its motion and sensor streams draw the vehicle's slip and the sensor's
noise. The agent's generator is keyed by an agent seed in a domain of its own (AGENT_DOMAIN), so it
is never one of the truth's streams, whatever the seeds: an agent that knows its own seed learns
nothing of the truth's draws, and changing the truth's noise leaves the agent's draws as they were.
"""
from __future__ import annotations

import numpy as np

# A SeedSequence is keyed by its entropy and its spawn key. The truth's streams are children
# (spawn key (i,)) of SeedSequence([spec seed, episode seed]); the agent's is the root of
# SeedSequence([AGENT_DOMAIN, agent seed]) with spawn key (AGENT_KEY,): a different spawn key,
# so no choice of seeds makes the two coincide.
AGENT_DOMAIN = 0x45_54_47_4F_41  # "ETGOA"
AGENT_KEY = 7


def truth_streams(spec_seed: int, episode_seed: int):
    """The truth's generators for one episode: (map, motion, sensor noise).

    The map stream depends only on the seeds, so every strategy meets the same world instance
    (the paired design). Child 2 of the sequence was once the agent's; it is skipped, not reused,
    so the truth's draws are those of every earlier run.
    """
    ss = np.random.SeedSequence([int(spec_seed), int(episode_seed)])
    map_s, motion_s, _, sensor_s = ss.spawn(4)
    return [np.random.default_rng(s) for s in (map_s, motion_s, sensor_s)]


def agent_rng(agent_seed: int) -> np.random.Generator:
    """The agent's own generator (its rollouts and every draw it makes), from its own seed."""
    return np.random.default_rng(np.random.SeedSequence([AGENT_DOMAIN, int(agent_seed)], spawn_key=(AGENT_KEY,)))

"""The seeded random streams of one episode, shared by the truth world and the agent."""
from __future__ import annotations

import numpy as np


def episode_streams(spec_seed: int, episode_seed: int):
    """Independent generators for one episode: (map, motion, model, sensor noise).

    The map stream depends only on the seeds, so every strategy meets the same world
    instance (the paired design); the model stream feeds the companion's rollouts.
    """
    ss = np.random.SeedSequence([int(spec_seed), int(episode_seed)])
    return [np.random.default_rng(s) for s in ss.spawn(4)]

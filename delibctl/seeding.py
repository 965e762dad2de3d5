"""The one place random streams are derived (numpy SeedSequence, Gymnasium-style).

Every draw of a study flows from its seed: trial ``i`` of run ``r`` gets its own stream, so any
trial can be replayed alone and a resumed run draws exactly what an uninterrupted one would.
"""

from __future__ import annotations

import numpy as np

# Spawn-key roots keep the streams of different purposes apart.
TRIALS = 0
KNOWLEDGE = 1


def trial_sequence(seed: int, run: int, trial: int) -> np.random.SeedSequence:
    """The seed sequence of trial ``trial`` of run ``run`` of a study seeded ``seed``."""
    return np.random.SeedSequence(seed, spawn_key=(TRIALS, run, trial))


def trial_seed(seed: int, run: int, trial: int) -> int:
    """A 63-bit integer naming the trial's stream (stored with the trial, replayable)."""
    return int(trial_sequence(seed, run, trial).generate_state(2, np.uint64)[0] >> np.uint64(1))


def rng(seed: int | np.random.SeedSequence, *key: int) -> np.random.Generator:
    """A generator for ``seed`` (optionally a sub-stream named by ``key``)."""
    if isinstance(seed, np.random.SeedSequence):
        seq = seed if not key else np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, *key))
    else:
        seq = np.random.SeedSequence(seed, spawn_key=key)
    return np.random.Generator(np.random.PCG64(seq))


def knowledge_rng(seed: int) -> np.random.Generator:
    return rng(seed, KNOWLEDGE)

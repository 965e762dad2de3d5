"""The one place random streams are derived (numpy SeedSequence, Gymnasium-style).

Every draw of a study flows from its seed: trial ``i`` of run ``r`` gets its own stream, so any
trial can be replayed alone and a resumed run draws exactly what an uninterrupted one would.
"""

from __future__ import annotations

import numpy as np

# Spawn-key roots keep the streams of different purposes apart.
TRIALS = 0
KNOWLEDGE = 1
REPLICATES = 2
SENSITIVITY = 3
SELECTION = 4


def trial_sequence(seed: int, run: int, trial: int) -> np.random.SeedSequence:
    """The seed sequence of trial ``trial`` of run ``run`` of a study seeded ``seed``."""
    return np.random.SeedSequence(seed, spawn_key=(TRIALS, run, trial))


def _seed63(seq: np.random.SeedSequence) -> int:
    """A 63-bit integer drawn from ``seq`` (stored as a signed 64-bit integer)."""
    return int(seq.generate_state(2, np.uint64)[0] >> np.uint64(1))


def trial_seed(seed: int, run: int, trial: int) -> int:
    """A 63-bit integer naming the trial's stream (stored with the trial, replayable)."""
    return _seed63(trial_sequence(seed, run, trial))


def replicate_seed(seed: int, replicate: int) -> int:
    """The study seed of replicate ``replicate`` (1, 2, ...) of a group of studies seeded ``seed``.

    Its own spawn-key root, so a replicate's training and evaluation streams (all derived from
    this seed) share nothing with the group seed's own study or with one another.
    """
    if replicate < 1:
        raise ValueError(f"replicates are numbered from 1, got {replicate}")
    return _seed63(np.random.SeedSequence(seed, spawn_key=(REPLICATES, replicate)))


def rng(seed: int | np.random.SeedSequence, *key: int) -> np.random.Generator:
    """A generator for ``seed`` (optionally a sub-stream named by ``key``)."""
    if isinstance(seed, np.random.SeedSequence):
        seq = seed if not key else np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, *key))
    else:
        seq = np.random.SeedSequence(seed, spawn_key=key)
    return np.random.Generator(np.random.PCG64(seq))


def knowledge_rng(seed: int) -> np.random.Generator:
    return rng(seed, KNOWLEDGE)


def degradation_rng(seed: int, axis: int, level: float) -> np.random.Generator:
    """The stream that degrades a profile set at ``level`` on degradation axis ``axis`` (0 noise,
    1 missing) for a sensitivity study seeded ``seed``: its own spawn-key root, and the level's
    exact IEEE-754 bits as part of the key (not a rounded copy), so no two levels share a draw
    and a rerun draws the same degraded table."""
    import struct

    if level < 0 or level != level:
        raise ValueError(f"a degradation level is a non-negative number, got {level}")
    bits = int.from_bytes(struct.pack(">d", float(level)), "big")
    return rng(seed, SENSITIVITY, axis, bits)


def selection_seed(seed: int, *key: int) -> int:
    """A 31-bit seed for one fit of the selection core (a learner's forests, its inner folds),
    keyed by e.g. (repetition, fold): scikit-learn takes seeds below 2**32."""
    seq = np.random.SeedSequence(seed, spawn_key=(SELECTION, *key))
    return int(seq.generate_state(1, np.uint32)[0] >> np.uint32(1))

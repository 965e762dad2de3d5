"""Evaluation (Figure 3): a prediction's error at the end of its cycle, and the reward from it.

The error is the Euclidean distance between the predicted and the actual ball centre (section
IV.B). Profiles learn the error itself (Q is an expected error, lower is better); the reward
stored beside it is its negative, for readers who think of bandits as maximising.
"""

from __future__ import annotations

import math

Vec = tuple[float, float]


def prediction_error(predicted: Vec, actual: Vec) -> float:
    return math.hypot(predicted[0] - actual[0], predicted[1] - actual[1])


def reward(error: float) -> float:
    return -error

"""Balanced assignments of decisions to codes: what keeps a master from sending every goal to
one code. Numpy and scipy only, shared by the tabular and the neural master."""

from __future__ import annotations

import numpy as np


def balanced_assignment(values: np.ndarray, temperature: float, iterations: int = 3) -> np.ndarray:
    """(..., B, K) master values -> assignment probabilities: each row sums to 1, and each
    code's column holds B / K of the mass (SwAV's Sinkhorn-Knopp equipartition). Each row's
    preferences among codes (values minus the row's mean) are scaled by their spread over the
    batch, so the temperature depends neither on the reward scale nor on how much the goals'
    values differ. A master whose values favour one code for every goal still spreads the
    goals over codes."""
    advantage = values - values.mean(axis=-1, keepdims=True)  # Sinkhorn ignores row shifts
    scale = advantage.std(axis=(-2, -1), keepdims=True) + 1e-8
    z = advantage / scale / temperature
    axes = (-2, -1)
    p = np.exp(z - z.max(axis=axes, keepdims=True))
    n, k = p.shape[-2:]
    for _ in range(iterations):
        p /= p.sum(axis=-2, keepdims=True) * k
        p /= p.sum(axis=-1, keepdims=True) * n
    return p * n


def equipartition_codes(values: np.ndarray) -> np.ndarray:
    """(B, K) master values -> (B,) codes maximising the total value with each code given to
    at most ceil(B / K) rows: the hard counterpart of :func:`balanced_assignment`, solved
    exactly as a linear assignment over K * ceil(B / K) code slots."""
    from scipy.optimize import linear_sum_assignment

    n, k = values.shape
    slots = np.repeat(values, -(-n // k), axis=1)  # column j * cap + i is a slot of code j
    rows, cols = linear_sum_assignment(slots, maximize=True)
    codes = np.empty(n, dtype=np.int64)
    codes[rows] = cols // -(-n // k)
    return codes

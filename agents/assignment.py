"""The balanced assignment of decisions to codes: what keeps a master from sending every goal
to one code. Numpy and scipy only, shared by the tabular and the neural master."""

from __future__ import annotations

import numpy as np


def equipartition_codes(values: np.ndarray) -> np.ndarray:
    """(B, K) master values -> (B,) codes maximising the total value with each code given to
    at most ceil(B / K) rows (SwAV's equipartition constraint, solved exactly rather than by
    Sinkhorn iterations) as a linear assignment over K * ceil(B / K) code slots."""
    from scipy.optimize import linear_sum_assignment

    n, k = values.shape
    slots = np.repeat(values, -(-n // k), axis=1)  # column j * cap + i is a slot of code j
    rows, cols = linear_sum_assignment(slots, maximize=True)
    codes = np.empty(n, dtype=np.int64)
    codes[rows] = cols // -(-n // k)
    return codes

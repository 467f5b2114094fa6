"""Medians and percentiles of the small arrays detection works on, without numpy's overhead.

``np.median`` and ``np.percentile`` spend tens of microseconds in Python for arrays of a few
hundred values, and a frame takes dozens of them; these give the same numbers (numpy's default
``linear`` percentile, the mean of the two middle values for an even count) from one
``np.partition``. Inputs must be free of NaN.
"""

from __future__ import annotations

import math

import numpy as np


def median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a non-empty 1-D array."""
    n = values.size
    k = n // 2
    if n % 2:
        return float(np.partition(values, k)[k])
    part = np.partition(values, (k - 1, k))
    return float((part[k - 1] + part[k]) / 2)  # in the array's dtype, as np.mean


def percentile(values: np.ndarray, q: float) -> float:
    """``float(np.percentile(values, q))`` (linear interpolation) of a non-empty 1-D array."""
    n = values.size
    index = q / 100.0 * (n - 1)
    below = min(int(math.floor(index)), n - 1)
    above = min(below + 1, n - 1)
    part = np.partition(values, (below, above)) if above != below else np.partition(values, below)
    a, b = part[below], part[above]  # numpy scalars: the arithmetic stays in the array's dtype, as numpy's
    gamma = index - below
    # numpy's _lerp: from the nearer end, so that gamma 1 gives b exactly
    return float(b - (b - a) * (1.0 - gamma) if gamma >= 0.5 else a + (b - a) * gamma)



def integer_median(values: np.ndarray) -> float:
    """``float(np.median(values))`` of a non-empty 1-D array of small non-negative integers
    (any integer dtype), from their histogram: one pass instead of a partition, a third of
    its time on a frame's 50,000 noise samples."""
    below = np.cumsum(np.bincount(values))  # below[v]: how many values are <= v
    n = int(below[-1])
    k = n // 2
    upper = int(np.searchsorted(below, k, side="right"))  # the k-th smallest (from 0)
    if n % 2:
        return float(upper)
    lower = int(np.searchsorted(below, k - 1, side="right"))
    return (lower + upper) / 2

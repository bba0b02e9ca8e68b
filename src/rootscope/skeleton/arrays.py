"""Array helpers of the skeleton's hot paths."""

from __future__ import annotations

import numpy as np


def unique_sorted(keys: np.ndarray) -> np.ndarray:
    """Return ``np.unique(keys)`` for a 1-D integer array, by sorting.

    numpy 2's ``np.unique`` without ``return_inverse`` hashes; on the 10^5-10^6 pair keys of
    a scan (spread over 10^9-10^10 values) that is 10-30x slower than a sort and a compare
    (35 ms against 3 ms for 240k keys). The result is the same array.
    """
    s = np.sort(keys)
    if len(s) == 0:
        return s
    first = np.empty(len(s), dtype=bool)
    first[0] = True
    np.not_equal(s[1:], s[:-1], out=first[1:])
    return s[first]


def unit(v: np.ndarray) -> np.ndarray:
    """Return ``v`` scaled to length 1 (``v`` itself when it has none)."""
    n = np.linalg.norm(v)
    return v / n if n > 0 else v


def spacing(dist: np.ndarray) -> float:
    """Return h, the median nearest-neighbour distance of a kNN table ``dist`` (n, k)
    (its mean distance where that is 0, and 1 where both are)."""
    return float(np.median(dist[:, 0])) or float(dist.mean()) or 1.0

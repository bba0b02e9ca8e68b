import numpy as np

from rootscope.skeleton.arrays import unique_sorted


def test_unique_sorted_equals_numpy_unique():
    rng = np.random.default_rng(3)
    for n, hi in ((0, 5), (1, 5), (1000, 10), (5000, 10**12)):
        keys = rng.integers(0, hi, n, dtype=np.int64)
        assert np.array_equal(unique_sorted(keys), np.unique(keys))

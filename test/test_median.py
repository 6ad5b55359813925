"""chatter_monitor.core.median: numpy's median, bit for bit, without its per-call cost."""

from __future__ import annotations

import numpy as np
import pytest

from chatter_monitor.core.median import median


def test_median_is_numpys_bit_for_bit():
    """Odd and even lengths, 1-D and along the last axis of 2-D blocks (as the noise floor
    takes them), heavy-tailed values (cubes of normals: ties of the middle pair's rounding
    matter), repeated values and an empty axis: the same values, types and shapes as
    ``np.median(a, axis=-1)``."""
    rng = np.random.default_rng(7)
    shapes = [(1,), (2,), (3,), (4,), (7,), (8,), (47,), (48,), (301,), (5, 48), (4, 47), (3, 2), (2, 1)]
    for shape in shapes:
        for _ in range(200):
            x = rng.standard_normal(shape) ** 3
            if rng.random() < 0.3:
                x = np.round(x, 1)                                # repeated values
            ours, theirs = median(x), np.median(x, axis=-1)
            assert type(ours) is type(theirs) and np.shape(ours) == np.shape(theirs), shape
            assert np.array_equal(ours, theirs), (shape, ours, theirs)
    assert median(np.array([3.0, np.inf, 1.0])) == 3.0 and median(np.array([1.0, np.inf])) == np.inf
    with pytest.warns(RuntimeWarning):                            # (numpy's, as numpy's)
        assert np.shape(median(np.zeros((3, 0)))) == (3,)

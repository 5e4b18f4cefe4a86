"""model/canonical against scipy.signal itself: the same realisation and transfer function, bit for
bit, for random systems of order 0-6 (well and badly scaled, a numerator coefficient below the
1e-14 that scipy strips, integer coefficients), and the same refusals."""
import warnings

import numpy as np
import pytest
from scipy import signal

from resetfx.model.canonical import ss2tf, tf2ss


def _systems():
    rng = np.random.default_rng(20261217)
    out = [([1.0], [2.0]), ([3], [1, 2, 5]), ([1e-15, 1.0, 2.0], [1.0, 3.0, 2.0]), ([0.0, 0.0], [4.0, 1.0]),
           ([2.0, 1.0], [0.0, 1e-3, 1.0]), ([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])]
    for order in range(1, 7):
        for scale in (1.0, 1e-6, 1e6):
            den = rng.normal(size=order + 1) * scale ** np.arange(order + 1)
            num = rng.normal(size=int(rng.integers(1, order + 2))) * scale
            out.append((num, den))
    return out


@pytest.mark.parametrize("num, den", _systems())
def test_the_same_bits_as_scipy(num, den):
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        want = signal.tf2ss(num, den)
        got = tf2ss(num, den)
    for w, g in zip(want, got):
        assert w.shape == g.shape and w.dtype == g.dtype and np.array_equal(w, g)
    if got[0].size:
        for w, g in zip(signal.ss2tf(*got), ss2tf(*got)):
            assert np.asarray(w).shape == np.asarray(g).shape and np.array_equal(w, g)


def test_the_same_refusals():
    for num, den in (([1.0, 2.0, 3.0], [1.0, 2.0]), ([1.0], [0.0, 0.0])):
        with pytest.raises(ValueError):
            signal.tf2ss(num, den)
        with pytest.raises(ValueError):
            tf2ss(num, den)

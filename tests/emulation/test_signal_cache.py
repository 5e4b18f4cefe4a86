"""The signals' part cache (emulation/signals._PART_CACHE) changes no bit: a scenario's signals made
with a warm cache equal those made from scratch, on another plant the plant-independent parts are
reused and the disturbance is the other plant's, and the shared arrays cannot be written."""
from dataclasses import replace

import numpy as np
import pytest

from resetfx.emulation import signals
from resetfx.emulation.config import Scenario
from resetfx.experiments.paper import PaperSetup


def _fresh(sc, cfg):
    signals._PART_CACHE.clear()
    signals._DIST_CACHE.clear()
    return signals.make_signals(sc, cfg)


def test_cached_signals_are_the_fresh_ones_and_read_only():
    cfg = PaperSetup().cfg
    sc = Scenario(amplitude_m=12e-6, freq_hz=5.0, noise_level=0.01, seed=3, duration_s=0.3, t_ss_s=0.1,
                  disturbance_level=0.1)
    a = _fresh(sc, cfg)
    b = signals.make_signals(sc, cfg)                    # from the cache
    for x, y in ((a.ref_counts, b.ref_counts), (a.noise_m, b.noise_m), (a.dist_in, b.dist_in)):
        assert np.array_equal(x, y) and x.dtype == y.dtype
    assert b.noise_m is a.noise_m and np.any(a.noise_m != 0) and np.any(a.dist_in != 0)
    with pytest.raises(ValueError):
        b.noise_m[0] = 0.0
    # another plant: the same reference and noise, its own disturbance, each equal to a fresh make
    other = replace(cfg, plant=replace(cfg.plant, num=tuple(0.8 * v for v in cfg.plant.num)))
    c = signals.make_signals(sc, other)
    d = _fresh(sc, other)
    assert c.noise_m is a.noise_m and np.array_equal(c.ref_counts, a.ref_counts)
    assert np.array_equal(c.dist_in, d.dist_in) and not np.array_equal(c.dist_in, a.dist_in)
    # another seed or amplitude is another entry
    e = signals.make_signals(replace(sc, seed=4), cfg)
    assert not np.array_equal(e.noise_m, a.noise_m)

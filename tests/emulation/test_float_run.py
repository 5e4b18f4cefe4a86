"""The compiled float64 controller over a signal (``float_controller.run_float``, the float reference
of the word-length search) against the plain-numpy ``FloatController.run`` it stands in for: the same
outputs and reset events bit for bit, on the budget signals of every paper sequence with and without
the shaping filter and under both reset laws; a changed coefficient is caught."""
from dataclasses import replace

import numpy as np
import pytest

from resetfx.core.errors import SpecError
from resetfx.emulation.float_controller import run_float
from resetfx.flow.pipeline import discrete_controller
from resetfx.flow.spec import parse_spec
from resetfx.model.discretise import FloatController
from resetfx.verification.inputs import budget_signals


def _dc(seq, shaping):
    return discrete_controller(parse_spec({"controller": {"sequence": seq, "shaping": shaping}}))


@pytest.fixture(scope="module")
def signals():
    # shortened: the numpy reference costs ~0.1 ms a sample; every reset path is still taken
    return {k: v[:3000] for k, v in budget_signals(20_000.0).items()}


@pytest.mark.parametrize("seq, shaping, law", [(1, False, (True, True)), (2, False, (False, True)),
                                               (3, True, (True, False)), (4, True, (True, True))])
def test_bit_identical_to_the_numpy_reference(signals, seq, shaping, law):
    dc = _dc(seq, shaping)
    fired = 0
    for e in signals.values():
        y0, r0 = FloatController(dc, *law).run(e)
        y1, r1 = run_float(dc, e, *law)
        assert np.array_equal(y0, y1) and np.array_equal(r0, r1)
        fired += int(r0.sum())
    assert fired > 20          # the reset law was exercised


def test_a_changed_coefficient_is_caught(signals):
    """The broken variant: one state-space entry off by one ulp changes the outputs."""
    dc = _dc(1, False)
    b = next(b for b in dc.blocks if b.ss.order)
    Ad = [list(r) for r in b.ss.Ad]
    Ad[0][0] = float(np.nextafter(Ad[0][0], 2.0))
    ss = replace(b.ss, Ad=tuple(map(tuple, Ad)))
    broken = replace(dc, blocks=tuple(replace(x, ss=ss) if x is b else x for x in dc.blocks))
    e = signals["sine_5hz_noisy"]
    assert not np.array_equal(run_float(dc, e)[0], run_float(broken, e)[0])


def test_bad_arguments():
    with pytest.raises(SpecError):
        run_float("not a controller", [1, 2])
    with pytest.raises(SpecError):
        run_float(_dc(1, False), np.zeros((2, 2)))

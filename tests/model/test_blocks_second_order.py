"""The continuous-time controller blocks with complex poles and zeros: notch, lowpass2, tf and ss.

The notch is checked against its analytic response, not against the formulas it was built from: the
attenuation at ``freq_hz`` is ``depth_db``, the -3 dB band found by bisection on the block's own
frequency response is ``width_hz`` wide (and centred geometrically on ``freq_hz``), DC and high
frequency pass with unity gain.  The firmware of these blocks (discretisation, range proof) is
tested elsewhere.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from resetfx.core.errors import SpecError
from resetfx.model import blocks
from resetfx.model import block_factories
from resetfx.model.notch import MAX_DAMPING


def mag(block, f_hz) -> float:
    return float(abs(block.freq_response(2 * math.pi * np.atleast_1d(float(f_hz)))[0]))


def db(block, f_hz) -> float:
    return 20 * math.log10(mag(block, f_hz))


def crossing(block, lo_hz, hi_hz, level, rising) -> float:
    """Frequency in (lo, hi) where |N| crosses ``level`` (bisection on the block's own response)."""
    for _ in range(200):
        mid = math.sqrt(lo_hz * hi_hz)
        above = mag(block, mid) > level
        if above == rising:
            hi_hz = mid
        else:
            lo_hz = mid
    return math.sqrt(lo_hz * hi_hz)


def analytic_notch(f_hz, f0_hz, zz, zp) -> complex:
    s, w = 2j * math.pi * f_hz, 2 * math.pi * f0_hz
    return (s * s + 2 * zz * w * s + w * w) / (s * s + 2 * zp * w * s + w * w)


@pytest.mark.parametrize("f0,depth,width", [(500.0, 30.0, 100.0), (120.0, 6.0, 40.0), (2000.0, 60.0, 300.0),
                                            (50.0, 20.0, 150.0)])
def test_notch_by_depth_and_width_has_that_depth_and_that_minus_3_db_band(f0, depth, width):
    n = blocks.notch(f0, depth_db=depth, width_hz=width)
    assert db(n, f0) == pytest.approx(-depth, abs=1e-4)
    half = 1 / math.sqrt(2)
    f1 = crossing(n, f0 / 1e3, f0, half, rising=False)
    f2 = crossing(n, f0, f0 * 1e3, half, rising=True)
    assert f2 - f1 == pytest.approx(width, rel=1e-5)
    assert f1 * f2 == pytest.approx(f0 * f0, rel=1e-6)       # geometric centre
    assert mag(n, f0 * 1e-4) == pytest.approx(1.0, abs=1e-6)   # unity DC gain
    assert abs(n.ss.D - 1.0) < 1e-12                            # unity high-frequency gain
    assert mag(n, f0 * 1e4) == pytest.approx(1.0, abs=1e-3)


def test_notch_by_dampings_is_the_analytic_transfer_function():
    n = blocks.notch(300.0, zero_damping=0.02, pole_damping=0.4)
    f = np.logspace(0, 4, 50)
    got = n.freq_response(2 * math.pi * f)
    want = np.array([analytic_notch(fi, 300.0, 0.02, 0.4) for fi in f])
    assert np.allclose(got, want, rtol=1e-9, atol=1e-12)
    assert mag(n, 300.0) == pytest.approx(0.02 / 0.4, rel=1e-9)
    assert n.role == "notch"
    assert dict(n.params) == {"freq_hz": 300.0, "zero_damping": 0.02, "pole_damping": 0.4}
    poles = n.ss.poles()
    assert np.all(np.abs(poles.imag) > 0) and np.all(poles.real < 0)     # complex poles


def test_notch_mixed_pairs_match_the_formulas():
    """depth + pole damping, zero damping + width: the other damping follows the docstring's rule."""
    a = blocks.notch(400.0, pole_damping=0.3, depth_db=20.0)
    assert db(a, 400.0) == pytest.approx(-20.0, abs=1e-4)
    assert a.param("pole_damping") == 0.3
    b = blocks.notch(400.0, zero_damping=0.01, width_hz=80.0)
    f1 = crossing(b, 1.0, 400.0, 1 / math.sqrt(2), rising=False)
    f2 = crossing(b, 400.0, 4e5, 1 / math.sqrt(2), rising=True)
    assert f2 - f1 == pytest.approx(80.0, rel=1e-5)
    assert b.param("zero_damping") == 0.01


def test_undamped_zeros_give_an_infinitely_deep_notch():
    n = blocks.notch(250.0, zero_damping=0.0, width_hz=50.0)
    assert mag(n, 250.0) < 1e-9
    assert n.param("pole_damping") == pytest.approx(50.0 / (2 * 250.0), rel=1e-7)   # width = 2 zeta_p f


def test_derived_dampings_are_snapped_to_seven_digits():
    n = blocks.notch(500.0, depth_db=30.0, width_hz=100.0)
    for key in ("zero_damping", "pole_damping"):
        v = n.param(key)
        assert float(f"{v:.7g}") == v


@pytest.mark.parametrize("kw,field,pattern", [
    ({}, "n.depth_db", r"needs depth_db or zero_damping"),
    ({"depth_db": 20.0}, "n.width_hz", r"needs width_hz or pole_damping"),
    ({"depth_db": 20.0, "zero_damping": 0.1, "width_hz": 10.0}, "n.zero_damping", r"not both"),
    ({"depth_db": 20.0, "width_hz": 10.0, "pole_damping": 0.1}, "n.pole_damping", r"not both"),
    ({"depth_db": 0.0, "pole_damping": 0.3}, "n.depth_db", r"out of range"),
    ({"depth_db": -6.0, "pole_damping": 0.3}, "n.depth_db", r"out of range"),
    ({"depth_db": math.inf, "pole_damping": 0.3}, "n.depth_db", r"finite"),
    ({"depth_db": 3.0, "width_hz": 10.0}, "n.depth_db", r"no -3 dB band"),
    ({"depth_db": 20.0, "width_hz": 0.0}, "n.width_hz", r"positive"),
    ({"depth_db": 20.0, "width_hz": 5000.0}, "n.width_hz", r"needs pole damping"),
    ({"zero_damping": -0.1, "pole_damping": 0.3}, "n.zero_damping", r"out of range"),
    ({"zero_damping": 0.5, "pole_damping": 0.3}, "n.zero_damping", r"must be below the pole damping"),
    ({"zero_damping": 0.3, "pole_damping": 0.3}, "n.zero_damping", r"must be below the pole damping"),
    ({"zero_damping": 0.1, "pole_damping": MAX_DAMPING * 1.01}, "n.pole_damping", r"out of range"),
    ({"zero_damping": 0.1, "pole_damping": 0.0}, "n.pole_damping", r"out of range"),
])
def test_notch_refusals_name_the_field(kw, field, pattern):
    with pytest.raises(SpecError, match=pattern) as exc:
        blocks.notch(500.0, name="n", **kw)
    assert exc.value.field == field


def test_notch_frequency_must_be_positive():
    with pytest.raises(SpecError) as exc:
        blocks.notch(0.0, zero_damping=0.0, pole_damping=0.3, name="n")
    assert exc.value.field == "n.freq_hz"


@pytest.mark.parametrize("f0,zeta", [(300.0, 0.05), (300.0, 0.5), (1000.0, 1 / math.sqrt(2)), (80.0, 1.5)])
def test_lowpass2_is_the_analytic_second_order_low_pass(f0, zeta):
    lp = blocks.lowpass2(f0, zeta)
    f = np.logspace(-1, 5, 40)
    w, w0 = 2 * math.pi * f, 2 * math.pi * f0
    want = w0 * w0 / ((1j * w) ** 2 + 2 * zeta * w0 * 1j * w + w0 * w0)
    assert np.allclose(lp.freq_response(w), want, rtol=1e-9, atol=1e-15)
    assert mag(lp, f0 * 1e-5) == pytest.approx(1.0, abs=1e-9)            # unity DC gain
    assert mag(lp, f0) == pytest.approx(1 / (2 * zeta), rel=1e-9)        # peak/dip at wn: 1/(2 zeta)
    assert lp.role == "lowpass" and dict(lp.params) == {"freq_hz": f0, "damping": zeta}
    if zeta < 1:
        assert np.all(np.abs(lp.ss.poles().imag) > 0)


@pytest.mark.parametrize("zeta", [0.0, -0.3, MAX_DAMPING * 1.5, math.nan])
def test_lowpass2_refuses_a_damping_out_of_range(zeta):
    with pytest.raises(SpecError) as exc:
        blocks.lowpass2(100.0, zeta, name="lp")
    assert exc.value.field == "lp.damping"


def test_lowpass2_equals_the_tf2_factory_with_unit_gain():
    """Same realisation as second_order_lowpass (k = 1): the same numbers reach the firmware."""
    a = blocks.lowpass2(700.0, 0.4).ss
    b = blocks.second_order_lowpass(700.0, 0.4, 1.0).ss
    assert a == b


def test_tf_accepts_complex_poles_and_zeros_of_high_order():
    w1, w2 = 2 * math.pi * 200, 2 * math.pi * 900
    num = np.polymul([1, 0.02 * w1, w1 * w1], [1, 0.1 * w2, w2 * w2])
    den = np.polymul(np.polymul([1, 0.5 * w1, w1 * w1], [1, 0.8 * w2, w2 * w2]), [1 / 5000, 1])
    blk = blocks.custom_tf(list(num), list(den), name="t")
    assert blk.ss.order == 5
    assert np.sum(np.abs(blk.ss.poles().imag) > 0) == 4
    f = np.array([10.0, 200.0, 900.0, 3000.0])
    s = 2j * math.pi * f
    assert np.allclose(blk.freq_response(2 * math.pi * f), np.polyval(num, s) / np.polyval(den, s), rtol=1e-8)


def test_tf_of_order_above_the_bound_is_refused_by_field():
    with pytest.raises(SpecError) as exc:
        blocks.custom_tf([1.0], [1.0] * (blocks.MAX_LINEAR_ORDER + 2), name="t")
    assert exc.value.field == "t.den"
    blocks.custom_tf([1.0], [1.0] + [0.0] * 3 + [1.0] * (blocks.MAX_LINEAR_ORDER - 3), name="t")   # order 8 is fine


def test_ss_block_is_the_transfer_function_of_its_matrices():
    A = [[0.0, 1.0], [-4e6, -400.0]]
    blk = blocks.linear_ss(A, [0.0, 1.0], [4e6, 0.0], 0.5, name="s")
    assert not blk.is_reset and blk.role == "custom"
    w = 2 * math.pi * np.array([1.0, 100.0, 318.3, 5000.0])
    want = 4e6 / ((1j * w) ** 2 + 400 * 1j * w + 4e6) + 0.5
    assert np.allclose(blk.freq_response(w), want, rtol=1e-9)


@pytest.mark.parametrize("args,field", [
    (([[1.0, 2.0]], [1.0], [1.0], 0.0), "s.A"),
    (([[-1.0]], [1.0, 2.0], [1.0], 0.0), "s.B"),
    (([[-1.0]], [1.0], [[1.0, 2.0]], 0.0), "s.C"),
    (([[-1.0]], [1.0], [1.0], [1.0, 2.0]), "s.D"),
    (([[math.nan]], [1.0], [1.0], 0.0), "s"),
    ((-np.eye(blocks.MAX_LINEAR_ORDER + 1), np.ones(blocks.MAX_LINEAR_ORDER + 1),
      np.ones(blocks.MAX_LINEAR_ORDER + 1), 0.0), "s.A"),
    ((["a"], [1.0], [1.0], 0.0), "s"),
])
def test_ss_block_refusals_name_the_field(args, field):
    with pytest.raises(SpecError) as exc:
        blocks.linear_ss(*args, name="s")
    assert exc.value.field == field


@pytest.mark.parametrize("kind,params", [
    ("notch", {"freq_hz": 500.0, "zero_damping": 0.01, "pole_damping": 0.2}),
    ("lowpass2", {"freq_hz": 800.0, "damping": 0.3}),
    ("tf", {"num": [1.0, 10.0, 1e6], "den": [1.0, 400.0, 1e6]}),
    ("ss", {"A": [[0.0, 1.0], [-1e6, -300.0]], "B": [0.0, 1.0], "C": [1e6, 0.0], "D": 0.0}),
])
def test_new_kinds_are_built_through_the_factory_table(kind, params):
    factory, keys = block_factories.BLOCK_FACTORIES[kind]
    assert set(keys) == set(params)
    blk = block_factories.block_from_params(kind, "b", params)
    assert blk.name == "b" and not blk.is_reset
    assert np.any(np.abs(blk.ss.poles().imag) > 0)        # each example has complex poles
    if blk.params:                                          # parametrised kinds round-trip their params
        again = block_factories.block_from_params(kind, "b", dict(blk.params))
        assert again.ss == blk.ss
    with pytest.raises(SpecError, match="has no shaping filter"):
        block_factories.block_from_params(kind, "b", params, shaping=blocks.lowpass(100.0))
    with pytest.raises(SpecError) as exc:
        block_factories.block_from_params(kind, "b", {**params, "extra": 1.0})
    assert exc.value.field == "b.params"

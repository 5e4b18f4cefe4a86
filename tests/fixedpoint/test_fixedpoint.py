"""Fixed-point arithmetic against independent references: exhaustive on tiny formats (rational
arithmetic), property-based against fxpmath for word lengths 8..48 (fxpmath is a test-only
dependency: the ``test`` extra), and the accumulator sizing with its 64-bit rule."""
from fractions import Fraction
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from resetfx.core.errors import FormatError
from resetfx.fixedpoint.arithmetic import (Overflow, QFormat, Rounding, accumulator_bits, accumulator_bound,
                                           coefficient_format, fit, quantise_value, requantise, shift_round)

_FXP_ROUNDING = {Rounding.FLOOR: "floor", Rounding.TRUNC: "trunc", Rounding.HALF_UP: "nearest_posinf",
                 Rounding.HALF_EVEN: "around"}


def quantise_fxpmath(values, fmt: QFormat, rounding: Rounding = Rounding.HALF_UP,
                     overflow: Overflow = Overflow.SATURATE) -> list[int]:
    """The quantisation of :func:`quantise_value` done by fxpmath, the independent reference.

    fxpmath requantises through float64: exact while |value * 2**frac| < 2**53.  The rounding map:
    floor -> 'floor', trunc -> 'trunc', half_up -> 'nearest_posinf', half_even -> 'around'.
    """
    from fxpmath import Fxp

    arr = np.atleast_1d(np.asarray(values, dtype=float))
    x = Fxp(None, signed=fmt.signed, n_word=fmt.word_bits, n_frac=fmt.frac_bits,
            rounding=_FXP_ROUNDING[rounding], overflow="saturate" if overflow is Overflow.SATURATE else "wrap")
    x.set_val(arr)
    raw = np.atleast_1d(x.val)
    return [int(v) for v in raw]


def ref_round(x: Fraction, mode: Rounding) -> int:
    """Rounding of an exact rational, written from the definitions (not from shift tricks)."""
    if mode is Rounding.FLOOR:
        return math.floor(x)
    if mode is Rounding.TRUNC:
        return math.trunc(x)
    if mode is Rounding.HALF_UP:
        return math.floor(x + Fraction(1, 2))
    f = math.floor(x)
    d = x - f
    if d > Fraction(1, 2):
        return f + 1
    if d < Fraction(1, 2):
        return f
    return f if f % 2 == 0 else f + 1


def ref_fit(v: int, fmt: QFormat, ovf: Overflow) -> int:
    if ovf is Overflow.SATURATE:
        return min(max(v, fmt.min_int), fmt.max_int)
    raw = v & ((1 << fmt.word_bits) - 1)
    if fmt.signed and raw >= 1 << (fmt.word_bits - 1):
        raw -= 1 << fmt.word_bits
    return raw


@pytest.mark.parametrize("mode", list(Rounding))
@pytest.mark.parametrize("word", [4, 5, 6])
def test_shift_round_exhaustive(mode, word):
    # every accumulator value of a `word+3`-bit product, every shift 0..word+2
    for acc in range(-(1 << (word + 2)), 1 << (word + 2)):
        for s in range(0, word + 3):
            assert shift_round(acc, s, mode.code) == ref_round(Fraction(acc, 1 << s), mode), (acc, s, mode)


@pytest.mark.parametrize("ovf", list(Overflow))
@pytest.mark.parametrize("word", [4, 5, 6])
@pytest.mark.parametrize("signed", [True, False])
def test_fit_exhaustive(ovf, word, signed):
    fmt = QFormat(word, 0, signed)
    for v in range(-(1 << (word + 2)), 1 << (word + 2)):
        assert fit(v, fmt.min_int, fmt.max_int, ovf.code) == ref_fit(v, fmt, ovf)


@pytest.mark.parametrize("mode", list(Rounding))
@pytest.mark.parametrize("ovf", list(Overflow))
def test_requantise_tiny_formats_all_values(mode, ovf):
    # product of two 4-bit formats requantised into every 4..6-bit format
    a, b = QFormat(4, 2), QFormat(4, 3)
    p = QFormat(a.word_bits + b.word_bits, a.frac_bits + b.frac_bits)   # the exact product's format
    for x in range(a.min_int, a.max_int + 1):
        for y in range(b.min_int, b.max_int + 1):
            acc = x * y
            for w in (4, 5, 6):
                for f in (0, 2, 4):
                    dst = QFormat(w, f)
                    got, over = requantise(acc, p.frac_bits - f, dst, mode, ovf)
                    exact = ref_round(Fraction(acc, 1 << p.frac_bits) * (1 << f), mode)
                    assert got == ref_fit(exact, dst, ovf)
                    assert over == (exact != got)


@settings(max_examples=300, deadline=None)
@given(word=st.integers(8, 48), frac_off=st.integers(-8, 12), mode=st.sampled_from(list(Rounding)),
       ovf=st.sampled_from(list(Overflow)), data=st.data())
def test_quantise_matches_fxpmath(word, frac_off, mode, ovf, data):
    frac = word - 4 + frac_off
    fmt = QFormat(word, frac)
    # stay inside fxpmath's exact float64 range (|value * 2^frac| < 2^53)
    lim = min(fmt.max_value * 1.5, 2.0 ** (52 - frac))
    vals = data.draw(st.lists(st.floats(-lim, lim, allow_nan=False, allow_infinity=False, allow_subnormal=False), min_size=1, max_size=20))
    # add exact ties to exercise the tie rules
    vals += [(k + 0.5) * fmt.lsb for k in range(-3, 3)]
    ours = [quantise_value(v, fmt, mode, ovf) for v in vals]
    theirs = quantise_fxpmath(vals, fmt, mode, ovf)
    assert ours == theirs


def test_format_notation_and_ranges():
    f = QFormat(32, 16)
    assert f.labview() == "<+-,32,16>" and f.q() == "Q15.16"
    assert f.min_int == -(2 ** 31) and f.max_int == 2 ** 31 - 1
    assert QFormat(16, 0).max_value == 32767
    assert hash(QFormat(8, 3)) == hash(QFormat(8, 3))


def test_accumulator_sizing_and_64_bit_rule():
    # the exact worst case over every register content: |c| * max|x| * 2**align, summed
    assert accumulator_bound([(-3, QFormat(8, 0), 2), (5, QFormat(16, 4), 0)]) == 3 * 128 * 4 + 5 * 32768
    assert accumulator_bound([]) == 0
    # an unsigned source reaches 2**W - 1, not 2**(W-1)
    assert QFormat(8, 0, signed=False).max_abs == 255 and QFormat(8, 0).max_abs == 128
    assert accumulator_bound([(1, QFormat(8, 0, signed=False), 0)]) == 255
    # a 24-bit coefficient times a 48-bit state fits when the coefficient is small
    assert accumulator_bits(accumulator_bound([(3, QFormat(48, 40), 0)]), "node x") == 50
    assert accumulator_bits(0, "node x") == 2 and accumulator_bits(1 << 62, "node x") == 64
    with pytest.raises(FormatError, match="64-bit"):
        accumulator_bits(1 << 63, "node x")
    with pytest.raises(FormatError):
        QFormat(0, 0)


def test_coefficient_format_holds_value():
    for v in (2.5e-5, 0.99517, -1.9231, 43.48, 1.0, -1.0, 1e6):
        fmt = coefficient_format(v, 18)
        q = quantise_value(v, fmt)
        assert fmt.min_int <= q <= fmt.max_int
        assert abs(q * fmt.lsb - v) <= fmt.lsb / 2
        assert abs(v) > fmt.max_value / 4  # best precision: the value uses the top bits

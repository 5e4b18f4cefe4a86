"""The exact path (resetfx.model.exact) against scipy's float formulas and against its own contract."""
from __future__ import annotations

import math
from decimal import Decimal

import numpy as np
import pytest
from scipy import signal

from resetfx.model import exact

RNG = np.random.default_rng(7)


def _random_stable(n: int):
    poles = -np.abs(RNG.uniform(50, 20_000, n))
    A = np.diag(poles) + np.triu(RNG.normal(0, 500, (n, n)), 1)
    return A, RNG.normal(0, 1, n), RNG.normal(0, 1, n), float(RNG.normal())


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_bilinear_and_zoh_equal_scipy(n):
    for _ in range(5):
        A, B, C, D = _random_stable(n)
        dt = 1 / 20_000
        for method, fn in (("bilinear", exact.bilinear), ("zoh", exact.zoh)):
            ref = signal.cont2discrete((A, B.reshape(n, 1), C.reshape(1, n), [[D]]), dt, method=method)
            ad, bd, cd, dd = fn(tuple(map(tuple, A)), tuple(B), tuple(C), D, dt)
            np.testing.assert_allclose(np.array(ad), ref[0], rtol=1e-11, atol=1e-13)
            np.testing.assert_allclose(np.array(bd), ref[1][:, 0], rtol=1e-11, atol=1e-13 * dt)
            np.testing.assert_allclose(np.array(cd), ref[2][0], rtol=1e-11, atol=1e-13)
            assert dd == pytest.approx(float(np.asarray(ref[3]).reshape(-1)[0]), rel=1e-11, abs=1e-13)


def test_matched_maps_poles_and_keeps_dc_gain():
    # (s + 300) / ((s + 100)(s + 2000)): poles exp(-100 T), exp(-2000 T), zero exp(-300 T), DC gain 300/2e5
    num, den = [1.0, 300.0], np.polymul([1, 100], [1, 2000])
    A, B, C, D = signal.tf2ss(num, den)
    T = 1 / 20_000
    ad, bd, cd, dd = exact.matched(tuple(map(tuple, A)), tuple(B[:, 0]), tuple(C[0]), float(D[0, 0]), T)
    Ad, Bd, Cd = np.array(ad), np.array(bd).reshape(-1, 1), np.array(cd).reshape(1, -1)
    np.testing.assert_allclose(sorted(np.linalg.eigvals(Ad).real), sorted([math.exp(-2000 * T), math.exp(-100 * T)]),
                               rtol=1e-12)
    dc = (Cd @ np.linalg.solve(np.eye(2) - Ad, Bd))[0, 0] + dd
    assert dc == pytest.approx(300 / 2e5, rel=1e-12)


def test_modal_diagonalises_with_unit_inputs():
    A = ((0.9, 0.05), (0.0, 0.5))
    lam, bm, cm = exact.modal(A, (1.0, 2.0), (0.3, -0.7))
    assert lam == pytest.approx((0.9, 0.5), abs=1e-15) and bm == pytest.approx((1.0, 1.0), abs=1e-15)
    # same transfer function: C (zI - A)^-1 B at a few points
    for z in (1.5, -2.0, 0.3 + 0.8j):
        ref = (np.array([0.3, -0.7]) @ np.linalg.solve(z * np.eye(2) - np.array(A), np.array([1.0, 2.0])))
        got = sum(c * b / (z - l) for l, b, c in zip(lam, bm, cm))
        assert got == pytest.approx(ref, rel=1e-12)
    assert exact.modal(((0.0, -0.5), (0.5, 0.0)), (1.0, 0.0), (0.0, 1.0)) is None   # complex poles


@pytest.mark.parametrize("x", [1.0, 7112212.409454905, 7112212.409454881, 3.0e-300, 123456789012.0, 0.1])
def test_snap_up_is_an_upper_bound_with_nine_digits(x):
    y = exact.snap_up(x)
    assert y >= x * (1 + 1e-12)
    assert len(Decimal(repr(y)).normalize().as_tuple().digits) <= exact.BOUND_DIGITS
    assert y <= x * (1 + 1e-8)


def test_snap_up_absorbs_last_bit_differences():
    """The two bounds seen on Haswell and SkylakeX for the same register snap to one value."""
    assert exact.snap_up(7112212.409454905) == exact.snap_up(7112212.409454881) == 7112212.41


def test_snap_rounds_to_seven_digits():
    assert exact.snap(43.48214567) == 43.48215
    assert exact.snap(-1.6180339887) == -1.618034
    assert exact.snap(0.0) == 0.0
    with pytest.raises(ValueError):
        exact.snap(math.nan)


def test_impulse_l1_matches_closed_form():
    # one pole lambda: sum |lambda^k b| = |b| / (1 - |lambda|); output adds |c| times it and |d|
    X, Y = exact.impulse_l1(((0.5,),), (2.0,), (3.0,), -1.0, 200)
    assert X[0] == pytest.approx(4.0, rel=1e-15) and Y == pytest.approx(13.0, rel=1e-15)

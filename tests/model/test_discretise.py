"""Discretisation against scipy.signal.cont2discrete and the continuous frequency response."""
import numpy as np
import pytest
from scipy import signal

from resetfx.model.blocks import clegg, fore, lead, lowpass, pi, shaping_filter
from resetfx.model.controller import Controller, build_controller
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.statespace import StateSpace
from resetfx.model.discretise import FloatController, discretise, discretise_ss
from resetfx.core.errors import SpecError

FS = 20_000.0
BLOCKS = [lead(25, 600), pi(43.48, 10), lowpass(200), shaping_filter(100, 200, 1.618),
          fore(15.43).ss, clegg().ss]


def _ss(b):
    return b.ss if hasattr(b, "ss") else b


def _c2d_response(ss, method, w):
    A, B, C, D = ss.matrices()
    Ad, Bd, Cd, Dd, dt = signal.cont2discrete((A, B, C, D), 1 / FS, method=method)
    z = np.exp(1j * w / FS)
    return np.array([(Cd @ np.linalg.solve(zi * np.eye(len(Ad)) - Ad, Bd))[0, 0] + Dd[0, 0] for zi in z])


@pytest.mark.parametrize("method,scipy_name", [("tustin", "bilinear"), ("zoh", "zoh")])
@pytest.mark.parametrize("block", range(len(BLOCKS)))
def test_matches_scipy_cont2discrete(method, scipy_name, block):
    ss = _ss(BLOCKS[block])
    w = 2 * np.pi * np.logspace(-1, np.log10(FS / 2.2), 60)
    ours = discretise_ss(ss, FS, method).freq_response(w)
    ref = _c2d_response(ss, scipy_name, w)
    np.testing.assert_allclose(ours, ref, rtol=1e-8, atol=1e-12)


@pytest.mark.parametrize("block", range(len(BLOCKS)))
def test_tustin_matches_continuous_below_fs_over_50(block):
    ss = _ss(BLOCKS[block])
    f = np.logspace(-1, np.log10(FS / 50), 80)
    w = 2 * np.pi * f
    hc = ss.freq_response(w)
    hd = discretise_ss(ss, FS, "tustin").freq_response(w)
    assert np.max(np.abs(np.abs(hd) / np.abs(hc) - 1)) < 0.01
    assert np.max(np.abs(np.degrees(np.angle(hd / hc)))) < 1.0


def test_prewarp_is_exact_at_the_prewarp_frequency():
    ss = lead(25, 600).ss
    f0 = 3000.0
    h = discretise_ss(ss, FS, "tustin", prewarp_hz=f0).freq_response([2 * np.pi * f0])[0]
    assert abs(h - ss.freq_response([2 * np.pi * f0])[0]) < 1e-9 * abs(h)


def test_matched_pole_zero_maps_poles_and_dc_gain():
    ss = lead(25, 600).ss
    d = discretise_ss(ss, FS, "matched")
    assert np.allclose(sorted(d.poles().real), [np.exp(-2 * np.pi * 600 / FS)])
    assert np.allclose(d.zeros().real, [np.exp(-2 * np.pi * 25 / FS)])
    assert abs(d.freq_response([1e-6])[0] - 1.0) < 1e-7
    # strictly proper FORE: its zero at infinity maps to z = -1
    f = discretise_ss(fore(15.43).ss, FS, "matched")
    assert np.allclose(f.zeros().real, [-1.0]) and abs(f.freq_response([1e-6])[0] - 1.0) < 1e-7


def test_modal_realisation_is_diagonal_for_the_shaping_filter():
    d = discretise_ss(shaping_filter(100, 200, 1.618).ss, FS)
    A = d.matrices()[0]
    assert np.allclose(A, np.diag(np.diag(A)))


def test_float_controller_linear_when_no_resets_equals_lsim():
    # lead + PI, no reset element: the float controller is an LTI filter
    c = build_controller({"lead": lead(25, 600), "lag": pi(43.48, 10)}, ["lead", "lag"])
    dc = discretise(c, FS)
    e = np.random.default_rng(0).normal(size=3000)
    y, _ = FloatController(dc).run(e)
    ss = c.linear_equivalent()
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete(ss.matrices(), 1 / FS, method="bilinear")
    _, yref, _ = signal.dlsim((Ad, Bd, Cd, Dd, 1 / FS), e)
    np.testing.assert_allclose(y, yref[:, 0], rtol=1e-9, atol=1e-9)


def test_reset_law_zero_crossing_and_zeno_guard():
    c = Controller("fore", (fore(15.43, 0.0),))
    fc = FloatController(discretise(c, FS))
    # sign flip every sample: a reset would fire at every sample without the guard
    _, r = fc.run(np.tile([1.0, -1.0], 50))
    fired = r[:, 0]
    # k = 0 has no previous sign; k = 1 crosses and fires; k = 2 is blocked; ... -> every odd sample
    np.testing.assert_array_equal(np.flatnonzero(fired), np.arange(1, 100, 2))


def test_sampling_rate_below_twice_the_fastest_corner_is_rejected():
    c = PiCgLpDesign(kp=43.48).controller(1)
    with pytest.raises(SpecError, match=r"loop.rate_hz.*twice the highest corner"):
        discretise(c, 1000.0)
    with pytest.raises(SpecError, match="unknown discretisation method"):
        discretise(c, FS, "euler")


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
def test_second_order_tf_with_constant_numerator_has_no_spurious_corner(method):
    """docs/checks.md gap 6: ss2tf round-off in the numerator used to read as a zero near 1e19 rad/s,
    refusing the block at 20 kHz and making matched's exp(s T) overflow.  Real poles 1000 and 5000
    rad/s: matched gives exactly exp(-p T)."""
    ss = StateSpace.from_tf([5e6], [1, 6000, 5e6])
    d = discretise_ss(ss, FS, method, field="lp")
    poles = sorted(np.linalg.eigvals(np.array(d.Ad)).real)
    assert np.all(np.isfinite(poles))
    if method == "matched":
        np.testing.assert_allclose(poles, sorted([np.exp(-5000 / FS), np.exp(-1000 / FS)]), rtol=1e-14)
    # DC gain 1 on every method (the zero-free block is matched at DC)
    A, B, C, D = d.matrices()
    assert (C @ np.linalg.solve(np.eye(2) - A, B))[0, 0] + D[0, 0] == pytest.approx(1.0, rel=1e-9)

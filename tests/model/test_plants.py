"""Plants against independent truths: integrating plants, resonances, state space, the input delay.

* a double integrator's exact split-ZOH step response against the analytic ``(t - s)^2 / 2m``;
* a mass with two lightly damped modes: the sampled frequency response against the analytic P(s)
  discretised by ``scipy.signal.cont2discrete`` (ZOH) and evaluated on the unit circle;
* the input delay (1.3 periods after a DAC update at 0.2 T) against a brute-force fine-step
  ``scipy.signal.lsim`` (ZOH input) of the delayed plant;
* the state-space form equals the transfer-function form; the gain reference and feedback sign;
* the Nyquist count of the DF-loop check against the closed-loop eigenvalues for linear controllers.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from resetfx.core.errors import SpecError
from resetfx.model.plant import PlantSpec, SplitZoh, delay_split
from resetfx.model.plant_forms import MAX_PLANT_ORDER, feedback_sign, is_unstable, low_frequency_form

T = 50e-6


def mass_terms(m=2.0):
    """1/(m s^2) + 0.3 w1^2/m/(s^2 + 2 0.02 w1 s + w1^2) - 0.1 w2^2/m/(s^2 + 2 0.01 w2 s + w2^2)."""
    w1, w2 = 2 * math.pi * 300.0, 2 * math.pi * 1200.0
    return [([1.0], [m, 0.0, 0.0]), ([0.3 * w1 ** 2 / m], [1.0, 2 * 0.02 * w1, w1 ** 2]),
            ([-0.1 * w2 ** 2 / m], [1.0, 2 * 0.01 * w2, w2 ** 2])]


def mass_two_modes(m=2.0):
    """A free mass with two lightly damped modes (:func:`mass_terms` summed) as num/den."""
    terms = mass_terms(m)
    num, den = np.array([0.0]), np.array([1.0])
    for n_, d_ in terms:
        num = np.polyadd(np.polymul(num, d_), np.polymul(n_, den))
        den = np.polymul(den, d_)
    return tuple(np.trim_zeros(num, "f")), tuple(den)


def test_double_integrator_step_is_t_squared_over_2m():
    m, s = 0.7, 13e-6
    p = PlantSpec(num=(1.0,), den=(m, 0.0, 0.0), input_unit="V", output_unit="m")
    z = SplitZoh.from_plant(p, T, s)
    x = np.zeros(2)
    u_prev = 0.0
    for k in range(400):
        t = k * T
        y = z.output(x, u_prev)
        truth = (t - s) ** 2 / (2 * m) if t > s else 0.0
        assert y == pytest.approx(truth, rel=1e-10, abs=1e-22), k
        x = z.step(x, u_prev, 1.0)
        u_prev = 1.0
    assert p.integrators == 2 and p.feedback_sign() == 1.0
    assert math.isinf(p.dc_gain()) or math.isnan(p.dc_gain())
    # its gain is read at 100 Hz (the default reference): |1/(m w^2)|
    assert p.reference_gain() == pytest.approx(1 / (m * (2 * math.pi * 100.0) ** 2), rel=1e-12)
    assert PlantSpec(num=(1.0,), den=(-m, 0.0, 0.0), gain_ref_hz=10.0).feedback_sign() == -1.0


def test_resonant_stage_sampled_response_matches_cont2discrete():
    num, den = mass_two_modes()
    p = PlantSpec(num=num, den=den, input_unit="V", output_unit="m")
    assert p.integrators == 2 and p.order == 6
    z = SplitZoh.from_plant(p, T, 0.0)          # DAC update at the period start: plain ZOH
    f = np.concatenate([np.logspace(0, math.log10(9_000), 300), [300.0, 1200.0]])
    zz = np.exp(1j * 2 * math.pi * f * T)
    # ZOH is linear: the sum of the terms' ZOH discretisations (each low-order, well conditioned;
    # the 6th-order polynomial through cont2discrete loses 6e-4 at 1 Hz)
    truth = np.zeros(zz.shape, dtype=complex)
    for n_, d_ in mass_terms():
        nd, dd, _ = signal.cont2discrete((np.array(n_), np.array(d_)), T, method="zoh")
        truth += np.polyval(np.ravel(nd), zz) / np.polyval(dd, zz)
    got = z.freq_response(2 * math.pi * f)
    np.testing.assert_allclose(got, truth, rtol=2e-6)
    # the continuous response carries the resonances (analytic P(j w) at the mode frequencies)
    w = 2 * math.pi * np.array([300.0, 1200.0])
    np.testing.assert_allclose(p.freq_response(w), np.polyval(num, 1j * w) / np.polyval(den, 1j * w), rtol=1e-12)


def test_state_space_form_equals_transfer_function_form():
    num, den = mass_two_modes()
    tf_p = PlantSpec(num=num, den=den, input_unit="V", output_unit="m")
    A, B, C, D = signal.tf2ss(num, den)
    ss_p = PlantSpec(a=A, b=B, c=C, d=D, input_unit="V", output_unit="m")
    assert ss_p.form == "ss" and tf_p.form == "tf" and ss_p.integrators == 2
    w = 2 * math.pi * np.logspace(0, 4, 50)
    np.testing.assert_allclose(ss_p.freq_response(w), tf_p.freq_response(w), rtol=1e-9)
    assert ss_p.feedback_sign() == tf_p.feedback_sign() == 1.0
    assert ss_p.reference_gain() == pytest.approx(tf_p.reference_gain(), rel=1e-9)
    za, zb = SplitZoh.from_plant(ss_p, T, 7e-6), SplitZoh.from_plant(tf_p, T, 7e-6)
    np.testing.assert_allclose(za.freq_response(w), zb.freq_response(w), rtol=1e-7)
    # a free mass written as a state space (position, velocity)
    free = PlantSpec(a=[[0.0, 1.0], [0.0, 0.0]], b=[0.0, 1.0], c=[1.0, 0.0])
    assert free.integrators == 2 and free.feedback_sign() == 1.0


@pytest.mark.parametrize("delay_periods", [0.0, 0.35, 1.3, 3.0])
def test_input_delay_matches_brute_force_fine_simulation(delay_periods):
    """u[k] written at s = 0.2 T, reaching the plant delay later: against lsim on a 1/100 T grid."""
    sub = 100
    dt = T / sub
    s_ticks, d_ticks = 20, int(round(delay_periods * sub))
    num, den = (1.0, 40.0), (1e-3, 0.3, 0.0)        # a damped mass with a zero
    p = PlantSpec(num=num, den=den, input_unit="V", output_unit="m", input_delay_s=d_ticks * dt)
    z = SplitZoh.from_plant(p, T, s_ticks * dt)
    q, r = delay_split(T, s_ticks * dt, p.input_delay_s)
    assert (q, round(r / dt)) == divmod(s_ticks + d_ticks, sub) and z.delay_periods == q
    rng = np.random.default_rng(5)
    n = 60
    codes = rng.uniform(-1, 1, n)
    # brute force: the continuous input on the fine grid, code k from kT + s + delay on
    fine = np.zeros(n * sub + 1)
    for k in range(n):
        fine[k * sub + s_ticks + d_ticks:] = codes[k]
    t = np.arange(n * sub + 1) * dt
    _, y_fine, _ = signal.lsim((np.array(num), np.array(den)), fine, t, interp=False)
    # split ZOH with the delay line
    hist = [0.0] * (q + 2)
    x = np.zeros(z.order)
    ys = []
    for k in range(n):
        u_old = hist[(k - q - 1) % (q + 2)]
        ys.append(z.output(x, u_old))
        hist[k % (q + 2)] = codes[k]
        x = z.step(x, u_old, hist[(k - q) % (q + 2)])
    np.testing.assert_allclose(ys, y_fine[::sub][:n], rtol=1e-6, atol=1e-9 * np.max(np.abs(y_fine)))
    # the frequency response includes z^-q: the same sequence through P_d(z) in steady state
    w = 2 * math.pi * np.array([50.0, 700.0])
    undelayed = SplitZoh.from_plant(PlantSpec(num=num, den=den), T, r if q == 0 else r)
    ratio = z.freq_response(w) / undelayed.freq_response(w)
    np.testing.assert_allclose(ratio, np.exp(-1j * w * T * q), rtol=1e-9)


def test_delay_zero_is_the_undelayed_split_exactly():
    p0 = PlantSpec()
    a = SplitZoh.from_plant(p0, T, 31 / 40e6)
    assert a.delay_periods == 0 and a.split_s == 31 / 40e6
    assert delay_split(T, 31 / 40e6, 0.0) == (0, 31 / 40e6)


def test_delay_beyond_100_periods_is_refused():
    p = PlantSpec(input_delay_s=101 * T)
    with pytest.raises(SpecError, match=r"^plant\.input_delay_s: .* 101 loop periods"):
        SplitZoh.from_plant(p, T, 0.0)


def test_low_frequency_form_and_sign():
    assert low_frequency_form([1.0], [1.0, 2.0, 0.0]) == (1, 0.5)
    assert low_frequency_form([1.0, 0.0], [1.0, 2.0]) == (-1, 0.5)
    # 1/(s^2 - a^2): DC gain negative, one real unstable pole: positive feedback gain
    assert feedback_sign([1.0], [1.0, 0.0, -4.0]) == 1.0
    assert feedback_sign([1.0], [1.0, -2.0]) == 1.0 and feedback_sign([-1.0], [1.0, -2.0]) == -1.0
    # (1 - s)/(s + 1): non-minimum phase zero, stable: the DC gain's sign
    assert feedback_sign([-1.0, 1.0], [1.0, 1.0]) == 1.0
    # poles at the origin and undamped modes are marginally stable, never "unstable" by rounding
    num, den = mass_two_modes()
    assert not is_unstable(den) and not is_unstable(np.polymul([1.0, 0.0, 1e6], [1.0, 0.0, 0.0]))
    assert is_unstable([1.0, 0.0, -4.0]) and is_unstable([1.0, -1e-3, 1e6])
    # a state-space free mass whose A is not in companion form
    rot = np.array([[math.cos(0.3), -math.sin(0.3)], [math.sin(0.3), math.cos(0.3)]])
    a = rot @ np.array([[0.0, 1.0], [0.0, 0.0]]) @ rot.T
    p = PlantSpec(a=a, b=rot @ np.array([0.0, 1.0]), c=np.array([1.0, 0.0]) @ rot.T)
    assert p.integrators == 2 and not p.unstable() and p.feedback_sign() == 1.0


@pytest.mark.parametrize("kwargs, field", [
    ({"num": (1.0,), "den": (1.0, 1.0), "a": [[-1.0]], "b": [1.0], "c": [1.0]}, "plant.num"),
    ({"b": [1.0], "c": [1.0]}, "plant.a"),
    ({"a": [[-1.0, 0.0]], "b": [1.0], "c": [1.0]}, "plant.a"),
    ({"a": [[-1.0]], "b": [1.0, 2.0], "c": [1.0]}, "plant.b"),
    ({"a": [[-1.0]], "b": [1.0], "c": [float("nan")]}, "plant.c"),
    ({"a": [[-1.0]], "b": [1.0], "c": [1.0], "d": [1.0, 2.0]}, "plant.d"),
    ({"a": np.eye(MAX_PLANT_ORDER + 1), "b": np.ones(33), "c": np.ones(33)}, "plant.a"),
    ({"num": (1.0,), "den": (1.0,) + (0.0,) * (MAX_PLANT_ORDER + 1)}, "plant.den"),
    ({"num": (1.0, 0.0, 0.0), "den": (1.0, 1.0)}, "plant"),
    ({"num": (1.0,), "den": (0.0, 0.0)}, "plant"),
    ({"num": (1.0,), "den": (0.0, 1.0)}, "plant.den"),
    ({"num": (1.0,), "den": (1.0, 0.0), "gain_ref_hz": 0.0}, "plant.gain_ref_hz"),
    ({"input_delay_s": -1e-6}, "plant.input_delay_s"),
    ({"input_delay_s": 2.0}, "plant.input_delay_s"),
])
def test_plant_refusals_name_the_field(kwargs, field):
    with pytest.raises(SpecError) as exc:
        PlantSpec(**kwargs)
    assert exc.value.field == field, str(exc.value)


def test_nyquist_count_matches_eigenvalues_for_linear_controllers():
    """The Nyquist machinery of the DF-loop check, on linear controllers where eigenvalues are exact."""
    from resetfx.analysis.loop_stability import df_loop_unstable_poles
    from resetfx.model.blocks import gain, lead
    from resetfx.model.controller import build_controller
    from resetfx.model.discretise import discretise
    from resetfx.model.loop_check import linear_closed_loop_poles
    plant = PlantSpec(num=(1.0,), den=(1.0, 0.0, -100.0), input_unit="V", output_unit="m", input_delay_s=0.7 * T)
    seen = set()
    for k in (5.0, 50.0, 150.0, 400.0, 3000.0, 3e4, 3e5):
        c = build_controller({"lead": lead(2.0, 60.0), "k": gain(k)}, ["lead", "k"])
        dc = discretise(c, 1 / T)
        z = SplitZoh.from_plant(plant, T, 0.3 * T)
        n_eig = int(np.sum(np.abs(linear_closed_loop_poles(dc, z, 1.0, 1.0)) > 1.0))
        assert df_loop_unstable_poles(c, dc, z, 1.0, 1.0) == n_eig, k
        seen.add(n_eig == 0)
    assert seen == {True, False}          # both stable and unstable gains were tried


@pytest.mark.parametrize("delay", [0.0, 0.4 * T, 2.6 * T])
def test_discrete_ss_matches_the_frequency_response(delay):
    """The state space the closed-loop check uses is the sampled plant of SplitZoh.freq_response."""
    from resetfx.model.statespace import transfer_at
    p = PlantSpec(num=(2.0, 1.0), den=(1e-3, 0.2, 0.0), input_delay_s=delay)
    z = SplitZoh.from_plant(p, T, 0.3 * T)
    w = 2 * math.pi * np.array([3.0, 80.0, 2500.0])
    Ad, Bd, Cd, Dd = z.discrete_ss()
    np.testing.assert_allclose(transfer_at((Ad, Bd, Cd, Dd), np.exp(1j * w * T)), z.freq_response(w), rtol=1e-9)

"""Exact time-domain reference for the HOSIDF: a reset element driven by a sine, and its harmonics.

This module owns the *independent truth* for the describing-function formulas of
:mod:`resetfx.analysis.hosidf`: piecewise matrix-exponential integration of the reset element (and
its shaping filter) with a sinusoidal input, resets x_r <- gamma x_r (eq. (2)) at the located
zero crossings of the trigger signal (eq. (1), Fig. 8),
and an FFT that turns one steady-state period back into H_n with the
phase convention of :mod:`resetfx.analysis.hosidf`.  No ODE solver is involved, so the only error
is float64 rounding and the crossing location tolerance.

Units: angular frequencies in rad/s (``omega_rad_s``), times in seconds (``_s``), phases in
radians (``_rad``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg

from resetfx.analysis.arguments import _check_reset, _omega_scalar
from resetfx.core.errors import SpecError, check_positive as _check_positive
from resetfx.model.blocks import ResetElement

__all__ = [
    "SinePeriod",
    "simulate_reset_sine",
    "harmonics_fft",
]


@dataclass(frozen=True)
class SinePeriod:
    """One steady-state period of a reset element's response to ``amplitude sin(omega t + phase)``.

    ``y_period[i] = y(t_start_s + i T / N)``; samples that fall on a reset instant hold the mean
    of the values just before and just after the reset (the value a Fourier series converges to).
    ``start_phase_rad = omega t_start_s`` (mod 2 pi) relates the samples to the time origin of the
    input, as needed by :func:`harmonics_fft`.
    """

    y_period: np.ndarray
    omega_rad_s: float
    amplitude: float
    t_start_s: float
    start_phase_rad: float
    reset_times_s: tuple[float, ...]
    periods_run: int

    def harmonics(self, n_max: int) -> np.ndarray:
        """H_n, n = 0..n_max, of this period for a unit input (see :func:`harmonics_fft`)."""
        return harmonics_fft(self.y_period, n_max, start_phase_rad=self.start_phase_rad,
                             amplitude=self.amplitude)


def _augmented_system(reset: ResetElement, omega_rad_s: float, amplitude: float):
    """State [x_r, x_s, g_sin, g_cos] with the sine generator g' = omega [g_cos, -g_sin].

    The input is u = g_sin; one matrix exponential of the augmented matrix propagates the reset
    element, the shaping filter and the sinusoidal input exactly over any interval without reset.
    """
    Ar, Br, Cr, Dr = reset.ss.matrices()
    nr = Ar.shape[0]
    if reset.shaping is not None:
        As, Bs, Cs, Ds = reset.shaping.ss.matrices()
    else:
        As, Bs, Cs, Ds = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]]))
    ns = As.shape[0]
    N = nr + ns + 2
    i_sin, i_cos = nr + ns, nr + ns + 1
    M = np.zeros((N, N))
    M[:nr, :nr] = Ar
    M[:nr, i_sin] = Br[:, 0]
    M[nr:nr + ns, nr:nr + ns] = As
    M[nr:nr + ns, i_sin] = Bs[:, 0]
    M[i_sin, i_cos] = omega_rad_s
    M[i_cos, i_sin] = -omega_rad_s
    c_out = np.zeros(N)
    c_out[:nr] = Cr[0]
    c_out[i_sin] = Dr[0, 0]
    c_trig = np.zeros(N)                   # trigger: shaping-filter output, or the input itself
    c_trig[nr:nr + ns] = Cs[0]
    c_trig[i_sin] += Ds[0, 0]
    return M, c_out, c_trig, nr, (i_sin, i_cos)


def simulate_reset_sine(reset: ResetElement, omega_rad_s: float, amplitude: float = 1.0,
                        periods: int | None = None, steps_per_period: int = 2048,
                        phase_rad: float = 0.0, max_periods: int = 2000,
                        rtol_steady: float = 1e-11) -> SinePeriod:
    """Exact steady-state response of a reset element to ``amplitude sin(omega t + phase_rad)``.

    Between resets the element (and its shaping filter, and the sine generator) is linear
    time-invariant, so ``expm(M h)`` of the augmented matrix propagates it exactly (no ODE
    solver).  The reset law is zero crossing of the trigger signal (the input, or the shaping
    filter output, eq. (1) and Fig. 8); each
    crossing is located by Brent's method on the exact solution and the reset x_r <- gamma x_r
    (eq. (2)) is applied there.  Starting from zero state, the simulation runs until the state
    after a reset repeats from one period to the next (or for ``periods`` periods), then samples
    one period uniformly, starting at a reset instant so both resets of the period fall on
    samples.

    Parameters
    ----------
    reset : ResetElement
        The reset element (its shaping filter, if any, decides the reset instants).
    omega_rad_s : float
        Input angular frequency in rad/s.
    amplitude : float
        Input amplitude (> 0).
    periods : int or None
        Number of transient periods; None runs until steady state (at most ``max_periods``).
    steps_per_period : int
        Samples in the returned period (even, >= 16).
    phase_rad : float
        Input phase.
    max_periods : int
        Cap for the automatic steady-state search.
    rtol_steady : float
        Relative change of the post-reset state between periods that counts as steady.

    Returns
    -------
    SinePeriod
        One steady-state period; ``.harmonics(n_max)`` gives H_n.

    Raises
    ------
    SpecError
        For bad arguments, or when the response does not settle into two resets per period.
    """
    reset = _check_reset(reset)
    w = _omega_scalar(omega_rad_s)
    amp = _check_positive("amplitude", amplitude)
    if (isinstance(steps_per_period, bool) or not isinstance(steps_per_period, (int, np.integer))
            or steps_per_period < 16 or steps_per_period % 2):
        raise SpecError("steps_per_period", f"must be an even integer >= 16, got {steps_per_period!r}", "16, 18, ...")
    if periods is not None and (isinstance(periods, bool) or not isinstance(periods, (int, np.integer)) or periods < 1):
        raise SpecError("periods", f"must be None or an integer >= 1, got {periods!r}", "None or >= 1")
    try:
        phase = float(phase_rad)
    except (TypeError, ValueError):
        raise SpecError("phase_rad", f"must be a number, got {phase_rad!r}", "a finite number") from None
    if not math.isfinite(phase):
        raise SpecError("phase_rad", f"must be finite, got {phase_rad!r}", "a finite number")

    M, c_out, c_trig, nr, (i_sin, i_cos) = _augmented_system(reset, w, amp)
    gamma = reset.gamma
    T = 2.0 * math.pi / w
    trig_scale = amp * (abs(reset.shaping.ss.eval_s(1j * w)) if reset.shaping is not None else 1.0)

    def trig_at(s: float, state: np.ndarray) -> float:
        return float(c_trig @ (linalg.expm(M * s) @ state))

    # -- transient: coarse exact steps, resets at located crossings --------------------------
    coarse = 64
    h_c = T / coarse
    F_c = linalg.expm(M * h_c)
    state = np.zeros(M.shape[0])
    state[i_sin], state[i_cos] = amp * math.sin(phase), amp * math.cos(phase)
    t = 0.0
    crossings: list[tuple[float, np.ndarray, np.ndarray]] = []   # (time, state before, state after reset)
    limit = max_periods if periods is None else int(periods)
    trig_prev = float(c_trig @ state)
    steady = False
    step = 0
    while step < limit * coarse:
        nxt = F_c @ state
        trig_next = float(c_trig @ nxt)
        if trig_prev * trig_next < 0.0:
            from scipy import optimize  # imported here: scipy.optimize costs ~1 s of every command's start-up
            s = optimize.brentq(trig_at, 0.0, h_c, args=(state,), xtol=1e-15 * T, rtol=4 * np.finfo(float).eps)
            before = linalg.expm(M * s) @ state
            after = before.copy()
            after[:nr] *= gamma                               # reset x_r(t+) = A_rho x_r(t), eq. (2)
            crossings.append((t + s, before, after))
            nxt = linalg.expm(M * (h_c - s)) @ after
            trig_next = float(c_trig @ nxt)
            if periods is None and len(crossings) >= 3:
                (t0, _, x0), (t1, _, _), (t2, _, x2) = crossings[-3:]
                same = np.linalg.norm(x2 - x0) <= rtol_steady * max(np.linalg.norm(x2), 1e-300)
                if same and abs((t2 - t1) - T / 2) <= 1e-9 * T and abs((t2 - t0) - T) <= 1e-9 * T:
                    steady = True
                    break
        state, trig_prev = nxt, trig_next
        t += h_c
        step += 1
    if len(crossings) < 2:
        raise SpecError("reset", f"the trigger signal crossed zero {len(crossings)} times at omega = {w:g} rad/s",
                        "a trigger signal that crosses zero (non-zero input / shaping filter) and periods >= 2")
    if periods is None and not steady:
        raise SpecError("max_periods", f"no steady state within {max_periods} periods at omega = {w:g} rad/s",
                        "a larger max_periods")

    # -- one steady-state period, sampled uniformly from the last reset instant ---------------
    N = int(steps_per_period)
    h = T / N
    F_h = linalg.expm(M * h)
    t_start, before, state = crossings[-1]
    y = np.empty(N)
    trig = np.empty(N)
    y[0] = 0.5 * (float(c_out @ before) + float(c_out @ state))
    trig[0] = float(c_trig @ state)
    half = N // 2
    for i in range(1, N):
        state = F_h @ state
        trig[i] = float(c_trig @ state)
        if i == half:                                   # the second reset of the period
            y_minus = float(c_out @ state)
            state[:nr] *= gamma
            y[i] = 0.5 * (y_minus + float(c_out @ state))
        else:
            y[i] = float(c_out @ state)
    # check that the period really has exactly two resets, at samples 0 and N/2
    tol = 1e-6 * trig_scale
    first, second = np.sign(trig[1:half]), np.sign(trig[half + 1:])
    if (abs(trig[0]) > tol or abs(trig[half]) > tol or np.any(first != first[0]) or np.any(second != second[0])
            or first[0] == second[0]):
        raise SpecError("periods", f"the response at omega = {w:g} rad/s is not at steady state with two resets "
                        "per period", "more transient periods (or periods=None)")
    start_phase = (w * t_start) % (2.0 * math.pi)
    return SinePeriod(y, w, amp, t_start, start_phase, (t_start, t_start + T / 2),
                      int(math.ceil(t_start / T)))


def harmonics_fft(y_period, n_max: int, start_phase_rad: float = 0.0, amplitude: float = 1.0) -> np.ndarray:
    """Complex harmonics of one uniformly sampled period, normalised as HOSIDFs.

    For samples ``y_period[i] = y(t_0 + i T/N)`` of
    ``y(t) = Y_0 + sum_n |H_n| amplitude sin(n omega t + arg H_n)`` the function returns
    ``[Y_0 / amplitude, H_1, ..., H_n_max]``, with ``start_phase_rad = omega t_0``.  From the DFT
    coefficient c_n (of e^{j n theta}): H_n = 2 j c_n e^{-j n omega t_0} / amplitude.

    Parameters
    ----------
    y_period : array_like
        One period, N >= 4 finite uniform samples.
    n_max : int
        Highest harmonic, 1 <= n_max < N/2.
    start_phase_rad : float
        omega t_0 in rad.
    amplitude : float
        Input amplitude (> 0) the harmonics are normalised by.

    Returns
    -------
    numpy.ndarray
        Complex, length n_max + 1: the mean over the amplitude, then H_1 .. H_n_max.
    """
    y = np.asarray(y_period, dtype=float).reshape(-1)
    if y.size < 4 or not np.all(np.isfinite(y)):
        raise SpecError("y_period", "needs at least 4 finite samples", "one period of finite samples")
    if isinstance(n_max, bool) or not isinstance(n_max, (int, np.integer)) or n_max < 1 or 2 * n_max >= y.size:
        raise SpecError("n_max", f"must be an integer with 1 <= n_max < N/2 = {y.size / 2:g}, got {n_max!r}",
                        "1 <= n_max < N/2")
    amp = _check_positive("amplitude", amplitude)
    c = np.fft.fft(y)[: n_max + 1] / y.size
    n = np.arange(n_max + 1)
    h = 2j * c * np.exp(-1j * n * float(start_phase_rad)) / amp
    h[0] = c[0].real / amp
    return h

"""Frequency-domain analysis of reset controllers: DF, HOSIDF, open loop, margins, tuning, reference.

This module owns *how the continuous-time controller behaves for sinusoidal inputs*:

* the describing function (DF, paper eq. ``DF``) and the higher-order sinusoidal input describing
  functions (HOSIDF, paper eq. ``HOSIDF``) of a reset element, with and without the shaping filter
  of paper Fig. ``extra_control_structure`` (second H_n equation of the shaping-filter subsection);
* the DF/HOSIDF of a whole sequence and of the open loop, L_n (paper eq. ``DFHOSIDFol``) and the
  four sequences of TABLE ``T1``;
* DF-based loop quantities: sensitivity (eq. ``old sensitivity`` with L = L_1), crossover
  frequency, phase margin;
* tuning helpers: Kp for a DF crossover, the shaping-filter knob ``a`` (eq. ``aaa``) and the CgLp
  correction factor alpha;
* an exact time-domain reference (piecewise matrix-exponential integration of the reset element
  with a sinusoidal input, resets at the located zero crossings of the trigger signal) and an FFT
  that turns one steady-state period back into H_n.  The tests use it as the independent truth
  for the HOSIDF formulas.

Phase convention
----------------
For the input ``u(t) = sin(omega t)`` the steady-state output of a reset element is
``y(t) = sum_n |H_n| sin(n omega t + arg H_n)``.  With this convention the paper's H_n is exact
for n = 1.  For odd n >= 3 two expressions of the paper are exact in magnitude only:

* with a shaping filter of phase phi the paper writes ``e^{j phi}``; the n-th harmonic of the
  output actually carries ``e^{j n phi}`` (the reset instants are shifted by -phi/omega, which
  rotates harmonic n by n*phi);
* in eq. ``DFHOSIDFol`` the reset element sees ``C_L1(j omega) sin(omega t)``, i.e. a sine shifted
  by theta = arg C_L1(j omega); harmonic n is then rotated by n*theta, not theta, so the exact
  n-th harmonic is ``C_L1 H_n C_L2(n j omega) G(n j omega) e^{j (n-1) theta}``.

The functions here return the exact harmonic by default (checked against the time-domain
reference in the tests).  Pass ``paper_phase=True`` to get the paper's expressions verbatim; the
magnitudes, which is what the paper plots and compares, are identical.

Units: angular frequencies are rad/s (``omega_rad_s``), user-facing frequencies Hz (``freq_hz``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import linalg, optimize

from resetfx.model import exact
from resetfx.core.errors import SpecError, check_positive as _check_positive
from resetfx.model.blocks import SEQUENCES, Controller, PiCgLpDesign, ResetElement, StateSpace, hz_to_rad_s

__all__ = [
    "theta_rho",
    "theta_shaping",
    "shaping_phase_rad",
    "describing_function",
    "hosidf",
    "controller_hosidf",
    "open_loop_hosidf",
    "df_sensitivity",
    "crossover_hz",
    "phase_margin_deg",
    "kp_for_crossover",
    "shaping_a_for",
    "cglp_alpha",
    "SinePeriod",
    "simulate_reset_sine",
    "harmonics_fft",
    "analysis_table",
    "sequence_l3",
]


# ---------------------------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------------------------

def _omega_array(omega_rad_s, field_name: str = "omega_rad_s") -> np.ndarray:
    try:
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number or an array of numbers, got {omega_rad_s!r}",
                        "positive finite angular frequencies in rad/s") from None
    if w.ndim != 1:
        w = w.reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0.0):
        raise SpecError(field_name, f"must be positive and finite, got {omega_rad_s!r}",
                        "positive finite angular frequencies in rad/s")
    return w


def _omega_scalar(omega_rad_s, field_name: str = "omega_rad_s") -> float:
    w = _omega_array(omega_rad_s, field_name)
    if w.size != 1:
        raise SpecError(field_name, f"must be a single frequency, got {w.size} values", "one positive number")
    return float(w[0])


def _check_order(n, field_name: str = "n") -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or int(n) < 1:
        raise SpecError(field_name, f"harmonic order must be an integer >= 1, got {n!r}", "1, 2, 3, ...")
    return int(n)


def _check_reset(reset, field_name: str = "reset") -> ResetElement:
    if not isinstance(reset, ResetElement):
        raise SpecError(field_name, f"expected a ResetElement, got {type(reset).__name__}",
                        "a resetfx.model.blocks.ResetElement")
    if reset.ss.order == 0:
        raise SpecError(f"{reset.name}.ss", "a reset element needs at least one state", "order >= 1")
    return reset




def _return_like(values: np.ndarray, omega_rad_s):
    """Scalar in, scalar out; array in, array out."""
    return complex(values[0]) if np.ndim(omega_rad_s) == 0 else values


# ---------------------------------------------------------------------------------------------
# DF and HOSIDF of one reset element
# ---------------------------------------------------------------------------------------------

def theta_rho(reset: ResetElement, omega_rad_s: float) -> np.ndarray:
    """Reset matrix term Theta_rho(omega) of the DF (paper, equation after eq. ``DF``).

    Theta_rho = 2/pi (I + e^{pi A/omega}) (I + A_rho e^{pi A/omega})^{-1} (I - A_rho)
    ((A/omega)^2 + I)^{-1}, with A_rho = gamma I (eq. ``E2``).

    Parameters
    ----------
    reset : ResetElement
        Reset element with base linear system (A_r, B_r, C_r, D_r) and reset value gamma.
    omega_rad_s : float
        Input angular frequency in rad/s.

    Returns
    -------
    numpy.ndarray
        Real n_r x n_r matrix.  The factors are functions of A_r (and A_rho is a multiple of I),
        so they commute; the matrix products/solves are written in the paper's order anyway.

    Raises
    ------
    SpecError
        For a non-positive frequency, or when ``I + A_rho e^{pi A/omega}`` or
        ``(A/omega)^2 + I`` is singular (e.g. a Clegg integrator with gamma = -1, or a base
        system with poles at +-j omega).
    """
    reset = _check_reset(reset)
    w = _omega_scalar(omega_rad_s)
    A = reset.ss.matrices()[0]
    nr = A.shape[0]
    eye = np.eye(nr)
    a_rho = reset.gamma * eye                      # eq. E2
    e_half = linalg.expm(np.pi * A / w)            # e^{pi A / omega}: state map over half a period
    try:
        left = np.linalg.solve((eye + a_rho @ e_half).T, (eye + e_half).T).T   # (I+E)(I+A_rho E)^-1
        right = np.linalg.solve((A / w) @ (A / w) + eye, eye - a_rho)        # ((A/w)^2+I)^-1 (I-A_rho)
    except np.linalg.LinAlgError:
        raise SpecError(f"{reset.name}.gamma",
                        f"Theta_rho is undefined at omega = {w:g} rad/s for gamma = {reset.gamma:g} "
                        "(singular I + A_rho e^(pi A/omega) or (A/omega)^2 + I)",
                        "gamma > -1 for integrating elements; no base poles at +-j omega") from None
    return (2.0 / np.pi) * left @ right


def shaping_phase_rad(reset: ResetElement, omega_rad_s: float) -> float:
    """Phase phi(omega) of the reset element's shaping filter C_s (0 without a filter)."""
    reset = _check_reset(reset)
    w = _omega_scalar(omega_rad_s)
    if reset.shaping is None:
        return 0.0
    cs = reset.shaping.ss.eval_s(1j * w)
    if cs == 0:
        raise SpecError(f"{reset.shaping.name}", f"shaping filter output is zero at omega = {w:g} rad/s",
                        "a shaping filter with non-zero gain at the analysed frequencies")
    return float(np.angle(cs))


def theta_shaping(reset: ResetElement, omega_rad_s: float) -> np.ndarray:
    """Theta_s = Theta_rho (-A_r sin(phi) + omega cos(phi) I) / omega (shaping-filter subsection).

    phi is the phase of the shaping filter at ``omega_rad_s``; without a shaping filter phi = 0
    and Theta_s = Theta_rho.
    """
    reset = _check_reset(reset)
    w = _omega_scalar(omega_rad_s)
    phi = shaping_phase_rad(reset, w)
    A = reset.ss.matrices()[0]
    eye = np.eye(A.shape[0])
    return theta_rho(reset, w) @ ((-A * math.sin(phi) + w * math.cos(phi) * eye) / w)


def hosidf(reset: ResetElement, omega_rad_s, n: int = 1, *, paper_phase: bool = False):
    """n-th order HOSIDF H_n(j omega) of a reset element (paper eq. ``HOSIDF``).

    * n = 1: C_r (j omega I - A_r)^{-1} (I + j Theta_rho) B_r + D_r  (the DF, eq. ``DF``);
    * odd n >= 3: C_r (j n omega I - A_r)^{-1} j Theta_rho B_r;
    * even n: 0.

    With a shaping filter (``reset.shaping`` not None) the reset instants are the zero crossings
    of the filter output, and the shaping-filter form is used: Theta_rho -> e^{j n phi} Theta_s
    (the paper writes e^{j phi}; identical for n = 1 and in magnitude for all n, see the module
    docstring; ``paper_phase=True`` uses e^{j phi}).

    Parameters
    ----------
    reset : ResetElement
        The reset element.
    omega_rad_s : float or array_like
        Input angular frequencies in rad/s.
    n : int
        Harmonic order, >= 1.
    paper_phase : bool
        Use the paper's e^{j phi} factor for n >= 3 instead of the exact e^{j n phi}.

    Returns
    -------
    complex or numpy.ndarray
        H_n for unit input amplitude, such that the steady-state output for u = sin(omega t) is
        sum_n |H_n| sin(n omega t + arg H_n).  Scalar for scalar input.
    """
    reset = _check_reset(reset)
    n = _check_order(n)
    w_arr = _omega_array(omega_rad_s)
    if n % 2 == 0:                                  # even harmonics vanish (eq. HOSIDF)
        return _return_like(np.zeros(w_arr.shape, dtype=complex), omega_rad_s)
    A, B, C, D = reset.ss.matrices()
    eye = np.eye(A.shape[0])
    out = np.empty(w_arr.shape, dtype=complex)
    for i, w in enumerate(w_arr):
        if reset.shaping is None:
            theta = theta_rho(reset, w)
            rot = 1.0
        else:
            phi = shaping_phase_rad(reset, w)
            theta = theta_shaping(reset, w)
            rot = np.exp(1j * (phi if (paper_phase or n == 1) else n * phi))
        # jTheta B term, resolved by (j n omega I - A)^-1
        reset_term = C @ np.linalg.solve(1j * n * w * eye - A, rot * 1j * (theta @ B))
        if n == 1:
            base = C @ np.linalg.solve(1j * w * eye - A, B)
            out[i] = base[0, 0] + reset_term[0, 0] + D[0, 0]
        else:
            out[i] = reset_term[0, 0]
    return _return_like(out, omega_rad_s)


def describing_function(reset: ResetElement, omega_rad_s):
    """Describing function N_DF(j omega) of a reset element (paper eq. ``DF``) = H_1."""
    return hosidf(reset, omega_rad_s, 1)


# ---------------------------------------------------------------------------------------------
# Sequences and the open loop
# ---------------------------------------------------------------------------------------------

def controller_hosidf(controller: Controller, omega_rad_s, n: int = 1, *, paper_phase: bool = False):
    """n-th harmonic of the controller output for e = sin(omega t): C_L1(jw) H_n(jw) C_L2(njw).

    This is eq. ``DFHOSIDFol`` without the plant (TABLE ``T1`` without G).  The controller must
    contain exactly one reset element (``Controller.split_at_reset``).  A controller without reset
    element is linear: its response for n = 1 and 0 for n >= 2.

    By default the exact harmonic phase is returned, i.e. the paper's expression times
    e^{j (n-1) arg C_L1(j omega)}; ``paper_phase=True`` gives the paper's expression verbatim.
    Magnitudes are the same.
    """
    if not isinstance(controller, Controller):
        raise SpecError("controller", f"expected a Controller, got {type(controller).__name__}",
                        "a resetfx.model.blocks.Controller")
    n = _check_order(n)
    w = _omega_array(omega_rad_s)
    if not controller.reset_elements:
        lin = controller.linear_equivalent().freq_response(w)
        return _return_like(lin if n == 1 else np.zeros(w.shape, dtype=complex), omega_rad_s)
    c_l1, reset, c_l2 = controller.split_at_reset()
    l1 = c_l1.freq_response(w)                                # C_L1(j omega)
    h_n = hosidf(reset, w, n, paper_phase=paper_phase)        # H_n(j omega)
    l2 = c_l2.freq_response(n * w)                            # C_L2(n j omega)
    out = l1 * h_n * l2
    if n > 1 and not paper_phase:
        out = out * np.exp(1j * (n - 1) * np.angle(l1))      # C_L1 shifts the input by arg C_L1
    return _return_like(out, omega_rad_s)


def open_loop_hosidf(controller: Controller, plant: StateSpace, omega_rad_s, n: int = 1, *,
                     paper_phase: bool = False):
    """L_n(j omega) = C_L1(jw) H_n(jw) C_L2(njw) G(njw) (paper eq. ``DFHOSIDFol``).

    Parameters
    ----------
    controller : Controller
        Series controller with exactly one reset element.
    plant : StateSpace
        Plant G.
    omega_rad_s : float or array_like
        Angular frequencies of the sinusoidal error in rad/s.
    n : int
        Harmonic order (n = 1: DF-based open loop, the same for every sequence).
    paper_phase : bool
        See :func:`controller_hosidf`.

    Returns
    -------
    complex or numpy.ndarray
        L_n, scalar for scalar input.
    """
    if not isinstance(plant, StateSpace):
        raise SpecError("plant", f"expected a StateSpace, got {type(plant).__name__}", "a resetfx.model.blocks.StateSpace")
    n = _check_order(n)
    w = _omega_array(omega_rad_s)
    c_n = np.atleast_1d(controller_hosidf(controller, w, n, paper_phase=paper_phase))
    out = c_n * plant.freq_response(n * w)                    # G(n j omega)
    return _return_like(out, omega_rad_s)


def df_sensitivity(controller: Controller, plant: StateSpace, omega_rad_s):
    """DF-based sensitivity S(j omega) = 1 / (1 + L_1(j omega)) (eq. ``old sensitivity`` with L = L_1)."""
    l1 = np.atleast_1d(open_loop_hosidf(controller, plant, omega_rad_s, 1))
    return _return_like(1.0 / (1.0 + l1), omega_rad_s)


def crossover_hz(controller: Controller, plant: StateSpace, freq_min_hz: float = 0.01,
                 freq_max_hz: float = 1.0e5, points: int = 2000) -> float:
    """First frequency (Hz) at which the DF open loop |L_1| crosses 1.

    |L_1| is evaluated on a log grid from ``freq_min_hz`` to ``freq_max_hz``; the first bracket in
    which log|L_1| changes sign is refined with Brent's method on log(frequency).

    Raises
    ------
    SpecError
        For a bad grid, or when |L_1| does not cross 1 inside the grid.
    """
    f_lo = _check_positive("freq_min_hz", freq_min_hz)
    f_hi = _check_positive("freq_max_hz", freq_max_hz)
    if f_hi <= f_lo:
        raise SpecError("freq_max_hz", f"must exceed freq_min_hz = {f_lo:g}, got {f_hi:g}", "> freq_min_hz")
    if isinstance(points, bool) or not isinstance(points, (int, np.integer)) or points < 2:
        raise SpecError("points", f"must be an integer >= 2, got {points!r}", ">= 2")

    def log_gain(log_f: float) -> float:
        return float(np.log(abs(open_loop_hosidf(controller, plant, hz_to_rad_s(math.exp(log_f)), 1))))

    log_f = np.linspace(math.log(f_lo), math.log(f_hi), int(points))
    g = np.log(np.abs(open_loop_hosidf(controller, plant, 2.0 * math.pi * np.exp(log_f), 1)))
    for k in range(len(g) - 1):
        if g[k] == 0.0:
            return float(math.exp(log_f[k]))
        if g[k] * g[k + 1] < 0.0:
            root = optimize.brentq(log_gain, log_f[k], log_f[k + 1], xtol=1e-13, rtol=4 * np.finfo(float).eps)
            return float(math.exp(root))
    raise SpecError("controller", f"the DF open loop |L_1| does not cross 1 between {f_lo:g} Hz and {f_hi:g} Hz",
                    "a loop gain that crosses 1 inside the search range (check Kp)")


def phase_margin_deg(controller: Controller, plant: StateSpace, freq_hz: float | None = None) -> float:
    """DF phase margin in degrees: 180 + arg L_1(j omega_c), wrapped to (-180, 180].

    ``freq_hz`` defaults to :func:`crossover_hz`.
    """
    fc = crossover_hz(controller, plant) if freq_hz is None else _check_positive("freq_hz", freq_hz)
    l1 = open_loop_hosidf(controller, plant, hz_to_rad_s(fc), 1)
    pm = math.degrees(np.angle(l1)) + 180.0
    pm = (pm + 180.0) % 360.0 - 180.0
    return 180.0 if pm == -180.0 else float(pm)


# ---------------------------------------------------------------------------------------------
# Tuning helpers
# ---------------------------------------------------------------------------------------------

def kp_for_crossover(design: PiCgLpDesign, plant: StateSpace, sequence=1, shaping: bool = False) -> float:
    """Proportional gain Kp that puts the DF crossover |L_1(j omega_c)| = 1 at ``design.wc_hz``.

    L_1 is linear in Kp (Kp only scales the PI block), so Kp = design.kp / |L_1(j omega_c)|.
    The DF is the same for the four orderings of TABLE ``T1``, but not for a sequence without the
    reset element (``["lead", "lag"]``, a linear controller) or with only some parts: ``sequence``
    must be the one that is built.
    """
    if not isinstance(design, PiCgLpDesign):
        raise SpecError("design", f"expected a PiCgLpDesign, got {type(design).__name__}", "a PiCgLpDesign")
    wc = hz_to_rad_s(_check_positive("design.wc_hz", design.wc_hz))
    l1 = open_loop_hosidf(design.controller(sequence, shaping=shaping), plant, wc, 1)
    if l1 == 0:
        raise SpecError("plant", "the DF open loop is zero at the crossover frequency", "a non-zero loop gain")
    # snapped to 7 significant digits: the DF goes through LAPACK, whose last bits depend on the
    # CPU, and Kp reaches every coefficient of the firmware (resetfx.model.exact)
    return exact.snap(float(design.kp / abs(l1)))


def shaping_a_for(wc_hz: float, wf_hz: float) -> float:
    """Shaping-filter knob a solving eq. ``aaa``: atan(a) - atan(1/a) = atan(wc/wf).

    For a > 0, atan(a) - atan(1/a) = 2 atan(a) - pi/2, hence a = tan(pi/4 + atan(wc/wf)/2): the
    lead (1 + s a/wc)/(1 + s/(wc a)) then cancels the LPF phase -atan(wc/wf) at wc.
    wf = 2 wc gives the golden ratio 1.618.
    """
    wc = _check_positive("wc_hz", wc_hz)
    wf = _check_positive("wf_hz", wf_hz)
    phi_c = -math.atan(wc / wf)          # phase of the LPF at the bandwidth
    return exact.snap(math.tan(math.pi / 4.0 - phi_c / 2.0))   # libm's tan/atan vary by CPU in the last bit


def cglp_alpha(gamma: float) -> float:
    """CgLp correction factor alpha = omega_d / omega_r for a FORE with reset value gamma.

    Not given by a formula in the paper (it cites Saikumar et al. 2019 and uses 1.62 for
    gamma = 0).  Derived here from the high-frequency DF asymptote of the FORE: for omega >> wr,
    Theta_rho -> 4 (1 - gamma) / (pi (1 + gamma)), so |N_DF| -> alpha wr / omega with
    alpha = |1 + j 4 (1 - gamma) / (pi (1 + gamma))|.  Placing the lead zero at wd = alpha wr
    makes the DF gain of lead x FORE flat.  gamma = 0 gives sqrt(1 + 16/pi^2) = 1.619.
    """
    try:
        g = float(gamma)
    except (TypeError, ValueError):
        raise SpecError("gamma", f"must be a number, got {gamma!r}", "-1 < gamma <= 1") from None
    if not math.isfinite(g) or g <= -1.0 or g > 1.0:
        raise SpecError("gamma", f"alpha is undefined for gamma = {gamma!r}", "-1 < gamma <= 1")
    return math.hypot(1.0, 4.0 * (1.0 - g) / (math.pi * (1.0 + g)))


# ---------------------------------------------------------------------------------------------
# Exact time-domain reference
# ---------------------------------------------------------------------------------------------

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
    filter output, eq. ``general reset controller`` and Fig. ``extra_control_structure``); each
    crossing is located by Brent's method on the exact solution and the reset x_r <- gamma x_r
    (eq. ``E2``) is applied there.  Starting from zero state, the simulation runs until the state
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
            s = optimize.brentq(trig_at, 0.0, h_c, args=(state,), xtol=1e-15 * T, rtol=4 * np.finfo(float).eps)
            before = linalg.expm(M * s) @ state
            after = before.copy()
            after[:nr] *= gamma                               # reset x_r(t+) = A_rho x_r(t), eq. E2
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


# ---------------------------------------------------------------------------------------------
# Summaries for the CLI and plots
# ---------------------------------------------------------------------------------------------

def _controller_kp(controller: Controller) -> float | None:
    for b in controller.blocks:
        params = dict(b.params)
        if "kp" in params:
            return float(params["kp"])
    return None


def analysis_table(controller: Controller, plant: StateSpace, freq_min_hz: float = 0.1,
                   freq_max_hz: float = 1000.0, points: int = 400) -> dict:
    """Small DF/HOSIDF summary of a loop, for the CLI.

    Returns
    -------
    dict
        ``sequence``, ``kp`` (None if no block carries one), ``gamma``, ``shaping`` (bool),
        ``crossover_hz``, ``phase_margin_deg``, ``peak_df_sensitivity`` (max |1/(1+L_1)|),
        ``max_abs_l3`` and ``max_abs_l3_freq_hz`` (max |L_3| on the log grid
        ``freq_min_hz..freq_max_hz``), and ``l3_over_l1_at_crossover``.
    """
    f_lo = _check_positive("freq_min_hz", freq_min_hz)
    f_hi = _check_positive("freq_max_hz", freq_max_hz)
    if f_hi <= f_lo:
        raise SpecError("freq_max_hz", f"must exceed freq_min_hz = {f_lo:g}, got {f_hi:g}", "> freq_min_hz")
    freq_hz = np.logspace(math.log10(f_lo), math.log10(f_hi), int(points))
    w = 2.0 * math.pi * freq_hz
    fc = crossover_hz(controller, plant)
    wc = hz_to_rad_s(fc)
    l3 = np.abs(open_loop_hosidf(controller, plant, w, 3))
    k = int(np.argmax(l3))
    resets = controller.reset_elements
    return {
        "sequence": controller.sequence_name,
        "kp": _controller_kp(controller),
        "gamma": resets[0].gamma if resets else None,
        "shaping": bool(resets and resets[0].shaping is not None),
        "crossover_hz": fc,
        "phase_margin_deg": phase_margin_deg(controller, plant, fc),
        "peak_df_sensitivity": float(np.max(np.abs(df_sensitivity(controller, plant, w)))),
        "max_abs_l3": float(l3[k]),
        "max_abs_l3_freq_hz": float(freq_hz[k]),
        "l3_over_l1_at_crossover": float(abs(open_loop_hosidf(controller, plant, wc, 3))
                                         / abs(open_loop_hosidf(controller, plant, wc, 1))),
    }


def sequence_l3(design: PiCgLpDesign, plant: StateSpace | None, omega_rad_s, shaping: bool = False,
                n: int = 3) -> dict[int, np.ndarray]:
    """|L_n| (default n = 3) of the four sequences of TABLE ``T1`` at ``omega_rad_s``.

    ``plant=None`` gives the controller harmonics only (the plant factor G(n j omega) is common to
    all sequences).  Returns ``{sequence number: |L_n| array}``.
    """
    if not isinstance(design, PiCgLpDesign):
        raise SpecError("design", f"expected a PiCgLpDesign, got {type(design).__name__}", "a PiCgLpDesign")
    w = _omega_array(omega_rad_s)
    out = {}
    for number in SEQUENCES:
        ctrl = design.controller(number, shaping=shaping)
        if plant is None:
            out[number] = np.abs(np.atleast_1d(controller_hosidf(ctrl, w, n)))
        else:
            out[number] = np.abs(np.atleast_1d(open_loop_hosidf(ctrl, plant, w, n)))
    return out

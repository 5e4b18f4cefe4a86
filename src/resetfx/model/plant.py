"""The continuous plant of the closed loop: its transfer function, its units, and exact ZOH stepping.

This module owns *what the plant is and in which units it is written*: a transfer function or a
state space (:mod:`resetfx.model.plant_forms` validates both), possibly with poles at the origin or
open-loop unstable, with an optional input delay, its reference gain and feedback sign
(``docs/plants.md``).  The paper identifies the
positioning stage as ``P(s) = 1/(1.077e-4 s^2 + 0.0049 s + 4.2218)`` (section CLOSED-LOOP
PERFORMANCE) but never states the units of its input and output.  :class:`PlantSpec` therefore
carries them explicitly:

* ``input_unit``: ``"V"`` (actuator volts: DAC code x DAC LSB) or ``"dac_code"`` (the raw DAC code
  the FPGA writes);
* ``output_unit``: ``"m"``, ``"mm"``, ``"um"`` or ``"counts"`` (encoder counts of the loop's
  encoder resolution, 100 nm by default).

The default, ``dac_code -> counts``, is the reading that reproduces the paper's measured tables
(see ``docs/units.md``); every other reading is one configuration value away.

Conversions (all pure functions of the spec and the hardware constants passed in):

* DAC code -> plant input: ``u = code * input_per_code(dac_lsb_v)``;
* plant output -> metres: ``position_m = y * metres_per_output(encoder_resolution_m)``;
* metres -> encoder counts: :func:`encoder_counts` (floor, as an incremental encoder counts, or
  round), i.e. ``floor(position_m / resolution_m)``;
* a controller gain written in the plant's own units (plant-input units per plant-output unit)
  -> the FPGA's counts-to-codes gain: :meth:`PlantSpec.gain_to_counts_codes`.

Exact sampling with a sub-sample actuator update
------------------------------------------------
The FPGA writes the new DAC code ``L`` clock ticks after the loop period starts, so within one
period of ``N`` ticks the plant input is piecewise constant: the previous code on ``[0, L)`` and the
new one on ``[L, N)``.  :func:`zoh_matrices` gives the exact transition over any interval ``tau``
from one matrix exponential of the augmented matrix ``[[A, B], [0, 0]] * tau``; :class:`SplitZoh`
precomputes the two sub-intervals of a period and steps ``x[k+1] = Phi2 (Phi1 x + Gam1 u_prev) +
Gam2 u_new`` with no approximation beyond float64 rounding.  An input delay moves the switching
instant to ``r`` with ``L/f_clk + delay = q T + r`` and the inputs to codes ``u[k-q-1]``, ``u[k-q]``
(:func:`resetfx.model.plant_forms.delay_split`).  :meth:`SplitZoh.freq_response` is the
matching discrete transfer function from the DAC code sequence to the sampled plant output
(needed for the linear-loop sensitivity check).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import linalg

from resetfx.core.errors import SpecError, check_positive as _check_pos
from resetfx.model.paper import PAPER_PLANT_DEN
from resetfx.model.plant_forms import (DEFAULT_GAIN_REF_HZ, MAX_DELAY_PERIODS, check_delay, check_ss_form,
                                       check_tf_form, delay_split, feedback_sign, is_unstable, low_frequency_form,
                                       tf_of_ss)
from resetfx.model.statespace import StateSpace

INPUT_UNITS = ("V", "dac_code")
OUTPUT_UNITS = ("m", "mm", "um", "counts")
_INPUT_ALIASES = {"v": "V", "volt": "V", "volts": "V", "dac_code": "dac_code", "code": "dac_code",
                  "codes": "dac_code", "dac": "dac_code", "count": "dac_code"}
_OUTPUT_ALIASES = {"m": "m", "metre": "m", "meter": "m", "mm": "mm", "um": "um", "µm": "um", "micron": "um",
                   "counts": "counts", "count": "counts", "encoder_counts": "counts"}
_METRES_PER = {"m": 1.0, "mm": 1e-3, "um": 1e-6}

#: Encoder resolution of the paper's Mercury 2000 encoder (section System Overview).
ENCODER_RESOLUTION_M = 100e-9
ENCODER_ROUNDINGS = ("floor", "round")


def parse_input_unit(value, field_name: str = "plant.input_unit") -> str:
    if isinstance(value, str) and value.strip().lower() in _INPUT_ALIASES:
        return _INPUT_ALIASES[value.strip().lower()]
    raise SpecError(field_name, f"unknown plant input unit {value!r}", ", ".join(INPUT_UNITS))


def parse_output_unit(value, field_name: str = "plant.output_unit") -> str:
    if isinstance(value, str) and value.strip().lower() in _OUTPUT_ALIASES:
        return _OUTPUT_ALIASES[value.strip().lower()]
    raise SpecError(field_name, f"unknown plant output unit {value!r}", ", ".join(OUTPUT_UNITS))


@dataclass(frozen=True)
class PlantSpec:
    """A SISO continuous plant, as a transfer function or a state space, with its units.

    Give exactly one form: ``PlantSpec(num=..., den=...)`` or ``PlantSpec(a=..., b=..., c=..., d=...)``;
    neither gives the paper's stage.  Poles at the origin (integrators, a free mass ``den = [m, 0, 0]``),
    lightly damped resonances and open-loop unstable poles are accepted (an unstable plant needs a
    controller whose linear closed loop is stable: :mod:`resetfx.model.loop_check`); ``docs/plants.md``.

    Parameters
    ----------
    num, den : tuple of float or None
        Transfer-function coefficients, highest power first; a missing ``num`` is ``(1.0,)``, a missing
        ``den`` the paper's (so no form at all is the paper's P(s)).
    input_unit : {"V", "dac_code"}
        What the plant input means.  ``"V"``: volts at the DAC output (code x DAC LSB);
        ``"dac_code"``: the raw 16-bit DAC code itself.
    output_unit : {"m", "mm", "um", "counts"}
        What the plant output means; ``"counts"`` are encoder counts of ``counts_resolution_m``.
    counts_resolution_m : float
        Metres per count of the encoder the plant was identified with (100 nm, the paper's
        encoder); independent of the loop's own encoder resolution, so a loop may be simulated
        with a finer encoder without changing the plant.
    name : str
        Label for reports.
    a, b, c, d : array_like or None
        The state-space form instead: A (n x n), B and C (n numbers), D (a number, default 0),
        order 1 .. :data:`resetfx.model.plant_forms.MAX_PLANT_ORDER`.
    input_delay_s : float
        A pure delay at the plant input (an amplifier or computation delay), seconds, ``>= 0``;
        the emulator models it exactly in its sub-period ZOH (:class:`SplitZoh`).
    gain_ref_hz : float or None
        Where the plant's gain is read (:meth:`reference_gain`): None = DC for a plant with a finite,
        non-zero DC gain and :data:`resetfx.model.plant_forms.DEFAULT_GAIN_REF_HZ` for an
        integrating (or differentiating) plant.

    Examples
    --------
    >>> p = PlantSpec()
    >>> p.input_unit, p.output_unit
    ('dac_code', 'counts')
    >>> round(p.dc_gain(), 5)
    0.23686
    >>> m = PlantSpec(num=(1.0,), den=(2.0, 0.0, 0.0), input_unit="V", output_unit="m")
    >>> m.integrators, m.feedback_sign()
    (2, 1.0)
    """

    num: tuple[float, ...] | None = None
    den: tuple[float, ...] | None = None
    input_unit: str = "dac_code"
    output_unit: str = "counts"
    counts_resolution_m: float = ENCODER_RESOLUTION_M
    name: str = "paper stage P(s)"
    a: tuple[tuple[float, ...], ...] | None = None
    b: tuple[float, ...] | None = None
    c: tuple[float, ...] | None = None
    d: float | None = None
    input_delay_s: float = 0.0
    gain_ref_hz: float | None = None
    _ss: StateSpace = field(default=None, compare=False, hash=False, repr=False)
    _tf: tuple = field(default=None, compare=False, hash=False, repr=False)

    def __post_init__(self):
        ss_given = [k for k in ("a", "b", "c", "d") if getattr(self, k) is not None]
        if ss_given:
            for k in ("num", "den"):
                if getattr(self, k) is not None:
                    raise SpecError(f"plant.{k}", f"given together with the state space ({', '.join(ss_given)})",
                                    "either num/den or A, B, C, D, not both")
            if self.a is None:
                raise SpecError("plant.a", f"is required with plant.{ss_given[0]}", "A, B, C (and D) of the state space")
            a, b, c, d = check_ss_form(self.a, self.b, self.c, self.d)
            for k, v in (("a", a), ("b", b), ("c", c), ("d", d)):
                object.__setattr__(self, k, v)
            ss = StateSpace(a, b, c, d)
            if not ss.round_trips():
                raise SpecError("plant.a", "the state space's poles or transfer function are not finite",
                                "finite matrices of moderate range")
            object.__setattr__(self, "_tf", tf_of_ss(ss))
        else:
            # a missing numerator is 1, a missing denominator the paper's (as the spec has always read them)
            if self.num is None:
                object.__setattr__(self, "num", (1.0,))
            if self.den is None:
                object.__setattr__(self, "den", PAPER_PLANT_DEN)
            num, den = check_tf_form(self.num, self.den)
            object.__setattr__(self, "num", num)
            object.__setattr__(self, "den", den)
            ss = StateSpace.from_tf(self.num, self.den, "plant")
            object.__setattr__(self, "_tf", (num, den))
        object.__setattr__(self, "input_unit", parse_input_unit(self.input_unit))
        object.__setattr__(self, "output_unit", parse_output_unit(self.output_unit))
        object.__setattr__(self, "counts_resolution_m", _check_pos("plant.counts_resolution_m", self.counts_resolution_m))
        object.__setattr__(self, "input_delay_s", check_delay(self.input_delay_s))
        if self.gain_ref_hz is not None:
            g = self.gain_ref_hz
            if isinstance(g, bool) or not isinstance(g, (int, float, np.integer, np.floating)) \
                    or not math.isfinite(float(g)) or not (0.0 <= float(g) <= 1e6):
                raise SpecError("plant.gain_ref_hz", f"{g!r:.60} is out of range", "0 (DC) .. 1e6 Hz")
            object.__setattr__(self, "gain_ref_hz", float(g))
        if ss.order == 0:
            raise SpecError("plant.den", "a static gain is not a dynamic plant", "a denominator of degree >= 1")
        object.__setattr__(self, "_ss", ss)
        if self.gain_ref_hz == 0.0 and self.integrators != 0:
            raise SpecError("plant.gain_ref_hz", f"0 (DC): the plant has {abs(self.integrators)} "
                            f"{'pole(s)' if self.integrators > 0 else 'zero(s)'} at the origin, so no finite, non-zero "
                            "DC gain", "a frequency > 0 Hz")

    # -- model ---------------------------------------------------------------------------------
    def ss(self) -> StateSpace:
        """Continuous state space (in the plant's own units), without the input delay."""
        return self._ss

    @property
    def order(self) -> int:
        return self._ss.order

    @property
    def form(self) -> str:
        """``"tf"`` or ``"ss"``: how the plant was given."""
        return "ss" if self.a is not None else "tf"

    def tf(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """``(num, den)``: the given transfer function, or that of the state space
        (:func:`resetfx.model.plant_forms.tf_of_ss`)."""
        return self._tf

    def poles(self) -> np.ndarray:
        """Poles of the plant (rad/s)."""
        return self._ss.poles()

    @property
    def integrators(self) -> int:
        """Poles at the origin net of zeros there (0: finite, non-zero DC gain; 2: a free mass)."""
        return low_frequency_form(*self._tf)[0]

    def unstable(self) -> bool:
        """True when a pole has ``Re > 0`` (poles on the imaginary axis, at the origin included, are
        marginally stable: :func:`resetfx.model.plant_forms.is_unstable`)."""
        return is_unstable(self._tf[1])

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """P(j omega) (vectorised), including the input delay ``exp(-j omega input_delay_s)``."""
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        if self.form == "tf":
            s = 1j * w
            out = np.polyval(self.num, s) / np.polyval(self.den, s)
        else:
            out = self._ss.freq_response(w)
        if self.input_delay_s > 0.0:
            out = out * np.exp(-1j * w * self.input_delay_s)
        return out

    def dc_gain(self) -> float:
        """P(0) (infinite or NaN for a plant with a pole at the origin)."""
        num, den = self._tf
        with np.errstate(divide="ignore", invalid="ignore"):
            return float(np.float64(np.polyval(num, 0.0)) / np.float64(np.polyval(den, 0.0)))

    def gain_ref_freq_hz(self) -> float:
        """The frequency at which :meth:`reference_gain` reads the plant (0 = DC)."""
        if self.gain_ref_hz is not None:
            return self.gain_ref_hz
        return 0.0 if self.integrators == 0 else DEFAULT_GAIN_REF_HZ

    def feedback_sign(self) -> float:
        """+1 or -1: the sign of controller gain giving negative feedback
        (:func:`resetfx.model.plant_forms.feedback_sign`)."""
        return feedback_sign(*self._tf)

    def reference_gain(self) -> float:
        """The plant's gain as users read it: ``|P(j 2 pi f_ref)|`` with ``f_ref =``
        :meth:`gain_ref_freq_hz`, signed by :meth:`feedback_sign` (for a stable plant read at DC:
        exactly :meth:`dc_gain`).  Scales plant-input noise (:mod:`resetfx.emulation.signals`).

        Returns
        -------
        float
            Plant-output units per plant-input unit.
        """
        f = self.gain_ref_freq_hz()
        if f == 0.0:
            dc = self.dc_gain()
            return dc if not self.unstable() else self.feedback_sign() * abs(dc)
        mag = float(np.abs(self.freq_response(2 * math.pi * f)[0]))
        return self.feedback_sign() * mag

    def describe(self) -> str:
        """One line for reports: the form and its numbers, the delay."""
        if self.form == "tf":
            s = f"P(s) = {list(self.num)} / {list(self.den)}"
        else:
            s = f"state space of order {self.order} (A, B, C, D = {self.d:g})"
        if self.input_delay_s > 0.0:
            s += f" with an input delay of {self.input_delay_s:g} s"
        return s

    # -- units ---------------------------------------------------------------------------------
    def input_per_code(self, dac_lsb_v: float) -> float:
        """Plant-input units per DAC code (the DAC LSB in volts, or 1 for ``dac_code``)."""
        if self.input_unit == "V":
            return _check_pos("loop.dac_lsb_v", dac_lsb_v)
        return 1.0

    def metres_per_output(self) -> float:
        """Metres per plant-output unit (``counts_resolution_m`` for ``counts``)."""
        if self.output_unit == "counts":
            return self.counts_resolution_m
        return _METRES_PER[self.output_unit]

    def output_to_counts(self, encoder_resolution_m: float = ENCODER_RESOLUTION_M) -> float:
        """Loop encoder counts per plant-output unit (exactly 1.0 when the units coincide)."""
        res = _check_pos("loop.encoder_resolution_m", encoder_resolution_m)
        m = self.metres_per_output()
        return 1.0 if m == res else m / res

    def code_to_input(self, code, dac_lsb_v: float):
        """DAC code -> plant input (plant-input units)."""
        return np.asarray(code, dtype=float) * self.input_per_code(dac_lsb_v)

    def output_to_m(self, y):
        """Plant output (plant-output units) -> position in metres."""
        return np.asarray(y, dtype=float) * self.metres_per_output()

    def m_to_output(self, position_m):
        """Position in metres -> plant output units."""
        return np.asarray(position_m, dtype=float) / self.metres_per_output()

    def gain_to_counts_codes(self, gain_native: float, dac_lsb_v: float,
                             encoder_resolution_m: float = ENCODER_RESOLUTION_M) -> float:
        """A controller gain in plant units (input unit per output unit) -> DAC codes per count.

        The FPGA controller maps error counts to DAC codes.  An error of one count is
        ``resolution_m / metres_per_output`` plant-output units; a gain ``K`` turns it into that
        many times ``K`` plant-input units, i.e. ``K * ... / input_per_code`` codes.
        """
        res = _check_pos("loop.encoder_resolution_m", encoder_resolution_m)
        return float(gain_native) * (res / self.metres_per_output()) / self.input_per_code(dac_lsb_v)

    def gain_from_counts_codes(self, gain_counts_codes: float, dac_lsb_v: float,
                               encoder_resolution_m: float = ENCODER_RESOLUTION_M) -> float:
        """Inverse of :meth:`gain_to_counts_codes`."""
        return float(gain_counts_codes) / self.gain_to_counts_codes(1.0, dac_lsb_v, encoder_resolution_m)

    def label(self) -> str:
        return f"{self.input_unit}->{self.output_unit}"


def encoder_counts(position_m, resolution_m: float = ENCODER_RESOLUTION_M, rounding: str = "floor") -> np.ndarray:
    """Position in metres -> integer encoder counts (``floor`` like an incremental encoder, or ``round``).

    >>> encoder_counts([0.0, 99e-9, 100e-9, -1e-9]).tolist()
    [0, 0, 1, -1]
    """
    res = _check_pos("loop.encoder_resolution_m", resolution_m)
    if rounding not in ENCODER_ROUNDINGS:
        raise SpecError("loop.encoder_rounding", f"unknown rounding {rounding!r}", ", ".join(ENCODER_ROUNDINGS))
    x = np.asarray(position_m, dtype=float) / res
    return (np.floor(x) if rounding == "floor" else np.floor(x + 0.5)).astype(np.int64)


# ---------------------------------------------------------------------------------------------
# Exact ZOH over sub-intervals
# ---------------------------------------------------------------------------------------------

def zoh_matrices(A, B, tau_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact transition over ``tau_s`` with a constant input: ``x(t+tau) = Phi x(t) + Gam u``.

    ``expm([[A, B], [0, 0]] tau) = [[Phi, Gam], [0, I]]``; ``tau = 0`` gives ``(I, 0)``.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    B = np.asarray(B, dtype=float).reshape(n, -1)
    tau = float(tau_s)
    if not math.isfinite(tau) or tau < 0.0:
        raise SpecError("zoh.tau_s", f"interval must be finite and >= 0, got {tau_s!r}", ">= 0 s")
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = linalg.expm(M * tau)
    return E[:n, :n].copy(), E[:n, n:].copy()


@dataclass(frozen=True)
class SplitZoh:
    """Exact plant stepping over one loop period split where the plant input changes.

    The plant input changes ``split_s + input_delay_s = q T + r`` after the period start
    (:func:`delay_split`): ``phi1, gam1`` propagate over ``[0, r)`` (input: code ``u[k-q-1]``),
    ``phi2, gam2`` over ``[r, T)`` (input: code ``u[k-q]``); ``delay_periods`` is ``q`` (0 without
    an input delay, when ``r`` is the DAC update instant and the inputs are the previous and the
    new code).  ``c, d`` read the output ``y = C x + D u``.
    """

    phi1: np.ndarray
    gam1: np.ndarray
    phi2: np.ndarray
    gam2: np.ndarray
    c: np.ndarray
    d: float
    period_s: float
    split_s: float
    delay_periods: int = 0

    @staticmethod
    def from_plant(plant: PlantSpec, period_s: float, split_s: float) -> "SplitZoh":
        """The split ZOH of ``plant`` (with its input delay) for a DAC update ``split_s`` into each period.

        Parameters
        ----------
        plant : PlantSpec
            The plant.
        period_s : float
            The loop period.
        split_s : float
            The DAC update instant, ``0 <= split_s < period_s``.

        Returns
        -------
        SplitZoh
        """
        T = _check_pos("loop.period_s", period_s)
        try:
            s = float(split_s)
        except (TypeError, ValueError):
            raise SpecError("loop.latency_ticks", f"split must be a number, got {split_s!r}", "0 <= split < period") from None
        if not (0.0 <= s < T):
            raise SpecError("loop.latency_ticks", f"DAC update at {s:g} s is outside the period [0, {T:g}) s",
                            "0 <= latency ticks < ticks per period")
        q, r = delay_split(T, s, plant.input_delay_s)
        if q > MAX_DELAY_PERIODS:
            raise SpecError("plant.input_delay_s", f"{plant.input_delay_s:g} s is {q} loop periods of {T:g} s",
                            f"at most {MAX_DELAY_PERIODS} loop periods ({MAX_DELAY_PERIODS * T:g} s)")
        A, B, C, D = plant.ss().matrices()
        phi1, gam1 = zoh_matrices(A, B, r)
        phi2, gam2 = zoh_matrices(A, B, T - r)
        return SplitZoh(phi1, gam1[:, 0].copy(), phi2, gam2[:, 0].copy(), C[0].copy(), float(D[0, 0]), T, r, q)

    @property
    def order(self) -> int:
        return self.c.shape[0]

    def step(self, x: np.ndarray, u_prev: float, u_new: float) -> np.ndarray:
        """State at the next period start from ``x`` with ``u_prev`` on [0, r), ``u_new`` on [r, T)
        (``u[k-q-1]`` and ``u[k-q]``)."""
        xm = self.phi1 @ x + self.gam1 * u_prev
        return self.phi2 @ xm + self.gam2 * u_new

    def output(self, x: np.ndarray, u_now: float) -> float:
        return float(self.c @ x + self.d * u_now)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """Discrete transfer function from the code sequence u_k (written at the split instant of
        period k) to the output sampled at period starts, y_k = y(k T):

        ``x[k+1] = Phi x[k] + Phi2 Gam1 u[k-q-1] + Gam2 u[k-q]``,  ``y[k] = C x[k] + D u[k-q-1]``, so
        ``P_d(z) = z^-q (C (zI - Phi)^-1 (Gam2 + Phi2 Gam1 z^-1) + D z^-1)``.
        """
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        phi = self.phi2 @ self.phi1
        g1 = self.phi2 @ self.gam1
        eye = np.eye(self.order)
        out = np.empty(w.shape, dtype=complex)
        for i, wi in enumerate(w):
            z = np.exp(1j * wi * self.period_s)
            out[i] = self.c @ np.linalg.solve(z * eye - phi, self.gam2 + g1 / z) + self.d / z
            if self.delay_periods:
                out[i] = out[i] * z ** (-self.delay_periods)
        return out

    def discrete_ss(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The sampled plant as a discrete state space from the code ``u[k]`` to ``y[k]``.

        The state is ``[x[k]; u[k-1]; ...; u[k-q-1]]`` (the plant state and the ``q + 1`` codes still
        to reach it), so ``y[k]`` does not depend on ``u[k]`` (``D = 0``).

        Returns
        -------
        tuple of numpy.ndarray
            ``(Ad, Bd, Cd, Dd)``: (n+q+1, n+q+1), (n+q+1, 1), (1, n+q+1), (1, 1).
        """
        n, q = self.order, self.delay_periods
        m = n + q + 1
        Ad, Bd, Cd = np.zeros((m, m)), np.zeros((m, 1)), np.zeros((1, m))
        Ad[:n, :n] = self.phi2 @ self.phi1
        Ad[:n, n + q] = self.phi2 @ self.gam1          # u[k-q-1] on [0, r)
        if q == 0:
            Bd[:n, 0] = self.gam2                       # u[k] on [r, T)
        else:
            Ad[:n, n + q - 1] += self.gam2              # u[k-q] on [r, T)
        Bd[n, 0] = 1.0                                  # the delay line shifts: u[k] -> slot u[k-1]
        for i in range(q):
            Ad[n + i + 1, n + i] = 1.0
        Cd[0, :n] = self.c
        Cd[0, n + q] = self.d
        return Ad, Bd, Cd, np.zeros((1, 1))

"""The continuous plant of the closed loop: its transfer function, its units, and exact ZOH stepping.

This module owns *what the plant is and in which units it is written*.  The paper identifies the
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
Gam2 u_new`` with no approximation beyond float64 rounding.  :meth:`SplitZoh.freq_response` is the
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


def _check_poly(field_name: str, values) -> tuple[float, ...]:
    try:
        arr = np.atleast_1d(np.asarray(values, dtype=float)).reshape(-1)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a sequence of numbers, got {values!r}", "polynomial coefficients") from None
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise SpecError(field_name, f"must be non-empty and finite, got {values!r}", "finite polynomial coefficients")
    return tuple(float(v) for v in arr)




@dataclass(frozen=True)
class PlantSpec:
    """A SISO continuous plant ``num(s)/den(s)`` with the units its numbers are written in.

    Parameters
    ----------
    num, den : tuple of float
        Transfer-function coefficients, highest power first (the paper's P(s) by default).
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

    Examples
    --------
    >>> p = PlantSpec()
    >>> p.input_unit, p.output_unit
    ('dac_code', 'counts')
    >>> round(p.dc_gain(), 5)
    0.23686
    """

    num: tuple[float, ...] = (1.0,)
    den: tuple[float, ...] = PAPER_PLANT_DEN
    input_unit: str = "dac_code"
    output_unit: str = "counts"
    counts_resolution_m: float = ENCODER_RESOLUTION_M
    name: str = "paper stage P(s)"
    _ss: StateSpace = field(default=None, compare=False, hash=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "num", _check_poly("plant.num", self.num))
        object.__setattr__(self, "den", _check_poly("plant.den", self.den))
        object.__setattr__(self, "input_unit", parse_input_unit(self.input_unit))
        object.__setattr__(self, "output_unit", parse_output_unit(self.output_unit))
        object.__setattr__(self, "counts_resolution_m", _check_pos("plant.counts_resolution_m", self.counts_resolution_m))
        if self.den[0] == 0.0:
            raise SpecError("plant.den", "leading denominator coefficient is zero", "den[0] != 0")
        ss = StateSpace.from_tf(self.num, self.den, "plant")
        if ss.order == 0:
            raise SpecError("plant.den", "a static gain is not a dynamic plant", "a denominator of degree >= 1")
        object.__setattr__(self, "_ss", ss)

    # -- model ---------------------------------------------------------------------------------
    def ss(self) -> StateSpace:
        """Continuous state space (in the plant's own units)."""
        return self._ss

    @property
    def order(self) -> int:
        return self._ss.order

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """P(j omega) from the polynomials (vectorised)."""
        s = 1j * np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        return np.polyval(self.num, s) / np.polyval(self.den, s)

    def dc_gain(self) -> float:
        return float(np.polyval(self.num, 0.0) / np.polyval(self.den, 0.0))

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
    """Exact plant stepping over one loop period split at the DAC update instant.

    ``phi1, gam1`` propagate over ``[0, split_s)`` (input: previous code), ``phi2, gam2`` over
    ``[split_s, period_s)`` (input: new code).  ``c, d`` read the output ``y = C x + D u``.
    """

    phi1: np.ndarray
    gam1: np.ndarray
    phi2: np.ndarray
    gam2: np.ndarray
    c: np.ndarray
    d: float
    period_s: float
    split_s: float

    @staticmethod
    def from_plant(plant: PlantSpec, period_s: float, split_s: float) -> "SplitZoh":
        T = _check_pos("loop.period_s", period_s)
        try:
            s = float(split_s)
        except (TypeError, ValueError):
            raise SpecError("loop.latency_ticks", f"split must be a number, got {split_s!r}", "0 <= split < period") from None
        if not (0.0 <= s < T):
            raise SpecError("loop.latency_ticks", f"DAC update at {s:g} s is outside the period [0, {T:g}) s",
                            "0 <= latency ticks < ticks per period")
        A, B, C, D = plant.ss().matrices()
        phi1, gam1 = zoh_matrices(A, B, s)
        phi2, gam2 = zoh_matrices(A, B, T - s)
        return SplitZoh(phi1, gam1[:, 0].copy(), phi2, gam2[:, 0].copy(), C[0].copy(), float(D[0, 0]), T, s)

    @property
    def order(self) -> int:
        return self.c.shape[0]

    def step(self, x: np.ndarray, u_prev: float, u_new: float) -> np.ndarray:
        """State at the next period start from ``x`` with ``u_prev`` on [0, split), ``u_new`` after."""
        xm = self.phi1 @ x + self.gam1 * u_prev
        return self.phi2 @ xm + self.gam2 * u_new

    def output(self, x: np.ndarray, u_now: float) -> float:
        return float(self.c @ x + self.d * u_now)

    def freq_response(self, omega_rad_s) -> np.ndarray:
        """Discrete transfer function from the code sequence u_k (written at the split instant of
        period k) to the output sampled at period starts, y_k = y(k T):

        ``x[k+1] = Phi x[k] + Phi2 Gam1 u[k-1] + Gam2 u[k]``,  ``y[k] = C x[k] + D u[k-1]``, so
        ``P_d(z) = C (zI - Phi)^-1 (Gam2 + Phi2 Gam1 z^-1) + D z^-1``.
        """
        w = np.atleast_1d(np.asarray(omega_rad_s, dtype=float))
        phi = self.phi2 @ self.phi1
        g1 = self.phi2 @ self.gam1
        eye = np.eye(self.order)
        out = np.empty(w.shape, dtype=complex)
        for i, wi in enumerate(w):
            z = np.exp(1j * wi * self.period_s)
            out[i] = self.c @ np.linalg.solve(z * eye - phi, self.gam2 + g1 / z) + self.d / z
        return out

"""Cycle-accurate model of the compactRIO control loop: encoder, FPGA controller, DAC and plant.

This module owns *the closed loop in time*.  One loop period (``ticks_per_period`` FPGA clock
ticks, 2000 at 40 MHz / 20 kHz) of iteration ``k`` is:

====================  ==========================================================================
tick 0                the encoder count is latched: ``count = Q((y(kT) + n_k) / resolution)``,
                      ``Q`` = floor (an incremental encoder) or round; ``n_k`` measurement noise;
                      plus the persistent offset of encoder glitches (lost/extra edges)
tick 0                ``e_k = ref_counts[k] - count`` (integers, as the FPGA holds them; int32)
ticks 0 .. L          the controller IR's integer schedule runs
tick L                the new DAC code (16-bit signed, saturating) is written; a stuck DAC keeps
                      putting out the previous code, a saturated actuator full scale
[0, L) and [L, N)     the plant integrates exactly (ZOH, :class:`resetfx.model.plant.SplitZoh`) with
                      the previous code, then with the new one, plus the disturbance ``d_k``
====================  ==========================================================================

``L`` is ``ir.latency_cycles`` unless :attr:`LoopConfig.latency_ticks` overrides it.

Signals (all deterministic functions of :attr:`Scenario.seed`, via ``numpy.random.Generator``):

* reference: ``ref_counts[k] = round(r(kT) / resolution)`` for a sine ``r = A sin(2 pi f t + phase)``,
  a step of height ``A`` or user samples ``Scenario.reference_m`` (the FPGA's reference generator
  works in encoder counts);
* measurement noise (paper Fig. ``Block diagram``, ``n``, added to the measured position): white,
  one independent value per loop period, ``uniform`` on ``[-level * A, level * A]`` (default: the
  paper gives noise as an amplitude) or ``gaussian`` with standard deviation ``level * A``;
  ``Scenario.noise_m`` gives the amplitude in metres instead;
* disturbance (Fig. ``Block diagram``, ``d``, summed between C(z) and the plant, i.e. at the
  plant input, in plant-input units): band-limited white noise, flat spectrum on
  ``disturbance_band_hz`` (0.5-30 Hz, "floor vibration"), made by zeroing the FFT of white noise
  outside the band.  It is scaled so that its open-loop effect on the position, ``P * d`` (periodic
  steady state, computed in the frequency domain), peaks at ``disturbance_level * A`` (10 %:
  "can cause 10 % positioning deviation").  It is held constant over each loop period.

Steady state (paper eq. ``new sensitivity``): statistics are taken over ``t >= t_ss`` with
``t_ss = max(settle_periods / f, settle_min_s)`` (default 3 periods and at least 0.5 s) and a
measurement window of ``max(measure_periods / f, measure_min_s)`` after it (default 3 periods and
at least 0.25 s); ``Scenario.t_ss_s`` / ``duration_s`` override the rule.

Faults (:class:`Scenario.faults <resetfx.emulation.faults.Faults>`: encoder glitches, stuck DAC,
saturated actuator) act inside the kernel; ``docs/faults.md`` gives what the controller does.

The whole loop runs in compiled numba code (no per-sample Python), written once from the
building blocks below (encoder latch, error, DAC output with its faults, plant step, statistics)
in two kernels that are bit-identical:

* the generic kernel (``_sim_one``): any controller, the IR through the flat-array interpreter
  ``emulate.controller_sample_nb`` or a float64 controller (:class:`FloatLoopController`, the
  arithmetic of :class:`resetfx.model.discretise.FloatController`) with the identical plant, encoder
  and DAC, for float-versus-fixed comparisons; ``numba.prange`` over simulations;
* the kernel specialised per IR (``sim`` of :func:`resetfx.emulation.emulate.fast_kernel`'s module, rendered
  from ``templates/python/kernel.py.j2``): the same loop with the IR's schedule inlined
  straight-line on local variables, 3-4 times faster and within 1.1x of a gcc -O2 build of the
  same loop around the generated C (``benchmarks/bench_loop.py``); jobs spread over threads.

:func:`run_batch` picks per controller (``fast``) and returns summary statistics
(:data:`SUMMARY_FIELDS`), optionally the full traces.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass, field
from typing import Sequence, Union

import numpy as np

from resetfx.core import budget
from resetfx.emulation import emulate
from resetfx.model import reset_law
from resetfx.model.discretise import DiscreteController
from resetfx.emulation.emulate import controller_sample_nb, flatten, initial_registers
from resetfx.core.errors import SpecError
from resetfx.emulation.faults import Faults, as_faults, check_reference
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.model.plant import ENCODER_RESOLUTION_M, ENCODER_ROUNDINGS, PlantSpec, SplitZoh

try:
    import numba
    from numba import njit, prange
except ImportError:  # pragma: no cover
    raise ImportError("resetfx.emulation.loop needs numba (the closed loop is a compiled kernel)")

#: DAC LSB for a +-10 V, 16-bit converter (20 V / 2^16).
DAC_LSB_20V = 20.0 / 2 ** 16
#: NI 9263 uncalibrated LSB in "Raw" mode (21.4 V / 2^16, see ENGINEERING.md).
DAC_LSB_NI9263 = 21.4 / 2 ** 16

SUMMARY_FIELDS = (
    "max_abs_e_counts",     # max |e_k| (FPGA error, counts) over t >= t_ss
    "max_abs_dac",          # max |DAC code| over t >= t_ss
    "max_abs_err_m",        # max |r - y| (true position error, metres) over t >= t_ss
    "rms_e_counts",         # rms of e_k over t >= t_ss
    "resets",               # reset events over t >= t_ss (all reset elements)
    "overflow_events",      # fixed point: node outputs changed by fit() (whole run)
    "max_abs_dac_all",      # max |DAC code| over the whole run
    "dac_saturated",        # samples with the DAC at a rail over t >= t_ss
    "diverged",             # 1 if the plant state became non-finite (simulation stopped)
    "max_abs_y_m",          # max |y| over t >= t_ss (metres)
)
_F = {name: i for i, name in enumerate(SUMMARY_FIELDS)}
N_SUMMARY = len(SUMMARY_FIELDS)

NOISE_MODELS = ("gaussian", "uniform")
#: where the white noise enters: at the sensor (added to the measured position before the encoder
#: latch, the paper's ``n``) or at the plant input (actuator noise, summed with the disturbance; its
#: amplitude in plant-input units is the metres amplitude divided by the plant's DC gain, so that
#: ``noise_level`` means the same static position deviation at either point).
NOISE_ENTRY_POINTS = ("sensor", "plant_input")
REFERENCES = ("sine", "step", "zero", "user")


# ---------------------------------------------------------------------------------------------
# Configuration
# ---------------------------------------------------------------------------------------------

def _pos(field_name, value, allowed="> 0"):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number, got {value!r}", allowed) from None
    if not math.isfinite(v) or v <= 0.0:
        raise SpecError(field_name, f"must be positive and finite, got {value!r}", allowed)
    return v


def _nonneg(field_name, value, allowed=">= 0"):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(field_name, f"must be a number, got {value!r}", allowed) from None
    if not math.isfinite(v) or v < 0.0:
        raise SpecError(field_name, f"must be finite and >= 0, got {value!r}", allowed)
    return v


@dataclass(frozen=True)
class LoopConfig:
    """The compactRIO loop hardware (defaults: the paper's setup, ENGINEERING.md platform notes).

    Parameters
    ----------
    plant : PlantSpec
        Plant and its units (default: the paper's P(s) read as DAC code -> encoder counts).
    clock_hz : float
        FPGA clock (40 MHz); ``clock_hz / rate_hz`` must be an integer number of ticks.
    rate_hz : float
        Control loop rate (20 kHz).
    encoder_resolution_m : float
        Metres per encoder count (100 nm).
    encoder_rounding : {"floor", "round"}
        Position -> count quantiser.
    dac_bits : int
        DAC word length (16, signed, saturating).
    dac_lsb_v : float
        Volts per DAC code, used when the plant input is in volts: :data:`DAC_LSB_20V` or
        :data:`DAC_LSB_NI9263`.
    latency_ticks : int or None
        Tick at which the new DAC code is written; None = the controller's latency
        (``ir.latency_cycles``).
    """

    plant: PlantSpec = field(default_factory=PlantSpec)
    clock_hz: float = 40e6
    rate_hz: float = 20e3
    encoder_resolution_m: float = ENCODER_RESOLUTION_M
    encoder_rounding: str = "floor"
    dac_bits: int = 16
    dac_lsb_v: float = DAC_LSB_20V
    latency_ticks: int | None = None

    def __post_init__(self):
        if not isinstance(self.plant, PlantSpec):
            raise SpecError("loop.plant", f"expected a PlantSpec, got {type(self.plant).__name__}", "a PlantSpec")
        clk = _pos("loop.clock_hz", self.clock_hz)
        rate = _pos("loop.rate_hz", self.rate_hz)
        ticks = clk / rate
        if abs(ticks - round(ticks)) > 1e-9 * ticks or round(ticks) < 2:
            raise SpecError("loop.rate_hz", f"clock {clk:g} Hz / rate {rate:g} Hz = {ticks:g} ticks is not an "
                            "integer >= 2", "a rate that divides the FPGA clock")
        _pos("loop.encoder_resolution_m", self.encoder_resolution_m)
        if self.encoder_rounding not in ENCODER_ROUNDINGS:
            raise SpecError("loop.encoder_rounding", f"unknown rounding {self.encoder_rounding!r}",
                            ", ".join(ENCODER_ROUNDINGS))
        if isinstance(self.dac_bits, bool) or not isinstance(self.dac_bits, int) or not (2 <= self.dac_bits <= 32):
            raise SpecError("loop.dac_bits", f"{self.dac_bits!r} out of range", "2..32")
        _pos("loop.dac_lsb_v", self.dac_lsb_v)
        if self.latency_ticks is not None:
            if (isinstance(self.latency_ticks, bool) or not isinstance(self.latency_ticks, (int, np.integer))
                    or not (0 <= self.latency_ticks < round(ticks))):
                raise SpecError("loop.latency_ticks", f"{self.latency_ticks!r} out of range",
                                f"None or 0..{int(round(ticks)) - 1}")

    @property
    def ticks_per_period(self) -> int:
        return int(round(self.clock_hz / self.rate_hz))

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def dac_max(self) -> int:
        return (1 << (self.dac_bits - 1)) - 1

    @property
    def dac_min(self) -> int:
        return -(1 << (self.dac_bits - 1))

    def split_s(self, latency_ticks: int) -> float:
        return latency_ticks / self.clock_hz


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment: reference, noise, disturbance, seed and timing.

    ``noise_level`` and ``disturbance_level`` are fractions of ``amplitude_m`` (0.01 = 1 %).
    ``noise_m`` (metres) overrides ``noise_level`` (the experiments' 100 nm).
    ``t_ss_s`` / ``duration_s`` override the steady-state rule (module docstring).

    ``reference_m``: a user-supplied reference in metres, one value per loop sample (it sets
    ``reference="user"``; the run is ``len(reference_m)`` samples unless ``duration_s`` is shorter).
    NaN or infinite values are refused with :class:`SpecError` naming the element
    (``scenario.reference_m[123]: not finite``).  Stored as a tuple (hashable, comparable).

    ``faults``: a :class:`resetfx.emulation.faults.Faults` (encoder glitches, stuck DAC, saturated actuator),
    injected inside the loop kernel; see :mod:`resetfx.emulation.faults` and ``docs/faults.md``.
    """

    reference: str = "sine"
    amplitude_m: float = 10e-6
    freq_hz: float = 1.0
    phase_rad: float = 0.0
    noise_level: float = 0.0
    noise_m: float | None = None
    noise_model: str = "uniform"
    noise_at: str = "sensor"
    disturbance_level: float = 0.0
    disturbance_band_hz: tuple[float, float] = (0.5, 30.0)
    seed: int = 0
    settle_periods: float = 3.0
    settle_min_s: float = 0.5
    measure_periods: float = 3.0
    measure_min_s: float = 0.25
    t_ss_s: float | None = None
    duration_s: float | None = None
    step_time_s: float = 0.0
    reference_m: tuple[float, ...] | None = field(default=None, repr=False)
    faults: Faults | None = None

    def __post_init__(self):
        if self.reference not in REFERENCES:
            raise SpecError("scenario.reference", f"unknown reference {self.reference!r}", ", ".join(REFERENCES))
        if self.reference_m is not None:
            if self.reference not in ("sine", "user"):      # "sine" is the default: a given reference_m wins
                raise SpecError("scenario.reference_m", f"given together with reference={self.reference!r}",
                                "reference='user' (or left at its default) with reference_m")
            arr = check_reference(self.reference_m, "scenario.reference_m")
            object.__setattr__(self, "reference_m", tuple(arr.tolist()))
            object.__setattr__(self, "reference", "user")
        elif self.reference == "user":
            raise SpecError("scenario.reference_m", "missing: reference='user' needs the reference samples",
                            "a sequence of finite values in metres, one per loop sample")
        f = as_faults(self.faults, "scenario.faults")
        object.__setattr__(self, "faults", f if f else None)
        _nonneg("scenario.amplitude_m", self.amplitude_m)
        if self.reference == "sine":
            _pos("scenario.freq_hz", self.freq_hz)
        _nonneg("scenario.noise_level", self.noise_level)
        if self.noise_at not in NOISE_ENTRY_POINTS:
            raise SpecError("scenario.noise_at", f"unknown noise entry point {self.noise_at!r}", ", ".join(NOISE_ENTRY_POINTS))
        if self.noise_m is not None:
            _nonneg("scenario.noise_m", self.noise_m)
        if self.noise_model not in NOISE_MODELS:
            raise SpecError("scenario.noise_model", f"unknown noise model {self.noise_model!r}", ", ".join(NOISE_MODELS))
        _nonneg("scenario.disturbance_level", self.disturbance_level)
        lo, hi = (tuple(self.disturbance_band_hz) + (None, None))[:2]
        if lo is None or hi is None or not (0 < float(lo) < float(hi)):
            raise SpecError("scenario.disturbance_band_hz", f"bad band {self.disturbance_band_hz!r}",
                            "(f_lo, f_hi) with 0 < f_lo < f_hi")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise SpecError("scenario.seed", f"must be a non-negative integer, got {self.seed!r}", ">= 0")
        for name in ("settle_periods", "settle_min_s", "measure_periods", "measure_min_s", "step_time_s"):
            _nonneg(f"scenario.{name}", getattr(self, name))
        if self.t_ss_s is not None:
            _nonneg("scenario.t_ss_s", self.t_ss_s)
        if self.duration_s is not None:
            _pos("scenario.duration_s", self.duration_s)
        if self.duration_s is not None and self.duration_s <= self.steady_state_s:
            raise SpecError("scenario.duration_s", f"{self.duration_s:g} s does not exceed t_ss = "
                            f"{self.steady_state_s:g} s", "> t_ss_s")

    @property
    def steady_state_s(self) -> float:
        if self.t_ss_s is not None:
            return float(self.t_ss_s)
        per = 1.0 / self.freq_hz if self.reference == "sine" else 0.0
        return max(self.settle_periods * per, self.settle_min_s)

    @property
    def total_s(self) -> float:
        """Run length in seconds (for a user reference without ``duration_s``: NaN, the length is
        ``len(reference_m)`` samples, see :meth:`n_samples`)."""
        if self.duration_s is not None:
            return float(self.duration_s)
        if self.reference == "user":
            return math.nan
        per = 1.0 / self.freq_hz if self.reference == "sine" else 0.0
        return self.steady_state_s + max(self.measure_periods * per, self.measure_min_s)

    def n_samples(self, rate_hz: float) -> int:
        """Loop samples of the run at ``rate_hz``."""
        if self.reference == "user" and self.duration_s is None:
            return len(self.reference_m)
        # checked before int(): a tiny freq_hz or a huge duration_s must not size an array
        return budget.check_loop_samples(round(self.total_s * rate_hz) if math.isfinite(self.total_s * rate_hz)
                                         else math.inf, self.total_s, rate_hz)

    @property
    def noise_amplitude_m(self) -> float:
        return float(self.noise_m) if self.noise_m is not None else self.noise_level * self.amplitude_m


# ---------------------------------------------------------------------------------------------
# Signals
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Signals:
    ref_counts: np.ndarray     # int64
    noise_m: np.ndarray        # float64, metres
    dist_in: np.ndarray        # float64, plant-input units
    k_ss: int


_DIST_CACHE: dict = {}
_DIST_CACHE_BYTES = 256 << 20


def _bandlimited(seed_seq, n: int, fs: float, band, plant: PlantSpec, target_dev_m: float) -> np.ndarray:
    """Band-limited white disturbance (flat in ``band``) scaled so that max|P * d| = target (metres).

    Made on an FFT-friendly length ``m >= n`` (periodic steady state over ``m`` samples) and cut to
    ``n``; the scale uses the first ``n`` samples.  Cached: sequences and noise levels sharing a
    seed and duration get the same (read-only) disturbance without recomputing it.
    """
    if target_dev_m <= 0.0 or n < 4:
        return np.zeros(n)
    key = (seed_seq.entropy, tuple(seed_seq.spawn_key), n, fs, tuple(band), plant.num, plant.den,
           plant.input_unit, plant.output_unit, plant.counts_resolution_m, target_dev_m)
    hit = _DIST_CACHE.get(key)
    if hit is not None:
        return hit
    from scipy.fft import irfft, next_fast_len, rfft, rfftfreq
    rng = np.random.default_rng(seed_seq)
    m = next_fast_len(n, real=True)
    spec = rfft(rng.standard_normal(m))
    f = rfftfreq(m, 1.0 / fs)
    mask = (f >= band[0]) & (f <= band[1])
    if not np.any(mask):             # run too short for the band: use the nearest bin
        mask[np.argmin(np.abs(f[1:] - band[0])) + 1] = True
    spec = np.where(mask, spec, 0.0)
    d = irfft(spec, m)[:n]
    y = irfft(spec * plant.freq_response(2 * np.pi * np.where(mask, f, 1.0)) * mask, m)[:n]
    peak_m = np.max(np.abs(y)) * plant.metres_per_output()
    out = np.zeros(n) if peak_m <= 0.0 else d * (target_dev_m / peak_m)
    out.setflags(write=False)
    # bounded by entries and by bytes: at a high loop rate one disturbance is tens of MB
    if len(_DIST_CACHE) > 256 or sum(a.nbytes for a in _DIST_CACHE.values()) + out.nbytes > _DIST_CACHE_BYTES:
        _DIST_CACHE.clear()
    _DIST_CACHE[key] = out
    return out


def make_signals(sc: Scenario, cfg: LoopConfig) -> Signals:
    """Reference counts, measurement noise and disturbance of one scenario (vectorised numpy)."""
    fs = cfg.rate_hz
    n = sc.n_samples(fs)
    k_ss = int(math.ceil(sc.steady_state_s * fs - 1e-9))
    t = np.arange(n) / fs
    res = cfg.encoder_resolution_m
    if sc.reference == "sine":
        r_m = sc.amplitude_m * np.sin(2 * np.pi * sc.freq_hz * t + sc.phase_rad)
    elif sc.reference == "step":
        r_m = np.where(t >= sc.step_time_s, sc.amplitude_m, 0.0)
    elif sc.reference == "user":
        if n > len(sc.reference_m):
            raise SpecError("scenario.duration_s", f"{sc.duration_s:g} s = {n} samples is longer than reference_m "
                            f"({len(sc.reference_m)} samples)", f"<= {len(sc.reference_m) / fs:g} s")
        if k_ss >= n:
            raise SpecError("scenario.t_ss_s", f"steady state starts at sample {k_ss}, after the {n} samples of "
                            "reference_m", "t_ss_s shorter than the reference")
        r_m = np.asarray(sc.reference_m[:n], dtype=np.float64)
        big = np.abs(r_m / res) >= 2.0 ** 31 - 1
        if big.any():
            k = int(np.argmax(big))
            raise SpecError(f"scenario.reference_m[{k}]", f"{r_m[k]!r} m is outside the int32 range of "
                            f"{res:g} m encoder counts", f"|value| < {(2.0 ** 31 - 1) * res:g} m")
    else:
        r_m = np.zeros(n)
    ref_counts = np.floor(r_m / res + 0.5).astype(np.int64)
    ss_noise, ss_dist = np.random.SeedSequence(int(sc.seed)).spawn(2)
    rng_noise = np.random.default_rng(ss_noise)
    a = sc.noise_amplitude_m
    if a > 0.0:
        if sc.noise_model == "gaussian":
            noise = rng_noise.standard_normal(n) * a
        else:
            noise = rng_noise.uniform(-a, a, n)
    else:
        noise = np.zeros(n)
    dist = _bandlimited(ss_dist, n, fs, sc.disturbance_band_hz, cfg.plant, sc.disturbance_level * sc.amplitude_m)
    if sc.noise_at == "plant_input" and a > 0.0:
        m_per_input = abs(cfg.plant.dc_gain()) * cfg.plant.metres_per_output()
        if not (math.isfinite(m_per_input) and m_per_input > 0):
            raise SpecError("scenario.noise_at", "plant-input noise needs a plant with a finite, non-zero DC gain", "sensor")
        dist = dist + noise / m_per_input
        noise = np.zeros(n)
    return Signals(ref_counts, noise, dist, k_ss)


# ---------------------------------------------------------------------------------------------
# Controllers the kernel can run
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FloatLoopController:
    """A float64 discrete controller in the loop (the arithmetic of ``discretise.FloatController``).

    ``dac_rounding``: ``"half_up"`` rounds the output to an integer code like the IR's DAC node,
    ``"none"`` keeps it real (only saturated).  ``input_bits`` saturates the error like the IR's
    input node.  ``latency_ticks`` None = what the IR builder would give this controller.
    ``zero_test``/``zeno_guard``: the reset law (``reset_law.reset_fires``); set them to the IR's
    (``compare.reset_law``) when this controller is the float reference of an IR.
    """

    dc: DiscreteController
    dac_rounding: str = "half_up"
    input_bits: int = 16
    latency_ticks: int | None = None
    zero_test: bool = True
    zeno_guard: bool = True

    def __post_init__(self):
        if not isinstance(self.dc, DiscreteController):
            raise SpecError("controller", f"expected a DiscreteController, got {type(self.dc).__name__}",
                            "a resetfx.model.discretise.DiscreteController")
        if self.dac_rounding not in ("half_up", "none"):
            raise SpecError("controller.dac_rounding", f"unknown {self.dac_rounding!r}", "half_up, none")
        for name in ("zero_test", "zeno_guard"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise SpecError(f"controller.{name}", f"{getattr(self, name)!r} is not a boolean", "true or false")

    @property
    def latency_cycles(self) -> int:
        if self.latency_ticks is not None:
            return int(self.latency_ticks)
        n = 2  # input + DAC
        for b in self.dc.blocks:
            n += 1
            if b.is_reset:
                n += 1 + (1 if b.gamma != 1.0 and b.ss.order else 0) + (1 if b.shaping is not None else 0)
        return n


Controllerish = Union[ControllerIR, FloatLoopController, DiscreteController]


def _as_controller(c) -> ControllerIR | FloatLoopController:
    if isinstance(c, (ControllerIR, FloatLoopController)):
        return c
    if isinstance(c, DiscreteController):
        return FloatLoopController(c)
    raise SpecError("controller", f"expected a ControllerIR, FloatLoopController or DiscreteController, got "
                    f"{type(c).__name__}", "ControllerIR (fixed point) or DiscreteController (float64)")


_FI_HEAD = 3
_FI_STRIDE = 10


def _flatten_float(dc: DiscreteController, zero_test: bool = True, zeno_guard: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Float controller as (int layout, float coefficients) for the kernel.

    fi = [n_blocks, total states, total shaping states, then per block:
          n, x_off, coef_off, is_reset, has_shaping, s_n, xs_off, s_coef_off, zero_test, zeno_guard]
    per block coefficients: A (n*n, row major), B (n), C (n), D, gamma; shaping: A, B, C, D.
    The reset-law switches are per block, like the IR's reset tests.
    """
    fi = [len(dc.blocks), 0, 0]
    fc: list[float] = []
    x_off = xs_off = 0
    for b in dc.blocks:
        A, B, C, D = b.ss.matrices()
        n = b.ss.order
        co = len(fc)
        fc += list(A.reshape(-1)) + list(B.reshape(-1)) + list(C.reshape(-1)) + [float(D[0, 0]), float(b.gamma)]
        has_s, sn, sco = 0, 0, 0
        if b.is_reset and b.shaping is not None:
            As, Bs, Cs, Ds = b.shaping.matrices()
            has_s, sn, sco = 1, b.shaping.order, len(fc)
            fc += list(As.reshape(-1)) + list(Bs.reshape(-1)) + list(Cs.reshape(-1)) + [float(Ds[0, 0])]
        fi += [n, x_off, co, int(b.is_reset), has_s, sn, xs_off, sco, int(zero_test), int(zeno_guard)]
        x_off += n
        xs_off += sn
    fi[1], fi[2] = x_off, xs_off
    return np.array(fi, dtype=np.int64), np.array(fc, dtype=np.float64)


# ---------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------

# The float reset law, compiled from its single definition in resetfx.model.reset_law (module globals,
# not closures, for numba's on-disk cache; see resetfx.emulation.emulate).
_trigger_sign_nb = njit(cache=True, inline="always")(reset_law.trigger_sign)
_reset_fires_nb = njit(cache=True, inline="always")(reset_law.reset_fires)


@njit(cache=True)
def _float_ctrl_step(e, fi, fc, x, xs, psign, preset, tmp):
    """One sample of the float64 controller; returns (output, resets fired)."""
    nb = fi[0]
    u = e
    fired_n = 0
    for b in range(nb):
        base = _FI_HEAD + _FI_STRIDE * b
        n = fi[base]
        xo = fi[base + 1]
        co = fi[base + 2]
        if fi[base + 3] == 1:
            trig = u
            if fi[base + 4] == 1:
                sn = fi[base + 5]
                so = fi[base + 6]
                sc = fi[base + 7]
                t = 0.0
                for j in range(sn):
                    t += fc[sc + sn * sn + sn + j] * xs[so + j]
                t += fc[sc + sn * sn + 2 * sn] * u
                for j in range(sn):
                    acc = 0.0
                    for m in range(sn):
                        acc += fc[sc + j * sn + m] * xs[so + m]
                    tmp[j] = acc + fc[sc + sn * sn + j] * u
                for j in range(sn):
                    xs[so + j] = tmp[j]
                trig = t
            sgn = _trigger_sign_nb(trig)
            fired = _reset_fires_nb(sgn, psign[b], preset[b] != 0, fi[base + 8] == 1, fi[base + 9] == 1)
            psign[b] = sgn
            preset[b] = 1 if fired else 0
            if fired:
                g = fc[co + n * n + 2 * n + 1]
                for j in range(n):
                    x[xo + j] = g * x[xo + j]
                fired_n += 1
        y = 0.0
        for j in range(n):
            y += fc[co + n * n + n + j] * x[xo + j]
        y += fc[co + n * n + 2 * n] * u
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += fc[co + j * n + m] * x[xo + m]
            tmp[j] = acc + fc[co + n * n + j] * u
        for j in range(n):
            x[xo + j] = tmp[j]
        u = y
    return u, fired_n


# -- building blocks of one loop period ---------------------------------------------------------
# The closed loop is written once from these helpers: the generic kernel below (_sim_one, any
# controller) and the kernels specialised per IR (templates/python/kernel.py.j2, which inline the
# controller and call these same functions for everything else).  Keep their semantics here.

#: Statistics accumulators of a run (float64 array indices).
_A_MAX_E, _A_MAX_DAC, _A_MAX_ERR, _A_SUM_E2, _A_N_SS, _A_N_RES, _A_MAX_DAC_ALL, _A_N_SAT, _A_MAX_Y = range(9)
N_ACC = 9


@njit(cache=True)
def _glitches_at(glitches, gp, k, enc_off):
    """Encoder glitches taking effect at sample k (table sorted by sample): (next row, offset)."""
    while gp < glitches.shape[0] and glitches[gp, 0] <= k:
        enc_off += glitches[gp, 1]
        gp += 1
    return gp, enc_off


@njit(cache=True)
def _latch(x, cvec, dfeed, code_prev, in_per_code, dk, out_to_counts, noise_k, inv_res, enc_round, enc_off):
    """Tick 0: plant output y = C x + D u_prev and the latched encoder count (int32 register, plus the
    persistent offset of lost/extra edges).  Returns (y, count, y is finite)."""
    y = dfeed * (code_prev * in_per_code + dk)
    for i in range(x.shape[0]):
        y += cvec[i] * x[i]
    if not math.isfinite(y):
        return y, np.int64(0), False
    pc = y * out_to_counts + noise_k * inv_res
    if enc_round == 1:
        pc = pc + 0.5
    pf = math.floor(pc)
    if enc_off != 0:
        pf = pf + enc_off
    if pf > 2147483647:
        pf = 2147483647.0
    elif pf < -2147483648:
        pf = -2147483648.0
    return y, np.int64(pf), True


@njit(cache=True)
def _loop_error(ref_k, cnt, feedback):
    """e_k = ref - count (the reference itself when the loop is open), as the FPGA's int32."""
    e = ref_k - cnt if feedback == 1 else ref_k
    if e > 2147483647:
        e = 2147483647
    elif e < -2147483648:
        e = -2147483648
    return e


@njit(cache=True)
def _dac_output(windows, wp, k, cmd, code_prev, dac_min, dac_max):
    """The code the DAC puts out at tick L: the commanded one unless a DAC fault window (sorted,
    non-overlapping) covers sample k.  Returns (next window, code)."""
    while wp < windows.shape[0] and k >= windows[wp, 1]:
        wp += 1
    if wp < windows.shape[0] and k >= windows[wp, 0]:
        m = windows[wp, 2]
        if m == 0:
            return wp, code_prev          # stuck: holds the previous output
        if m == 1:
            return wp, dac_max
        return wp, dac_min
    return wp, cmd


@njit(cache=True)
def _plant_step(x, xm, phi1, gam1, phi2, gam2, u1, u2):
    """Exact split ZOH over one period: u1 on [0, L), u2 on [L, N)."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += phi1[i, j] * x[j]
        xm[i] = acc + gam1[i] * u1
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += phi2[i, j] * xm[j]
        x[i] = acc + gam2[i] * u2


@njit(cache=True)
def _stats_sample(st, k, k_ss, e, code, y, ref_k, out_to_m, res_m, fired, dac_min, dac_max):
    ac = abs(code)
    if ac > st[_A_MAX_DAC_ALL]:
        st[_A_MAX_DAC_ALL] = ac
    if k >= k_ss:
        ae = abs(float(e))
        if ae > st[_A_MAX_E]:
            st[_A_MAX_E] = ae
        st[_A_SUM_E2] += float(e) * float(e)
        st[_A_N_SS] += 1.0
        if ac > st[_A_MAX_DAC]:
            st[_A_MAX_DAC] = ac
        ym = y * out_to_m
        er = abs(ref_k * res_m - ym)
        if er > st[_A_MAX_ERR]:
            st[_A_MAX_ERR] = er
        if abs(ym) > st[_A_MAX_Y]:
            st[_A_MAX_Y] = abs(ym)
        st[_A_N_RES] += fired
        if code >= dac_max or code <= dac_min:
            st[_A_N_SAT] += 1.0


@njit(cache=True)
def _stats_finish(st, ovf, diverged, summ):
    summ[0] = st[_A_MAX_E]
    summ[1] = st[_A_MAX_DAC]
    summ[2] = st[_A_MAX_ERR]
    summ[3] = math.sqrt(st[_A_SUM_E2] / st[_A_N_SS]) if st[_A_N_SS] > 0 else 0.0
    summ[4] = st[_A_N_RES]
    tot = 0
    for i in range(ovf.shape[0]):
        tot += ovf[i]
    summ[5] = tot
    summ[6] = st[_A_MAX_DAC_ALL]
    summ[7] = st[_A_N_SAT]
    summ[8] = diverged
    summ[9] = st[_A_MAX_Y]


@njit(cache=True)
def _record_sample(k, y, out_to_m, cnt, e, code, cmd, fired, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res):
    tr_y[k] = y * out_to_m
    tr_cnt[k] = cnt
    tr_e[k] = e
    tr_dac[k] = code
    tr_cmd[k] = cmd
    tr_res[k] = fired


@njit(cache=True)
def _sim_one(kind, regs, ops, coef, src, align, step_start, raw_idx, out_idx, flag_idx,
             fi, fc, fdac_round, err_min, err_max,
             phi1, gam1, phi2, gam2, cvec, dfeed, in_per_code, out_to_counts, out_to_m, inv_res, enc_round,
             dac_min, dac_max, feedback, ref, noise_m, dist, k_ss, res_m, glitches, windows,
             record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ):
    """One closed-loop simulation (module docstring for the timeline) with any controller: ``kind``
    0: fixed-point IR (generic interpreter), 1: float64 controller."""
    n = phi1.shape[0]
    x = np.zeros(n)
    xm = np.zeros(n)
    st = np.zeros(N_ACC)
    res = np.zeros((ops.shape[0], 2), dtype=np.int64)
    ovf = np.zeros(ops.shape[0], dtype=np.int64)
    nb = fi[0]
    fx = np.zeros(max(fi[1], 1))
    fxs = np.zeros(max(fi[2], 1))
    psign = np.zeros(max(nb, 1), dtype=np.int64)
    preset = np.zeros(max(nb, 1), dtype=np.int64)
    tmp = np.zeros(max(fi[1], fi[2], 1) + 1)
    code_prev = 0.0
    if kind == 0:
        code_prev = float(regs[out_idx])
    diverged = 0.0
    enc_off = 0
    gp = 0
    wp = 0
    for k in range(ref.shape[0]):
        dk = dist[k]
        # ---- tick 0: sample the plant output and latch the encoder; the error in counts
        gp, enc_off = _glitches_at(glitches, gp, k, enc_off)
        y, cnt, finite = _latch(x, cvec, dfeed, code_prev, in_per_code, dk, out_to_counts, noise_m[k], inv_res,
                                enc_round, enc_off)
        if not finite:
            diverged = 1.0
            break
        e = _loop_error(ref[k], cnt, feedback)
        # ---- controller
        fired = 0
        if kind == 0:
            regs[raw_idx] = e
            controller_sample_nb(regs, res, ops, coef, src, align, step_start, ovf)
            cmd = float(regs[out_idx])
            for j in range(flag_idx.shape[0]):
                fired += regs[flag_idx[j]]
        else:
            ef = float(e)
            if ef > err_max:
                ef = err_max
            elif ef < err_min:
                ef = err_min
            uf, fired = _float_ctrl_step(ef, fi, fc, fx, fxs, psign, preset, tmp)
            if fdac_round == 1:
                uf = math.floor(uf + 0.5)
            if uf > dac_max:
                uf = dac_max
            elif uf < dac_min:
                uf = dac_min
            elif not (uf == uf):
                uf = 0.0
            cmd = uf
        # ---- tick L: the DAC puts out the new code (unless a DAC fault holds or forces it)
        wp, code = _dac_output(windows, wp, k, cmd, code_prev, dac_min, dac_max)
        # ---- plant: previous code on [0, L), new code on [L, N)
        _plant_step(x, xm, phi1, gam1, phi2, gam2, code_prev * in_per_code + dk, code * in_per_code + dk)
        _stats_sample(st, k, k_ss, e, code, y, ref[k], out_to_m, res_m, fired, dac_min, dac_max)
        if record == 1:
            _record_sample(k, y, out_to_m, cnt, e, code, cmd, fired, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res)
        code_prev = code
    _stats_finish(st, ovf, diverged, summ)


@njit(cache=True)
def _run_range(order, lo, hi, kinds, cidx, op_off, cf_off, ss_off, rg_off, ops_all, coef_all, src_all, align_all,
               ss_all, regs0_all, raw_idx, out_idx, fl_off, flag_all, fi_off, fi_all, fc_off, fc_all, fdac_round,
               err_min, err_max, phi1_all, gam1_all, phi2_all, gam2_all, cvec, dfeed, in_per_code, out_to_counts,
               out_to_m, inv_res, enc_round, dac_min, dac_max, feedback, sig_off, ref_all, noise_all, dist_all, k_ss,
               res_m, gl_off, gl_all, win_off, win_all, record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ):
    for i in range(lo, hi):
        _run_job(order[i], kinds, cidx, op_off, cf_off, ss_off, rg_off, ops_all, coef_all, src_all, align_all,
                 ss_all, regs0_all, raw_idx, out_idx, fl_off, flag_all, fi_off, fi_all, fc_off, fc_all, fdac_round,
                 err_min, err_max, phi1_all, gam1_all, phi2_all, gam2_all, cvec, dfeed, in_per_code, out_to_counts,
                 out_to_m, inv_res, enc_round, dac_min, dac_max, feedback, sig_off, ref_all, noise_all, dist_all, k_ss,
                 res_m, gl_off, gl_all, win_off, win_all, record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ)


@njit(cache=True)
def _run_job(s, kinds, cidx, op_off, cf_off, ss_off, rg_off, ops_all, coef_all, src_all, align_all,
             ss_all, regs0_all, raw_idx, out_idx, fl_off, flag_all, fi_off, fi_all, fc_off, fc_all, fdac_round,
             err_min, err_max, phi1_all, gam1_all, phi2_all, gam2_all, cvec, dfeed, in_per_code, out_to_counts,
             out_to_m, inv_res, enc_round, dac_min, dac_max, feedback, sig_off, ref_all, noise_all, dist_all, k_ss,
             res_m, gl_off, gl_all, win_off, win_all, record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ):
    c = cidx[s]
    regs = regs0_all[rg_off[c]:rg_off[c + 1]].copy()
    a, b = sig_off[s], sig_off[s + 1]
    ta, tb = (a, b) if record == 1 else (0, 0)
    _sim_one(kinds[c], regs, ops_all[op_off[c]:op_off[c + 1]], coef_all[cf_off[c]:cf_off[c + 1]],
             src_all[cf_off[c]:cf_off[c + 1]], align_all[cf_off[c]:cf_off[c + 1]], ss_all[ss_off[c]:ss_off[c + 1]],
             raw_idx[c], out_idx[c], flag_all[fl_off[c]:fl_off[c + 1]],
             fi_all[fi_off[c]:fi_off[c + 1]], fc_all[fc_off[c]:fc_off[c + 1]], fdac_round[c], err_min[c], err_max[c],
             phi1_all[c], gam1_all[c], phi2_all[c], gam2_all[c], cvec, dfeed, in_per_code, out_to_counts, out_to_m,
             inv_res, enc_round, dac_min, dac_max, feedback[s], ref_all[a:b], noise_all[a:b], dist_all[a:b], k_ss[s],
             res_m, gl_all[gl_off[s]:gl_off[s + 1]], win_all[win_off[s]:win_off[s + 1]], record, tr_y[ta:tb],
             tr_cnt[ta:tb], tr_e[ta:tb], tr_dac[ta:tb], tr_cmd[ta:tb], tr_res[ta:tb], summ[s])


@njit(parallel=True, cache=True)
def _run_parallel(order, kinds, cidx, op_off, cf_off, ss_off, rg_off, ops_all, coef_all, src_all, align_all,
                  ss_all, regs0_all, raw_idx, out_idx, fl_off, flag_all, fi_off, fi_all, fc_off, fc_all, fdac_round,
                  err_min, err_max, phi1_all, gam1_all, phi2_all, gam2_all, cvec, dfeed, in_per_code, out_to_counts,
                  out_to_m, inv_res, enc_round, dac_min, dac_max, feedback, sig_off, ref_all, noise_all, dist_all,
                  k_ss, res_m, gl_off, gl_all, win_off, win_all, record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res,
                  summ):
    for i in prange(order.shape[0]):
        _run_job(order[i], kinds, cidx, op_off, cf_off, ss_off, rg_off, ops_all, coef_all, src_all, align_all,
                 ss_all, regs0_all, raw_idx, out_idx, fl_off, flag_all, fi_off, fi_all, fc_off, fc_all, fdac_round,
                 err_min, err_max, phi1_all, gam1_all, phi2_all, gam2_all, cvec, dfeed, in_per_code, out_to_counts,
                 out_to_m, inv_res, enc_round, dac_min, dac_max, feedback, sig_off, ref_all, noise_all, dist_all,
                 k_ss, res_m, gl_off, gl_all, win_off, win_all, record, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res,
                 summ)


# ---------------------------------------------------------------------------------------------
# Python API
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    """One simulation: a controller (fixed IR or float) in the loop with a scenario.
    ``feedback=False`` opens the loop (the error input is the reference itself)."""

    controller: Controllerish
    scenario: Scenario
    feedback: bool = True
    tag: tuple = ()


@dataclass
class Trace:
    """Full time series of one simulation (loop period k at ``t_s[k] = k T``)."""

    t_s: np.ndarray
    ref_counts: np.ndarray
    position_m: np.ndarray      # y(kT) in metres (before noise)
    counts: np.ndarray          # latched encoder count
    error_counts: np.ndarray    # e_k = ref - count
    dac: np.ndarray             # code the DAC put out at tick L of period k (int for fixed point)
    resets: np.ndarray          # resets fired in period k
    noise_m: np.ndarray
    dist_in: np.ndarray
    k_ss: int
    dac_command: np.ndarray | None = None   # code the controller wrote (== dac unless a DAC fault)


@dataclass
class BatchResult:
    jobs: tuple[Job, ...]
    summary: np.ndarray                 # (n_jobs, N_SUMMARY)
    traces: list[Trace] | None
    wall_s: float = 0.0
    samples: int = 0

    def field(self, name: str) -> np.ndarray:
        if name not in _F:
            raise SpecError("summary field", f"unknown {name!r}", ", ".join(SUMMARY_FIELDS))
        return self.summary[:, _F[name]]

    def row(self, i: int) -> dict[str, float]:
        return {k: float(self.summary[i, j]) for k, j in _F.items()}


@functools.lru_cache(maxsize=64)
def _split_zoh(plant: PlantSpec, period_s: float, split_s: float) -> SplitZoh:
    return SplitZoh.from_plant(plant, period_s, split_s)


def _controller_arrays(ctrls, cfg: LoopConfig):
    """Concatenate every distinct controller into the kernel's flat arrays."""
    kinds, op_off, cf_off, ss_off, rg_off, fl_off, fi_off, fc_off = [], [0], [0], [0], [0], [0], [0], [0]
    ops_l, coef_l, src_l, align_l, ss_l, regs_l, flag_l, fi_l, fc_l = [], [], [], [], [], [], [], [], []
    raw_idx, out_idx, fdac, emin, emax, phis = [], [], [], [], [], []
    from resetfx.emulation.emulate import N_COLS
    for c in ctrls:
        if isinstance(c, ControllerIR):
            f = flatten(c)
            kinds.append(0)
            ops_l.append(f.ops)
            coef_l.append(f.coef)
            src_l.append(f.src)
            align_l.append(f.align)
            ss_l.append(f.step_start)
            regs_l.append(initial_registers(c))
            flag_l.append(f.flag_idx)
            raw_idx.append(f.raw_input)
            out_idx.append(f.output)
            fi_l.append(np.array([0, 0, 0], dtype=np.int64))
            fc_l.append(np.zeros(0))
            fdac.append(1)
            e = c.reg("e").fmt if "e" in c._index else c.reg(c.raw_input).fmt
            emin.append(float(e.min_int))
            emax.append(float(e.max_int))
            lat = c.latency_cycles
        else:
            fi, fc = _flatten_float(c.dc, c.zero_test, c.zeno_guard)
            kinds.append(1)
            ops_l.append(np.zeros((0, N_COLS), dtype=np.int64))
            coef_l.append(np.zeros(0, dtype=np.int64))
            src_l.append(np.zeros(0, dtype=np.int64))
            align_l.append(np.zeros(0, dtype=np.int64))
            ss_l.append(np.zeros(1, dtype=np.int64))
            regs_l.append(np.zeros(1, dtype=np.int64))
            flag_l.append(np.zeros(0, dtype=np.int64))
            raw_idx.append(0)
            out_idx.append(0)
            fi_l.append(fi)
            fc_l.append(fc)
            fdac.append(1 if c.dac_rounding == "half_up" else 0)
            emin.append(-float(1 << (c.input_bits - 1)))
            emax.append(float((1 << (c.input_bits - 1)) - 1))
            lat = c.latency_cycles
        lat = cfg.latency_ticks if cfg.latency_ticks is not None else lat
        if not (0 <= lat < cfg.ticks_per_period):
            raise SpecError("loop.latency_ticks", f"controller latency {lat} ticks does not fit the period",
                            f"0..{cfg.ticks_per_period - 1}")
        phis.append(_split_zoh(cfg.plant, cfg.period_s, cfg.split_s(lat)))
        for lst, off, arr in ((ops_l, op_off, ops_l[-1]), (coef_l, cf_off, coef_l[-1]), (ss_l, ss_off, ss_l[-1]),
                              (regs_l, rg_off, regs_l[-1]), (flag_l, fl_off, flag_l[-1]), (fi_l, fi_off, fi_l[-1]),
                              (fc_l, fc_off, fc_l[-1])):
            off.append(off[-1] + arr.shape[0])
    cat = lambda lst, dt, shape=None: (np.concatenate(lst).astype(dt) if lst else np.zeros(0, dt))
    arrays = dict(
        kinds=np.array(kinds, dtype=np.int64),
        op_off=np.array(op_off, dtype=np.int64), cf_off=np.array(cf_off, dtype=np.int64),
        ss_off=np.array(ss_off, dtype=np.int64), rg_off=np.array(rg_off, dtype=np.int64),
        ops_all=np.ascontiguousarray(np.concatenate(ops_l).astype(np.int64).reshape(-1, N_COLS)),
        coef_all=cat(coef_l, np.int64), src_all=cat(src_l, np.int64), align_all=cat(align_l, np.int64),
        ss_all=cat(ss_l, np.int64), regs0_all=cat(regs_l, np.int64),
        raw_idx=np.array(raw_idx, dtype=np.int64), out_idx=np.array(out_idx, dtype=np.int64),
        fl_off=np.array(fl_off, dtype=np.int64), flag_all=cat(flag_l, np.int64),
        fi_off=np.array(fi_off, dtype=np.int64), fi_all=cat(fi_l, np.int64),
        fc_off=np.array(fc_off, dtype=np.int64), fc_all=cat(fc_l, np.float64),
        fdac_round=np.array(fdac, dtype=np.int64), err_min=np.array(emin), err_max=np.array(emax),
        phi1_all=np.ascontiguousarray(np.stack([p.phi1 for p in phis])),
        gam1_all=np.ascontiguousarray(np.stack([p.gam1 for p in phis])),
        phi2_all=np.ascontiguousarray(np.stack([p.phi2 for p in phis])),
        gam2_all=np.ascontiguousarray(np.stack([p.gam2 for p in phis])),
        cvec=np.ascontiguousarray(phis[0].c), dfeed=float(phis[0].d),
    )
    return arrays


#: ``run_batch(fast="auto")`` compiles the specialised kernel of an IR (about 2-3 s, once per
#: machine: it is cached on disk) when one batch simulates at least this many samples with it
#: (about 0.2 s of generic kernel time); an IR whose kernel is already compiled in this process or
#: cached on disk always uses it.  Call :func:`resetfx.emulation.emulate.fast_kernel` to compile ahead.
FAST_MIN_SAMPLES = 1_000_000
#: Environment variable overriding ``fast``: ``0``/``off`` generic kernel only, ``1``/``on``
#: specialised kernels always (compiling as needed).
FAST_ENV = "RESETFX_FAST_KERNEL"


def _fast_mode(fast) -> str:
    env = os.environ.get(FAST_ENV, "").strip().lower()
    if env in ("0", "false", "no", "off"):
        return "off"
    if env in ("1", "true", "yes", "on"):
        return "on"
    if fast is True:
        return "on"
    if fast is False:
        return "off"
    if fast == "auto":
        return "auto"
    raise SpecError("fast", f"unknown value {fast!r}", "True, False, 'auto'")


def run_batch(jobs: Sequence[Job], cfg: LoopConfig = LoopConfig(), record: bool = False, parallel: bool = True,
              signals: Sequence[Signals] | None = None, fast: bool | str = "auto") -> BatchResult:
    """Run many closed-loop simulations in compiled code, over all cores when ``parallel``.

    Fixed-point controllers run in the kernel specialised for their IR (the closed loop with the
    controller's schedule inlined, :func:`resetfx.emulation.emulate.fast_kernel`; jobs spread over threads)
    when ``fast`` is True, or with ``"auto"`` when it is already compiled or the batch is long
    enough to pay for compiling it (:data:`FAST_MIN_SAMPLES`); every other job runs in the generic
    kernel (``prange`` over jobs).  Both kernels are bit-identical.

    Results do not depend on ``parallel``, ``fast`` or the order of ``jobs``: every job is a
    deterministic function of its controller, scenario (seed, faults) and ``cfg``.  ``signals``
    lets a caller supply the reference/noise/disturbance arrays instead of :func:`make_signals`.
    """
    import time
    if not isinstance(cfg, LoopConfig):
        raise SpecError("loop", f"expected a LoopConfig, got {type(cfg).__name__}", "a LoopConfig")
    mode = _fast_mode(fast)
    jobs = tuple(jobs)
    if not jobs:
        return BatchResult(jobs, np.zeros((0, N_SUMMARY)), [] if record else None)
    ctrls, index, cidx = [], {}, []
    for j in jobs:
        if not isinstance(j, Job):
            raise SpecError("jobs", f"expected Job, got {type(j).__name__}", "resetfx.emulation.loop.Job")
        c = _as_controller(j.controller)
        key = id(j.controller)
        if key not in index:
            index[key] = len(ctrls)
            ctrls.append(c)
        cidx.append(index[key])
    arr = _controller_arrays(ctrls, cfg)
    if signals is None:
        # the batch's arrays are estimated (and refused over the budget) before any is made
        total_n = sum(j.scenario.n_samples(cfg.rate_hz) for j in jobs)
        budget.check_memory("loop.rate_hz", budget.loop_batch_bytes(total_n, record),
                            f"a batch of {len(jobs)} closed-loop runs ({total_n} samples)",
                            "fewer or shorter runs per batch, or a lower loop.rate_hz")
        signals = [make_signals(j.scenario, cfg) for j in jobs]
    elif len(signals) != len(jobs):
        raise SpecError("signals", f"{len(signals)} signal sets for {len(jobs)} jobs", "one per job")
    lens = np.array([s.ref_counts.shape[0] for s in signals], dtype=np.int64)
    # fault tables, one pair per job
    gl_l, win_l = [], []
    for j, s in zip(jobs, signals):
        f = j.scenario.faults if isinstance(j.scenario, Scenario) else None
        g, w = f.kernel_tables(s.ref_counts.shape[0]) if f else (np.zeros((0, 2), np.int64), np.zeros((0, 3), np.int64))
        gl_l.append(g)
        win_l.append(w)
    gl_off = np.concatenate([[0], np.cumsum([g.shape[0] for g in gl_l])]).astype(np.int64)
    win_off = np.concatenate([[0], np.cumsum([w.shape[0] for w in win_l])]).astype(np.int64)
    gl_all = np.ascontiguousarray(np.concatenate(gl_l).astype(np.int64).reshape(-1, 2))
    win_all = np.ascontiguousarray(np.concatenate(win_l).astype(np.int64).reshape(-1, 3))
    sig_off = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
    ref_all = np.concatenate([s.ref_counts for s in signals]).astype(np.int64)
    noise_all = np.concatenate([s.noise_m for s in signals]).astype(np.float64)
    dist_all = np.concatenate([s.dist_in for s in signals]).astype(np.float64)
    k_ss = np.array([s.k_ss for s in signals], dtype=np.int64)
    feedback = np.array([1 if j.feedback else 0 for j in jobs], dtype=np.int64)
    total = int(sig_off[-1])
    tn = total if record else 0
    tr_y, tr_cnt, tr_e = np.zeros(tn), np.zeros(tn, dtype=np.int64), np.zeros(tn, dtype=np.int64)
    tr_dac, tr_cmd, tr_res = np.zeros(tn), np.zeros(tn), np.zeros(tn, dtype=np.int64)
    summ = np.zeros((len(jobs), N_SUMMARY))
    plant = cfg.plant
    res_m = cfg.encoder_resolution_m
    out_m = plant.metres_per_output()
    out_to_counts = plant.output_to_counts(res_m)
    in_per_code = plant.input_per_code(cfg.dac_lsb_v)
    enc_round = 1 if cfg.encoder_rounding == "round" else 0
    cidx_arr = np.array(cidx, dtype=np.int64)
    order = np.argsort(-lens, kind="stable").astype(np.int64)     # longest first: good load balance

    # which IR controllers run in their specialised kernel
    kernels: dict[int, emulate.FastKernel] = {}
    if mode != "off":
        per_ctrl = np.bincount(cidx_arr, weights=lens, minlength=len(ctrls))
        for ci, c in enumerate(ctrls):
            if isinstance(c, ControllerIR) and (mode == "on" or per_ctrl[ci] >= FAST_MIN_SAMPLES
                                                or emulate.fast_kernel_available(c, "sim")):
                fk = emulate.fast_kernel(c)
                if fk is not None:
                    kernels[ci] = fk
    is_fast = np.array([cidx[s] in kernels for s in range(len(jobs))], dtype=bool)
    order_g = order[~is_fast[order]]
    order_f = order[is_fast[order]]

    t0 = time.perf_counter()
    if order_g.shape[0]:
        common = (arr["kinds"], cidx_arr, arr["op_off"], arr["cf_off"], arr["ss_off"], arr["rg_off"], arr["ops_all"],
                  arr["coef_all"], arr["src_all"], arr["align_all"], arr["ss_all"], arr["regs0_all"], arr["raw_idx"],
                  arr["out_idx"], arr["fl_off"], arr["flag_all"], arr["fi_off"], arr["fi_all"], arr["fc_off"],
                  arr["fc_all"], arr["fdac_round"], arr["err_min"], arr["err_max"], arr["phi1_all"], arr["gam1_all"],
                  arr["phi2_all"], arr["gam2_all"], arr["cvec"], arr["dfeed"], in_per_code, out_to_counts, out_m,
                  1.0 / res_m, enc_round, float(cfg.dac_min), float(cfg.dac_max), feedback, sig_off, ref_all,
                  noise_all, dist_all, k_ss, res_m, gl_off, gl_all, win_off, win_all, 1 if record else 0,
                  tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res, summ)
        if parallel and order_g.shape[0] > 1:
            old = numba.get_parallel_chunksize()
            numba.set_parallel_chunksize(1)
            try:
                _run_parallel(order_g, *common)
            finally:
                numba.set_parallel_chunksize(old)
        else:
            _run_range(order_g, 0, order_g.shape[0], *common)
    if order_f.shape[0]:
        rg_off, regs0 = arr["rg_off"], arr["regs0_all"]
        inv_res, dmin, dmax, rec = 1.0 / res_m, float(cfg.dac_min), float(cfg.dac_max), 1 if record else 0

        def one(s):
            c = cidx[s]
            a, b = sig_off[s], sig_off[s + 1]
            ta, tb = (a, b) if record else (0, 0)
            kernels[c].sim(regs0[rg_off[c]:rg_off[c + 1]].copy(), arr["phi1_all"][c], arr["gam1_all"][c],
                           arr["phi2_all"][c], arr["gam2_all"][c], arr["cvec"], arr["dfeed"], in_per_code,
                           out_to_counts, out_m, inv_res, enc_round, dmin, dmax, feedback[s], ref_all[a:b],
                           noise_all[a:b], dist_all[a:b], k_ss[s], res_m, gl_all[gl_off[s]:gl_off[s + 1]],
                           win_all[win_off[s]:win_off[s + 1]], rec, tr_y[ta:tb], tr_cnt[ta:tb], tr_e[ta:tb],
                           tr_dac[ta:tb], tr_cmd[ta:tb], tr_res[ta:tb], summ[s])

        n_threads = numba.get_num_threads() if parallel else 1
        if n_threads > 1 and order_f.shape[0] > 1:
            # the kernels release the GIL: one Python thread per core, jobs longest first
            from concurrent.futures import ThreadPoolExecutor
            with ThreadPoolExecutor(max_workers=min(n_threads, order_f.shape[0])) as pool:
                for _ in pool.map(one, order_f.tolist()):
                    pass
        else:
            for s in order_f.tolist():
                one(s)
        for fk in kernels.values():
            emulate.mark_compiled(fk, "sim")
    wall = time.perf_counter() - t0
    traces = None
    if record:
        traces = []
        fs = cfg.rate_hz
        for i, s in enumerate(signals):
            a, b = sig_off[i], sig_off[i + 1]
            dac, cmd = tr_dac[a:b].copy(), tr_cmd[a:b].copy()
            if isinstance(ctrls[cidx[i]], ControllerIR) or ctrls[cidx[i]].dac_rounding == "half_up":
                dac, cmd = dac.astype(np.int64), cmd.astype(np.int64)
            traces.append(Trace(np.arange(b - a) / fs, s.ref_counts, tr_y[a:b].copy(), tr_cnt[a:b].copy(),
                                tr_e[a:b].copy(), dac, tr_res[a:b].copy(), s.noise_m, s.dist_in, s.k_ss, cmd))
    return BatchResult(jobs, summ, traces, wall, total)


@dataclass
class LoopResult:
    summary: dict[str, float]
    trace: Trace | None
    scenario: Scenario


def simulate(controller: Controllerish, cfg: LoopConfig = LoopConfig(), scenario: Scenario = Scenario(),
             record: bool = False, feedback: bool = True, fast: bool | str = "auto") -> LoopResult:
    """One closed-loop simulation (single thread).  See :func:`run_batch` for many (and ``fast``)."""
    br = run_batch([Job(controller, scenario, feedback)], cfg, record=record, parallel=False, fast=fast)
    return LoopResult(br.row(0), br.traces[0] if record else None, scenario)


def prepare_fast_kernels(controllers: Sequence[ControllerIR], cfg: LoopConfig = LoopConfig()) -> int:
    """Compile (or load from the on-disk cache) the specialised closed-loop kernels of
    ``controllers`` ahead of time, so that later :func:`run_batch` calls use them whatever their
    size (``fast="auto"``) and no compile lands inside a timed run.  Returns how many are ready."""
    n = 0
    for c in controllers:
        if isinstance(c, ControllerIR):
            sc = Scenario(reference="zero", duration_s=2.0 / cfg.rate_hz, t_ss_s=0.0)
            run_batch([Job(c, sc)], cfg, parallel=False, fast=True)
            n += int(emulate.fast_kernel_available(c, "sim"))
    return n


def discrete_loop_gain(controller_dc: DiscreteController, cfg: LoopConfig, freq_hz, latency_ticks: int) -> np.ndarray:
    """L(e^{jwT}) of a *linear* discrete controller in this loop, in counts -> codes -> counts:
    C(z) (all blocks in series, resets ignored) times the exact sampled plant with the sub-sample
    DAC update (:meth:`resetfx.model.plant.SplitZoh.freq_response`), converted to counts and codes."""
    w = 2 * np.pi * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    c = np.ones(w.shape, dtype=complex)
    for b in controller_dc.blocks:
        c = c * b.ss.freq_response(w)
    pz = SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(latency_ticks)).freq_response(w)
    out_to_counts = cfg.plant.output_to_counts(cfg.encoder_resolution_m)
    return c * pz * cfg.plant.input_per_code(cfg.dac_lsb_v) * out_to_counts


# ---------------------------------------------------------------------------------------------
# Adapters for resetfx.flow.spec (the TOML design spec)
# ---------------------------------------------------------------------------------------------

def loop_config_from_spec(spec) -> LoopConfig:
    """The loop hardware of a :class:`resetfx.flow.spec.Spec` (plant units, clock, encoder, DAC).

    The spec's ``counts`` output unit means counts of its own encoder, so the plant's
    ``counts_resolution_m`` is set to the spec's sensor resolution.
    """
    p, lc = spec.plant, spec.loop
    plant = PlantSpec(tuple(p.num), tuple(p.den), p.input_unit, p.output_unit,
                      counts_resolution_m=lc.encoder_resolution_m)
    return LoopConfig(plant=plant, clock_hz=lc.clock_hz, rate_hz=lc.rate_hz, encoder_resolution_m=lc.encoder_resolution_m,
                      encoder_rounding=lc.encoder_quantiser, dac_bits=lc.dac_bits, dac_lsb_v=lc.dac_lsb_v)


def closed_loop_error_trace(spec, ir: ControllerIR, n: int = 40_000, seed: int = 0, freq_hz: float = 10.0,
                            amplitude_counts: float = 100.0, noise_level: float = 0.01,
                            disturbance_level: float = 0.1) -> np.ndarray:
    """Error counts the controller sees in a closed-loop run of ``n`` samples (a sine reference with
    noise and disturbance: many zero crossings, hence many resets): test vectors for verification.

    Returns an int64 array of length ``n``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise SpecError("closed_loop.n", f"must be a positive integer, got {n!r}", ">= 1")
    cfg = loop_config_from_spec(spec)
    sc = Scenario(amplitude_m=amplitude_counts * cfg.encoder_resolution_m, freq_hz=freq_hz, noise_level=noise_level,
                  disturbance_level=disturbance_level, seed=seed, duration_s=n / cfg.rate_hz, t_ss_s=0.0)
    tr = simulate(ir, cfg, sc, record=True).trace
    e = tr.error_counts[:n]
    if e.shape[0] < n:
        e = np.concatenate([e, np.zeros(n - e.shape[0], dtype=np.int64)])
    return e.astype(np.int64)

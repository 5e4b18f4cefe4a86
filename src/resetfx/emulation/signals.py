"""The signals of one closed-loop experiment: reference, measurement noise and disturbance.

Owns :class:`Signals` and :func:`make_signals`, which turns a :class:`resetfx.emulation.config.Scenario`
into arrays (all deterministic functions of :attr:`Scenario.seed`, via ``numpy.random.Generator``):

* reference: ``ref_counts[k] = round(r(kT) / resolution)`` for a sine ``r = A sin(2 pi f t + phase)``,
  a step of height ``A`` or user samples ``Scenario.reference_m`` (the FPGA's reference generator
  works in encoder counts);
* measurement noise (paper Fig. 6, ``n``, added to the measured position): white,
  one independent value per loop period, ``uniform`` on ``[-level * A, level * A]`` (default: the
  paper gives noise as an amplitude) or ``gaussian`` with standard deviation ``level * A``;
  ``Scenario.noise_m`` gives the amplitude in metres instead;
* disturbance (Fig. 6, ``d``, summed between C(z) and the plant, i.e. at the
  plant input, in plant-input units): band-limited white noise, flat spectrum on
  ``disturbance_band_hz`` (0.5-30 Hz, "floor vibration"), made by zeroing the FFT of white noise
  outside the band.  It is scaled so that its open-loop effect on the position, ``P * d`` (periodic
  steady state, computed in the frequency domain), peaks at ``disturbance_level * A`` (10 %:
  "can cause 10 % positioning deviation").  It is held constant over each loop period.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.model.plant import PlantSpec


@dataclass(frozen=True)
class Signals:
    """The arrays of one run, one value per loop sample, and where its steady state starts."""

    ref_counts: np.ndarray     # int64
    noise_m: np.ndarray        # float64, metres
    dist_in: np.ndarray        # float64, plant-input units
    k_ss: int


_DIST_CACHE: dict = {}
_DIST_CACHE_BYTES = 256 << 20
#: The plant-independent signals (reference counts, measurement noise, the disturbance's white noise
#: spectrum) by what makes them: a calibration runs the same scenarios on many plants, a sweep the
#: same noise on many IRs.  Read-only arrays, bounded like the disturbance cache.
_PART_CACHE: dict = {}


def _kept(key, make):
    """``make()``'s read-only array(s), from :data:`_PART_CACHE` when ``key`` was made before."""
    hit = _PART_CACHE.get(key)
    if hit is not None:
        return hit
    out = make()
    for a in (out if isinstance(out, tuple) else (out,)):
        if isinstance(a, np.ndarray):
            a.setflags(write=False)
    size = sum(a.nbytes for a in (out if isinstance(out, tuple) else (out,)) if isinstance(a, np.ndarray))
    if len(_PART_CACHE) > 512 or sum(_nbytes(v) for v in _PART_CACHE.values()) + size > _DIST_CACHE_BYTES:
        _PART_CACHE.clear()
    _PART_CACHE[key] = out
    return out


def _nbytes(v) -> int:
    return sum(a.nbytes for a in (v if isinstance(v, tuple) else (v,)) if isinstance(a, np.ndarray))


def _bandlimited(seed_seq, n: int, fs: float, band, plant: PlantSpec, target_dev_m: float) -> np.ndarray:
    """Band-limited white disturbance (flat in ``band``) scaled so that max|P * d| = target (metres).

    Made on an FFT-friendly length ``m >= n`` (periodic steady state over ``m`` samples) and cut to
    ``n``; the scale uses the first ``n`` samples.  Cached: sequences and noise levels sharing a
    seed and duration get the same (read-only) disturbance without recomputing it.
    """
    if target_dev_m <= 0.0 or n < 4:
        return np.zeros(n)
    key = (seed_seq.entropy, tuple(seed_seq.spawn_key), n, fs, tuple(band), plant, target_dev_m)
    hit = _DIST_CACHE.get(key)
    if hit is not None:
        return hit
    from scipy.fft import irfft, next_fast_len, rfft, rfftfreq
    m = next_fast_len(n, real=True)

    def white():
        rng = np.random.default_rng(seed_seq)
        spec = rfft(rng.standard_normal(m))
        f = rfftfreq(m, 1.0 / fs)
        mask = (f >= band[0]) & (f <= band[1])
        if not np.any(mask):             # run too short for the band: use the nearest bin
            mask[np.argmin(np.abs(f[1:] - band[0])) + 1] = True
        spec = np.where(mask, spec, 0.0)
        return spec, f, mask, irfft(spec, m)[:n]
    spec, f, mask, d = _kept(("white",) + key[:5], white)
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
    """Reference counts, measurement noise and disturbance of one scenario (vectorised numpy).

    Parameters
    ----------
    sc : Scenario
        The experiment (reference, noise, disturbance, seed, timing).
    cfg : LoopConfig
        The loop hardware (rate, encoder resolution, plant).

    Returns
    -------
    Signals
        ``sc.n_samples(cfg.rate_hz)`` samples of each signal and the first steady-state sample.
    """
    fs = cfg.rate_hz
    n = sc.n_samples(fs)
    k_ss = int(math.ceil(sc.steady_state_s * fs - 1e-9))
    t = np.arange(n) / fs
    res = cfg.encoder_resolution_m
    if sc.reference == "sine":
        r_m = None
        ref_counts = _kept(("sine", sc.amplitude_m, sc.freq_hz, sc.phase_rad, n, fs, res), lambda: np.floor(
            sc.amplitude_m * np.sin(2 * np.pi * sc.freq_hz * t + sc.phase_rad) / res + 0.5).astype(np.int64))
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
    if r_m is not None:
        ref_counts = np.floor(r_m / res + 0.5).astype(np.int64)
    ss_noise, ss_dist = np.random.SeedSequence(int(sc.seed)).spawn(2)
    a = sc.noise_amplitude_m

    def measurement_noise():
        rng_noise = np.random.default_rng(ss_noise)
        if sc.noise_model == "gaussian":
            return rng_noise.standard_normal(n) * a
        return rng_noise.uniform(-a, a, n)
    noise = _kept(("noise", int(sc.seed), sc.noise_model, a, n), measurement_noise) if a > 0.0 else np.zeros(n)
    dist = _bandlimited(ss_dist, n, fs, sc.disturbance_band_hz, cfg.plant, sc.disturbance_level * sc.amplitude_m)
    if sc.noise_at == "plant_input" and a > 0.0:
        # the plant's gain as users read it: DC, or |P| at gain_ref_hz for an integrating plant
        m_per_input = abs(cfg.plant.reference_gain()) * cfg.plant.metres_per_output()
        if not (math.isfinite(m_per_input) and m_per_input > 0):
            raise SpecError("scenario.noise_at", f"plant-input noise needs a finite, non-zero plant gain at "
                            f"{cfg.plant.gain_ref_freq_hz():g} Hz", "sensor, or a plant.gain_ref_hz where |P| > 0")
        dist = dist + noise / m_per_input
        noise = np.zeros(n)
    return Signals(ref_counts, noise, dist, k_ss)

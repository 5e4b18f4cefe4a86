"""The bridge from a design spec to the loop emulator: the emulator never reads a spec.

Owns :func:`loop_config_from_spec` (the spec's plant, loop, sensor and actuator sections as the
emulator's :class:`resetfx.emulation.config.LoopConfig`) and :func:`closed_loop_error_trace` (error
counts from a closed-loop run on the spec's stage: test vectors for verification).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from resetfx.core.errors import SpecError
from resetfx.emulation.batch import simulate
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.flow.spec import Spec


def loop_config_from_spec(spec: Spec) -> LoopConfig:
    """The loop hardware of a spec (plant units, clock, encoder, DAC).

    The spec's ``counts`` output unit means counts of its own encoder, so the plant's
    ``counts_resolution_m`` is set to the spec's sensor resolution.

    Parameters
    ----------
    spec : Spec
        A parsed design spec.

    Returns
    -------
    LoopConfig
        The loop with the controller's own latency (``latency_ticks`` None).
    """
    p, lc = spec.plant, spec.loop
    plant = replace(p, counts_resolution_m=lc.encoder_resolution_m)
    return LoopConfig(plant=plant, clock_hz=lc.clock_hz, rate_hz=lc.rate_hz, encoder_resolution_m=lc.encoder_resolution_m,
                      encoder_rounding=lc.encoder_quantiser, dac_bits=lc.dac_bits, dac_lsb_v=lc.dac_lsb_v)


def closed_loop_error_trace(spec: Spec, ir: ControllerIR, n: int = 40_000, seed: int = 0, freq_hz: float = 10.0,
                            amplitude_counts: float = 100.0, noise_level: float = 0.01,
                            disturbance_level: float = 0.1) -> np.ndarray:
    """Error counts the controller sees in a closed-loop run of ``n`` samples (a sine reference with
    noise and disturbance: many zero crossings, hence many resets): test vectors for verification.

    Parameters
    ----------
    spec : Spec
        The design spec (its loop hardware, :func:`loop_config_from_spec`).
    ir : ControllerIR
        The controller in the loop.
    n : int
        Samples.
    seed : int
        Seed of the noise and disturbance.
    freq_hz : float
        Reference frequency, Hz.
    amplitude_counts : float
        Reference amplitude, encoder counts.
    noise_level, disturbance_level : float
        Fractions of the amplitude (:class:`resetfx.emulation.config.Scenario`).

    Returns
    -------
    numpy.ndarray
        int64 error counts, length ``n``.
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

"""The linear loop gain of a discrete controller in the emulated loop, in the frequency domain.

Owns :func:`discrete_loop_gain`: the open-loop transfer L(e^{jwT}) the time-domain emulator
(:mod:`resetfx.emulation.batch`) should reproduce for a linear controller, used to check the
emulated sensitivity against the linear theory.
"""
from __future__ import annotations

import numpy as np

from resetfx.emulation.config import LoopConfig
from resetfx.model.discretise import DiscreteController
from resetfx.model.plant import SplitZoh


def discrete_loop_gain(controller_dc: DiscreteController, cfg: LoopConfig, freq_hz, latency_ticks: int) -> np.ndarray:
    """L(e^{jwT}) of a *linear* discrete controller in this loop, in counts -> codes -> counts:
    C(z) (all blocks in series, resets ignored) times the exact sampled plant with the sub-sample
    DAC update (:meth:`resetfx.model.plant.SplitZoh.freq_response`), converted to counts and codes.

    Parameters
    ----------
    controller_dc : DiscreteController
        The controller (its reset elements are taken as their linear base systems).
    cfg : LoopConfig
        The loop (plant, period, encoder resolution, DAC LSB).
    freq_hz : float or array_like
        Frequencies in Hz.
    latency_ticks : int
        Tick of the DAC write within the period.

    Returns
    -------
    numpy.ndarray
        Complex loop gain (counts per count), one value per frequency.
    """
    w = 2 * np.pi * np.atleast_1d(np.asarray(freq_hz, dtype=float))
    c = np.ones(w.shape, dtype=complex)
    for b in controller_dc.blocks:
        c = c * b.ss.freq_response(w)
    pz = SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(latency_ticks)).freq_response(w)
    out_to_counts = cfg.plant.output_to_counts(cfg.encoder_resolution_m)
    return c * pz * cfg.plant.input_per_code(cfg.dac_lsb_v) * out_to_counts

"""The emulator with an input delay and with integrating plants.

* both closed-loop kernels (generic and specialised) against a plain-Python loop that holds the last
  ``q + 2`` DAC codes and steps :class:`resetfx.model.plant.SplitZoh` (itself checked against a
  brute-force fine-step simulation in tests/model/test_plants.py), bit for bit, for a delay of 1.3
  periods on the paper's stage;
* a free mass in the loop of a gain + lead controller: no divergence, and plant-input noise is scaled
  by the plant's reference gain (|P| at ``gain_ref_hz``).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from resetfx.emulation import batch, emulate, signals
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.fixedpoint import quantise
from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.plant import PlantSpec, SplitZoh


def python_loop_delayed(ir, cfg: LoopConfig, sig: signals.Signals):
    z = SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(ir.latency_cycles))
    q = z.delay_periods
    regs = emulate.initial_registers(ir)
    x = np.zeros(z.order)
    hist = [0.0] * (q + 2)
    cnts, dacs = [], []
    for k in range(sig.ref_counts.shape[0]):
        u_old = hist[(k - q - 1) % (q + 2)]
        y = float(z.c @ x) + z.d * (u_old + sig.dist_in[k])
        cnt = int(math.floor(y + sig.noise_m[k] / cfg.encoder_resolution_m))
        e = int(sig.ref_counts[k]) - cnt
        code = float(emulate.run_controller(ir, np.array([e]), regs=regs).dac[0])
        hist[k % (q + 2)] = code
        x = z.step(x, u_old + sig.dist_in[k], hist[(k - q) % (q + 2)] + sig.dist_in[k])
        cnts.append(cnt)
        dacs.append(code)
    return np.array(cnts), np.array(dacs)


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "specialised"])
def test_delayed_loop_matches_python_loop_bit_for_bit(fast):
    dc = discretise.discretise(PiCgLpDesign(kp=20.0).controller(1), 20_000)
    ir = quantise.build_ir(dc, quantise.POLICIES["default"])
    cfg = LoopConfig(plant=PlantSpec(input_delay_s=1.3 / 20_000))
    assert SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(ir.latency_cycles)).delay_periods == 1
    sc = Scenario(amplitude_m=10e-6, freq_hz=50.0, noise_level=0.01, disturbance_level=0.1, seed=3,
                  duration_s=0.05, t_ss_s=0.0)
    sig = signals.make_signals(sc, cfg)
    tr = batch.simulate(ir, cfg, sc, record=True, fast=fast).trace
    cnt, dac = python_loop_delayed(ir, cfg, sig)
    np.testing.assert_array_equal(tr.counts, cnt)
    np.testing.assert_array_equal(tr.dac, dac)
    # and the delay changes the loop (the same run without it differs)
    tr0 = batch.simulate(ir, replace(cfg, plant=PlantSpec()), sc, record=True, fast=fast).trace
    assert not np.array_equal(tr0.dac, tr.dac)


def test_free_mass_plant_input_noise_uses_the_reference_gain():
    p = PlantSpec(num=(1.0,), den=(1.0, 0.0, 0.0), input_unit="V", output_unit="m", gain_ref_hz=50.0)
    cfg = LoopConfig(plant=p)
    sc = Scenario(reference="zero", noise_m=1e-6, noise_at="plant_input", noise_model="uniform", seed=1,
                  duration_s=0.01, t_ss_s=0.0)
    sig = signals.make_signals(sc, cfg)
    # noise of 1 um at the output is 1 um / |P(j 2 pi 50)| volts at the input
    assert np.max(np.abs(sig.dist_in)) == pytest.approx(1e-6 * (2 * math.pi * 50.0) ** 2, rel=1e-3)

"""Tests of resetfx.model.plant and resetfx.emulation.loop against independent truths.

* the exact sub-sample ZOH: the plant's response to a DAC step written at tick L matches the
  analytic continuous step response delayed by L clock ticks (scipy.signal.step);
* the fixed-point closed loop against a plain-Python loop written from the timeline in the
  module docstring (encoder latch, integer error, one IR sample per period via
  ``emulate.run_controller`` with carried registers, ``SplitZoh.step``): bit for bit;
* the float64 controller inside the kernel against ``discretise.FloatController``;
* with a very wide word-length policy, the fixed-point loop against the float64 discrete loop;
* a linear PI + lead design: measured pseudo-sensitivity against 1/|1 + L(e^{jwT})| of the exact
  discrete loop (controller x sampled plant with the sub-sample DAC update) within 1 %;
* batched and parallel runs against single runs: bit-identical (both kernels: generic and
  specialised per IR, see also tests/emulation/test_fast_kernel.py);
* configuration validation raises SpecError naming the field.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from resetfx.model import discretise
from resetfx.model.blocks import gain, lead, pi
from resetfx.model.controller import build_controller
from resetfx.model.paper import PAPER_PLANT_DEN, PiCgLpDesign
from resetfx.emulation import batch, emulate, float_controller, loop_blocks, loop_gain, signals
from resetfx.model.hardware import DAC_LSB_20V, DAC_LSB_NI9263
from resetfx.flow import loop_setup
from resetfx.fixedpoint import quantise
from resetfx.core.errors import SpecError
from resetfx.experiments.paper import PaperSetup
from resetfx.emulation.batch import Job
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.model.plant import PlantSpec, SplitZoh, encoder_counts, zoh_matrices

KP_100HZ = 43.482688248490035


@pytest.fixture(scope="module")
def setup():
    return PaperSetup()


def gain_ir(k: float = 1.0):
    c = build_controller({"gain": gain(k)}, ["gain"])
    return quantise.build_ir(discretise.discretise(c, 20_000), quantise.POLICIES["default"])


# ---------------------------------------------------------------------------------------------
# plant
# ---------------------------------------------------------------------------------------------

def test_zoh_matrices_zero_interval_is_identity():
    A = np.array([[0.0, 1.0], [-3.0, -0.5]])
    B = np.array([0.0, 2.0])
    phi, gam = zoh_matrices(A, B, 0.0)
    np.testing.assert_array_equal(phi, np.eye(2))
    np.testing.assert_array_equal(gam, np.zeros((2, 1)))


def test_split_zoh_composes_to_full_period():
    p = PlantSpec()
    z = SplitZoh.from_plant(p, 50e-6, 7 / 40e6)
    A, B, _, _ = p.ss().matrices()
    phi, gam = zoh_matrices(A, B, 50e-6)
    np.testing.assert_allclose(z.phi2 @ z.phi1, phi, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(z.phi2 @ z.gam1 + z.gam2, gam[:, 0], rtol=1e-12, atol=1e-18)


def second_order_step(t, a2, a1, a0):
    """Closed-form step response of 1/(a2 s^2 + a1 s + a0) (underdamped), 0 for t < 0."""
    wn = math.sqrt(a0 / a2)
    zeta = a1 / (2 * math.sqrt(a0 * a2))
    wd = wn * math.sqrt(1 - zeta ** 2)
    t = np.asarray(t, dtype=float)
    y = (1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))) / a0
    return np.where(t > 0, y, 0.0)


def test_closed_form_step_agrees_with_scipy():
    t = np.linspace(0, 0.05, 1001)
    _, s = signal.step(([1.0], list(PAPER_PLANT_DEN)), T=t)
    np.testing.assert_allclose(second_order_step(t, *PAPER_PLANT_DEN), s, rtol=0, atol=1e-6 * np.max(s))


@pytest.mark.parametrize("latency_ticks", [0, 3, 7, 1000, 1999])
def test_dac_step_at_tick_L_matches_delayed_continuous_step(latency_ticks):
    """Open loop (error input = reference counts), unit-gain controller: the code c appears at tick
    L of period 0, so y(kT) = c * s(kT - L / f_clk), s = the continuous step response of P."""
    cfg = LoopConfig(latency_ticks=latency_ticks)
    code = 1000
    sc = Scenario(reference="step", amplitude_m=code * 1e-7, duration_s=0.05, t_ss_s=0.0)
    tr = batch.simulate(gain_ir(), cfg, sc, record=True, feedback=False).trace
    assert np.all(tr.dac == code)
    tau = latency_ticks / cfg.clock_hz
    expected_m = code * second_order_step(tr.t_s - tau, *cfg.plant.den) * 1e-7   # 100 nm counts -> m
    scale = np.max(np.abs(expected_m))
    np.testing.assert_allclose(tr.position_m, expected_m, rtol=0, atol=1e-10 * scale)
    # the delay is visible in the first sample
    assert tr.position_m[0] == 0.0
    if latency_ticks > 0:
        undelayed = code * second_order_step(tr.t_s[1], *cfg.plant.den) * 1e-7
        assert tr.position_m[1] < undelayed * (1 - 0.5 * latency_ticks / 2000)


def test_split_zoh_freq_response_matches_simulated_sinusoid():
    """The discrete transfer P_d(z) (sub-sample update) against the loop kernel run open loop."""
    cfg = LoopConfig(latency_ticks=1500)
    f = 200.0
    amp = 3000
    sc = Scenario(amplitude_m=amp * 1e-7, freq_hz=f, duration_s=0.3, t_ss_s=0.2)
    tr = batch.simulate(gain_ir(), cfg, sc, record=True, feedback=False).trace
    k = np.arange(tr.t_s.size)
    w = 2 * np.pi * f
    pd = SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(1500)).freq_response(w)[0]
    sl = slice(tr.k_ss, None)
    y_counts = tr.position_m[sl] / 1e-7
    u = tr.dac[sl].astype(float)
    X = np.column_stack([np.sin(w * k[sl] / cfg.rate_hz), np.cos(w * k[sl] / cfg.rate_hz)])
    cu = np.linalg.lstsq(X, u, rcond=None)[0]
    cy = np.linalg.lstsq(X, y_counts, rcond=None)[0]
    h = complex(cy[0], cy[1]) / complex(cu[0], cu[1])   # phasor ratio (sin/cos coefficients)
    assert abs(abs(h) / abs(pd) - 1) < 2e-3
    assert abs(np.angle(h / pd)) < 2e-3


def test_units_conversions():
    p = PlantSpec(input_unit="V", output_unit="m")
    assert p.gain_to_counts_codes(KP_100HZ, DAC_LSB_20V) == pytest.approx(KP_100HZ * 1e-7 * 2 ** 16 / 20)
    q = PlantSpec()                                  # dac_code -> counts: the FPGA's own units
    assert q.gain_to_counts_codes(KP_100HZ, DAC_LSB_NI9263) == pytest.approx(KP_100HZ)
    assert PlantSpec(output_unit="um").gain_to_counts_codes(1.0, 1.0) == pytest.approx(0.1)
    assert q.output_to_counts(100e-9) == 1.0 and q.output_to_counts(1e-9) == pytest.approx(100.0)
    assert encoder_counts([-1e-9, 0.0, 149e-9, 151e-9], rounding="round").tolist() == [0, 0, 1, 2]
    assert encoder_counts([-1e-9, 0.0, 149e-9, 151e-9]).tolist() == [-1, 0, 1, 1]


# ---------------------------------------------------------------------------------------------
# the loop timeline, bit for bit, against a plain-Python loop
# ---------------------------------------------------------------------------------------------

def python_loop(ir, cfg: LoopConfig, sig: signals.Signals):
    """The closed loop written out per sample in Python (slow, obvious)."""
    z = SplitZoh.from_plant(cfg.plant, cfg.period_s, cfg.split_s(ir.latency_cycles))
    regs = emulate.initial_registers(ir)
    x = np.zeros(z.order)
    code_prev = 0
    out_pos, out_cnt, out_dac = [], [], []
    for k in range(sig.ref_counts.shape[0]):
        y = float(z.c @ x) + z.d * code_prev
        cnt = int(math.floor(y + sig.noise_m[k] / cfg.encoder_resolution_m))
        e = int(sig.ref_counts[k]) - cnt
        code = int(emulate.run_controller(ir, np.array([e]), regs=regs).dac[0])
        x = z.step(x, code_prev + sig.dist_in[k], code + sig.dist_in[k])
        out_pos.append(y * 1e-7)
        out_cnt.append(cnt)
        out_dac.append(code)
        code_prev = code
    return np.array(out_pos), np.array(out_cnt), np.array(out_dac)


@pytest.mark.parametrize("fast", [False, True], ids=["generic", "specialised"])
@pytest.mark.parametrize("sequence", [1, 2])
def test_fixed_loop_matches_python_loop_bit_for_bit(setup, sequence, fast):
    """Both closed-loop kernels: the generic one and the one specialised for the IR."""
    cfg = setup.cfg
    ir = setup.ir(sequence)
    sc = Scenario(amplitude_m=10e-6, freq_hz=50.0, noise_level=0.01, noise_model="uniform",
                  disturbance_level=0.1, seed=3, duration_s=0.06, t_ss_s=0.0)
    sig = signals.make_signals(sc, cfg)
    tr = batch.simulate(ir, cfg, sc, record=True, fast=fast).trace
    pos, cnt, dac = python_loop(ir, cfg, sig)
    np.testing.assert_array_equal(tr.counts, cnt)
    np.testing.assert_array_equal(tr.dac, dac)
    np.testing.assert_array_equal(tr.dac_command, dac)          # no DAC fault: written = put out
    np.testing.assert_allclose(tr.position_m, pos, rtol=1e-12, atol=1e-18)
    assert np.sum(tr.resets) > 5


def test_float_kernel_matches_floatcontroller(setup):
    """The kernel's float64 controller (open loop, unrounded DAC) against FloatController.run."""
    dc = setup.discrete(1, shaping=True)
    fc = float_controller.FloatLoopController(dc, dac_rounding="none", input_bits=16)
    sc = Scenario(amplitude_m=3e-6, freq_hz=7.0, duration_s=0.3, t_ss_s=0.0)
    tr = batch.simulate(fc, LoopConfig(), sc, record=True, feedback=False).trace
    ref, resets = discretise.FloatController(dc).run(tr.ref_counts.astype(float))
    np.testing.assert_allclose(tr.dac, np.clip(ref, -32768, 32767), rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(tr.resets, resets.sum(axis=1))
    assert resets.sum() >= 4


# ---------------------------------------------------------------------------------------------
# fixed point vs float64 with a very wide policy
# ---------------------------------------------------------------------------------------------
# The reset loop is sensitive to single-LSB events: with the real 100 nm encoder and 16-bit DAC, one
# DAC code rounded differently moves a count, which moves a reset instant, and the two trajectories
# separate (both valid).  Sample-by-sample agreement is therefore checked (a) on a harness loop with
# negligible quantisation (1 pm encoder counts, 0.1 mV DAC codes, P read as V -> 100 nm counts),
# and (b) at the controller level, replaying a hardware closed-loop error sequence; (c) on the
# hardware loop the statistics the paper reports must agree.

VERY_WIDE = replace(quantise.POLICIES["wide"], signal_bits=36, state_bits=36, coef_bits=26)
FINE_CFG = LoopConfig(plant=PlantSpec(input_unit="V", output_unit="counts"), encoder_resolution_m=1e-12,
                      dac_bits=31, dac_lsb_v=1e-4)


@pytest.mark.parametrize("sequence", [1, 2, 4])
def test_very_wide_policy_matches_float_closed_loop(sequence):
    st = PaperSetup(FINE_CFG, policy=replace(VERY_WIDE, input_bits=28, dac_bits=31))
    sc = Scenario(amplitude_m=10e-6, freq_hz=10.0, noise_level=0.01, noise_model="uniform",
                  disturbance_level=0.1, seed=0, duration_s=0.5, t_ss_s=0.25)
    br = batch.run_batch([Job(st.ir(sequence), sc), Job(st.float_controller(sequence), sc)], FINE_CFG, record=True)
    fx, fl = br.traces
    amp_counts = 10e-6 / 1e-12
    assert np.max(np.abs(fx.position_m - fl.position_m)) < 1e-4 * 10e-6
    assert np.max(np.abs(fx.counts - fl.counts)) < 1e-4 * amp_counts
    assert np.max(np.abs(fx.dac - fl.dac)) < 1e-4 * np.max(np.abs(fl.dac))
    np.testing.assert_array_equal(fx.resets, fl.resets)
    assert fx.resets.sum() > 50
    assert br.summary[0, loop_blocks.SUMMARY_INDEX["overflow_events"]] == 0 and br.summary[0, loop_blocks.SUMMARY_INDEX["dac_saturated"]] == 0
    assert br.summary[0, 0] == pytest.approx(br.summary[1, 0], rel=1e-4)


def test_controller_replay_of_hardware_loop_matches_float(setup):
    """Default policy on the real loop: the IR and the float controller fed the same closed-loop error
    sequence agree within the DAC rounding (and fire the same resets)."""
    for sequence in (1, 2, 3, 4):
        sc = Scenario(amplitude_m=10e-6, freq_hz=100.0, noise_level=0.01, disturbance_level=0.1, seed=4,
                      duration_s=0.3, t_ss_s=0.1)
        tr = batch.simulate(setup.ir(sequence), setup.cfg, sc, record=True).trace
        u, rs = discretise.FloatController(setup.discrete(sequence)).run(tr.error_counts.astype(float))
        assert np.max(np.abs(tr.dac - np.clip(u, -32768, 32767))) < 1.0
        np.testing.assert_array_equal(tr.resets, rs.sum(axis=1))


@pytest.mark.parametrize("sequence", [1, 3])
def test_hardware_loop_statistics_fixed_vs_float(setup, sequence):
    sc = Scenario(amplitude_m=10e-6, freq_hz=10.0, noise_level=0.01, noise_model="uniform", disturbance_level=0.1,
                  seed=1, settle_periods=3, measure_periods=5)
    br = batch.run_batch([Job(setup.ir(sequence), sc), Job(setup.float_controller(sequence), sc)], setup.cfg)
    F = loop_blocks.SUMMARY_INDEX
    assert br.summary[0, F["max_abs_e_counts"]] == pytest.approx(br.summary[1, F["max_abs_e_counts"]], rel=0.15)
    assert br.summary[0, F["max_abs_dac"]] == pytest.approx(br.summary[1, F["max_abs_dac"]], rel=0.15)


# ---------------------------------------------------------------------------------------------
# linear loop: measured sensitivity against the discrete loop gain
# ---------------------------------------------------------------------------------------------

def test_linear_design_sensitivity_matches_discrete_loop():
    cfg = LoopConfig(encoder_rounding="round")
    parts = {"lead": lead(25.0, 600.0), "lag": pi(1.0, 10.0)}
    c1 = build_controller(parts, ["lead", "lag"])
    wc = 2 * np.pi * 100.0
    kp = 1.0 / abs(c1.linear_equivalent().eval_s(1j * wc) * cfg.plant.ss().eval_s(1j * wc))
    parts["lag"] = pi(kp, 10.0)
    dc = discretise.discretise(build_controller(parts, ["lead", "lag"], "pi_lead"), cfg.rate_hz)
    ir = quantise.build_ir(dc, quantise.POLICIES["default"])
    freqs = np.array([10.0, 30.0, 100.0, 300.0])
    L = loop_gain.discrete_loop_gain(dc, cfg, freqs, ir.latency_cycles)
    S = 1.0 / np.abs(1.0 + L)
    Cz = np.ones(freqs.shape, dtype=complex)
    for b in dc.blocks:
        Cz = Cz * b.ss.freq_response(2 * np.pi * freqs)
    CS = np.abs(Cz) * S
    e_in = ir.reg("e").fmt.max_int
    jobs = []
    for f, s, cs in zip(freqs, S, CS):
        amp = min(600.0 / s, 20000.0 / cs, 0.6 * e_in / s, 6000.0)      # counts: big error, no saturation
        jobs.append(Job(ir, Scenario(amplitude_m=round(amp) * 1e-7, freq_hz=float(f), settle_periods=20,
                                     settle_min_s=0.4, measure_periods=10, measure_min_s=0.1)))
    br = batch.run_batch(jobs, cfg)
    for j, (f, s) in enumerate(zip(freqs, S)):
        amp_counts = jobs[j].scenario.amplitude_m / 1e-7
        measured = br.summary[j, 0] / amp_counts
        assert br.summary[j, loop_blocks.SUMMARY_INDEX["dac_saturated"]] == 0
        assert measured == pytest.approx(s, rel=0.01), f"{f} Hz: measured {measured:.5f}, 1/|1+L| = {s:.5f}"


# ---------------------------------------------------------------------------------------------
# batching and parallelism
# ---------------------------------------------------------------------------------------------

def test_batch_parallel_bit_identical_to_single_runs(setup):
    jobs = []
    for s in (1, 2, 3, 4):
        for f, seed in ((3.0, 0), (40.0, 5)):
            jobs.append(Job(setup.ir(s), Scenario(amplitude_m=10e-6, freq_hz=f, noise_level=0.01, disturbance_level=0.1,
                                                  seed=seed, duration_s=0.3, t_ss_s=0.1)))
    jobs.append(Job(setup.float_controller(1), jobs[0].scenario))
    par = batch.run_batch(jobs, setup.cfg, record=True, parallel=True)
    ser = batch.run_batch(jobs[::-1], setup.cfg, record=True, parallel=False)
    for i, j in enumerate(jobs):
        single = batch.simulate(j.controller, setup.cfg, j.scenario, record=True)
        np.testing.assert_array_equal(par.summary[i], np.array([single.summary[k] for k in loop_blocks.SUMMARY_FIELDS]))
        np.testing.assert_array_equal(ser.summary[len(jobs) - 1 - i], par.summary[i])
        for a in ("position_m", "counts", "dac", "resets", "error_counts"):
            np.testing.assert_array_equal(getattr(par.traces[i], a), getattr(single.trace, a))
    # the same seed gives the same signals; another seed does not
    a = signals.make_signals(jobs[0].scenario, setup.cfg)
    b = signals.make_signals(jobs[0].scenario, setup.cfg)
    np.testing.assert_array_equal(a.noise_m, b.noise_m)
    np.testing.assert_array_equal(a.dist_in, b.dist_in)
    c = signals.make_signals(jobs[1].scenario, setup.cfg)
    assert not np.array_equal(a.noise_m[:100], c.noise_m[:100])


def test_disturbance_is_sized_to_ten_percent_open_loop_deviation(setup):
    sc = Scenario(amplitude_m=10e-6, freq_hz=1.0, disturbance_level=0.1, seed=2, duration_s=2.0, t_ss_s=0.5)
    sig = signals.make_signals(sc, setup.cfg)
    # open loop: P driven by the disturbance alone (controller output 0) through the same kernel
    only_d = signals.Signals(np.zeros_like(sig.ref_counts), np.zeros(sig.noise_m.size), sig.dist_in, sig.k_ss)
    tr2 = batch.run_batch([Job(gain_ir(0.0), sc, feedback=False)], setup.cfg, record=True, signals=[only_d]).traces[0]
    peak = np.max(np.abs(tr2.position_m[sig.k_ss:]))
    assert 0.07 * 10e-6 < peak <= 0.101 * 10e-6
    spec = np.abs(np.fft.rfft(sig.dist_in))
    f = np.fft.rfftfreq(sig.dist_in.size, 1 / setup.cfg.rate_hz)
    assert np.sum(spec[f > 35.0] ** 2) < 1e-3 * np.sum(spec ** 2)


def test_closed_loop_error_trace_for_spec():
    from resetfx.flow import pipeline, spec
    s = spec.default_spec()
    ir = quantise.build_ir(pipeline.discrete_controller(s), s.fixed_point.policy)
    e = loop_setup.closed_loop_error_trace(s, ir, 5000)
    assert e.dtype == np.int64 and e.shape == (5000,)
    assert np.sum(np.diff(np.sign(e)) != 0) > 20


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("make, field", [
    (lambda: LoopConfig(rate_hz=30_000), "loop.rate_hz"),
    (lambda: LoopConfig(encoder_rounding="ceil"), "loop.encoder_rounding"),
    (lambda: LoopConfig(latency_ticks=2000), "loop.latency_ticks"),
    (lambda: LoopConfig(dac_lsb_v=-1.0), "loop.dac_lsb_v"),
    (lambda: PlantSpec(input_unit="A"), "plant.input_unit"),
    (lambda: PlantSpec(output_unit="inch"), "plant.output_unit"),
    (lambda: Scenario(noise_model="pink"), "scenario.noise_model"),
    (lambda: Scenario(freq_hz=0.0), "scenario.freq_hz"),
    (lambda: Scenario(seed=-1), "scenario.seed"),
    (lambda: Scenario(duration_s=0.1, t_ss_s=0.2), "scenario.duration_s"),
    (lambda: batch.run_batch([Job("not a controller", Scenario())]), "controller"),
])
def test_validation_names_the_field(make, field):
    with pytest.raises(SpecError) as ei:
        make()
    assert ei.value.field == field


def test_noise_entry_point_is_configurable():
    """Sensor noise reaches the controller directly (many more resets); actuator noise only through
    the plant; both are seeded and reproducible."""
    from resetfx.model import discretise
    from resetfx.fixedpoint import quantise
    from resetfx.emulation.config import LoopConfig, Scenario
    from resetfx.emulation.batch import simulate
    ir = quantise.build_ir(discretise.discretise(PiCgLpDesign(kp=43.48).controller(1), 20000))
    runs = {}
    for at in ("sensor", "plant_input"):
        sc = Scenario(freq_hz=5.0, noise_level=0.03, noise_at=at, seed=3)
        a = simulate(ir, LoopConfig(), sc, record=True)
        b = simulate(ir, LoopConfig(), sc, record=True)
        assert a.summary == b.summary
        runs[at] = a
    assert np.all(runs["sensor"].trace.noise_m != 0) and np.all(runs["plant_input"].trace.noise_m == 0)
    assert np.any(runs["plant_input"].trace.dist_in != 0)
    assert runs["sensor"].summary["resets"] > 1.5 * runs["plant_input"].summary["resets"]
    with pytest.raises(SpecError, match="scenario.noise_at"):
        Scenario(noise_at="dac")

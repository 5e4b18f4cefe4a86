"""Faults in the closed loop (resetfx.emulation.faults): each one runs, is visible in the trace, does what
docs/faults.md says, and the generated C fed the error counts the emulated controller saw under
the fault gives bit-identical DAC codes and states (the controller is the same under every
fault; only its inputs or its actuator change).  A NaN or infinite user reference is refused up
front with a message naming the element.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from resetfx.emulation import emulate
from resetfx.emulation.batch import Job, run_batch, simulate
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.signals import make_signals
from resetfx.core.errors import SpecError
from resetfx.experiments.paper import PaperSetup
from resetfx.emulation.faults import ActuatorSaturation, EncoderGlitch, Faults, StuckDac, check_reference

FS = 20_000
SINE = dict(amplitude_m=10e-6, freq_hz=1.0, duration_s=3.0, t_ss_s=2.0)
HOLD = dict(reference="step", amplitude_m=10e-6, duration_s=3.0, t_ss_s=2.5)
K0 = FS                    # encoder glitch at t = 1 s
A = int(1.25 * FS)         # DAC faults from t = 1.25 s


@pytest.fixture(scope="module")
def setup():
    return PaperSetup()


@pytest.fixture(scope="module")
def ir(setup):
    return setup.ir(1)


def run(setup, ir, faults=None, **kw):
    r = simulate(ir, setup.cfg, Scenario(**kw, faults=faults), record=True)
    tr = r.trace
    replay = emulate.run_controller(ir, tr.error_counts, record_states=True)
    # the controller in the loop is the emulated controller fed the counts it saw, bit for bit
    np.testing.assert_array_equal(replay.dac, tr.dac_command)
    np.testing.assert_array_equal(replay.resets.sum(axis=1), tr.resets)
    return r, tr, replay


@pytest.fixture(scope="module")
def clean_hold(setup, ir):
    return run(setup, ir, **HOLD)


@pytest.fixture(scope="module")
def clean_sine(setup, ir):
    return run(setup, ir, **SINE)


@pytest.fixture(scope="module")
def glitched(setup, ir):
    return run(setup, ir, Faults(encoder_glitches=(EncoderGlitch(K0, -1),)), **HOLD)


@pytest.fixture(scope="module")
def stuck(setup, ir):
    return run(setup, ir, Faults(stuck_dac=(StuckDac(A, A + FS),)), **SINE)          # 1 s


@pytest.fixture(scope="module")
def saturated(setup, ir):
    return run(setup, ir, Faults(saturation=(ActuatorSaturation(A, A + 200, +1),)), **SINE)   # 10 ms


# ---------------------------------------------------------------------------------------------
# encoder glitch: a permanent 1-count position error the integrator removes from e
# ---------------------------------------------------------------------------------------------

def test_encoder_glitch_is_a_persistent_count_offset(clean_hold, glitched):
    _, t0, _ = clean_hold
    _, t1, _ = glitched
    # identical up to and including the plant state at the glitch sample; the count jumps by -1 there
    np.testing.assert_array_equal(t1.position_m[:K0 + 1], t0.position_m[:K0 + 1])
    np.testing.assert_array_equal(t1.counts[:K0], t0.counts[:K0])
    assert t1.counts[K0] - t0.counts[K0] == -1
    # from then on the latched count is one below what the position gives (persistent offset)
    ideal = np.floor(t1.position_m / 1e-7 + 1e-9 * np.sign(t1.position_m))
    off = t1.counts - ideal
    assert np.all(off[:K0] == 0) and np.mean(off[K0:] == -1) > 0.999


def test_encoder_glitch_position_error_and_integrator(clean_hold, glitched):
    _, t0, _ = clean_hold
    _, t1, _ = glitched
    tail = slice(-FS // 2, None)
    shift = np.mean(t1.position_m[tail] / 1e-7 - t1.ref_counts[tail]) - np.mean(t0.position_m[tail] / 1e-7
                                                                                 - t0.ref_counts[tail])
    assert shift == pytest.approx(1.0, abs=0.1)          # the stage ends one count (100 nm) off
    assert abs(np.mean(t1.error_counts[tail])) < 0.1     # the error the FPGA sees is back to zero mean
    # a one-count disturbance adds at most one count to the clean loop's +-1-count limit cycle (which
    # count the glitch lands on depends on the cycle's phase), and after 10 ms the error is back within it
    limit_cycle = np.max(np.abs(t0.error_counts[K0 - FS // 2:K0]))
    assert np.max(np.abs(t1.error_counts[K0:])) <= limit_cycle + 1
    assert np.max(np.abs(t1.error_counts[K0 + FS // 100:])) <= limit_cycle


def test_several_glitches_add_up(setup, ir):
    f = Faults(encoder_glitches=(EncoderGlitch(3000, 2), EncoderGlitch(1000, -1), EncoderGlitch(3000, 1)))
    _, t, _ = run(setup, ir, f, **{**HOLD, "duration_s": 0.5, "t_ss_s": 0.1})
    ideal = np.floor(t.position_m / 1e-7 + 1e-9 * np.sign(t.position_m))
    off = t.counts - ideal
    assert np.all(off[:1000] == 0)
    assert np.mean(off[1000:3000] == -1) > 0.999 and np.mean(off[3000:] == 2) > 0.999


# ---------------------------------------------------------------------------------------------
# stuck DAC: the controller keeps integrating, up to the anti-windup clamp
# ---------------------------------------------------------------------------------------------

def test_stuck_dac_holds_the_last_code_and_winds_up_to_the_clamp(ir, clean_sine, stuck):
    _, t0, c0 = clean_sine
    r, t, c = stuck
    b = A + FS
    np.testing.assert_array_equal(t.dac[:A], t0.dac[:A])
    assert np.all(t.dac[A:b] == t.dac[A - 1])                         # the DAC holds its last code
    assert np.any(t.dac_command[A:b] != t.dac[A:b])                   # ... while the controller moves on
    np.testing.assert_array_equal(t.dac[b:], t.dac_command[b:])       # and follows again afterwards
    integ = next(reg for reg in ir.state_registers if reg.can_saturate)
    j = c.state_names.index(integ.name)
    lo, hi = integ.fit_min, integ.fit_max                             # its anti-windup clamp
    assert np.abs(c0.states[:, j]).max() < hi // 100                  # clean: far from the clamp
    assert c.states[b - 1, j] in (lo, hi)                             # windup up to the clamp, not the format
    assert c.overflow_events[integ.name] > 1000
    assert np.min(t.dac_command[A:b]) == ir.reg(ir.output).fmt.min_int or \
        np.max(t.dac_command[A:b]) == ir.reg(ir.output).fmt.max_int   # the command saturates the DAC code
    assert np.max(np.abs(t.error_counts[b:])) > 100 * np.max(np.abs(t0.error_counts[FS:]))   # windup overshoot
    assert np.max(np.abs(t.error_counts[-FS // 4:])) <= np.max(np.abs(t0.error_counts[FS:]))   # recovered
    assert r.summary["diverged"] == 0


def test_stuck_from_sample_zero_holds_the_initial_code(setup, ir):
    _, t, _ = run(setup, ir, Faults(stuck_dac=(StuckDac(0, 500),)), **{**SINE, "duration_s": 0.2, "t_ss_s": 0.0})
    assert np.all(t.dac[:500] == 0) and np.any(t.dac_command[:500] != 0)


# ---------------------------------------------------------------------------------------------
# saturated actuator
# ---------------------------------------------------------------------------------------------

def test_saturated_actuator_forces_full_scale(setup, ir, clean_sine, saturated):
    _, t0, _ = clean_sine
    r, t, c = saturated
    b = A + 200
    assert np.all(t.dac[A:b] == setup.cfg.dac_max)
    assert t.dac_command[b - 1] == setup.cfg.dac_min                   # the controller pushes back fully
    assert np.max(np.abs(t.position_m[A:] - t.ref_counts[A:] * 1e-7)) > 100e-6   # the stage runs away
    assert c.overflow_events["e"] > 0                                 # the error leaves the 14-bit input
    assert np.max(np.abs(t.error_counts[-FS // 4:])) <= np.max(np.abs(t0.error_counts[FS:]))   # recovered
    _, tm, _ = run(setup, ir, Faults(saturation=(ActuatorSaturation(A, A + 100, -1),)), **SINE)
    assert np.all(tm.dac[A:A + 100] == setup.cfg.dac_min)


def test_fault_windows_end_at_the_run(setup, ir):
    sc = dict(SINE, duration_s=0.1, t_ss_s=0.0)
    _, t, _ = run(setup, ir, Faults(saturation=(ActuatorSaturation(1000, None, -1),)), **sc)
    assert np.all(t.dac[1000:] == setup.cfg.dac_min)


# ---------------------------------------------------------------------------------------------
# the generated C agrees with the emulator on the counts seen under every fault
# ---------------------------------------------------------------------------------------------

@pytest.mark.tools
@pytest.mark.parametrize("case", ["glitched", "stuck", "saturated"])
def test_generated_c_matches_the_emulator_under_the_fault(request, ir, case):
    from resetfx.verification.c_target import verify_c
    _, tr, replay = request.getfixturevalue(case)
    res = verify_c(ir, tr.error_counts)
    assert res.ok, res.describe()
    assert res.n_samples == tr.error_counts.shape[0] and res.n_resets == int(tr.resets.sum())
    assert res.overflow_events == replay.overflow_events
    if case != "glitched":                     # the DAC faults drive the controller to its limits
        assert res.n_dac_saturations > 0 and sum(res.overflow_events.values()) > 0


# ---------------------------------------------------------------------------------------------
# batches, determinism
# ---------------------------------------------------------------------------------------------

def test_faults_in_a_batch_are_per_job_and_order_free(setup, ir):
    base = dict(SINE, duration_s=0.6, t_ss_s=0.1)
    fl = [None, Faults(stuck_dac=(StuckDac(3000, 5000),)), Faults(encoder_glitches=(EncoderGlitch(100, 1),)),
          Faults(saturation=(ActuatorSaturation(4000, 4050, 1),))]
    jobs = [Job(ir, Scenario(**base, faults=f)) for f in fl] + [Job(setup.float_controller(1), Scenario(**base, faults=fl[1]))]
    a = run_batch(jobs, setup.cfg, record=True, parallel=True)
    b = run_batch(jobs[::-1], setup.cfg, record=True, parallel=False)
    for i, j in enumerate(jobs):
        s = simulate(j.controller, setup.cfg, j.scenario, record=True)
        np.testing.assert_array_equal(a.summary[i], b.summary[len(jobs) - 1 - i])
        np.testing.assert_array_equal(a.traces[i].dac, s.trace.dac)
    np.testing.assert_array_equal(a.traces[0].dac, a.traces[0].dac_command)      # no fault: the same
    assert np.all(a.traces[4].dac[3000:5000] == a.traces[4].dac[2999])           # float controller too


def test_no_faults_is_the_same_as_none(setup, ir):
    sc = dict(SINE, duration_s=0.2, t_ss_s=0.0)
    assert Scenario(**sc, faults=Faults()) == Scenario(**sc)
    assert simulate(ir, setup.cfg, Scenario(**sc, faults=Faults())).summary == \
        simulate(ir, setup.cfg, Scenario(**sc)).summary


# ---------------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("bad, index", [(math.nan, 123), (math.inf, 0), (-math.inf, 4999)])
def test_non_finite_reference_is_rejected_naming_the_element(bad, index):
    ref = np.linspace(0, 10e-6, 5000)
    ref[index] = bad
    with pytest.raises(SpecError) as ei:
        Scenario(reference_m=ref)
    assert ei.value.field == f"scenario.reference_m[{index}]"
    assert str(ei.value).startswith(f"scenario.reference_m[{index}]: not finite")


def test_user_reference_runs(setup, ir):
    ref = 5e-6 * np.sin(2 * np.pi * 3.0 * np.arange(8000) / FS)
    sc = Scenario(reference_m=ref, t_ss_s=0.1)
    assert sc.reference == "user" and sc.n_samples(FS) == 8000 and hash(sc) == hash(Scenario(reference_m=ref, t_ss_s=0.1))
    r = simulate(ir, setup.cfg, sc, record=True)
    np.testing.assert_array_equal(r.trace.ref_counts, np.floor(ref / 1e-7 + 0.5).astype(np.int64))
    assert r.summary["max_abs_e_counts"] < 20
    assert make_signals(Scenario(reference_m=ref, t_ss_s=0.1, duration_s=0.2), setup.cfg).ref_counts.size == 4000


@pytest.mark.parametrize("make, field", [
    (lambda: Scenario(reference="user"), "scenario.reference_m"),
    (lambda: Scenario(reference="step", reference_m=[0.0, 1e-6]), "scenario.reference_m"),
    (lambda: Scenario(reference_m=[]), "scenario.reference_m"),
    (lambda: Scenario(reference_m=["a", "b"]), "scenario.reference_m"),
    (lambda: check_reference([[1.0, 2.0]]), "scenario.reference_m"),
    (lambda: make_signals(Scenario(reference_m=[1.0, 2.0e300], t_ss_s=0.0), LoopConfig()),
     "scenario.reference_m[1]"),
    (lambda: make_signals(Scenario(reference_m=[0.0] * 10, t_ss_s=1.0), LoopConfig()), "scenario.t_ss_s"),
    (lambda: EncoderGlitch(10, 0), "faults.encoder_glitches.counts"),
    (lambda: EncoderGlitch(-1), "faults.encoder_glitches.sample"),
    (lambda: StuckDac(10, 5), "faults.stuck_dac.stop"),
    (lambda: StuckDac(1.5, 5), "faults.stuck_dac.start"),
    (lambda: ActuatorSaturation(0, 5, 2), "faults.saturation.sign"),
    (lambda: Faults(stuck_dac=(StuckDac(10, 20),), saturation=(ActuatorSaturation(15, 30),)), "faults.saturation[0]"),
    (lambda: Faults(stuck_dac=[StuckDac(10, None), StuckDac(50, 60)]), "faults.stuck_dac[1]"),
    (lambda: Faults(stuck_dac=["x"]), "faults.stuck_dac[0]"),
    (lambda: Scenario(faults="glitch"), "scenario.faults"),
    (lambda: run_batch([Job(PaperSetup().ir(1), Scenario(duration_s=0.01, t_ss_s=0.0,
                                                             faults=Faults(stuck_dac=(StuckDac(500, 600),))))]),
     "scenario.faults.stuck_dac[0].start"),
    (lambda: run_batch([Job(PaperSetup().ir(1), Scenario(duration_s=0.01, t_ss_s=0.0,
                                                             faults=Faults(encoder_glitches=(EncoderGlitch(200),))))]),
     "scenario.faults.encoder_glitches[0].sample"),
])
def test_validation_names_the_field(make, field):
    with pytest.raises(SpecError) as ei:
        make()
    assert ei.value.field == field


def test_faults_accept_plain_data():
    f = Faults(encoder_glitches=[(5, 1)], stuck_dac=[{"start": 1, "stop": 3}], saturation=ActuatorSaturation(4, 6, -1))
    g, w = f.kernel_tables(10)
    assert g.tolist() == [[5, 1]] and w.tolist() == [[1, 3, 0], [4, 6, 2]]
    assert Scenario(faults={"stuck_dac": [(1, 3)]}).faults == Faults(stuck_dac=(StuckDac(1, 3),))

"""The kernel specialised per IR (resetfx.emulation.kernel_source + templates/python/kernel.py.j2)
against the two interpreters it must equal bit for bit:

* ``emulate.reference_run`` (plain Python ints, straight from the IR dataclasses) and the generic
  numba interpreter ``emulate.run_controller``: DAC codes, every persisting register, reset flags,
  overflow events per node and probes, on every rounding x overflow mode, on the paper's designs
  and on random fuzz designs (narrowed registers that wrap or saturate, gated reset nodes,
  negative shifts, inputs beyond the input format);
* the generic closed-loop kernel: the closed loop with the controller inlined gives the same
  traces and statistics, with and without faults, single and batched;
* the generated source calls the arithmetic of resetfx.fixedpoint.arithmetic and never re-derives it, is
  deterministic, and is cached on disk so a second process loads it instead of compiling it;
* without a usable cache folder everything falls back to the generic interpreter.
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from resetfx.model import discretise
from resetfx.model.blocks import gain
from resetfx.model.controller import build_controller
from resetfx.emulation import batch, emulate
from resetfx.verification import fuzz_design
from resetfx.fixedpoint import quantise
from resetfx.emulation import kernel_source as python_lang
from resetfx.experiments.paper import PaperSetup
from resetfx.emulation.faults import ActuatorSaturation, EncoderGlitch, Faults, StuckDac
from resetfx.fixedpoint.arithmetic import Overflow, Rounding
from resetfx.emulation.batch import Job
from resetfx.emulation.config import Scenario

SRC = Path(__file__).resolve().parents[2] / "src"


@pytest.fixture(scope="module")
def setup():
    return PaperSetup()


def gain_ir(k: float = 1.0):
    c = build_controller({"gain": gain(k)}, ["gain"])
    return quantise.build_ir(discretise.discretise(c, 20_000), quantise.POLICIES["default"])


def error_input(n: int, seed: int = 0, hi: int = 9000) -> np.ndarray:
    """Slow sine + noise + full-scale steps + values beyond the 14-bit input + sign flips."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    e = np.round(3000 * np.sin(2 * np.pi * k / 900) + rng.normal(0, 40, n)).astype(np.int64)
    e[n // 5: n // 5 + 400] = hi                     # saturates integrators and the DAC
    e[n // 2: n // 2 + 300] = -hi
    e[3 * n // 4: 3 * n // 4 + 200: 2] = 1           # a sign flip every sample (Zeno guard)
    e[3 * n // 4 + 1: 3 * n // 4 + 200: 2] = -1
    e[-50:] = np.array([2**31 - 1, -(2**31)] * 25)  # int32 extremes
    return e


def assert_same(a: emulate.ControllerTrace, b: emulate.ControllerTrace, what: str):
    np.testing.assert_array_equal(a.dac, b.dac, err_msg=f"{what}: dac")
    np.testing.assert_array_equal(a.resets, b.resets, err_msg=f"{what}: resets")
    np.testing.assert_array_equal(a.states, b.states, err_msg=f"{what}: states")
    assert a.state_names == b.state_names
    assert a.overflow_events == b.overflow_events, what


MODES = [(r, o) for r in Rounding for o in Overflow]


@pytest.mark.parametrize("rounding, overflow", MODES, ids=[f"{r.value}-{o.value}" for r, o in MODES])
def test_every_rounding_and_overflow_mode_matches_both_interpreters(rounding, overflow):
    """A compact policy (so nodes round at every step and the narrow states overflow) of the
    paper's sequence 1 with the reset element's shaping filter, in every mode."""
    st = PaperSetup(policy=replace(quantise.POLICIES["compact"], rounding=rounding, overflow=overflow))
    ir = st.ir(1, shaping=True)
    e = error_input(3000, seed=1)
    fast = emulate.run_controller(ir, e, record_states=True, fast=True)
    assert_same(fast, emulate.reference_run(ir, e, record_states=True), "fast vs reference_run")
    e_long = error_input(40_000, seed=2)
    assert_same(emulate.run_controller(ir, e_long, record_states=True, fast=True),
                emulate.run_controller(ir, e_long, record_states=True), "fast vs generic")
    assert fast.resets.sum() > 10
    assert sum(fast.overflow_events.values()) > 0          # the modes are exercised, not just compiled


@pytest.mark.parametrize("sequence", [1, 2, 3, 4])
def test_paper_designs_match_the_generic_interpreter(setup, sequence):
    ir = setup.ir(sequence, shaping=sequence in (1, 4))
    e = error_input(50_000, seed=sequence)
    names = tuple(r.name for r in ir.registers if r.role in ("signal", "output"))
    fast = emulate.run_controller(ir, e, record_states=True, fast=True, probes=names)
    gen = emulate.run_controller(ir, e, record_states=True, probes=names)
    assert_same(fast, gen, f"sequence {sequence}")
    for p in names:
        np.testing.assert_array_equal(fast.probes[p], gen.probes[p], err_msg=p)
    assert_same(emulate.run_controller(ir, e[:2000], record_states=True, fast=True),
                emulate.reference_run(ir, e[:2000], record_states=True), "fast vs reference_run")


@pytest.mark.parametrize("seed", [3, 11, 29, 47, 58, 71])
def test_random_fuzz_designs_match(seed):
    """Random designs of the fuzzer (any block order, rounding, overflow, word lengths; a narrowed
    register that wraps or saturates) on their own input families."""
    design = fuzz_design.random_design(seed, name=f"fk{seed}", force_narrow="any" if seed % 2 else None)
    try:
        ir = design.build_ir()
    except Exception as exc:  # noqa: BLE001 - the flow may refuse a random design; that is not this test
        pytest.skip(f"design refused by the flow: {exc}")
    # quantise.build_ir can store Register.can_saturate as numpy.bool_, which ir.to_json (hence the
    # digest naming the kernel) refuses; plain bools give the same IR
    ir = replace(ir, registers=tuple(replace(r, can_saturate=bool(r.can_saturate)) for r in ir.registers))
    assert emulate.fast_kernel(ir, strict=True) is not None
    e = design.inputs(20_000)
    assert_same(emulate.run_controller(ir, e, record_states=True, fast=True),
                emulate.run_controller(ir, e, record_states=True), design.describe())
    assert_same(emulate.run_controller(ir, e[:1500], record_states=True, fast=True),
                emulate.reference_run(ir, e[:1500], record_states=True), design.describe())


def test_chunked_runs_continue_the_register_file(setup):
    """``process(whole) == concat(process(chunks))`` with the register file carried over."""
    ir = setup.ir(2)
    e = error_input(9000, seed=5)
    whole = emulate.run_controller(ir, e, record_states=True, fast=True)
    regs = emulate.initial_registers(ir)
    parts = [emulate.run_controller(ir, c, record_states=True, regs=regs, fast=True) for c in np.array_split(e, 7)]
    np.testing.assert_array_equal(np.concatenate([p.dac for p in parts]), whole.dac)
    np.testing.assert_array_equal(np.concatenate([p.states for p in parts]), whole.states)
    gen_regs = emulate.initial_registers(ir)
    emulate.run_controller(ir, e, regs=gen_regs)
    np.testing.assert_array_equal(regs, gen_regs)          # the same register file afterwards


def test_single_sample_function_matches(setup):
    ir = setup.ir(3)
    fk = emulate.fast_kernel(ir, strict=True)
    e = error_input(500, seed=6)
    regs = emulate.initial_registers(ir)
    ovf = np.zeros(emulate.flatten(ir).ops.shape[0], dtype=np.int64)
    dac = []
    for v in e:
        regs[ir.reg_index(ir.raw_input)] = v
        fk.sample(regs, ovf)
        dac.append(regs[ir.reg_index(ir.output)])
    np.testing.assert_array_equal(dac, emulate.reference_run(ir, e).dac)


# ---------------------------------------------------------------------------------------------
# the closed loop with the controller inlined
# ---------------------------------------------------------------------------------------------

TRACE_FIELDS = ("position_m", "counts", "error_counts", "dac", "dac_command", "resets")

FAULTS = Faults(encoder_glitches=(EncoderGlitch(2000, -1), EncoderGlitch(6000, 3)),
                stuck_dac=(StuckDac(9000, 10500),), saturation=(ActuatorSaturation(14000, 14150, -1),))


@pytest.mark.parametrize("sequence, faults", [(1, None), (4, FAULTS), (1, FAULTS)])
def test_closed_loop_fast_equals_generic(setup, sequence, faults):
    sc = Scenario(amplitude_m=10e-6, freq_hz=20.0, noise_level=0.01, disturbance_level=0.1, seed=7,
                  duration_s=1.0, t_ss_s=0.3, faults=faults)
    ir = setup.ir(sequence)
    a = batch.simulate(ir, setup.cfg, sc, record=True, fast=True)
    b = batch.simulate(ir, setup.cfg, sc, record=True, fast=False)
    assert a.summary == b.summary
    for f in TRACE_FIELDS:
        np.testing.assert_array_equal(getattr(a.trace, f), getattr(b.trace, f), err_msg=f)
    assert a.summary["resets"] > 10


def test_batch_mixes_specialised_generic_and_float_jobs(setup):
    """A batch with IRs in their specialised kernels, an IR forced generic by an
    environment-free path (a float controller) and faults: identical to single generic runs,
    whatever ``parallel`` and ``fast``."""
    jobs = []
    for s in (1, 2, 3):
        for seed, faults in ((0, None), (1, FAULTS)):
            jobs.append(Job(setup.ir(s), Scenario(amplitude_m=10e-6, freq_hz=30.0, noise_level=0.01,
                                                  disturbance_level=0.1, seed=seed, duration_s=0.8, t_ss_s=0.2,
                                                  faults=faults)))
    jobs.append(Job(setup.float_controller(1), jobs[1].scenario))
    fast_par = batch.run_batch(jobs, setup.cfg, record=True, parallel=True, fast=True)
    gen_ser = batch.run_batch(jobs[::-1], setup.cfg, record=True, parallel=False, fast=False)
    for i in range(len(jobs)):
        np.testing.assert_array_equal(fast_par.summary[i], gen_ser.summary[len(jobs) - 1 - i])
        for f in TRACE_FIELDS:
            np.testing.assert_array_equal(getattr(fast_par.traces[i], f), getattr(gen_ser.traces[len(jobs) - 1 - i], f))


def test_fast_flag_validation():
    from resetfx.core.errors import SpecError
    with pytest.raises(SpecError) as ei:
        batch.run_batch([Job(gain_ir(), Scenario(duration_s=0.01, t_ss_s=0.0))], fast="sometimes")
    assert ei.value.field == "fast"


# ---------------------------------------------------------------------------------------------
# the generated source
# ---------------------------------------------------------------------------------------------

def test_generated_source_calls_the_single_arithmetic(setup):
    ir = setup.ir(1, shaping=True)
    src = python_lang.render_kernel(ir)
    assert src == python_lang.render_kernel(ir)                   # deterministic
    compile(src, "<kernel>", "exec")
    assert "from resetfx.emulation.emulate import shift_round_nb as shift_round" in src
    assert "from resetfx.emulation.emulate import fit_nb as fit" in src
    assert ">>" not in src                                        # no shift or rounding re-derived
    assert " & " not in src and "min(" not in src and "max(" not in src.replace("max(N_OPS", "")
    n_nodes = len(ir.nodes)
    # one shift_round and one fit per node in each of sample, run and sim
    assert len(re.findall(r"\bshift_round\(acc, ", src)) == 3 * n_nodes
    assert len(re.findall(r"\bfit\(v, ", src)) == 3 * n_nodes
    assert ir.digest() in src and python_lang.dependency_fingerprint() in src
    # the shared numba functions are the compilations of resetfx.fixedpoint.arithmetic's
    from resetfx.fixedpoint import arithmetic as fixedpoint
    assert emulate.shift_round_nb.py_func is fixedpoint.shift_round
    assert emulate.fit_nb.py_func is fixedpoint.fit


def test_kernel_is_cached_on_disk_and_loaded_by_a_new_process(tmp_path):
    """First process compiles (numba cache misses), a second one loads the machine code (hits): the
    marker of its use does not make numba compile again.  Once every file of the kernel is older than
    the cache's age, a new process removes it and compiles it again."""
    script = textwrap.dedent("""
        import numpy as np
        from resetfx.model import discretise
        from resetfx.model.blocks import gain
        from resetfx.model.controller import build_controller
        from resetfx.emulation import emulate
        from resetfx.fixedpoint import quantise
        c = build_controller({"gain": gain(3.0)}, ["gain"])
        ir = quantise.build_ir(discretise.discretise(c, 20_000), quantise.POLICIES["default"])
        tr = emulate.run_controller(ir, np.arange(-20, 20), fast=True)
        fk = emulate.fast_kernel(ir, strict=True)
        st = fk.run.stats
        print(fk.path.parent, int(tr.dac.sum()), len(st.cache_hits), len(st.cache_misses))
    """)
    env = dict(os.environ, RESETFX_KERNEL_CACHE=str(tmp_path / "kernels"), PYTHONPATH=str(SRC))
    def run():
        o = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
        assert o.returncode == 0, o.stderr
        return o.stdout.split()

    first, second = run(), run()
    assert Path(first[0]) == tmp_path / "kernels" and first[1] == second[1]
    assert first[3] == "1" and first[2] == "0"                    # compiled
    assert second[2] == "1" and second[3] == "0"                  # loaded from the cache
    assert len(list((tmp_path / "kernels").glob("resetfx_kernel_*.py"))) == 1
    from resetfx.core import cache_evict
    from resetfx.emulation import kernel_cache
    (entry,) = [e for e in kernel_cache.entries(tmp_path / "kernels") if e.name.startswith("resetfx_kernel_")]
    assert any(p.name.endswith(".nbc") for p in entry.paths) and any(p.suffix == ".used" for p in entry.paths)
    old = time.time() - 40 * 86400
    for p in entry.paths:
        os.utime(p, (old, old))
    (tmp_path / "kernels" / cache_evict.STAMP).unlink()            # as if the last sweep was yesterday
    third = run()
    assert third[1] == first[1] and third[3] == "1" and third[2] == "0"    # removed, compiled again


def test_falls_back_to_the_generic_interpreter_without_a_cache_folder(monkeypatch, setup):
    ir = gain_ir(2.5)
    monkeypatch.setattr(emulate, "kernel_cache_dir", lambda: None)
    monkeypatch.setattr(emulate, "_FAST_KERNELS", {})
    with pytest.warns(RuntimeWarning, match="generic interpreter"):
        assert emulate.fast_kernel(ir) is None
    with pytest.raises(OSError):
        emulate.fast_kernel(ir, strict=True)
    e = np.arange(-100, 100)
    with pytest.warns(RuntimeWarning):
        tr = emulate.run_controller(ir, e, fast=True)
    np.testing.assert_array_equal(tr.dac, emulate.reference_run(ir, e).dac)
    sc = Scenario(duration_s=0.05, t_ss_s=0.0)
    with pytest.warns(RuntimeWarning):
        a = batch.simulate(ir, setup.cfg, sc, fast=True)
    assert a.summary == batch.simulate(ir, setup.cfg, sc, fast=False).summary
    assert not emulate.fast_kernel_available(ir)


def test_environment_switch_forces_the_generic_kernel(monkeypatch, setup):
    ir = setup.ir(1)
    sc = Scenario(duration_s=0.05, t_ss_s=0.0)
    called = []
    monkeypatch.setattr(emulate, "fast_kernel", lambda *a, **k: called.append(1))
    monkeypatch.setenv(batch.FAST_ENV, "0")
    batch.simulate(ir, setup.cfg, sc, fast=True)
    assert not called


def test_prepare_fast_kernels_compiles_ahead(setup):
    ir = setup.ir(2)
    assert batch.prepare_fast_kernels([ir, setup.float_controller(1)], setup.cfg) == 1
    assert emulate.fast_kernel_available(ir, "sim")
    fk = emulate.fast_kernel(ir)
    assert fk.path.with_name(f"{fk.path.stem}.sim.ok").exists()

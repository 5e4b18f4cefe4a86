"""The batched closed-loop kernel compiled by gcc (resetfx.emulation.batch_c, templates/c/batch_kernel.c.j2)
against the numba batched kernel and the generic closed-loop kernel (the flat-IR interpreter,
itself held bit-exact against the plain-Python loop), on every sample of the traces and every
summary statistic:

* every lane count 1..16 on a shuffled queue with refills and an empty run, with and without
  traces, against both the numba batched kernel and the generic kernel;
* the paper's six IRs (with and without the shaping filter), fuzzed IRs (random designs of
  resetfx.verification.fuzz_design, some in their own drawn plants with input delays), 1 and 2
  threads through run_batch;
* adversarial inputs: a saturating DAC, a bang-bang reference, a reset at every sample, a 1e30
  disturbance (the latch clamp), references at and beyond the int32 edge (the error register's
  rails), a diverging lane;
* the comparison can fail: the kernel with the plant output's two terms swapped (one float
  addition in another order) disagrees;
* the cache key changes with the flags, the CPU and the source; a damaged object is rebuilt; two
  builds of one key at once both end with a good object; a compiler that fails gives one warning
  and the numba kernel, with the same results.
"""
from __future__ import annotations

import threading
import warnings
from dataclasses import replace

import numpy as np
import pytest

from resetfx.emulation import batch_backend, batch_c, batch_kernel, signals
from resetfx.emulation.batch import Job, run_batch
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.experiments.paper import PaperSetup
from resetfx.fixedpoint import quantise
from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign
from resetfx.toolchain.tools import has_tool
from resetfx.verification.fuzz_design import random_design
from tests.emulation.test_batch_kernel import assert_same_job, check_order_and_threads, direct, mix, reference

pytestmark = [pytest.mark.tools, pytest.mark.skipif(not has_tool("cc"), reason="no C compiler")]


@pytest.fixture(scope="module")
def setup():
    return PaperSetup()


@pytest.fixture
def use_c(monkeypatch):
    """The C back-end, forced (and fresh failure state, so a test's broken compiler stays in it)."""
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "c")
    monkeypatch.setitem(batch_backend._STATE, "c_failed", "")


def c_kernel(ir, order):
    bk = batch_backend.block_kernel(ir, order)
    assert bk is not None and bk.backend == "c", "the C kernel was not built"
    return bk


def test_c_equals_numba_and_generic_on_every_lane_count(setup, use_c, monkeypatch):
    """One shuffled queue of 12 jobs (mixed lengths, a saturating, a diverging and an open-loop
    job, an empty run) on every lane count 1..16: the C kernel's summaries and traces equal the
    numba batched kernel's and the generic kernel's, and it steps the same number of time steps."""
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 11)
    sigs.append(signals.Signals(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), 0))   # an empty run
    fbs.append(True)
    ref = reference(ir, cfg, scs, sigs[:-1], fbs[:-1], monkeypatch)
    ck = c_kernel(ir, 2)
    nk = batch_kernel.batch_kernel(ir, 2, strict=True)
    for lanes in range(1, batch_kernel.BLOCK_LANES + 1):
        order = np.random.default_rng(lanes).permutation(len(sigs))
        for record in (False, True) if lanes in (1, 5, 8, 16) else (lanes % 2 == 0,):
            c_out, jt, c_stats = direct(ir, cfg, sigs, fbs, [(order, lanes)], record, kernel=ck)
            n_out, _, n_stats = direct(ir, cfg, sigs, fbs, [(order, lanes)], record, kernel=nk)
            what = f"{lanes} lanes, record={record}"
            np.testing.assert_array_equal(c_out.summ, n_out.summ, err_msg=what)
            np.testing.assert_array_equal(c_out.summ[:-1], ref.summary, err_msg=what)
            assert c_stats.lane_samples == n_stats.lane_samples and c_stats.samples == n_stats.samples
            if record:
                for name in ("tr_y", "tr_cnt", "tr_e", "tr_dac", "tr_cmd", "tr_res"):
                    np.testing.assert_array_equal(getattr(c_out, name), getattr(n_out, name), err_msg=f"{what}: {name}")


@pytest.mark.parametrize("seq,shaping", [(1, False), (2, False), (3, False), (4, False), (1, True), (4, True)])
def test_paper_irs_bit_identical_on_one_and_two_threads(setup, use_c, monkeypatch, seq, shaping):
    ir, cfg = setup.ir(seq, shaping), setup.cfg
    scs, sigs, fbs = mix(cfg, 13)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    assert ref.summary[:, 5].sum() > 0 and ref.summary[:, 4].sum() > 0     # overflow events and resets counted
    check_order_and_threads(ir, cfg, scs, sigs, fbs, ref, seq)
    assert batch_c.is_ready(ir, 2, "block_record") and batch_c.is_ready(ir, 2, "block")


def _adversarial(cfg, n=1500):
    """Signals that push the loop to its edges: a reference far beyond the DAC's reach (saturation,
    the integrators' clamps), a bang-bang reference at the int32 edge and beyond (the error rails),
    a disturbance of 1e30 and of -1e30 (the latch clamp, both rails), an alternating reference
    (a reset every sample), huge noise, and a NaN disturbance (the lane diverges)."""
    k = np.arange(n)
    out = []
    big = np.full(n, 5_000_000, dtype=np.int64)
    out.append((signals.Signals(big, np.zeros(n), np.zeros(n), 10), True))
    bang = np.where((k // 37) % 2 == 0, 2**31 - 1, -2**31).astype(np.int64)
    out.append((signals.Signals(bang, np.zeros(n), np.zeros(n), 0), True))
    beyond = np.where((k // 11) % 2 == 0, 2**40, -2**40).astype(np.int64)
    out.append((signals.Signals(beyond, np.zeros(n), np.zeros(n), 0), False))
    for v in (1e30, -1e30):
        d = np.zeros(n)
        d[200:] = v
        out.append((signals.Signals(np.zeros(n, dtype=np.int64), np.zeros(n), d, 0), True))
    alt = np.where(k % 2 == 0, 60, -60).astype(np.int64)
    out.append((signals.Signals(alt, np.zeros(n), np.zeros(n), 0), False))
    out.append((signals.Signals(alt * 1000, np.random.default_rng(3).normal(0, 1e-2, n), np.zeros(n), 0), True))
    d = np.zeros(n)
    d[300] = np.nan
    out.append((signals.Signals(np.full(n, 400, dtype=np.int64), np.zeros(n), d, 5), True))
    return [s for s, _ in out], [f for _, f in out]


def test_adversarial_inputs(setup, use_c, monkeypatch):
    """Saturation, rails, resets every sample, 1e30, int32-edge references, divergence: C == generic
    (the paper's IR and one without Zeno guard, whose resets fire every sample)."""
    cfg = setup.cfg
    no_zeno = quantise.build_ir(discretise.discretise(PiCgLpDesign(kp=20.0).controller(1), 20_000),
                                replace(quantise.POLICIES["default"], zeno_guard=False))
    for ir in (setup.ir(1), no_zeno, setup.ir(4, True)):
        sigs, fbs = _adversarial(cfg)
        scs = [Scenario(duration_s=s.ref_counts.shape[0] / cfg.rate_hz, t_ss_s=0.0) for s in sigs]
        ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
        # the inputs do what they claim
        assert ref.summary[0, 7] > 100                                    # DAC saturated
        assert {2**31 - 1, -2**31} <= set(np.unique(ref.traces[1].error_counts).tolist())   # both error rails
        assert {2**31 - 1, -2**31} & set(np.unique(ref.traces[3].counts).tolist())   # 1e30: a count rail
        assert ref.summary[-1, 8] == 1.0                                  # the NaN lane diverged
        got = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], cfg, record=True, signals=sigs, fast=True)
        assert got.batched_samples == got.samples
        for i in range(len(sigs)):
            assert_same_job(got, i, ref, i, f"{ir.name}, input {i}")
    assert ref.traces[5].resets.sum() > 0


def _fuzzed(seed):
    """A random design's IR and its loop: its own drawn plant (maybe delayed) or the paper's."""
    d = random_design(seed, f"fz{seed}", plant_prob=0.7)
    ir = d.build_ir()
    if d.plant is not None:
        cfg = LoopConfig(plant=d.plant.build(ir.fs_hz), rate_hz=ir.fs_hz, clock_hz=ir.fs_hz * 2000,
                         dac_bits=ir.reg(ir.output).fmt.word_bits)
    else:
        cfg = LoopConfig(rate_hz=ir.fs_hz, clock_hz=ir.fs_hz * 2000, dac_bits=ir.reg(ir.output).fmt.word_bits)
    return ir, cfg


@pytest.mark.parametrize("seed", [3, 11, 29, 47, 58, 71])
def test_fuzzed_irs(use_c, monkeypatch, seed):
    ir, cfg = _fuzzed(seed)
    scs = [Scenario(amplitude_m=a, freq_hz=f, noise_level=0.05, disturbance_level=0.2, seed=i, duration_s=0.02 + 0.003 * i,
                    t_ss_s=0.005) for i, (a, f) in enumerate([(1e-6, 30.0), (50e-6, 200.0), (5e-3, 700.0), (2e-6, 3000.0),
                                                              (1e-4, 45.0), (3e-5, 1500.0)])]
    sigs = [signals.make_signals(sc, cfg) for sc in scs]
    fbs = [True, True, False, True, True, False]
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    got = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], cfg, record=True, signals=sigs, fast=True)
    backend = batch_backend.block_kernel(ir, _order(ir, cfg)).backend
    assert backend == "c", f"fuzzed design {seed} ran in {backend}"
    assert got.batched_samples == got.samples
    for i in range(len(scs)):
        assert_same_job(got, i, ref, i, f"fuzz seed {seed}, job {i}")


def _order(ir, cfg):
    from resetfx.emulation import kernel_args as ka
    return int(ka.controller_tables([ir], cfg).phi1_all[0].shape[0])


def test_one_float_operation_out_of_order_is_caught(setup, use_c, monkeypatch):
    """The comparison can fail: the kernel with the plant's mid-period state summed in another
    order (m0 = 0 + g0 u1 + a00 x0 + a01 x1: the same sum, other roundings) disagrees with the
    reference on the traces and the summaries; the kernel as rendered agrees."""
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 6)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    src = batch_c.render(ir, 2, "block_record")
    good = "m0 = 0.0 + a0_0 * x0 + a0_1 * x1 + g0 * u1;"
    assert src.count(good) == 1
    broken = src.replace(good, "m0 = 0.0 + g0 * u1 + a0_0 * x0 + a0_1 * x1;")
    lib, key, path = batch_c.entry_lib(ir, 2, "block_record", src=broken)
    bk = batch_kernel.BatchKernel(ir.digest(), 2, key, path, batch_c.CBlocks(ir, 2, (("block_record", lib),)), "c")
    out, jt, _ = direct(ir, cfg, sigs, fbs, [(np.arange(6), 4)], True, kernel=bk)
    assert not np.array_equal(out.summ, ref.summary)
    assert not np.array_equal(out.tr_y, np.concatenate([t.position_m for t in ref.traces]))
    out, _, _ = direct(ir, cfg, sigs, fbs, [(np.arange(6), 4)], True, kernel=c_kernel(ir, 2))
    np.testing.assert_array_equal(out.summ, ref.summary)
    np.testing.assert_array_equal(out.tr_y, np.concatenate([t.position_m for t in ref.traces]))


def test_cache_key_follows_source_flags_and_cpu(setup, monkeypatch):
    src = batch_c.render(setup.ir(1), 2)
    cc = ("gcc",)
    base = batch_c.entry_key(src, cc)
    assert batch_c.entry_key(src, cc) == base
    assert batch_c.entry_key(src + " ", cc) != base
    assert batch_c.entry_key(src, cc, batch_c.FLAGS[:-1]) != base
    assert batch_c.entry_key(src, cc, tuple(f if f != "-O2" else "-O3" for f in batch_c.FLAGS)) != base
    assert batch_c.entry_key(batch_c.render(setup.ir(2), 2), cc) != base
    # another CPU (gcc's expansion of -march=native) is another object
    monkeypatch.setattr(batch_c, "target_cpu", lambda cc: "x86_64 -march=znver4 -mavx512f")
    assert batch_c.entry_key(src, cc) != base


def test_the_cpu_is_gccs_expansion_of_native():
    cpu = batch_c.target_cpu(("gcc",))
    assert "-march=" in cpu and "-march=native" not in cpu and "/dev/null" not in cpu
    assert cpu == batch_c.target_cpu.__wrapped__(("gcc",))                    # deterministic


def test_damaged_object_is_rebuilt_and_concurrent_builds_agree(setup, tmp_path, monkeypatch):
    monkeypatch.setenv("RESETFX_KERNEL_CACHE", str(tmp_path))
    src = batch_c.render(setup.ir(3), 2)
    cc = ("gcc",)
    key = batch_c.entry_key(src, cc)
    assert not batch_c.is_built(key)
    paths, errors = [], []

    def one():
        try:
            paths.append(batch_c.build(src, key, cc))
        except Exception as exc:  # noqa: BLE001 - collected for the assertion
            errors.append(exc)

    threads = [threading.Thread(target=one) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(paths) == 2 and paths[0] == paths[1]
    assert batch_c.is_built(key)
    assert [p.name for p in (tmp_path / batch_c.CACHE_SUBDIR).iterdir()] == [batch_c.entry_folder(key).name]
    good = paths[0].read_bytes()
    paths[0].write_bytes(good[: len(good) // 2])                  # truncated: not trusted
    assert not batch_c.is_built(key)
    assert batch_c.build(src, key, cc).read_bytes() == good
    assert batch_c.is_built(key)


def test_a_failing_compiler_falls_back_to_numba_with_one_warning(setup, tmp_path, monkeypatch):
    """A compiler that answers --version and -### but fails every compile: one RuntimeWarning,
    then the numba kernel, with the same results as C; auto mode with no compiler is numba."""
    fake = tmp_path / "cc"
    fake.write_text("#!/bin/sh\n"
                    "case \"$1\" in --version) echo 'fakecc 1.0'; exit 0;; -###) "
                    "echo ' /usr/lib/fake/cc1 -E -quiet /dev/null \"-march=fake\" -mfake' >&2; exit 0;; esac\n"
                    "echo 'fakecc: internal error' >&2; exit 1\n")
    fake.chmod(0o755)
    ir, cfg = setup.ir(2), setup.cfg
    scs, sigs, fbs = mix(cfg, 5)
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "c")
    monkeypatch.setitem(batch_backend._STATE, "c_failed", "")
    c_sum = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], cfg, signals=sigs, fast=True).summary
    monkeypatch.setenv("RESETFX_CC", str(fake))
    monkeypatch.setenv("RESETFX_KERNEL_CACHE", str(tmp_path / "k"))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        got = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], cfg, signals=sigs, fast=True)
        again = run_batch([Job(setup.ir(3), sc, fb) for sc, fb in zip(scs, fbs)], cfg, signals=sigs, fast=True)
    mine = [x for x in w if issubclass(x.category, RuntimeWarning) and "batched C kernel" in str(x.message)]
    assert len(mine) == 1 and "C compilation failed" in str(mine[0].message)
    assert got.batched_samples == got.samples and again.batched_samples == again.samples   # numba ran them
    np.testing.assert_array_equal(got.summary, c_sum)
    assert batch_backend.backend() == "numba" and "numba" in batch_backend.describe()
    monkeypatch.setitem(batch_backend._STATE, "c_failed", "")
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "auto")
    monkeypatch.setenv("RESETFX_CC", str(tmp_path / "missing-cc"))
    assert batch_backend.backend() == "numba"
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "fortran")
    with pytest.raises(ValueError):
        batch_backend.backend()


def test_threshold_follows_the_backend(monkeypatch):
    monkeypatch.setitem(batch_backend._STATE, "c_failed", "")
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "c")
    assert batch_backend.min_samples(1_000_000) == batch_backend.C_MIN_SAMPLES < 1_000_000
    assert batch_backend.min_jobs() == 1
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "numba")
    assert batch_backend.min_samples(1_000_000) == 1_000_000
    assert batch_backend.min_jobs() == batch_kernel.BATCH_MIN_JOBS


def test_wrong_arrays_are_refused(setup, use_c):
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 3)
    ck = c_kernel(ir, 2)
    with pytest.raises(ValueError):
        direct(ir, cfg, sigs, fbs, [(np.array([0, 1, 7]), 2)], False, kernel=ck)     # no job 7
    with pytest.raises(TypeError):
        direct(ir, cfg, sigs, fbs, [(np.arange(3), 2)], False, pm_fix=lambda pm: pm.astype(np.float32), kernel=ck)


def test_a_lone_job_runs_on_one_lane_until_the_scalar_kernel_is_compiled(setup, use_c, tmp_path, monkeypatch):
    """With C, a lone fault-free job runs in the batched kernel on one lane (no numba compile) while
    numba's scalar kernel for it is not compiled, and in that kernel once it is; the same bits."""
    monkeypatch.setenv("RESETFX_KERNEL_CACHE", str(tmp_path))       # nothing compiled yet
    # an IR of its own: another test in this process may have compiled the paper's IRs' kernels
    own = PaperSetup(kp_native=setup.kp_native_value * 1.01)
    ir, cfg = own.ir(3), own.cfg
    scs, sigs, fbs = mix(cfg, 1)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    for record in (False, True):
        got = run_batch([Job(ir, scs[0])], cfg, signals=sigs, record=record, fast=True)
        assert got.batched_samples == got.samples
        np.testing.assert_array_equal(got.summary, ref.summary)
        if record:
            assert_same_job(got, 0, ref, 0, "one lane")
    from resetfx.emulation.batch import prepare_fast_kernels
    prepare_fast_kernels([ir], cfg, batched=False)
    for record in (False, True):
        got = run_batch([Job(ir, scs[0])], cfg, signals=sigs, record=record, fast=True)
        assert got.batched_samples == 0
        np.testing.assert_array_equal(got.summary, ref.summary)


def test_a_cold_run_of_the_step_responses_compiles_no_generic_kernel(tmp_path):
    """With C, the step responses of a first run (one job per IR, traces kept, fresh caches) run in
    the C kernel: numba compiles neither the generic kernel (_run_job, _sim_one: 24 s of CPU) nor a
    specialised one for them (it did before: reproduce.generic_kernel compiled it ahead instead)."""
    import os
    import subprocess
    import sys
    from tests.experiments.test_reproduce import _GENERIC
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), RESETFX_KERNEL_CACHE=str(tmp_path / "kernels"),
               RESETFX_BATCH_BACKEND="c")
    compiled = subprocess.run([sys.executable, "-c", _GENERIC, "steps"], env=env, check=True, capture_output=True,
                              text=True).stdout.split()
    assert "_run_job" not in compiled and "_sim_one" not in compiled and "sim" not in compiled, compiled
    assert any((tmp_path / "kernels" / batch_c.CACHE_SUBDIR).iterdir())           # the C kernels it built


def test_numba_kernel_runs_a_batch_only_where_it_pays(setup, tmp_path, monkeypatch):
    """The tier between the back-ends (batch_backend.block_kernel): with a C compiler (``auto``),
    numba's batched kernel runs a batch once it is compiled in this process, or from the on-disk
    cache for a batch long enough to repay the load; otherwise the C kernel (half a second of
    compile instead of 3-10 s).  Forced C stays C; a lone job never goes to numba's kernel; the
    results are the same bits either way."""
    monkeypatch.setitem(batch_backend._STATE, "c_failed", "")
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "auto")
    monkeypatch.setenv("RESETFX_KERNEL_CACHE", str(tmp_path))
    own = PaperSetup(kp_native=setup.kp_native_value * 1.02)     # an IR no other test compiled in this process
    ir, cfg = own.ir(4), own.cfg
    order = 2
    if batch_backend.backend() != "c":
        pytest.skip("no working C compiler")
    n = 2 * batch_kernel.BATCH_MIN_JOBS
    # nothing compiled: C, even for a long batch (numba's compile pays from 1e9 samples)
    assert batch_backend.block_kernel(ir, order, samples=50_000_000).backend == "c"
    assert batch_backend.block_kernel(ir, order, samples=batch_backend.NUMBA_COMPILE_MIN_SAMPLES).backend == "numba"
    # numba's compiled ahead in this process: it runs every batch of several jobs, not a lone one
    from resetfx.emulation.batch import prepare_fast_kernels
    scs, sigs, fbs = mix(cfg, n)
    ref = run_batch([Job(ir, sc) for sc in scs], cfg, signals=sigs, fast=True)     # C (nothing else compiled)
    prepare_fast_kernels([ir], cfg, batched="numba", scalar=False)
    assert batch_kernel.batch_kernel_loaded(ir, order)
    assert batch_backend.block_kernel(ir, order, samples=1).backend == "numba"
    assert batch_backend.block_kernel(ir, order, samples=0).backend == "c"          # a lone job
    got = run_batch([Job(ir, sc) for sc in scs], cfg, signals=sigs, fast=True)
    np.testing.assert_array_equal(got.summary, ref.summary)
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "c")                               # forced: C
    assert batch_backend.block_kernel(ir, order, samples=1).backend == "c"
    # on disk but not loaded (another process compiled it): a short batch stays in C, a long one loads it
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "auto")
    monkeypatch.setattr(batch_kernel, "batch_kernel_loaded", lambda *a, **k: False)
    monkeypatch.setattr(batch_backend, "batch_kernel_loaded", lambda *a, **k: False)
    assert batch_kernel.batch_kernel_available(ir, order)
    assert batch_backend.block_kernel(ir, order, samples=1_000_000).backend == "c"
    assert batch_backend.block_kernel(ir, order, samples=batch_backend.NUMBA_LOAD_MIN_SAMPLES).backend == "numba"


def test_a_batch_builds_the_objects_of_its_irs_at_once(setup, use_c, tmp_path, monkeypatch):
    """Several IRs with no object yet: plan builds them on numba's threads at once (a lock per
    object); every one is built, once, and the batch's results are the scalar kernels' bits."""
    monkeypatch.setenv("RESETFX_KERNEL_CACHE", str(tmp_path))
    own = PaperSetup(kp_native=setup.kp_native_value * 1.03)     # IRs no other test built in this process
    irs, cfg = [own.ir(s) for s in (1, 2, 3)], own.cfg
    scs, sigs, fbs = mix(cfg, 2)
    jobs = [Job(ir, sc) for ir in irs for sc in scs]
    got = run_batch(jobs, cfg, signals=[s for _ in irs for s in sigs], fast=True)
    assert got.batched_samples == got.samples
    assert len(list(tmp_path.rglob("*.so"))) == len(irs)
    monkeypatch.setenv(batch_kernel.BATCH_ENV, "0")                 # the truth: no batched kernel at all
    ref = run_batch(jobs, cfg, signals=[s for _ in irs for s in sigs], fast=False)
    np.testing.assert_array_equal(got.summary, ref.summary)

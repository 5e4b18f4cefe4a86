"""The batched closed-loop kernel (resetfx.emulation.batch_kernel + templates/python/batch_kernel.py.j2)
against the generic closed-loop kernel (the flat-IR interpreter, itself held bit-exact against a
plain-Python loop in test_loop.py and test_plant_delay.py), sample by sample and statistic by
statistic:

* whatever the number of lanes (1, 3, 8, 16 on a queue of 10 jobs, a batch of 17 jobs), the order of
  the jobs (shuffled) and the number of threads (1, 2), with lanes refilled from the queue when their
  run ends (mixed lengths, an empty run), and a refill that forgets to clear a lane's state is caught;
* on lanes that saturate the DAC, reset at every sample (an IR without Zeno guard, open loop),
  diverge (a non-finite disturbance: the lane stops, the others go on), run open loop, differ in
  length, and on a plant with an input delay;
* a plant perturbed by one ulp changes the results (the comparison can fail);
* jobs with faults, and with numba lone jobs, go to the scalar kernels, and ``RESETFX_BATCH_KERNEL=0`` turns
  batching off, with the same results.
"""
from __future__ import annotations

from dataclasses import replace

import numba
import numpy as np
import pytest

from resetfx.emulation import batch_backend, batch_kernel, batch_queues, emulate, kernel_args as ka, signals, vector_width
from resetfx.emulation.batch import Job, run_batch
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.faults import Faults, StuckDac
from resetfx.experiments.paper import PaperSetup
from resetfx.fixedpoint import quantise
from resetfx.model import discretise
from resetfx.model.paper import PiCgLpDesign
from resetfx.model.plant import PlantSpec

TRACE_FIELDS = ("position_m", "counts", "error_counts", "dac", "dac_command", "resets")


@pytest.fixture(scope="module")
def setup():
    return PaperSetup()


def mix(cfg: LoopConfig, n_jobs: int = 17):
    """Jobs of one IR that differ in length, frequency, seed and feedback; job 1 saturates the DAC,
    job 2 diverges at sample 700 (a NaN disturbance), job 3 runs open loop."""
    scs, sigs, fbs = [], [], []
    for i in range(n_jobs):
        sc = Scenario(amplitude_m=(400e-6 if i == 1 else 10e-6), freq_hz=float(20 + 37 * i), noise_level=0.01,
                      disturbance_level=0.1, seed=i, duration_s=0.03 + 0.004 * (i % 5), t_ss_s=0.01)
        s = signals.make_signals(sc, cfg)
        if i == 2:
            d = s.dist_in.copy()
            d[700] = np.nan
            s = signals.Signals(s.ref_counts, s.noise_m, d, s.k_ss)
        scs.append(sc)
        sigs.append(s)
        fbs.append(i != 3)
    return scs, sigs, fbs


def reference(ir, cfg, scs, sigs, fbs, monkeypatch):
    """Every job alone in the generic kernel (no batching, no specialised kernel)."""
    monkeypatch.setenv(batch_kernel.BATCH_ENV, "0")
    try:
        return run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], cfg, record=True, signals=sigs, fast=False)
    finally:
        monkeypatch.delenv(batch_kernel.BATCH_ENV)


def assert_same_job(a, ia, b, ib, what):
    np.testing.assert_array_equal(a.summary[ia], b.summary[ib], err_msg=f"{what}: summary")
    for f in TRACE_FIELDS:
        np.testing.assert_array_equal(getattr(a.traces[ia], f), getattr(b.traces[ib], f), err_msg=f"{what}: {f}")


def direct(ir, cfg, sigs, fbs, queues, record, pm_fix=None, kernel=None):
    """The batched kernel on explicit queues ``(job indices, lanes)`` (as run_batch would call it)."""
    jobs = [Job(ir, Scenario(), fb) for fb in fbs]
    ctrl = ka.controller_tables([ir], cfg)
    jt = ka.job_tables(jobs, sigs, [0] * len(jobs))
    out = ka.trace_tables(int(jt.sig_off[-1]), len(jobs), record)
    args = ka.BatchArgs(ctrl, ka.loop_constants(cfg), jt, out)
    pv = ka._plant_view(0, ctrl)
    pm = batch_kernel.plant_vector(pv.phi1, pv.gam1, pv.phi2, pv.gam2, pv.cvec, pv.dfeed)
    if pm_fix is not None:
        pm = pm_fix(pm)
    bk = kernel or batch_kernel.batch_kernel(ir, pv.phi1.shape[0], strict=True)
    stats = batch_kernel.run_blocks([(bk, np.asarray(q, dtype=np.int64), lanes, ka._registers(0, ctrl), pm,
                                      int(pv.qdelay)) for q, lanes in queues], args, parallel=False)
    return out, jt, stats


def check_order_and_threads(ir, cfg, scs, sigs, fbs, ref, seed):
    """run_batch on the jobs shuffled, on 1 and 2 threads, with and without traces: every job (all
    of them in the batched kernel) equals its reference run."""
    perm = np.random.default_rng(seed).permutation(len(scs))
    old = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            got = run_batch([Job(ir, scs[i], fbs[i]) for i in perm], cfg, record=True,
                            signals=[sigs[i] for i in perm], fast=True)
            assert got.batched_samples == got.samples
            for k, i in enumerate(perm):
                assert_same_job(got, k, ref, i, f"{threads} threads, job {i}")
            summ = run_batch([Job(ir, scs[i], fbs[i]) for i in perm], cfg, signals=[sigs[i] for i in perm],
                             fast=True).summary
            np.testing.assert_array_equal(summ, ref.summary[perm])
    finally:
        numba.set_num_threads(old)


def test_run_batch_bit_identical_whatever_order_and_threads(setup, monkeypatch):
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    # the mix covers what it claims
    assert ref.summary[1, 7] > 100                           # DAC saturated samples
    assert ref.summary[2, 8] == 1.0 and ref.summary[:, 8].sum() == 1.0   # exactly one lane diverged
    assert ref.traces[2].dac[700:].max() == 0 and ref.traces[2].dac[:700].any()
    assert not np.array_equal(ref.traces[3].dac, ref.traces[4].dac[:ref.traces[3].dac.shape[0]])
    check_order_and_threads(ir, cfg, scs, sigs, fbs, ref, 5)
    assert batch_backend.block_available(ir, 2, "block") and batch_backend.block_available(ir, 2, "block_record")


@pytest.mark.parametrize("lanes", [1, 3, 8, 16])
def test_every_lane_count_gives_the_same_samples(setup, monkeypatch, lanes):
    """One queue of 10 jobs (mixed lengths, shuffled, one of them empty) on 1, 3, 8 and 16 lanes:
    with fewer lanes than jobs every lane is refilled (the queue's next job starts where a run ended)."""
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 9)
    sigs.append(signals.Signals(np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0), 0))   # an empty run
    fbs.append(True)
    ref = reference(ir, cfg, scs, sigs[:-1], fbs[:-1], monkeypatch)
    order = np.random.default_rng(lanes).permutation(len(sigs))
    lens = np.array([s.ref_counts.shape[0] for s in sigs])
    for record in (True, False):
        out, jt, stats = direct(ir, cfg, sigs, fbs, [(order, lanes)], record)
        np.testing.assert_array_equal(out.summ[:-1], ref.summary, err_msg=f"{lanes} lanes, record={record}")
        assert out.summ[-1, 8] == 0.0 and out.summ[-1, 4] == 0.0    # the empty run: nothing counted
        assert stats.samples == lens.sum()
        # lanes refill: the kernel's busy lanes stepped fewer lane-samples than with every lane
        # waiting for the longest run (no refill); it steps whole vectors of lanes
        steps, rest = divmod(stats.lane_samples, batch_queues.stepped_lanes(lanes))
        assert rest == 0 and steps * min(lanes, len(order)) < lanes * lens.max() * -(-len(order) // lanes)
        if lanes == 1:
            assert steps == lens.sum()                                # one lane is never idle
        if record:
            for i, t in enumerate(ref.traces):
                v = ka._trace_view(i, jt, out)
                for mine, theirs in ((v.tr_y, t.position_m), (v.tr_cnt, t.counts), (v.tr_e, t.error_counts),
                                     (v.tr_dac, t.dac), (v.tr_cmd, t.dac_command), (v.tr_res, t.resets)):
                    np.testing.assert_array_equal(mine, theirs, err_msg=f"{lanes} lanes, job {i}")


@pytest.mark.parametrize("cleared", ["plant state", "statistics", "register"])
def test_a_lane_refilled_without_clearing_is_caught(setup, monkeypatch, cleared):
    """The comparison can fail on a refill: the same kernel with one of the lines that clear a lane
    for its next job deleted (plant state, statistics, one register) disagrees with the reference;
    the first run of each lane (cleared at the start) still agrees."""
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 6)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    src = batch_kernel.render_batch_kernel(ir, 2)
    lines = src.splitlines(keepends=True)
    hit = [i for i, ln in enumerate(lines) if f"# refill: {cleared}" in ln]
    assert hit
    # the clearing runs once per lane before the first run as well; keep it there by making the
    # broken line depend on "first" (the lane's first job), as a forgotten refill clear would
    i = hit[0]
    ind = lines[i][:len(lines[i]) - len(lines[i].lstrip())]
    lines[i] = f"{ind}if first:\n{ind}    {lines[i].lstrip()}"
    mod, path = emulate.import_generated("resetfx_batch_test_broken_" + cleared.replace(" ", "_"), "".join(lines))
    broken = batch_kernel.BatchKernel(ir.digest(), 2, "broken", path, mod)
    out, _, _ = direct(ir, cfg, sigs, fbs, [(np.arange(6), 2)], False, kernel=broken)
    assert np.array_equal(out.summ[:2], ref.summary[:2])           # the lanes' first runs: right
    assert not np.array_equal(out.summ[2:], ref.summary[2:])       # the refilled runs: caught
    out, _, _ = direct(ir, cfg, sigs, fbs, [(np.arange(6), 2)], False)
    np.testing.assert_array_equal(out.summ, ref.summary)


def test_a_plant_one_ulp_off_is_caught(setup, monkeypatch):
    """The comparison above can fail: the same kernel with one plant coefficient moved by one ulp."""
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 4)
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)

    def nudge(pm):
        pm = pm.copy()
        pm[0] = np.nextafter(pm[0], np.inf)
        return pm

    out, _, _ = direct(ir, cfg, sigs, fbs, [(np.arange(4), 4)], False, nudge)
    assert not np.array_equal(out.summ, ref.summary)
    out, _, _ = direct(ir, cfg, sigs, fbs, [(np.arange(4), 4)], False)
    np.testing.assert_array_equal(out.summ, ref.summary)


def test_reset_at_every_sample_without_zeno_guard(monkeypatch):
    """An IR without Zeno guard, open loop, an error that changes sign every sample: a reset per sample."""
    policy = replace(quantise.POLICIES["default"], zeno_guard=False)
    ir = quantise.build_ir(discretise.discretise(PiCgLpDesign(kp=20.0).controller(1), 20_000), policy)
    cfg = LoopConfig()
    n = 2000
    scs, sigs = [], []
    for i in range(3):
        ref_counts = np.where(np.arange(n) % 2 == 0, 50 + 10 * i, -50 - 10 * i).astype(np.int64)
        sigs.append(signals.Signals(ref_counts, np.zeros(n), np.zeros(n), 10))
        scs.append(Scenario(duration_s=n / cfg.rate_hz, t_ss_s=0.0))
    fbs = [False] * 3
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    assert ref.traces[0].resets[20:].min() == 1                 # every sample resets
    got = run_batch([Job(ir, sc, False) for sc in scs], cfg, record=True, signals=sigs, fast=True)
    for i in range(3):
        assert_same_job(got, i, ref, i, f"job {i}")


def test_plant_with_input_delay(monkeypatch):
    dc = discretise.discretise(PiCgLpDesign(kp=20.0).controller(1), 20_000)
    ir = quantise.build_ir(dc, quantise.POLICIES["default"])
    delayed = LoopConfig(plant=PlantSpec(input_delay_s=2.3 / 20_000))
    scs, sigs, fbs = mix(delayed, 5)
    ref = reference(ir, delayed, scs, sigs, fbs, monkeypatch)
    got = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], delayed, record=True, signals=sigs, fast=True)
    for i in range(5):
        assert_same_job(got, i, ref, i, f"job {i}")
    plain = run_batch([Job(ir, sc, fb) for sc, fb in zip(scs, fbs)], LoopConfig(), fast=True)
    assert not np.array_equal(plain.summary, got.summary)        # the delay matters


def test_a_huge_finite_output_latches_the_rail_the_exact_loop_latches(setup, monkeypatch):
    """A disturbance of 1e30 drives y far beyond the int64 range of the counts while it stays finite:
    every kernel latches the int32 rail of the exact arithmetic (reference_loop: Python integers).
    (numba's floor converts to int64, undefined there: the vectorised kernel latched the negative
    rail for a huge positive output, the scalar ones the positive rail.)"""
    from resetfx.emulation.reference_loop import reference_closed_loop
    ir, cfg = setup.ir(1), setup.cfg
    n = 600
    scs, sigs = [], []
    for i in range(4):
        d = np.zeros(n)
        d[100 + 10 * i:] = (1e30, -1e30, 3e28, -5e27)[i]
        sigs.append(signals.Signals(np.zeros(n, dtype=np.int64), np.zeros(n), d, 10))
        scs.append(Scenario(duration_s=n / cfg.rate_hz, t_ss_s=0.0))
    fbs = [True] * 4
    ref = reference(ir, cfg, scs, sigs, fbs, monkeypatch)
    got = run_batch([Job(ir, sc) for sc in scs], cfg, record=True, signals=sigs, fast=True)
    for backend in ("numba", "c"):       # a lone job: numba's scalar sim_fixed, or the C kernel on one lane
        monkeypatch.setenv(batch_backend.BACKEND_ENV, backend)
        one = run_batch([Job(ir, scs[0])], cfg, signals=sigs[:1], fast=True)
        np.testing.assert_array_equal(one.summary[0], ref.summary[0])
    monkeypatch.delenv(batch_backend.BACKEND_ENV)
    rails = set()
    for i in range(4):
        counts, dac = reference_closed_loop(ir, cfg, sigs[i])
        assert counts.shape[0] == n                                             # y stayed finite
        np.testing.assert_array_equal(ref.traces[i].counts, counts, err_msg=f"generic, job {i}")
        np.testing.assert_array_equal(ref.traces[i].dac, dac, err_msg=f"generic, job {i}")
        assert_same_job(got, i, ref, i, f"batched, job {i}")
        rails |= set(np.unique(counts[np.abs(counts) > 2**30]).tolist())
        assert np.abs(ref.traces[i].position_m).max() / cfg.encoder_resolution_m > 2.0**66   # beyond int64
    assert rails == {2147483647, -2147483648}                                  # both rails latched


def test_queues_are_balanced_and_sorted_by_length():
    lens = np.array([5, 50, 7, 40, 9] + [10] * 12)
    qs = batch_kernel.queues_of(np.arange(17), lens, 2)
    assert sorted(q.shape[0] for q, _, _ in qs) == [8, 9]
    assert {int(q[0]) for q, _, _ in qs} == {1, 3}                       # longest first, dealt in turn
    assert all(np.all(np.diff(lens[q]) <= 0) for q, _, _ in qs)
    assert sorted(np.concatenate([q for q, _, _ in qs]).tolist()) == list(range(17))
    for q, lanes, work in qs:                                            # the work is the kernel's steps
        assert lanes in batch_kernel.LANE_CHOICES
        assert work == lanes * batch_kernel.lane_steps(lens[q].tolist(), lanes)
    # a queue steps whole vectors of lanes: five jobs cost 8 lanes (4 or 8 per vector), not 5
    (q5, lanes5, work5), = batch_kernel.queues_of(np.arange(5), np.full(5, 100), 1)
    assert work5 == 8 * 100 == batch_queues.stepped_lanes(lanes5) * 100
    assert len(batch_kernel.queues_of(np.arange(3), lens[:3], 8)) == 3      # no empty queue
    with pytest.raises(ValueError):
        batch_kernel.queues_of(np.arange(3), lens[:3], 1, batch_kernel.BLOCK_LANES + 1)


def test_lane_schedule_and_choice():
    """The schedule model is list scheduling; the lane count is the busiest of the choices."""
    assert batch_kernel.lane_steps([10, 10, 10, 10], 2) == 20
    assert batch_kernel.lane_steps([30, 10, 10, 10], 2) == 30            # one lane runs three short runs
    assert batch_kernel.lane_steps([], 4) == 0
    assert batch_kernel.best_lanes([100] * 16) == 16                     # all equal: widest
    assert batch_kernel.best_lanes([100] * 20) == 4                      # 5 waves of 4 beat 16 + 4 idle lanes
    assert batch_kernel.best_lanes([7, 5, 3]) == 3
    assert list(batch_kernel.queues_per_ir(np.array([10, 10, 10, 10]), 2)) == [1, 1, 1, 1]
    assert list(batch_kernel.queues_per_ir(np.array([90, 10]), 2)) == [2, 1]


def test_the_tables_split_no_ir_into_queues_that_cost_more(setup):
    """The jobs of the paper's tables (seven IRs, three of them with five jobs): costed in whole
    vectors of lanes, no five-job IR is split in two (two vectors of mostly idle lanes), and the
    threads' makespan is shorter than with the split the busy-lane count chose (1.89 -> 1.96 cores)."""
    from resetfx.experiments import paper_tables
    by: dict = {}
    for j in paper_tables.table_jobs(setup, paper_tables.ReproSettings()):
        by.setdefault(j.controller, []).append(j.scenario.n_samples(setup.cfg.rate_hz))
    lens = [np.array(v) for v in by.values()]
    work = np.array([l.sum() for l in lens])

    def tasks_of(i, n):
        return [w for _, _, w in batch_kernel.queues_of(np.arange(len(lens[i])), lens[i], n)]

    def span(qs):
        return batch_queues.makespan([c for i, n in enumerate(qs.tolist()) for c in tasks_of(i, n)], 2)

    costed = batch_kernel.queues_per_ir(work, 2, tasks_of)
    busy_only = batch_kernel.queues_per_ir(work, 2)
    assert all(n == 1 for n, l in zip(costed.tolist(), lens) if len(l) <= 8)
    assert any(n > 1 for n, l in zip(busy_only.tolist(), lens) if len(l) <= 8)      # what it did before
    assert span(costed) <= span(busy_only)
    if vector_width.vector_lanes() == 8:               # with 4 lanes per vector the split cost the same
        assert span(costed) < span(busy_only)


def test_faults_and_lone_jobs_fall_back_with_the_same_results(setup, monkeypatch):
    ir, cfg = setup.ir(1), setup.cfg
    scs, sigs, fbs = mix(cfg, 4)
    scs[1] = replace(scs[1], faults=Faults(stuck_dac=(StuckDac(200, 400),)))
    jobs = [Job(ir, sc, fb) for sc, fb in zip(scs, fbs)]
    ctrl = ka.controller_tables([ir], cfg)
    jt = ka.job_tables(jobs, sigs, [0] * 4)
    plan = batch_backend.plan([ir], ctrl, jt, np.diff(jt.sig_off), "on", 0)
    assert [list(p[2]) for p in plan] == [[0, 2, 3]]             # the faulty job is not batched
    assert batch_backend.plan([ir], ctrl, jt, np.diff(jt.sig_off), "off", 0) == []
    monkeypatch.setenv(batch_backend.BACKEND_ENV, "numba")
    assert batch_backend.plan([ir], ka.controller_tables([ir], cfg), ka.job_tables(jobs[:1], sigs[:1], [0]),
                              np.diff(jt.sig_off)[:1], "on", 0) == []   # a lone job: numba's scalar kernel
    monkeypatch.delenv(batch_backend.BACKEND_ENV)
    got = run_batch(jobs, cfg, record=True, signals=sigs, fast=True)
    monkeypatch.setenv(batch_kernel.BATCH_ENV, "0")
    assert batch_backend.plan([ir], ctrl, jt, np.diff(jt.sig_off), "on", 0) == []
    ref = run_batch(jobs, cfg, record=True, signals=sigs, fast=False)
    for i in range(4):
        assert_same_job(got, i, ref, i, f"job {i}")


def test_generated_source_is_deterministic_and_strict(setup):
    """Same IR, same text; no fastmath (which would reassociate the float64 plant), and the
    arithmetic imported from the one definition."""
    ir = setup.ir(1)
    a = batch_kernel.render_batch_kernel(ir, 2)
    assert a == batch_kernel.render_batch_kernel(ir, 2)
    assert "fastmath=" not in a and "parallel=True" not in a
    assert "from resetfx.emulation.emulate import fit_nb as fit" in a
    assert "def block(" in a and "def block_record(" in a
    with pytest.raises(ValueError):
        batch_kernel.batch_kernel(ir, batch_kernel.MAX_PLANT_ORDER + 1, strict=True)

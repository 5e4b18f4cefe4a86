"""The Python API of the loop emulator: run many closed-loop simulations and collect the results.

Owns :class:`Job` (a controller in the loop with a scenario), :class:`Trace`, :class:`BatchResult`,
:func:`run_batch`, :func:`simulate` and :func:`prepare_fast_kernels`, and the choice of kernel per
controller.  The loop runs in compiled numba code (no per-sample Python) in three kernels that are
bit-identical (:mod:`resetfx.emulation.kernel`, :mod:`resetfx.emulation.batch_kernel`):

* the generic kernel: any controller, the IR through the flat-array interpreter or a float64
  controller (:class:`resetfx.emulation.float_controller.FloatLoopController`, the arithmetic of
  :class:`resetfx.model.discretise.FloatController`), for float-versus-fixed comparisons;
* the kernel specialised per IR (:func:`resetfx.emulation.emulate.fast_kernel`): the same loop with
  the IR's schedule inlined, 3-4 times faster than the generic one and about as fast as a gcc -O2
  build of the same loop around the generated C (``benchmarks/bench_loop.py``);
* the batched kernel per (IR, plant order), compiled by gcc or by numba
  (:mod:`resetfx.emulation.batch_backend`): blocks of simulations of one IR advanced together,
  vectorised across them (SIMD), for the fault-free jobs of an IR that
  :func:`resetfx.emulation.batch_backend.plan` gives it (with numba at least
  :data:`resetfx.emulation.batch_kernel.BATCH_MIN_JOBS` of them; jobs with faults, float
  controllers and the rest run in the other two).

:func:`run_batch` picks per controller (``fast``) and returns summary statistics
(:data:`resetfx.emulation.loop_blocks.SUMMARY_FIELDS`), optionally the full traces.  The loop's
timeline is in :mod:`resetfx.emulation.loop_blocks`, its configuration in
:mod:`resetfx.emulation.config`, its signals in :mod:`resetfx.emulation.signals`.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Sequence

import numba
import numpy as np

from resetfx.core import budget
from resetfx.core.errors import SpecError
from resetfx.emulation import batch_backend, batch_kernel, batch_queues, emulate
from resetfx.emulation.config import LoopConfig, Scenario
from resetfx.emulation.float_controller import Controllerish, _as_controller
from resetfx.emulation.kernel import job_entries, run_fast, run_generic
from resetfx.emulation.kernel_args import (BatchArgs, _plant_view, _registers, _trace_view, controller_tables,
                                           job_tables, loop_constants, trace_tables)
from resetfx.emulation.loop_blocks import N_SUMMARY, SUMMARY_FIELDS, SUMMARY_INDEX
from resetfx.emulation.signals import Signals, make_signals
from resetfx.fixedpoint.ir import ControllerIR


@dataclass(frozen=True)
class Job:
    """One simulation: a controller (fixed IR or float) in the loop with a scenario.
    ``feedback=False`` opens the loop (the error input is the reference itself)."""

    controller: Controllerish
    scenario: Scenario
    feedback: bool = True
    tag: tuple = ()


@dataclass(frozen=True)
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


@dataclass(frozen=True)
class BatchResult:
    """Summary statistics of every job of a batch (one row each), optionally their traces."""

    jobs: tuple[Job, ...]
    summary: np.ndarray                 # (n_jobs, N_SUMMARY)
    traces: list[Trace] | None
    wall_s: float = 0.0                 # kernel wall time, seconds
    samples: int = 0                    # loop samples simulated
    batched_samples: int = 0            # of which in the batched kernel
    lane_samples: int = 0               # lane-samples the batched kernel stepped (busy and idle)
    batched_cpu_s: float = 0.0          # CPU seconds of the batched kernel's calls

    def field(self, name: str) -> np.ndarray:
        """Column ``name`` (one of :data:`SUMMARY_FIELDS`) of the summary, one value per job."""
        if name not in SUMMARY_INDEX:
            raise SpecError("summary field", f"unknown {name!r}", ", ".join(SUMMARY_FIELDS))
        return self.summary[:, SUMMARY_INDEX[name]]

    def row(self, i: int) -> dict[str, float]:
        """The summary of job ``i`` by field name."""
        return {k: float(self.summary[i, j]) for k, j in SUMMARY_INDEX.items()}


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


def _available(c: ControllerIR, entry: str, order: int) -> bool:
    if entry == "sim_fixed":
        return batch_kernel.batch_kernel_available(c, order, "sim_fixed")
    return emulate.fast_kernel_available(c, entry)


def _fast_kernels(ctrls, cidx: np.ndarray, lens: np.ndarray, mode: str, entries, orders) -> tuple[dict, dict]:
    """The IR controllers (by row) that run in their specialised kernels, and those kernels:
    (:class:`~resetfx.emulation.emulate.FastKernel` per row, the
    :class:`~resetfx.emulation.batch_kernel.BatchKernel` whose ``sim_fixed`` runs the row's
    fault-free jobs without traces).  ``cidx`` -1: a job the batched kernel runs; ``entries``: where
    each job would run (:func:`resetfx.emulation.kernel.job_entries`); ``orders``: plant order per row."""
    kernels: dict[int, emulate.FastKernel] = {}
    fixed: dict[int, batch_kernel.BatchKernel] = {}
    if mode == "off":
        return kernels, fixed
    keep = cidx >= 0
    per_ctrl = np.bincount(cidx[keep], weights=lens[keep], minlength=len(ctrls))
    for ci, c in enumerate(ctrls):
        if not np.any(cidx == ci) or not isinstance(c, ControllerIR):
            continue
        needed = {entries[s] for s in np.flatnonzero(cidx == ci).tolist()}
        if mode == "on" or per_ctrl[ci] >= FAST_MIN_SAMPLES or all(_available(c, e, orders[ci]) for e in needed):
            fk = emulate.fast_kernel(c)
            if fk is None:
                continue
            kernels[ci] = fk
            bk = batch_kernel.batch_kernel(c, orders[ci]) if "sim_fixed" in needed else None
            if bk is not None:
                fixed[ci] = bk
    return kernels, fixed


def run_batch(jobs: Sequence[Job], cfg: LoopConfig = LoopConfig(), record: bool = False, parallel: bool = True,
              signals: Sequence[Signals] | None = None, fast: bool | str = "auto", *,
              batch_kernels: bool | str = True) -> BatchResult:
    """Run many closed-loop simulations in compiled code, over all cores when ``parallel``.

    Several fault-free jobs of one IR run in its batched kernel (blocks of jobs advanced together,
    vectorised across them, blocks spread over threads; :mod:`resetfx.emulation.batch_kernel`,
    off with ``RESETFX_BATCH_KERNEL=0``); other fixed-point jobs run in the kernel specialised for
    their IR (the closed loop with the controller's schedule inlined,
    :func:`resetfx.emulation.emulate.fast_kernel`; jobs spread over threads).  Both are used when
    ``fast`` is True, or with ``"auto"`` when already compiled or when the batch is long enough to
    pay for compiling (:data:`FAST_MIN_SAMPLES`); every other job runs in the generic kernel.  All
    three kernels are bit-identical.

    Results do not depend on ``parallel``, ``fast`` or the order of ``jobs``: every job is a
    deterministic function of its controller, scenario (seed, faults) and ``cfg``.

    Parameters
    ----------
    jobs : sequence of Job
        The simulations.
    cfg : LoopConfig
        The loop hardware, shared by every job.
    record : bool
        Keep the full traces (:class:`Trace`, one per job).
    parallel : bool
        Spread the jobs over numba's threads.
    signals : sequence of Signals, optional
        The reference/noise/disturbance arrays of each job instead of :func:`make_signals`.
    fast : bool or "auto"
        Use the specialised kernels (overridden by the environment variable :data:`FAST_ENV`).
    batch_kernels : bool or "numba"
        False: no batched kernel, every job in the scalar kernels (what compiles those ahead);
        ``"numba"``: numba's batched kernels, whatever the back-end (what compiles them ahead).

    Returns
    -------
    BatchResult
        One summary row per job (in the order of ``jobs``), the traces when ``record``.
    """
    if not isinstance(cfg, LoopConfig):
        raise SpecError("loop", f"expected a LoopConfig, got {type(cfg).__name__}", "a LoopConfig")
    mode = _fast_mode(fast)
    jobs = tuple(jobs)
    if not jobs:
        return BatchResult(jobs, np.zeros((0, N_SUMMARY)), [] if record else None)
    ctrls, index, cidx = [], {}, []
    for j in jobs:
        if not isinstance(j, Job):
            raise SpecError("jobs", f"expected Job, got {type(j).__name__}", "resetfx.emulation.batch.Job")
        c = _as_controller(j.controller)
        key = id(j.controller)
        if key not in index:
            index[key] = len(ctrls)
            ctrls.append(c)
        cidx.append(index[key])
    ctrl = controller_tables(ctrls, cfg)
    if signals is None:
        # the batch's arrays are estimated (and refused over the budget) before any is made
        total_n = sum(j.scenario.n_samples(cfg.rate_hz) for j in jobs)
        budget.check_memory("loop.rate_hz", budget.loop_batch_bytes(total_n, record),
                            f"a batch of {len(jobs)} closed-loop runs ({total_n} samples)",
                            "fewer or shorter runs per batch, or a lower loop.rate_hz")
        signals = [make_signals(j.scenario, cfg) for j in jobs]
    elif len(signals) != len(jobs):
        raise SpecError("signals", f"{len(signals)} signal sets for {len(jobs)} jobs", "one per job")
    jt = job_tables(jobs, signals, cidx)
    total = int(jt.sig_off[-1])
    args = BatchArgs(ctrl, loop_constants(cfg), jt, trace_tables(total, len(jobs), record))
    lens = np.diff(jt.sig_off)
    order = np.argsort(-lens, kind="stable").astype(np.int64)     # longest first: good load balance
    # several fault-free jobs of one IR: its batched kernel (SIMD across the jobs); the rest in
    # the scalar kernels (specialised or generic)
    batched = (batch_backend.plan(ctrls, ctrl, jt, lens, mode, FAST_MIN_SAMPLES, "block_record" if record else "block",
                                  numba=batch_kernels == "numba") if batch_kernels else [])
    in_batched = np.zeros(len(jobs), dtype=bool)
    for _, _, idx in batched:
        in_batched[idx] = True
    kernels, fixed = _fast_kernels(ctrls, np.where(in_batched, -1, jt.cidx), lens, mode,
                                   job_entries(np.arange(len(jobs), dtype=np.int64), args),
                                   [int(p.shape[0]) for p in ctrl.phi1_all])
    is_fast = np.array([cidx[s] in kernels for s in range(len(jobs))], dtype=bool)
    rest = order[~in_batched[order]]
    order_g = rest[~is_fast[rest]]
    order_f = rest[is_fast[rest]]

    t0 = time.perf_counter()
    tasks = []
    n_queues = batch_queues.queues_per_ir(
        np.array([lens[idx].sum() for _, _, idx in batched]), numba.get_num_threads() if parallel else 1,
        lambda i, n: [w for _, _, w in batch_queues.queues_of(batched[i][2], lens[batched[i][2]], n)])
    for (c, bk, idx), nq in zip(batched, n_queues):
        pv = _plant_view(c, ctrl)
        pm = batch_kernel.plant_vector(pv.phi1, pv.gam1, pv.phi2, pv.gam2, pv.cvec, pv.dfeed)
        tasks += [(bk, q, lanes, _registers(c, ctrl), pm, int(pv.qdelay), work)
                  for q, lanes, work in batch_queues.queues_of(idx, lens[idx], int(nq))]
    lane_stats = batch_kernel.BlockStats()
    if tasks:
        tasks.sort(key=lambda t: -t[6])                           # the most work first: load balance
        lane_stats = batch_kernel.run_blocks([t[:6] for t in tasks], args, parallel)
    if order_g.shape[0]:
        run_generic(order_g, args, parallel)
    if order_f.shape[0]:
        for c, entry in run_fast(order_f, args, kernels, parallel, fixed):
            if entry == "sim_fixed":
                batch_kernel.mark_compiled(fixed[c], entry)
            else:
                emulate.mark_compiled(kernels[c], entry)
    wall = time.perf_counter() - t0
    traces = None
    if record:
        traces = []
        for i, s in enumerate(signals):
            v = _trace_view(i, jt, args.out)
            dac, cmd = v.tr_dac.copy(), v.tr_cmd.copy()
            if isinstance(ctrls[cidx[i]], ControllerIR) or ctrls[cidx[i]].dac_rounding == "half_up":
                dac, cmd = dac.astype(np.int64), cmd.astype(np.int64)
            # the signals' arrays may be shared, read-only (signals._PART_CACHE): a trace owns copies
            traces.append(Trace(np.arange(v.tr_y.shape[0]) / cfg.rate_hz, s.ref_counts.copy(), v.tr_y.copy(),
                                v.tr_cnt.copy(), v.tr_e.copy(), dac, v.tr_res.copy(), s.noise_m.copy(),
                                s.dist_in.copy(), s.k_ss, cmd))
    return BatchResult(jobs, args.out.summ, traces, wall, total, lane_stats.samples, lane_stats.lane_samples,
                       lane_stats.cpu_s)


@dataclass(frozen=True)
class LoopResult:
    """One simulation: its summary by field name, its trace (when recorded) and its scenario."""

    summary: dict[str, float]
    trace: Trace | None
    scenario: Scenario


def simulate(controller: Controllerish, cfg: LoopConfig = LoopConfig(), scenario: Scenario = Scenario(),
             record: bool = False, feedback: bool = True, fast: bool | str = "auto") -> LoopResult:
    """One closed-loop simulation (single thread).  See :func:`run_batch` for many (and ``fast``).

    Parameters
    ----------
    controller : ControllerIR, FloatLoopController or DiscreteController
        The controller in the loop (a DiscreteController runs as a default FloatLoopController).
    cfg : LoopConfig
        The loop hardware.
    scenario : Scenario
        The experiment.
    record : bool
        Keep the full trace.
    feedback : bool
        False opens the loop (the error input is the reference itself).
    fast : bool or "auto"
        As for :func:`run_batch`.

    Returns
    -------
    LoopResult
    """
    br = run_batch([Job(controller, scenario, feedback)], cfg, record=record, parallel=False, fast=fast)
    return LoopResult(br.row(0), br.traces[0] if record else None, scenario)


def prepare_fast_kernels(controllers: Sequence[ControllerIR], cfg: LoopConfig = LoopConfig(),
                         batched: bool | str = True, scalar: bool = True) -> int:
    """Compile (or load from the on-disk cache) the specialised closed-loop kernels of
    ``controllers`` ahead of time (and their batched kernels, without traces), so that later
    :func:`run_batch` calls use them whatever their size (``fast="auto"``) and no compile lands
    inside a timed run.

    Parameters
    ----------
    controllers : sequence of ControllerIR
        The IRs (other controllers are skipped).
    cfg : LoopConfig
        The loop the kernels will run in.
    batched : bool or "numba"
        The batched kernels without traces: True, those a batch of the IR's jobs would run
        (:func:`resetfx.emulation.batch_backend.block_kernel`: with a C compiler, the C kernel, half
        a second to build); ``"numba"``, numba's (3-10 s to compile, about 2/3 of the C kernel's CPU
        per sample, and what later batches run once it is compiled in the process: for a long study).
    scalar : bool
        The specialised scalar kernels: where a fault-free job without traces runs (``sim_fixed``
        of the batched kernel's module for the loop's plant order,
        :func:`resetfx.emulation.batch_kernel.sim_entry`) and ``sim`` (traces, faults).

    Returns
    -------
    int
        How many specialised scalar kernels are ready.
    """
    n = 0
    for c in controllers:
        if isinstance(c, ControllerIR):
            sc = Scenario(reference="zero", duration_s=2.0 / cfg.rate_hz, t_ss_s=0.0)
            if scalar:
                # the fixed-order loop (a fault-free job without traces) and the general one (traces, faults)
                run_batch([Job(c, sc)], cfg, parallel=False, fast=True, batch_kernels=False)
                run_batch([Job(c, sc)], cfg, parallel=False, fast=True, record=True, batch_kernels=False)
                order = int(controller_tables([c], cfg).phi1_all[0].shape[0])
                entry = batch_kernel.sim_entry(order, False, False)
                n += int(_available(c, entry, order) and emulate.fast_kernel_available(c, "sim"))
            if batched and batch_kernel.batch_enabled():
                run_batch([Job(c, sc)] * batch_kernel.BATCH_MIN_JOBS, cfg, parallel=False, fast=True,
                          batch_kernels="numba" if batched == "numba" else True)
    return n

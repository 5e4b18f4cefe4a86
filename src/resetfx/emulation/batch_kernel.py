"""The batched closed-loop kernel: many simulations of one IR advanced together, vectorised across them.

Owns the numba spelling of the kernel specialised per (IR, plant order) that
:func:`resetfx.emulation.batch.run_batch` uses when a batch holds several fault-free jobs of one
IR: its render context (:func:`batch_context`, for ``templates/python/batch_kernel.py.j2``), its
compilation and cache (:func:`batch_kernel`, beside the specialised kernels of
:func:`resetfx.emulation.emulate.fast_kernel`) and the driver over queues (:func:`run_blocks`, for
either spelling).  The data layout both spellings share, and the plant as one vector, are
:mod:`resetfx.emulation.batch_layout`; the C spelling is :mod:`resetfx.emulation.batch_c`; which one
runs, and which jobs (:func:`resetfx.emulation.batch_backend.plan`), is
:mod:`resetfx.emulation.batch_backend`.  The queues of jobs and their lane counts are
:mod:`resetfx.emulation.batch_queues` (re-exported here).

The generated module also holds ``sim_fixed``, one simulation of a fault-free job without traces
with the plant unrolled for its order (what a single run calls: :func:`sim_entry`).

The generated ``block(queue, n_lanes, regs0, pm, qdelay, hw, jobs, out)`` runs the loop of
:func:`resetfx.emulation.kernel._sim_one` for the simulations of ``queue`` on ``n_lanes`` lanes
time-major (for each sample, for each lane); when a lane's run ends it takes the queue's next job
(lane refill: chunks of samples end where the shortest busy run ends, so a lane is busy for a whole
chunk or idle for it, and lanes idle only while the queue drains).  The lane loop is written for
LLVM's loop vectoriser, which must prove the lanes independent with few run-time overlap checks
(it gives up above eight): the state of every lane lives in the rows of two lane-minor arrays
(int64 registers and counters, float64 plant and statistics); a scalar loop transposes each
lane's signals into lane-minor chunk columns of :data:`CHUNK` samples (one int64 and one float64
array, small enough for L1), which the lane loop reads in place, and while a chunk computes the
loop over its samples prefetches each lane's next chunk a few lines per sample
(:mod:`resetfx.emulation.prefetch`: sixteen lanes of three arrays are too many streams for the
hardware prefetchers, and the transposition waited on DRAM); it steps whole vectors of lanes
(:func:`resetfx.emulation.vector_width.vector_lanes`: 8 with AVX-512), the controller is spelled in
select form (saturation, rounding, gating, reset tests), registers of at most 32 bits are loaded
sign-extended and node outputs whose fit limits lie in int32 sign-extended after their fit, and the
coefficient and shift of an aligned term are run-time values (:func:`_run_time_coefficients`), so
that every product of an int32 IR is one 32 x 32 -> 64-bit instruction (vpmuldq; LLVM folded a
literal's shift into it, a 64-bit vpmullq of 3 uops and 15 cycles), and the plant is unrolled for
its order (known at render time).  Per lane it performs the scalar kernel's operations in the same
order (numba without fastmath: no reassociation, no FMA contraction), so every sample and summary
statistic is bit-identical to the scalar kernels whatever the lane count, queue order or
thread count (``tests/emulation/test_batch_kernel.py``).

What it does not do (:func:`resetfx.emulation.batch.run_batch` runs those jobs in the scalar
kernels instead): faults (encoder glitches, DAC fault windows), float controllers.  One plant per
queue: every job of a batch shares ``LoopConfig`` and therefore the plant.  Queues are sorted
longest first, so the runs the lanes drain on are the shortest.
"""
from __future__ import annotations

import hashlib
import os
import threading
import time
import warnings
from dataclasses import dataclass

import numba
import numpy as np

from resetfx.core.templates import render
from resetfx.emulation.batch_queues import (BLOCK_LANES, LANE_CHOICES, best_lanes, lane_steps,  # noqa: F401
                                            queues_of, queues_per_ir, stepped_lanes)
from resetfx.emulation.emulate import import_generated, kernel_cache_dir
from resetfx.emulation.batch_layout import CHUNK, batch_layout, limits_int32, plant_vector  # noqa: F401
from resetfx.emulation.kernel_source import dependency_fingerprint, kernel_context
from resetfx.fixedpoint.ir import ControllerIR

#: Template of the generated batched kernel module.
BATCH_TEMPLATE = "python/batch_kernel.py.j2"
#: Bumped when the generated module's interface changes.
BATCH_ABI = 5
#: Vectors of lanes one iteration of the lane loop steps, statement group by statement group (the
#: template's ``halves``).  One: two (lane l beside lane l + 8, two independent chains in the
#: out-of-order window) ran the paper's PI+CgLp IRs 8 % faster per lane-sample but took 10 s more
#: to compile per kernel, and LLVM stopped vectorising the lane loop of the larger shaping IRs
#: (160 instead of 26 ns per lane-sample).
CHAINS = 1
#: Rows per chain (lanes l and l + HALF share an iteration when CHAINS is 2).
HALF = BLOCK_LANES // CHAINS
#: Environment variable: ``0``/``off`` never uses the batched kernel.
BATCH_ENV = "RESETFX_BATCH_KERNEL"
#: Plant orders the kernel is rendered for (each order is a separate kernel; higher ones fall back).
MAX_PLANT_ORDER = 8


@dataclass(frozen=True)
class BatchKernel:
    """A compiled batched kernel: the generated module (``block``, ``block_record``) and its file."""

    digest: str          # IR digest
    order: int           # plant order
    key: str             # content hash of the generated source
    path: object
    module: object
    backend: str = "numba"   # or "c": resetfx.emulation.batch_backend


def batch_context(ir: ControllerIR, order: int) -> dict:
    """Render context of the batched kernel of ``ir`` for a plant of ``order`` states (plain data).

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant's state dimension.

    Returns
    -------
    dict
        The specialised kernel's context (:func:`resetfx.emulation.kernel_source.kernel_context`:
        steps, registers) plus the lane layout (:func:`batch_layout`).
    """
    ctx = kernel_context(ir)
    regs = ctx["registers"]
    lay = batch_layout(ir, order)
    carried = [dict(regs[c["index"]], **c) for c in lay["carried"]]
    # a run-time coefficient is a register local, one per lane (the template suffixes it per half);
    # a node whose fit limits lie in int32 is sign-extended from 32 bits after its fit (the same
    # value: LLVM then knows the products that read it are 32 x 32 -> 64-bit)
    steps = [dict(st, ops=[dict(op, terms=[dict(t, coef_var=bool(o.terms[i].coef_reg))
                                           for i, t in enumerate(op["terms"])],
                                i32=limits_int32(ir.reg(o.dst).fit_min, ir.reg(o.dst).fit_max))
                           if op["kind"] == "node" else op
                           for op, o in zip(st["ops"], step.ops)]) for st, step in zip(ctx["steps"], ir.steps)]
    rt_coefs = _run_time_coefficients(steps, ir)
    ctx.update(lay)
    ctx.update({
        "abi": BATCH_ABI, "batch_steps": steps, "half": HALF,
        "halves": [{"s": "" if c == 0 else f"_{c}", "off": c * HALF} for c in range(CHAINS)],
        "plant_range": list(range(lay["order"])), "carried": carried, "rt_coefs": rt_coefs,
        "raw_var": regs[ctx["raw_input"]]["var"], "out_var": regs[ctx["output"]]["var"],
        "flags": [r["var"] for r in ctx["flags"]],
        "deps": dependency_fingerprint(),
    })
    return ctx


def _run_time_coefficients(steps: list, ir: ControllerIR) -> list[int]:
    """Turn the literal int32 coefficients and the alignments of aligned terms (``(c * x) << align``)
    of ``steps`` into the kernel's run-time constants ``kc<j>``, ``ka<j>`` (rewriting their terms in
    place) and return their values, coefficient and alignment in turn (the generated module's
    ``COEFS``, which the driver passes as the ``kc`` argument).  LLVM reads a shift by a constant as
    a product and folds it into the coefficient (``x * (c << align)``: a factor beyond int32, so a
    64-bit product, vpmullq: 3 uops, 15 cycles of latency on the loop's longest chain); values it
    cannot see stay an int32 factor (vpmuldq, 5 cycles) and a shift.  Same product, same bits."""
    values: list[int] = []
    for st, step in zip(steps, ir.steps):
        for op, o in zip(st["ops"], step.ops):
            if op["kind"] != "node":
                continue
            for t, term in zip(op["terms"], o.terms):
                if t["align"] and not term.coef_reg and limits_int32(term.coef, term.coef):
                    j = len(values) // 2
                    t.update(coef=f"kc{j}", coef_var=False, align=f"ka{j}")
                    values += [int(term.coef), int(term.align)]
    return values


def render_batch_kernel(ir: ControllerIR, order: int) -> str:
    """Source of the batched kernel module of ``ir`` for a plant of ``order`` states (deterministic text).

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order.

    Returns
    -------
    str
    """
    return render(BATCH_TEMPLATE, batch_context(ir, order))


_KERNELS: dict[str, BatchKernel] = {}
_LOCK = threading.Lock()
_SOURCES: dict = {}


def _source(ir: ControllerIR, order: int) -> tuple[str, str]:
    hit = _SOURCES.get((ir, order))
    if hit is None:
        src = render_batch_kernel(ir, order)
        hit = (src, hashlib.sha256(src.encode()).hexdigest()[:20])
        if len(_SOURCES) > 256:
            _SOURCES.clear()
        _SOURCES[(ir, order)] = hit
    return hit


def batch_kernel_loaded(ir: ControllerIR, order: int, entry: str = "block") -> bool:
    """True when ``entry`` of the batched kernel of (``ir``, ``order``) is compiled in this process
    (using it costs nothing more; nothing is rendered to find out)."""
    hit = _SOURCES.get((ir, order))
    bk = _KERNELS.get(hit[1]) if hit is not None else None
    return bk is not None and bool(getattr(bk.module, entry).signatures)


def batch_kernel_available(ir: ControllerIR, order: int, entry: str = "block") -> bool:
    """True when ``entry`` of the batched kernel of (``ir``, ``order``) is compiled in this process
    or cached on disk (using it costs at most a cache load)."""
    try:
        src, key = _source(ir, order)
    except Exception:  # noqa: BLE001 - an IR the template cannot spell has no batched kernel
        return False
    bk = _KERNELS.get(key)
    if bk is not None and getattr(bk.module, entry).signatures:
        return True
    d = kernel_cache_dir()
    return d is not None and (d / f"resetfx_batch_{key}.{entry}.ok").exists()


def mark_compiled(bk: BatchKernel, entry: str) -> None:
    """Record that ``entry`` of ``bk`` is compiled (numba cached it beside the module)."""
    try:
        bk.path.with_name(f"{bk.path.stem}.{entry}.ok").touch()
    except OSError:  # pragma: no cover - only a hint for batch_kernel_available
        pass


def batch_kernel(ir: ControllerIR, order: int, strict: bool = False) -> BatchKernel | None:
    """The batched kernel of ``ir`` for a plant of ``order`` states, rendered, written beside the
    specialised kernels (content-hashed name) and imported; None (with a :class:`RuntimeWarning`)
    when it cannot be built, so the caller falls back to the scalar kernels; ``strict`` raises.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order (0..:data:`MAX_PLANT_ORDER`).
    strict : bool
        Raise instead of returning None.

    Returns
    -------
    BatchKernel or None
    """
    try:
        if not 0 <= int(order) <= MAX_PLANT_ORDER:
            raise ValueError(f"plant order {order} outside 0..{MAX_PLANT_ORDER}")
        src, key = _source(ir, int(order))
        hit = _KERNELS.get(key)
        if hit is not None:
            return hit
        with _LOCK:
            hit = _KERNELS.get(key)
            if hit is not None:
                return hit
            mod, path = import_generated(f"resetfx_batch_{key}", src)
            if mod.IR_DIGEST != ir.digest() or mod.PLANT_ORDER != int(order):
                raise RuntimeError(f"generated batched kernel {path} does not match IR {ir.digest()}")
            bk = BatchKernel(ir.digest(), int(order), key, path, mod)
            _KERNELS[key] = bk
            return bk
    except Exception as exc:  # noqa: BLE001 - graceful fallback is the contract
        if strict:
            raise
        warnings.warn(f"batched kernel for {ir.name} unavailable ({type(exc).__name__}: {exc}); "
                      f"using the scalar kernels", RuntimeWarning, stacklevel=2)
        return None


def sim_entry(order: int, faults: bool, record: bool) -> str:
    """Where one closed-loop job of a specialised IR runs: ``"sim_fixed"`` (this module's
    fixed-order single-run loop: the plant unrolled, no fault tables, no traces) for a plant of at
    most :data:`MAX_PLANT_ORDER` states, a job without faults and no traces; else ``"sim"`` (the
    specialised kernel's general loop, :func:`resetfx.emulation.emulate.fast_kernel`).

    Parameters
    ----------
    order : int
        The plant's state dimension.
    faults : bool
        The job has glitch or DAC-window rows.
    record : bool
        Traces are kept.

    Returns
    -------
    str
    """
    if not faults and not record and 0 <= int(order) <= MAX_PLANT_ORDER:
        return "sim_fixed"
    return "sim"


#: A batch runs an IR's jobs in its batched kernel when it holds at least this many fault-free
#: jobs of that IR (a single simulation runs faster in the scalar kernel ``sim``).
BATCH_MIN_JOBS = 2


def batch_enabled() -> bool:
    """False when the environment variable :data:`BATCH_ENV` turns the batched kernel off."""
    return os.environ.get(BATCH_ENV, "").strip().lower() not in ("0", "false", "no", "off")


@dataclass(frozen=True)
class BlockStats:
    """What the batched kernel did in one batch: samples of the runs, and lane-samples it stepped
    (whole vectors of lanes x time steps; the difference is lanes idle)."""

    samples: int = 0
    lane_samples: int = 0
    cpu_s: float = 0.0        # CPU seconds of the kernel calls (thread time: what load distorts least)

    @property
    def busy(self) -> float:
        """Share of lane-samples that advanced a run (1.0: no lane ever idled)."""
        return self.samples / self.lane_samples if self.lane_samples else 1.0


def run_blocks(tasks: list[tuple], args, parallel: bool) -> BlockStats:
    """Run ``tasks`` (``(BatchKernel, queue, lanes, regs0, pm, qdelay)``: a queue of job indices of one
    IR on ``lanes`` refilling lanes of its batched kernel, with the IR's initial register file,
    :func:`plant_vector` of the plant and the whole periods of its input delay) of the batch ``args``;
    summaries, and traces when ``args.out.record``, land in ``args.out``.  One Python thread per
    numba thread when ``parallel`` (the kernel releases the GIL), queues of every IR in one pool,
    in the given order (most work first).

    Parameters
    ----------
    tasks : list of tuple
        The queues to run.
    args : resetfx.emulation.kernel_args.BatchArgs
        The batch.
    parallel : bool
        Spread the queues over threads.

    Returns
    -------
    BlockStats
        Samples and lane-samples stepped.
    """
    record = args.out.record == 1
    if any(not 1 <= int(t[2]) <= BLOCK_LANES for t in tasks):
        raise ValueError(f"a queue on more than {BLOCK_LANES} lanes")
    lens = np.diff(args.jobs.sig_off)

    def one(t):
        bk, q, lanes, regs0, pm, qdelay = t
        # one argument layout, one compiled signature: a strided queue (queues_of deals every n-th
        # job) typed the kernel anew (about 15 s of compiling per IR, cold)
        q = np.ascontiguousarray(q, dtype=np.int64)
        c0 = time.thread_time()
        steps = (bk.module.block_record if record else bk.module.block)(q, int(lanes), regs0, pm, int(qdelay),
                                                                         args.hw, args.jobs, args.out, bk.module.COEFS)
        # lane-samples as the kernel steps them: whole vectors of lanes (a queue of 5 steps 8)
        return int(lens[q].sum()), int(steps) * stepped_lanes(min(int(lanes), q.shape[0])), time.thread_time() - c0

    n_threads = numba.get_num_threads() if parallel else 1
    if n_threads > 1 and len(tasks) > 1:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(max_workers=min(n_threads, len(tasks))) as pool:
            done = list(pool.map(one, tasks))
    else:
        done = [one(t) for t in tasks]
    for bk in {id(t[0]): t[0] for t in tasks}.values():
        if bk.backend == "numba":             # a C object is in the cache once it is built
            mark_compiled(bk, "block_record" if record else "block")
    return BlockStats(sum(d[0] for d in done), sum(d[1] for d in done), sum(d[2] for d in done))

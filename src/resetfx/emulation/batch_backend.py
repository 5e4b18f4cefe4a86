"""Which spelling of the batched closed-loop kernel runs, and which jobs of a batch it runs.

Owns the choice between the two back-ends of the batched kernel, which compute the same bits:

* ``"c"``: :mod:`resetfx.emulation.batch_c`, compiled by the machine's C compiler in about a
  second of CPU per (IR, plant order) and kept in the kernel cache;
* ``"numba"``: :mod:`resetfx.emulation.batch_kernel`'s generated module, 3-10 s of numba compile
  per (IR, plant order), also cached.

C runs when a C compiler is found (:func:`resetfx.toolchain.tools.cc_command`), numba otherwise;
the environment variable :data:`BACKEND_ENV` forces either (``c`` / ``numba``).  The two are tiers,
as in a JIT: numba's lane loop takes about 2/3 of the C kernel's CPU per sample, so with a C
compiler numba's kernel still runs the batches that repay it (:func:`block_kernel`: compiled in the
process, e.g. ahead by :func:`resetfx.emulation.batch.prepare_fast_kernels` with ``"numba"``, or
long enough to repay a load from the cache or a compile), and C the rest: a first run no longer
waits seconds per IR for a kernel that saves milliseconds.  A compiler that
fails (missing, refusing the flags, printing diagnostics) gives one :class:`RuntimeWarning` and
the numba kernel for the rest of the process; an IR the C target cannot spell (a
:class:`~resetfx.core.errors.FormatError` of :mod:`resetfx.codegen.c_lang`) runs in numba alone.

Also owns :func:`plan`, which jobs of a batch run in a batched kernel: a compile is paid for only
by enough samples (:func:`min_samples`), a threshold that follows the back-end's compile cost.
"""
from __future__ import annotations

import os
import threading
import warnings

import numba
import numpy as np

from resetfx.core.errors import FormatError, SpecError, ToolError, ToolMissingError
from resetfx.emulation import batch_c, emulate
from resetfx.emulation.batch_kernel import (BATCH_MIN_JOBS, MAX_PLANT_ORDER, BatchKernel, batch_enabled, batch_kernel,
                                            batch_kernel_available, batch_kernel_loaded)
from resetfx.fixedpoint.ir import ControllerIR

#: Environment variable forcing the back-end: ``c`` or ``numba`` (unset or ``auto``: C when a
#: compiler is found).
BACKEND_ENV = "RESETFX_BATCH_BACKEND"
_CHOICES = ("auto", "c", "numba")
#: With the C back-end an IR's jobs are batched when they simulate at least this many samples (about
#: a second of loop time), or its object is already built.  Its compile (about half a second of CPU,
#: once per machine: the object is kept) replaces the numba kernels a batch would otherwise compile
#: for them: 2-3 s per IR for the specialised scalar kernels, 24 s once for the generic kernel (what
#: the step responses of a cold ``resetfx reproduce`` paid: four IRs of 40 000 samples, one job each).
#: Shorter batches run in the generic kernel, which a few thousand samples need not wait 0.5 s for.
C_MIN_SAMPLES = 25_000
#: With the C back-end, numba's batched kernel of an IR still runs a batch when it is compiled in
#: this process, or when the IR's jobs in the batch simulate at least this many samples and it is
#: in the on-disk cache: numba's lane loop takes about 2/3 of the C kernel's CPU per sample (gcc
#: vectorises it with 256-bit vectors and keeps five 64-bit products), but loading it from the
#: cache costs about 0.1 s, which 6-7 ns saved per sample repay from about 15 M samples.
NUMBA_LOAD_MIN_SAMPLES = 20_000_000
#: ... and it is compiled for a batch of at least this many samples of one IR (3-10 s of compile
#: repaid at 6-7 ns per sample); or ahead, by :func:`resetfx.emulation.batch.prepare_fast_kernels`.
NUMBA_COMPILE_MIN_SAMPLES = 1_000_000_000

_STATE = {"c_failed": ""}
_LOCK = threading.Lock()


def requested() -> str:
    """The back-end :data:`BACKEND_ENV` asks for: ``"auto"``, ``"c"`` or ``"numba"``.

    Raises
    ------
    SpecError
        Any other value (one line naming the variable and the allowed values).
    """
    v = os.environ.get(BACKEND_ENV, "").strip().lower() or "auto"
    if v not in _CHOICES:
        raise SpecError(BACKEND_ENV, f"unknown batched-kernel back-end {v!r}", ", ".join(_CHOICES))
    return v


def backend() -> str:
    """The back-end batched kernels use in this process now: ``"c"`` or ``"numba"``."""
    want = requested()
    if want == "numba" or _STATE["c_failed"]:
        return "numba"
    if want == "auto" and not batch_c.compiler_works():
        return "numba"
    return "c"


def describe() -> str:
    """One line saying which back-end runs and how (for ``--version`` and the benchmarks)."""
    b = backend()
    if b == "c":
        return f"C ({batch_c.compiler_name()}, {' '.join(batch_c.FLAGS[:3])})"
    why = f": {_STATE['c_failed']}" if _STATE["c_failed"] else (" (forced)" if requested() == "numba" else
                                                                 " (no C compiler)")
    return "numba" + why


def _c_kernel(ir: ControllerIR, order: int, entry: str) -> BatchKernel | None:
    """The C kernel with ``entry`` built, or None (numba then) with one warning per process when
    the compiler fails."""
    try:
        blocks, key, path = batch_c.c_blocks(ir, order, entry)
    except (FormatError, SpecError):
        return None                                  # an IR C cannot spell: numba runs it
    except (ToolMissingError, ToolError) as exc:
        # the compiler: it will fail for every IR, so once per process is enough
        with _LOCK:
            first = not _STATE["c_failed"]
            _STATE["c_failed"] = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        if first:
            warnings.warn(f"the batched C kernel cannot be built ({_STATE['c_failed']}); using numba's",
                          RuntimeWarning, stacklevel=3)
        return None
    except (OSError, RuntimeError) as exc:           # this kernel's cache entry or object
        warnings.warn(f"the batched C kernel of {ir.name} is unavailable ({type(exc).__name__}: {exc}); "
                      f"using numba's", RuntimeWarning, stacklevel=3)
        return None
    return BatchKernel(ir.digest(), int(order), key, path, blocks, "c")


def block_kernel(ir: ControllerIR, order: int, entry: str = "block", samples: int = 0,
                 numba: bool = False) -> BatchKernel | None:
    """The batched kernel of (``ir``, ``order``) with ``entry`` ready for a batch of ``samples``
    samples of it, None when neither back-end can build one (numba's own warning).

    With the C back-end, numba's kernel runs instead when ``numba`` asks for it (a compile ahead
    of time), or, unless :data:`BACKEND_ENV` forces C, when it is compiled in this process or when
    the batch is long enough to repay
    loading it from the on-disk cache (:data:`NUMBA_LOAD_MIN_SAMPLES`) or compiling it
    (:data:`NUMBA_COMPILE_MIN_SAMPLES`): the two compute the same bits, numba's faster per sample,
    C's compiled in a tenth of the time.  A C compiler that fails leaves numba's.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order.
    entry : str
        ``"block"`` or ``"block_record"`` (the C back-end builds each function's object when needed).
    samples : int
        Samples of the IR's jobs in the batch (what may repay numba's kernel); 0 for a lone job,
        which numba's batched kernel never runs.
    numba : bool
        Numba's kernel, whatever the back-end.

    Returns
    -------
    BatchKernel or None
    """
    if not numba and backend() == "c" and 0 <= int(order) <= MAX_PLANT_ORDER and not (
            requested() == "auto" and _numba_pays(ir, int(order), entry, int(samples))):
        bk = _c_kernel(ir, int(order), entry)
        if bk is not None:
            return bk
    return batch_kernel(ir, order)


def _numba_pays(ir: ControllerIR, order: int, entry: str, samples: int) -> bool:
    """With the C back-end: whether numba's kernel runs a batch of ``samples`` of ``ir`` sooner
    (:func:`block_kernel`)."""
    if samples <= 0:
        return False                                 # a lone job: numba's batched kernel never runs one
    if batch_kernel_loaded(ir, order, entry) or samples >= NUMBA_COMPILE_MIN_SAMPLES:
        return True
    return samples >= NUMBA_LOAD_MIN_SAMPLES and batch_kernel_available(ir, order, entry)


def block_available(ir: ControllerIR, order: int, entry: str = "block") -> bool:
    """True when ``entry`` (``"block"`` or ``"block_record"``) of the batched kernel of (``ir``,
    ``order``) in the current back-end is ready: loaded, or in the on-disk cache.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order.
    entry : str
        The kernel function.

    Returns
    -------
    bool
    """
    if backend() == "c":
        return batch_c.is_ready(ir, int(order), entry)
    return batch_kernel_available(ir, order, entry)


def min_jobs() -> int:
    """Fault-free jobs of one IR a batch needs for its batched kernel: one with the C back-end (a
    lone job on one lane takes 2.6 times the scalar kernel's CPU per sample, 104 against 40 ns,
    but no numba compile: 2-3 s per IR, 24 s for the generic kernel), unless the scalar kernel is
    compiled already (:func:`_scalar_ready`); :data:`~resetfx.emulation.batch_kernel.BATCH_MIN_JOBS`
    with numba."""
    return 1 if backend() == "c" else BATCH_MIN_JOBS


def _scalar_ready(ir: ControllerIR, order: int, entry: str) -> bool:
    """True when the numba scalar kernel a lone job of ``ir`` would run in is compiled (``sim_fixed``
    for a batch without traces, ``sim`` with them): faster per sample than one lane of a batch."""
    if entry == "block":
        return batch_kernel_available(ir, order, "sim_fixed")
    return emulate.fast_kernel_available(ir, "sim")


def min_samples(numba_min: int) -> int:
    """Samples of one IR that pay for compiling its batched kernel: :data:`C_MIN_SAMPLES` with
    the C back-end, ``numba_min`` (the caller's threshold for a numba compile) otherwise."""
    return C_MIN_SAMPLES if backend() == "c" else int(numba_min)


def plan(ctrls, ctrl_tables, jobs, lens: np.ndarray, mode: str, numba_min: int,
         entry: str = "block", numba: bool = False) -> list[tuple]:
    """Which jobs of a batch run in batched kernels: ``(controller row, BatchKernel, job indices)``
    per IR with at least :func:`min_jobs` fault-free jobs,
    when ``mode`` is ``"on"``, or ``"auto"`` and the kernel's ``entry`` (``"block"``, or
    ``"block_record"`` for a batch that keeps traces) is ready (:func:`block_available`) or the
    IR's jobs simulate at least :func:`min_samples` samples (they pay for the compile).

    Parameters
    ----------
    ctrls : sequence
        The batch's distinct controllers (rows of ``ctrl_tables``).
    ctrl_tables : resetfx.emulation.kernel_args.ControllerTables
        Their tables (plant order per controller).
    jobs : resetfx.emulation.kernel_args.JobTables
        The jobs (controller per job, fault tables).
    lens : numpy.ndarray
        Samples per job.
    mode : str
        ``"on"``, ``"auto"`` or ``"off"`` (:func:`resetfx.emulation.batch._fast_mode`).
    numba_min : int
        The ``"auto"`` threshold of a numba compile (``block_record`` took 14 s of CPU per IR,
        and a few short recorded runs did not repay it).
    entry : str
        The kernel function the batch calls.
    numba : bool
        Numba's batched kernels whatever the back-end (:func:`block_kernel`; lone jobs excepted).

    Returns
    -------
    list of tuple
    """
    out = []
    if mode == "off" or not batch_enabled():
        return out
    threshold, jobs_needed = min_samples(numba_min), min_jobs()
    no_faults = (np.diff(jobs.gl_off) == 0) & (np.diff(jobs.win_off) == 0)
    wanted = []                                      # (row, jobs, block_kernel's arguments)
    for c, ctl in enumerate(ctrls):
        if not isinstance(ctl, ControllerIR):
            continue
        idx = np.flatnonzero((jobs.cidx == c) & no_faults).astype(np.int64)
        if idx.shape[0] < jobs_needed:
            continue
        order = int(ctrl_tables.phi1_all[c].shape[0])
        if order > MAX_PLANT_ORDER:
            continue
        if idx.shape[0] < BATCH_MIN_JOBS and _scalar_ready(ctl, order, entry):
            continue                                 # a lone job: the compiled scalar kernel is faster
        samples = int(lens[idx].sum())
        if mode == "on" or samples >= threshold or block_available(ctl, order, entry):
            several = idx.shape[0] >= BATCH_MIN_JOBS
            wanted.append((c, idx, (ctl, order, entry, samples if several else 0, numba and several)))
    for (c, idx, _), bk in zip(wanted, _kernels([w[2] for w in wanted])):
        # a lone job goes to C's kernel only: numba's would compile for seconds to run it slower
        if bk is not None and (bk.backend == "c" or idx.shape[0] >= BATCH_MIN_JOBS):
            out.append((c, bk, idx))
    return out


def _kernels(wanted: list[tuple]) -> list:
    """:func:`block_kernel` of each argument tuple of ``wanted``; with the C back-end and several
    objects to build, built at once on numba's threads (each a compiler process: a first run's
    batch of four IRs waited for four compiles one after another)."""
    to_build = (sum(1 for ctl, order, entry, *_ in wanted if not batch_c.is_ready(ctl, order, entry))
                if len(wanted) > 1 and backend() == "c" else 0)
    threads = min(to_build, numba.get_num_threads())
    if threads < 2:
        return [block_kernel(*w) for w in wanted]
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(max_workers=threads) as pool:
        return list(pool.map(lambda w: block_kernel(*w), wanted))

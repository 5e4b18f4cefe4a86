"""The batched closed-loop kernel compiled by the machine's C compiler: build, cache, load, call.

Owns the C back-end of :mod:`resetfx.emulation.batch_kernel`: the kernel of one (IR, plant order)
rendered from ``templates/c/batch_kernel.c.j2`` (:mod:`resetfx.codegen.c_batch`: the controller
spelled as the firmware spells it, the loop as the numba kernel runs it), compiled into a shared
object with :data:`FLAGS` (a fraction of a second of CPU, where numba took 3-10 s per IR), kept in
the kernel cache (``RESETFX_KERNEL_CACHE``) and loaded with ctypes.  A call releases the GIL
(ctypes does for every foreign call), so :func:`resetfx.emulation.batch_kernel.run_blocks` runs
its queues on threads in parallel as it does with numba.  :class:`CBlocks` has the numba module's
``block`` / ``block_record`` signature, so nothing above the kernel knows which back-end ran.

The cache entry of a kernel is a folder named by :func:`entry_key`, a digest of the rendered
source, the compiler's whole ``--version`` text, the flags and the CPU the object is built for
(gcc's own expansion of ``-march=native``: a cache folder shared between machines never loads an
object built for another CPU).  The object is built in a private folder, sealed
(:mod:`resetfx.toolchain.build_cache`: the key and the object's hash, written last) and then
renamed into place, so two processes building the same key at once both end up with a good
object (the loser of the rename uses the winner's), and a damaged or truncated object is rebuilt,
never loaded.

Bits: the float64 plant and statistics are the same IEEE operations in the same order as the numba
kernels (``-ffp-contract=off``: gcc would otherwise fuse multiply-adds under ``-march=native``;
no ``-ffast-math``); integers are the firmware's exact arithmetic.  So the results are the numba
kernels' on every CPU, whatever the flags (``tests/emulation/test_batch_c.py``).
"""
from __future__ import annotations

import ctypes
import os
import platform
import shlex
import shutil
import subprocess
import threading
import uuid
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from resetfx.codegen.c_batch import render_batch_c
from resetfx.emulation.batch_layout import batch_layout
from resetfx.emulation import emulate
from resetfx.emulation.kernel_source import dependency_fingerprint
from resetfx.emulation.loop_blocks import _PC_LIMIT, N_SUMMARY
from resetfx.fixedpoint.ir import ControllerIR
from resetfx.toolchain import build_cache
from resetfx.toolchain import run as toolrun
from resetfx.toolchain.gcc import compile_c, compiler_version
from resetfx.toolchain.tools import cc_command

#: Bumped when the C kernel's interface changes (the loader checks the object's ``rfx_batch_abi``).
C_ABI = 1
#: How the kernel is compiled (see ``benchmarks/bench_all.py`` section 2 for the measurements
#: behind the choice, and the module docstring for the two that decide the bits).
FLAGS = ("-std=c99", "-O2", "-march=native", "--param=vect-epilogues-nomask=0", "-ffp-contract=off",
         "-fno-trapping-math", "-fopenmp-simd", "-fno-builtin-lfloor", "-fPIC", "-shared", "-fvisibility=hidden")
#: Folder of the C kernels inside the kernel cache.
CACHE_SUBDIR = "cbatch"
#: Name of the object inside an entry.
OBJECT = "kernel.so"

_I64P = ctypes.POINTER(ctypes.c_int64)
_F64P = ctypes.POINTER(ctypes.c_double)
_ARGTYPES = [_I64P, ctypes.c_int64, ctypes.c_int64, _I64P, _F64P, ctypes.c_int64, _F64P, ctypes.c_int64,
             _I64P, _I64P, _I64P, _I64P, _F64P, _F64P, _I64P, _F64P, _F64P, _I64P, _I64P, _F64P, _F64P, _I64P]


def render(ir: ControllerIR, order: int, entry: str = "block") -> str:
    """The C source of function ``entry`` of the batched kernel of ``ir`` for a plant of ``order`` states.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order.
    entry : str
        ``"block"`` (summaries) or ``"block_record"`` (summaries and traces).

    Returns
    -------
    str
    """
    lay = batch_layout(ir, int(order))
    return render_batch_c(ir, lay, _PC_LIMIT, C_ABI, dependency_fingerprint(), entry == "block_record")


@lru_cache(maxsize=8)
def target_cpu(cc: tuple[str, ...]) -> str:
    """What ``-march=native`` means to the compiler ``cc`` on this machine: its own expansion (the
    ``cc1`` line of ``-### -E -march=native``: the architecture, every ISA extension on or off and
    the cache sizes), plus the machine type.  Part of every key: another CPU is another object."""
    proc = toolrun.run([*cc, "-###", "-E", "-march=native", "-x", "c", os.devnull], timeout=60)
    # gcc's cc1 line names -march=<cpu> and every -m<isa> flag; clang's -cc1 line -target-cpu and -target-feature
    lines = [ln.strip() for ln in (proc.stderr or "").splitlines()
             if "cc1" in ln and ("-march=" in ln or "-target-cpu" in ln)]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(f"{cc[0]} does not say what -march=native means here (exit {proc.returncode})")
    words = [w for w in lines[0].split()[1:] if w.strip('"') != os.devnull]
    return platform.machine() + " " + " ".join(words)


def entry_key(src: str, cc: tuple[str, ...], flags=None) -> str:
    """The cache key of the object built from ``src`` by ``cc`` with ``flags`` (hex digest).

    Parameters
    ----------
    src : str
        The rendered kernel.
    cc : tuple of str
        The compiler command (:func:`resetfx.toolchain.tools.cc_command`).
    flags : sequence of str, optional
        The compile flags (default :data:`FLAGS`).

    Returns
    -------
    str
    """
    flags = FLAGS if flags is None else tuple(flags)
    return build_cache.key(["resetfx batched C kernel", str(C_ABI), shlex.join(cc), compiler_version(shlex.join(cc)),
                            " ".join(flags), target_cpu(tuple(cc)), src])


def _cache_root() -> Path:
    d = emulate.kernel_cache_dir()       # the one folder of generated kernels (through the module: one truth)
    if d is None:
        raise OSError("no writable folder for compiled kernels (set RESETFX_KERNEL_CACHE)")
    root = d / CACHE_SUBDIR
    root.mkdir(parents=True, exist_ok=True)
    return root


def entry_folder(key: str) -> Path:
    """The cache folder of the object of ``key``."""
    return _cache_root() / key[:24]


def is_built(key: str) -> bool:
    """True when the object of ``key`` is in the cache, complete and intact (loading it costs no compile)."""
    try:
        return build_cache.is_sealed(entry_folder(key), key)
    except OSError:
        return False


def build(src: str, key: str, cc: tuple[str, ...], flags=None) -> Path:
    """The object of ``src`` in the cache: built unless a sealed one is there.  Returns its path.

    Parameters
    ----------
    src : str
        The rendered kernel.
    key : str
        :func:`entry_key` of it.
    cc : tuple of str
        The compiler command.
    flags : sequence of str, optional
        The compile flags (default :data:`FLAGS`).

    Raises
    ------
    resetfx.core.errors.ToolError
        The compiler failed or printed diagnostics.
    OSError
        No writable cache folder.
    """
    flags = FLAGS if flags is None else tuple(flags)
    final = entry_folder(key)
    if build_cache.is_sealed(final, key):
        return final / OBJECT
    if final.exists():
        build_cache.discard(final)           # unsealed or damaged: never trusted
    tmp = final.with_name(f".build-{final.name}-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    tmp.mkdir()
    try:
        (tmp / "kernel.c").write_text(src)
        compile_c([tmp / "kernel.c"], tmp / OBJECT, flags, cc=shlex.join(cc), workdir=tmp)
        build_cache.seal(tmp, key, [OBJECT])
        try:
            os.replace(tmp, final)
        except OSError:
            # another process published the same key first: its object is as good as ours
            if not build_cache.is_sealed(final, key):
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final / OBJECT


def _ptr(a: np.ndarray, dtype, name: str):
    if a.dtype != dtype or not a.flags.c_contiguous:
        raise TypeError(f"batched C kernel: {name} must be a contiguous {np.dtype(dtype).name} array, "
                        f"got {a.dtype} {'contiguous' if a.flags.c_contiguous else 'strided'}")
    return a.ctypes.data_as(_I64P if dtype == np.int64 else _F64P)


#: The kernel's functions, one object each (a batch without traces never pays for the other's
#: compile), and the C symbol of each.
ENTRIES = {"block": "rfx_block", "block_record": "rfx_block_record"}


def _call(fn, queue, n_lanes, regs0, pm, qdelay, hw, jobs, out) -> int:
    """One call of a kernel function on the arrays of a batch (checked: types, layout, job indices)."""
    hwv = np.array([hw.in_per_code, hw.out_to_counts, hw.out_to_m, hw.inv_res, hw.dac_min, hw.dac_max,
                    hw.res_m], dtype=np.float64)
    summ = out.summ
    if summ.ndim != 2 or summ.shape[1] != N_SUMMARY:
        raise TypeError(f"batched C kernel: summary rows of {N_SUMMARY} expected, got shape {summ.shape}")
    n_jobs = jobs.sig_off.shape[0] - 1
    if summ.shape[0] != n_jobs or jobs.sig_at.shape[0] != n_jobs:
        raise ValueError(f"batched C kernel: {n_jobs} jobs but {summ.shape[0]} summary rows")
    if queue.shape[0] and (int(queue.min()) < 0 or int(queue.max()) >= n_jobs):
        raise ValueError(f"batched C kernel: a queued job outside 0..{n_jobs - 1}")
    steps = fn(_ptr(queue, np.int64, "queue"), queue.shape[0], int(n_lanes), _ptr(regs0, np.int64, "regs0"),
               _ptr(pm, np.float64, "plant"), int(qdelay), _ptr(hwv, np.float64, "hw"), int(hw.enc_round),
               _ptr(jobs.feedback, np.int64, "feedback"), _ptr(jobs.sig_off, np.int64, "sig_off"),
               _ptr(jobs.sig_at, np.int64, "sig_at"), _ptr(jobs.ref_all, np.int64, "ref_all"),
               _ptr(jobs.noise_all, np.float64, "noise_all"), _ptr(jobs.dist_all, np.float64, "dist_all"),
               _ptr(jobs.k_ss, np.int64, "k_ss"), _ptr(summ, np.float64, "summ"),
               _ptr(out.tr_y, np.float64, "tr_y"), _ptr(out.tr_cnt, np.int64, "tr_cnt"),
               _ptr(out.tr_e, np.int64, "tr_e"), _ptr(out.tr_dac, np.float64, "tr_dac"),
               _ptr(out.tr_cmd, np.float64, "tr_cmd"), _ptr(out.tr_res, np.int64, "tr_res"))
    if steps < 0:
        raise MemoryError("batched C kernel: its work arrays could not be allocated")
    return steps


@dataclass(frozen=True)
class CBlocks:
    """The C kernel of one (IR, plant order) with the numba module's interface (``block``,
    ``block_record``, ``COEFS``): each function's object is built or loaded when first called
    (:func:`entry_lib`), or taken from ``preloaded`` (entry -> loaded library)."""

    ir: ControllerIR
    order: int
    preloaded: tuple = ()

    #: What run_blocks passes as the numba kernel's run-time coefficients (the C kernel spells its
    #: literals: gcc sees no reason to fold a shift into a coefficient).
    COEFS = None

    def _fn(self, entry: str):
        lib = dict(self.preloaded).get(entry)
        if lib is None:
            lib = entry_lib(self.ir, self.order, entry)[0]
        return getattr(lib, ENTRIES[entry])

    def block(self, queue, n_lanes, regs0, pm, qdelay, hw, jobs, out, kc=None) -> int:
        """Summaries of the simulations ``queue`` (the numba ``block``'s arguments and result)."""
        return _call(self._fn("block"), queue, n_lanes, regs0, pm, qdelay, hw, jobs, out)

    def block_record(self, queue, n_lanes, regs0, pm, qdelay, hw, jobs, out, kc=None) -> int:
        """Summaries and traces of the simulations ``queue`` (the numba ``block_record``'s)."""
        if out.record != 1:
            raise ValueError("batched C kernel: block_record needs trace arrays (record=1)")
        return _call(self._fn("block_record"), queue, n_lanes, regs0, pm, qdelay, hw, jobs, out)


_LOADED: dict[str, object] = {}
_LOCK = threading.Lock()
_KEY_LOCKS: dict[str, threading.Lock] = {}


def load(path: Path, ir: ControllerIR, entry: str):
    """Load the object at ``path`` and check it is ``entry`` of the kernel of ``ir`` (interface and
    IR digest); returns the ctypes library.

    Raises
    ------
    RuntimeError
        The object is another kernel's or another interface's.
    OSError
        It cannot be loaded.
    """
    lib = ctypes.CDLL(str(path))
    lib.rfx_batch_abi.restype = ctypes.c_int64
    lib.rfx_batch_digest.restype = ctypes.c_char_p
    if lib.rfx_batch_abi() != C_ABI or lib.rfx_batch_digest().decode() != ir.digest():
        raise RuntimeError(f"{path} is not the batched C kernel of IR {ir.digest()} (interface {C_ABI})")
    fn = getattr(lib, ENTRIES[entry])
    fn.restype = ctypes.c_int64
    fn.argtypes = _ARGTYPES
    return lib


_KEYS: dict = {}


def source_and_key(ir: ControllerIR, order: int, entry: str = "block") -> tuple[str, str]:
    """The rendered ``entry`` of the kernel of (``ir``, ``order``) and its :func:`entry_key` with
    this process's compiler and :data:`FLAGS` (rendered once per IR, order and entry)."""
    cc = tuple(cc_command())
    k = (ir, int(order), entry, cc, FLAGS)
    hit = _KEYS.get(k)
    if hit is None:
        src = render(ir, order, entry)
        hit = (src, entry_key(src, cc))
        if len(_KEYS) > 256:
            _KEYS.clear()
        _KEYS[k] = hit
    return hit


def is_ready(ir: ControllerIR, order: int, entry: str = "block") -> bool:
    """True when ``entry`` of the C kernel of (``ir``, ``order``) is loaded or built in the cache
    (using it needs no compile)."""
    try:
        _, key = source_and_key(ir, order, entry)
    except Exception:  # noqa: BLE001 - no compiler, or an IR C cannot spell: not ready
        return False
    return key in _LOADED or is_built(key)


def compiler_name() -> str:
    """The first line of the C compiler's ``--version`` (what the benchmarks and ``--version`` print)."""
    return compiler_version(shlex.join(cc_command())).splitlines()[0]


def entry_lib(ir: ControllerIR, order: int, entry: str = "block", src: str | None = None,
              flags=None) -> tuple[object, str, Path]:
    """``entry`` of the C kernel of (``ir``, ``order``): loaded in this process, else from the
    cache, else built.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant order.
    entry : str
        ``"block"`` or ``"block_record"``.
    src : str, optional
        Another source than the rendered one (the tests' broken kernels).
    flags : sequence of str, optional
        Other flags than :data:`FLAGS`.

    Returns
    -------
    tuple
        (ctypes library, key, object path).

    Raises
    ------
    resetfx.core.errors.ToolMissingError, resetfx.core.errors.ToolError, OSError, RuntimeError
        No compiler, a failed compile, no cache folder, an object that does not match.
    """
    if entry not in ENTRIES:
        raise ValueError(f"unknown batched kernel function {entry!r}; expected one of {', '.join(ENTRIES)}")
    cc = tuple(cc_command())
    flags = FLAGS if flags is None else tuple(flags)
    if src is None and flags == FLAGS:
        src, key = source_and_key(ir, order, entry)
    else:
        src = render(ir, order, entry) if src is None else src
        key = entry_key(src, cc, flags)
    hit = _LOADED.get(key)
    if hit is None:
        # one lock per object: a batch builds the objects of its IRs at once (a compiler process
        # each, on every core), and two threads wanting one object build it once
        with _LOCK:
            lock = _KEY_LOCKS.setdefault(key, threading.Lock())
        with lock:
            hit = _LOADED.get(key)
            if hit is None:
                hit = _LOADED[key] = load(build(src, key, cc, flags), ir, entry)
    return hit, key, entry_folder(key) / OBJECT


def c_blocks(ir: ControllerIR, order: int, entry: str = "block") -> tuple[CBlocks, str, Path]:
    """The C kernel of (``ir``, ``order``) with ``entry`` ready (built or loaded now: a failing
    compiler fails here, not inside a batch's threads); the other function follows when called.

    Returns
    -------
    tuple
        (:class:`CBlocks`, key of ``entry``'s object, its path).
    """
    lib, key, path = entry_lib(ir, order, entry)
    return CBlocks(ir, int(order), ((entry, lib),)), key, path


def compiler_works() -> bool:
    """True when a C compiler is found and says what ``-march=native`` means (cheap: no compile)."""
    try:
        target_cpu(tuple(cc_command()))
    except (OSError, RuntimeError, subprocess.SubprocessError, Exception):  # noqa: BLE001 - any failure: no C
        return False
    return True

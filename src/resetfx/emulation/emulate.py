"""The bit-true emulator of the quantised controller IR (the Python back-end of the IR).

Owns: interpreting a :class:`resetfx.fixedpoint.ir.ControllerIR` sample by sample, exactly as the C and
Verilog back-ends execute it.  Three executors of the same IR exist:

* :func:`reference_run`: plain Python ints, op by op, calling :func:`resetfx.fixedpoint.arithmetic.shift_round`
  and :func:`resetfx.fixedpoint.arithmetic.fit` directly: slow (microseconds per op) and obviously right;
* :func:`run_controller`: the IR flattened into integer arrays (:class:`FlatIR`) and interpreted by
  a numba-compiled kernel that calls the *same* two functions compiled for int64; tens of
  nanoseconds per sample.  Tests check the two agree bit for bit;
* ``run_controller(..., fast=True)``: a kernel *specialised* for one IR (:func:`fast_kernel`): the
  schedule rendered straight-line from the IR through ``templates/python/kernel.py.j2``
  (:mod:`resetfx.emulation.kernel_source`), calling the same two compiled functions, cached on disk by
  content; about 5 times faster than the flat interpreter, bit-exact with both (tests on every
  rounding and overflow mode, the paper's designs and random fuzz designs).

None of them decides any arithmetic: coefficients, shifts, rounding and overflow modes, the
reset law and the schedule all come from the IR.  The closed loop (plant, encoder, DAC) lives in
:mod:`resetfx.emulation.batch`.
"""
from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from resetfx.core.cache_dirs import default_dirs, first_writable
from resetfx.emulation import kernel_cache
from resetfx.fixedpoint import arithmetic as fixedpoint
from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import ControllerIR, Node

import numba

# the IR's tables (re-exported: emulate.FlatIR and emulate.flatten are what callers name)
from resetfx.emulation.flat_ir import (  # noqa: F401
    K_KIND, K_DST, K_NT, K_T0, K_SHIFT, K_RND, K_OVF, K_MIN, K_MAX, K_WHEN, K_TRIG, K_PSIGN, K_ZERO, K_ZENO,
    N_COLS, KIND_NODE, KIND_RESET, FlatIR, flatten)


# ---------------------------------------------------------------------------------------------
# The kernel: one control sample.  Written once; compiled by numba.
# ---------------------------------------------------------------------------------------------

# The arithmetic the kernel calls: resetfx.fixedpoint.arithmetic's functions compiled for int64 (also what
# the specialised kernels of resetfx.emulation.kernel_source import: the single definitions).
_shift_round_nb = numba.njit(cache=True, inline="always")(fixedpoint.shift_round)
_fit_nb = numba.njit(cache=True, inline="always")(fixedpoint.fit)
_shift_round_k, _fit_k = _shift_round_nb, _fit_nb
#: Public names of the compiled arithmetic (imported by the generated kernel modules).
shift_round_nb, fit_nb = numba.njit(cache=True)(fixedpoint.shift_round), numba.njit(cache=True)(fixedpoint.fit)


# The kernel and its runner are module-level functions that reach the arithmetic through module
# globals, not closures: numba's on-disk cache keys a closure by its pickled cell contents, which for
# a dispatcher include a per-process random id, so a closure was recompiled (about 2 s) in every
# process and its cache index grew by one entry per run.
def controller_sample(regs, res, ops, coef, src, align, step_start, ovf_count):
    """One control sample of the flattened IR (see :func:`flatten`); ``res`` is scratch."""
    n_steps = step_start.shape[0] - 1
    for s in range(n_steps):
        a, b = step_start[s], step_start[s + 1]
        # evaluate every op of the step from the registers as they were at the step's start
        for i in range(a, b):
            kind = ops[i, K_KIND]
            if kind == KIND_NODE:
                when = ops[i, K_WHEN]
                if when >= 0 and regs[when] == 0:
                    res[i, 0] = regs[ops[i, K_DST]]
                    continue
                acc = 0
                t0 = ops[i, K_T0]
                for t in range(t0, t0 + ops[i, K_NT]):
                    acc += (coef[t] * regs[src[t]]) << align[t]
                v = _shift_round_k(acc, ops[i, K_SHIFT], ops[i, K_RND])
                out = _fit_k(v, ops[i, K_MIN], ops[i, K_MAX], ops[i, K_OVF])
                if out != v:
                    ovf_count[i] += 1
                res[i, 0] = out
            else:
                trig = regs[ops[i, K_TRIG]]
                prev = regs[ops[i, K_PSIGN]]
                last = regs[ops[i, K_DST]]
                sgn = 1 if trig > 0 else (-1 if trig < 0 else 0)
                cond = (trig > 0 and prev < 0) or (trig < 0 and prev > 0)
                if ops[i, K_ZERO] == 1 and trig == 0:
                    cond = True
                if ops[i, K_ZENO] == 1 and last != 0:
                    cond = False
                res[i, 0] = 1 if cond else 0
                res[i, 1] = sgn
        # commit
        for i in range(a, b):
            regs[ops[i, K_DST]] = res[i, 0]
            if ops[i, K_KIND] == KIND_RESET:
                regs[ops[i, K_PSIGN]] = res[i, 1]


def _run_generic(regs, ops, coef, src, align, step_start, raw_idx, out_idx, e_raw, out, state_idx, states,
                 record, flag_idx, flags, ovf_count, probe_idx, probe):
    res = np.zeros((ops.shape[0], 2), dtype=np.int64)
    for k in range(e_raw.shape[0]):
        regs[raw_idx] = e_raw[k]
        controller_sample_nb(regs, res, ops, coef, src, align, step_start, ovf_count)
        out[k] = regs[out_idx]
        for j in range(probe_idx.shape[0]):
            probe[k, j] = regs[probe_idx[j]]
        for j in range(flag_idx.shape[0]):
            flags[k, j] = regs[flag_idx[j]]
        if record:
            for j in range(state_idx.shape[0]):
                states[k, j] = regs[state_idx[j]]


controller_sample_nb = numba.njit(cache=True)(controller_sample)
_run_nb = numba.njit(cache=True)(_run_generic)


@dataclass
class ControllerTrace:
    """Result of running the controller IR on an input sequence."""

    dac: np.ndarray                 # (n,) output codes
    resets: np.ndarray              # (n, n_reset_elements) 0/1: reset fired at sample k
    states: np.ndarray | None       # (n, n_state_regs) register values after sample k
    state_names: tuple[str, ...]
    overflow_events: dict[str, int]  # per node (dst name / label): samples where fit() changed the value
    probes: dict[str, np.ndarray] | None = None  # integer traces of the registers asked for


def initial_registers(ir: ControllerIR) -> np.ndarray:
    return np.array([r.init for r in ir.registers], dtype=np.int64)


def _check_input(ir: ControllerIR, e_raw) -> np.ndarray:
    from resetfx.core.errors import SpecError
    arr = np.asarray(e_raw)
    if arr.ndim != 1:
        raise SpecError("input", f"error counts must be a 1-D sequence, got shape {arr.shape}", "1-D integer array")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise SpecError("input", "error counts must be finite integers", "int32 encoder counts")
    lo, hi = ir.reg(ir.raw_input).fmt.min_int, ir.reg(ir.raw_input).fmt.max_int
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < lo or arr.max() > hi):
        raise SpecError("input", f"error counts outside the raw input format [{lo}, {hi}]", f"{lo}..{hi}")
    return arr


def _overflow_dict(ir: ControllerIR, counts) -> dict[str, int]:
    out = {}
    i = 0
    for step in ir.steps:
        for op in step.ops:
            if isinstance(op, Node):
                key = op.dst if not op.when else f"{op.dst}(reset)"
                out[key] = out.get(key, 0) + int(counts[i])
            i += 1
    return out


# ---------------------------------------------------------------------------------------------
# Fast path: a kernel module specialised per IR, rendered from it (resetfx.emulation.kernel_source,
# templates/python/kernel.py.j2) and compiled by numba: the schedule straight-line on one local
# variable per register, inside the sample loop (run) and inside the closed loop (sim, used by
# resetfx.emulation.kernel).  Same arithmetic functions, same schedule semantics: tests hold it bit-exact
# against reference_run and the generic kernel.
# ---------------------------------------------------------------------------------------------

#: Environment variable naming the folder of the generated kernel modules (and their numba cache).
KERNEL_CACHE_ENV = "RESETFX_KERNEL_CACHE"


@dataclass(frozen=True)
class FastKernel:
    """A compiled specialised kernel: the generated module (``sample``, ``run``, ``sim``) and its file."""

    digest: str          # IR digest
    key: str             # content hash of the generated source (module name suffix)
    path: Path
    module: object

    @property
    def sample(self):
        """``sample(regs, ovf)``: one control sample on a register file (numba; from Python or njit code)."""
        return self.module.sample

    @property
    def run(self):
        """``run(e_raw, regs, out, record, states, flags, ovf, probe_idx, probe)`` (numba)."""
        return self.module.run

    @property
    def sim(self):
        """The closed loop with this controller inlined (see :mod:`resetfx.emulation.kernel`)."""
        return self.module.sim


_FAST_KERNELS: dict[str, FastKernel] = {}   # process-level cache by source key
_FAST_LOCK = threading.Lock()


def kernel_cache_dir() -> Path | None:
    """Folder for the generated kernel modules: ``$RESETFX_KERNEL_CACHE``, else
    ``$XDG_CACHE_HOME/resetfx/kernels`` (``~/.cache/resetfx/kernels``), else a per-user folder in the
    temporary directory; None when none is writable.  The first call of a process removes the
    kernels nobody used for a month (:mod:`resetfx.emulation.kernel_cache`)."""
    env = os.environ.get(KERNEL_CACHE_ENV)
    d = first_writable(([Path(env)] if env else []) + default_dirs("kernels"))
    if d is not None:
        kernel_cache.sweep_once(d)
    return d


_SOURCE_CACHE: dict[int, tuple] = {}    # id(ir) -> (weakref to ir, source, key): renders once per IR object


def _kernel_source(ir: ControllerIR) -> tuple[str, str]:
    """Rendered kernel module of ``ir`` and its content key (sha256 prefix)."""
    import hashlib
    import weakref
    hit = _SOURCE_CACHE.get(id(ir))
    if hit is not None and hit[0]() is ir:
        return hit[1], hit[2]
    from resetfx.emulation import kernel_source as python_lang
    src = python_lang.render_kernel(ir)
    key = hashlib.sha256(src.encode()).hexdigest()[:20]
    if len(_SOURCE_CACHE) > 512:
        _SOURCE_CACHE.clear()
    _SOURCE_CACHE[id(ir)] = (weakref.ref(ir), src, key)
    return src, key


def fast_kernel_available(ir: ControllerIR, entry: str = "run") -> bool:
    """True when the function ``entry`` (``"run"`` or ``"sim"``) of the specialised kernel of ``ir``
    has been compiled, in this process or by an earlier one into the on-disk cache (so using it
    costs at most a cache load, not a compile)."""
    try:
        src, key = _kernel_source(ir)
    except Exception:  # noqa: BLE001 - an IR the template cannot spell simply has no fast kernel
        return False
    fk = _FAST_KERNELS.get(key)
    if fk is not None and getattr(fk.module, entry).signatures:
        return True
    d = kernel_cache_dir()
    return d is not None and (d / f"resetfx_kernel_{key}.{entry}.ok").exists()


def mark_compiled(fk: FastKernel, entry: str) -> None:
    """Record that ``entry`` of ``fk`` is compiled (numba has cached it beside the module)."""
    try:
        fk.path.with_name(f"{fk.path.stem}.{entry}.ok").touch()
    except OSError:  # pragma: no cover - only a hint for fast_kernel_available
        pass


def import_generated(name: str, src: str):
    """Write the generated module ``src`` as ``name.py`` into :func:`kernel_cache_dir` (atomically,
    and only when its content changed: an unchanged file keeps its mtime, which numba's cache
    index checks) and import it (once per process).  Returns (module, path); raises OSError when
    no folder is writable.  Shared by the specialised kernels and the batched ones
    (:mod:`resetfx.emulation.batch_kernel`)."""
    import importlib.util
    import sys
    d = kernel_cache_dir()
    if d is None:
        raise OSError("no writable folder for generated kernels (set RESETFX_KERNEL_CACHE)")
    path = d / f"{name}.py"
    if not path.exists() or path.read_text() != src:
        # atomic: a concurrent process sees either no file or the whole file
        tmp = d / f".{name}.{os.getpid()}.{threading.get_ident()}.tmp"
        tmp.write_text(src)
        os.replace(tmp, path)
    mod = sys.modules.get(name)
    if mod is None:
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        kernel_cache.mark_module_used(path)
    return mod, path


def fast_kernel(ir: ControllerIR, strict: bool = False) -> FastKernel | None:
    """The specialised kernel of ``ir``: rendered from the IR through ``templates/python/kernel.py.j2``,
    written to :func:`kernel_cache_dir` under a name made of its content hash (which covers the IR,
    the template and the modules compiled into it), imported with importlib (so numba's
    ``cache=True`` stores the machine code beside it: a later process loads it instead of compiling
    it, a few seconds per IR) and kept for the process.

    Returns None (the caller falls back to the generic interpreter) when numba is missing, no cache
    folder is writable or the compile fails, with a :class:`RuntimeWarning`; ``strict=True``
    raises instead.
    """
    import warnings

    try:
        src, key = _kernel_source(ir)
    except Exception as exc:  # noqa: BLE001 - an IR the template cannot spell falls back
        if strict:
            raise
        warnings.warn(f"specialised kernel for {ir.name} unavailable ({type(exc).__name__}: {exc}); "
                      f"using the generic interpreter", RuntimeWarning, stacklevel=2)
        return None
    hit = _FAST_KERNELS.get(key)
    if hit is not None:
        return hit
    with _FAST_LOCK:
        hit = _FAST_KERNELS.get(key)
        if hit is not None:
            return hit
        try:
            mod, path = import_generated(f"resetfx_kernel_{key}", src)
            if mod.IR_DIGEST != ir.digest() or mod.N_REGS != len(ir.registers):
                raise RuntimeError(f"generated kernel {path} does not match IR {ir.digest()}")
            fk = FastKernel(ir.digest(), key, path, mod)
        except Exception as exc:  # noqa: BLE001 - graceful fallback is the contract
            if strict:
                raise
            warnings.warn(f"specialised kernel for {ir.name} unavailable ({type(exc).__name__}: {exc}); "
                          f"using the generic interpreter", RuntimeWarning, stacklevel=2)
            return None
        _FAST_KERNELS[key] = fk
        return fk


def run_controller(ir: ControllerIR, e_raw, record_states: bool = False, regs: np.ndarray | None = None,
                   probes: tuple[str, ...] = (), fast: bool = False, gain_writes=None) -> ControllerTrace:
    """Run the IR over ``e_raw`` (int error counts) with the compiled kernel.  ``regs`` (the register
    file, modified in place) lets a caller continue a run in chunks; ``probes`` names registers
    (e.g. the last block's output signal) whose value after every sample is returned.

    ``fast=True`` runs the kernel specialised for this IR (:func:`fast_kernel`: straight-line code
    per step, compiled once per IR and cached on disk) instead of the generic interpreter; the
    results are bit-identical, the generic interpreter is used when it is unavailable.

    Parameters
    ----------
    ir : ControllerIR
        The quantised controller.
    e_raw : array_like of int
        Error counts, one per sample (the encoder count error, before input saturation).
    record_states : bool
        Also return every persisting register after every sample.
    regs : ndarray, optional
        The register file to start from and update in place (continuing a run in chunks).
    probes : tuple of str
        Register names whose value after every sample is returned.
    fast : bool
        Use the kernel specialised for this IR.
    gain_writes : mapping, GainWrites or None
        Run-time coefficient writes ``{sample: code}`` (or ``{register: {sample: code}}``), applied
        between samples as :mod:`resetfx.emulation.gain_writes` defines; the run is cut at the
        writes and each stretch runs on the same kernel.

    Returns
    -------
    ControllerTrace
        DAC codes, overflow counts and, if asked, states and probes."""
    from resetfx.emulation.gain_writes import gain_writes as _writes
    e = _check_input(ir, e_raw)
    writes = _writes(ir, gain_writes, e.shape[0])
    f = flatten(ir)
    if regs is None:
        regs = initial_registers(ir)
    fk = fast_kernel(ir) if fast else None
    if fk is not None and not (isinstance(regs, np.ndarray) and regs.dtype == np.int64
                               and regs.shape == (len(ir.registers),) and regs.flags.c_contiguous):
        from resetfx.core.errors import SpecError
        raise SpecError("regs", f"register file must be a contiguous int64 array of {len(ir.registers)} values",
                        "emulate.initial_registers(ir) or a copy of it")
    n = e.shape[0]
    out = np.zeros(n, dtype=np.int64)
    states = np.zeros((n if record_states else 0, f.state_idx.shape[0]), dtype=np.int64)
    flags = np.zeros((n, f.flag_idx.shape[0]), dtype=np.int64)
    ovf = np.zeros(f.ops.shape[0], dtype=np.int64)
    probe_idx = np.array([ir.reg_index(p) for p in probes], dtype=np.int64)
    probe = np.zeros((n, probe_idx.shape[0]), dtype=np.int64)
    for a, b in (writes.segments(n) if writes else [(0, n)]):
        if writes:
            writes.apply(ir, regs, a)
        rec = states[a:b] if record_states else states
        if fk is not None:
            fk.run(e[a:b], regs, out[a:b], record_states, rec, flags[a:b], ovf, probe_idx, probe[a:b])
        else:
            _run_nb(regs, f.ops, f.coefs_for(regs), f.src, f.align, f.step_start, f.raw_input, f.output, e[a:b],
                    out[a:b], f.state_idx, rec, record_states, f.flag_idx, flags[a:b], ovf, probe_idx, probe[a:b])
    if fk is not None:
        mark_compiled(fk, "run")
    return ControllerTrace(out, flags, states if record_states else None,
                           tuple(r.name for r in ir.state_registers), _overflow_dict(ir, ovf),
                           {p: probe[:, j].copy() for j, p in enumerate(probes)})


def reference_run(ir: ControllerIR, e_raw, record_states: bool = False, gain_writes=None) -> ControllerTrace:
    """Plain-Python interpreter of the IR, straight from its dataclasses (the slow, obvious path);
    ``gain_writes`` as for :func:`run_controller`."""
    from resetfx.emulation.gain_writes import gain_writes as _writes
    e = _check_input(ir, e_raw)
    gw = _writes(ir, gain_writes, e.shape[0])
    regs = {r.name: r.init for r in ir.registers}
    flags_names = list(facts(ir).reset_flags)
    state_names = [r.name for r in ir.state_registers]
    out, flags, states = [], [], []
    ovf: dict[str, int] = {}
    for k, ek in enumerate(e):
        gw.apply(ir, regs, k)
        regs[ir.raw_input] = int(ek)
        for step in ir.steps:
            writes = {}
            for op in step.ops:
                if isinstance(op, Node):
                    key = op.dst if not op.when else f"{op.dst}(reset)"
                    ovf.setdefault(key, 0)
                    if op.when and regs[op.when] == 0:
                        writes[op.dst] = regs[op.dst]
                        continue
                    acc = sum(((regs[t.coef_reg] if t.coef_reg else t.coef) * regs[t.src]) << t.align for t in op.terms)
                    d = ir.reg(op.dst)
                    v, over = fixedpoint.requantise(acc, op.shift, d.fmt, op.rounding, op.overflow, (d.fit_min, d.fit_max))
                    ovf[key] += int(over)
                    writes[op.dst] = v
                else:
                    t, p, last = regs[op.trigger], regs[op.prev_sign], regs[op.flag]
                    cond = (t > 0 and p < 0) or (t < 0 and p > 0) or (op.zero_test and t == 0)
                    if op.zeno_guard and last:
                        cond = False
                    writes[op.flag] = int(cond)
                    writes[op.prev_sign] = (t > 0) - (t < 0)
            regs.update(writes)
        out.append(regs[ir.output])
        flags.append([regs[f] for f in flags_names])
        if record_states:
            states.append([regs[s] for s in state_names])
    return ControllerTrace(np.array(out, dtype=np.int64), np.array(flags, dtype=np.int64).reshape(len(e), len(flags_names)),
                           np.array(states, dtype=np.int64).reshape(len(e), len(state_names)) if record_states else None,
                           tuple(state_names), ovf)


def to_real(ir: ControllerIR, name: str, values) -> np.ndarray:
    """Integer register values -> real units (for comparisons with the float controller)."""
    return np.asarray(values, dtype=float) * ir.reg(name).fmt.lsb

"""The bit-true emulator of the quantised controller IR (the Python back-end of the IR).

Owns: interpreting a :class:`resetfx.ir.ControllerIR` sample by sample, exactly as the C and
Verilog back-ends execute it.  Two interpreters of the same IR exist:

* :func:`reference_run`: plain Python ints, op by op, calling :func:`resetfx.fixedpoint.shift_round`
  and :func:`resetfx.fixedpoint.fit` directly: slow (microseconds per op) and obviously right;
* :func:`run_controller`: the IR flattened into integer arrays (:class:`FlatIR`) and interpreted by
  a numba-compiled kernel that calls the *same* two functions compiled for int64; tens of
  nanoseconds per sample.  Tests check the two agree bit for bit.

Neither interpreter decides any arithmetic: coefficients, shifts, rounding and overflow modes, the
reset law and the schedule all come from the IR.  The closed loop (plant, encoder, DAC) lives in
:mod:`resetfx.loop`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import fixedpoint
from .ir import ControllerIR, Node, ResetTest

try:  # numba is the compiled kernel; without it the reference interpreter is used (slow).
    import numba
    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover
    numba = None
    _HAVE_NUMBA = False

# op table columns
K_KIND, K_DST, K_NT, K_T0, K_SHIFT, K_RND, K_OVF, K_MIN, K_MAX, K_WHEN, K_TRIG, K_PSIGN, K_ZERO, K_ZENO = range(14)
N_COLS = 14
KIND_NODE, KIND_RESET = 0, 1


@dataclass(frozen=True)
class FlatIR:
    """The IR as integer arrays for the compiled kernel (a pure re-encoding; no new arithmetic)."""

    ops: np.ndarray          # (n_ops, N_COLS) int64
    coef: np.ndarray         # (n_terms,) int64
    src: np.ndarray          # (n_terms,) int64
    align: np.ndarray        # (n_terms,) int64
    step_start: np.ndarray   # (n_steps + 1,) int64
    n_regs: int
    raw_input: int
    output: int
    state_idx: np.ndarray    # registers recorded as "states" (persisting between samples)
    flag_idx: np.ndarray     # reset flags, one per reset element


def flatten(ir: ControllerIR) -> FlatIR:
    rows, coef, src, align, step_start = [], [], [], [], [0]
    for step in ir.steps:
        for op in step.ops:
            row = [0] * N_COLS
            if isinstance(op, Node):
                d = ir.reg(op.dst)
                row[K_KIND] = KIND_NODE
                row[K_DST] = ir.reg_index(op.dst)
                row[K_NT] = len(op.terms)
                row[K_T0] = len(coef)
                row[K_SHIFT] = op.shift
                row[K_RND] = op.rounding.code
                row[K_OVF] = op.overflow.code
                row[K_MIN] = d.fmt.min_int
                row[K_MAX] = d.fmt.max_int
                row[K_WHEN] = ir.reg_index(op.when) if op.when else -1
                for t in op.terms:
                    coef.append(t.coef)
                    src.append(ir.reg_index(t.src))
                    align.append(t.align)
            elif isinstance(op, ResetTest):
                row[K_KIND] = KIND_RESET
                row[K_DST] = ir.reg_index(op.flag)
                row[K_TRIG] = ir.reg_index(op.trigger)
                row[K_PSIGN] = ir.reg_index(op.prev_sign)
                row[K_ZERO] = int(op.zero_test)
                row[K_ZENO] = int(op.zeno_guard)
                row[K_WHEN] = -1
            rows.append(row)
        step_start.append(len(rows))
    state_idx = [ir.reg_index(r.name) for r in ir.state_registers]
    flag_idx = [ir.reg_index(b.flag) for b in ir.blocks if b.is_reset]
    return FlatIR(np.array(rows, dtype=np.int64).reshape(-1, N_COLS), np.array(coef, dtype=np.int64),
                  np.array(src, dtype=np.int64), np.array(align, dtype=np.int64),
                  np.array(step_start, dtype=np.int64), len(ir.registers), ir.reg_index(ir.raw_input),
                  ir.reg_index(ir.output), np.array(state_idx, dtype=np.int64), np.array(flag_idx, dtype=np.int64))


# ---------------------------------------------------------------------------------------------
# The kernel: one control sample.  Written once; compiled by numba when available.
# ---------------------------------------------------------------------------------------------

def _make_kernel(shift_round, fit):
    def controller_sample(regs, res, ops, coef, src, align, step_start, ovf_count):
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
                    v = shift_round(acc, ops[i, K_SHIFT], ops[i, K_RND])
                    out = fit(v, ops[i, K_MIN], ops[i, K_MAX], ops[i, K_OVF])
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

    return controller_sample


if _HAVE_NUMBA:
    _shift_round_nb = numba.njit(cache=True, inline="always")(fixedpoint.shift_round)
    _fit_nb = numba.njit(cache=True, inline="always")(fixedpoint.fit)
    controller_sample_nb = numba.njit(cache=True)(_make_kernel(_shift_round_nb, _fit_nb))

    def _bind():
        sample = controller_sample_nb

        def run(regs, ops, coef, src, align, step_start, raw_idx, out_idx, e_raw, out, state_idx, states,
                record, flag_idx, flags, ovf_count, probe_idx, probe):
            res = np.zeros((ops.shape[0], 2), dtype=np.int64)
            for k in range(e_raw.shape[0]):
                regs[raw_idx] = e_raw[k]
                sample(regs, res, ops, coef, src, align, step_start, ovf_count)
                out[k] = regs[out_idx]
                for j in range(probe_idx.shape[0]):
                    probe[k, j] = regs[probe_idx[j]]
                for j in range(flag_idx.shape[0]):
                    flags[k, j] = regs[flag_idx[j]]
                if record:
                    for j in range(state_idx.shape[0]):
                        states[k, j] = regs[state_idx[j]]
        return numba.njit(cache=True)(run)
    _run_nb = _bind()
else:  # pragma: no cover
    controller_sample_nb = None
    _run_nb = None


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
    from .errors import SpecError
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


def run_controller(ir: ControllerIR, e_raw, record_states: bool = False, regs: np.ndarray | None = None,
                   probes: tuple[str, ...] = ()) -> ControllerTrace:
    """Run the IR over ``e_raw`` (int error counts) with the compiled kernel.  ``regs`` (the register
    file, modified in place) lets a caller continue a run in chunks; ``probes`` names registers
    (e.g. the last block's output signal) whose value after every sample is returned."""
    e = _check_input(ir, e_raw)
    if not _HAVE_NUMBA:  # pragma: no cover
        return reference_run(ir, e, record_states)
    f = flatten(ir)
    if regs is None:
        regs = initial_registers(ir)
    n = e.shape[0]
    out = np.zeros(n, dtype=np.int64)
    states = np.zeros((n if record_states else 0, f.state_idx.shape[0]), dtype=np.int64)
    flags = np.zeros((n, f.flag_idx.shape[0]), dtype=np.int64)
    ovf = np.zeros(f.ops.shape[0], dtype=np.int64)
    probe_idx = np.array([ir.reg_index(p) for p in probes], dtype=np.int64)
    probe = np.zeros((n, probe_idx.shape[0]), dtype=np.int64)
    _run_nb(regs, f.ops, f.coef, f.src, f.align, f.step_start, f.raw_input, f.output, e, out, f.state_idx,
            states, record_states, f.flag_idx, flags, ovf, probe_idx, probe)
    return ControllerTrace(out, flags, states if record_states else None,
                           tuple(r.name for r in ir.state_registers), _overflow_dict(ir, ovf),
                           {p: probe[:, j].copy() for j, p in enumerate(probes)})


def reference_run(ir: ControllerIR, e_raw, record_states: bool = False) -> ControllerTrace:
    """Plain-Python interpreter of the IR, straight from its dataclasses (the slow, obvious path)."""
    e = _check_input(ir, e_raw)
    regs = {r.name: r.init for r in ir.registers}
    flags_names = [b.flag for b in ir.blocks if b.is_reset]
    state_names = [r.name for r in ir.state_registers]
    out, flags, states = [], [], []
    ovf: dict[str, int] = {}
    for ek in e:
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
                    acc = sum((t.coef * regs[t.src]) << t.align for t in op.terms)
                    fmt = ir.reg(op.dst).fmt
                    v, over = fixedpoint.requantise(acc, op.shift, fmt, op.rounding, op.overflow)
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

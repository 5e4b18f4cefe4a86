"""The quantised IR as the integer tables the generic emulator kernel reads (:class:`FlatIR`).

Owns the re-encoding of a :class:`resetfx.fixedpoint.ir.ControllerIR`'s schedule into int64 arrays
(one row per op with the columns ``K_*``; terms, sources, alignments and coefficient registers in
flat arrays) and :func:`flatten`, which makes it once per IR object.  No arithmetic is decided here:
the kernel of :mod:`resetfx.emulation.emulate` interprets the tables with the arithmetic of
:mod:`resetfx.fixedpoint.arithmetic`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import ControllerIR, Node, ResetTest

__all__ = ["FlatIR", "flatten", "N_COLS", "KIND_NODE", "KIND_RESET"]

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
    coef_reg: np.ndarray | None = None   # (n_terms,) coefficient register of each term, -1: constant

    def coefs_for(self, regs: np.ndarray) -> np.ndarray:
        """The coefficient table with every run-time coefficient at its value in ``regs`` (a gain
        changes only between samples, so a run between two writes uses one table)."""
        if self.coef_reg is None or not (self.coef_reg >= 0).any():
            return self.coef
        return np.where(self.coef_reg >= 0, regs[np.maximum(self.coef_reg, 0)], self.coef).astype(np.int64)


#: flatten's tables by IR (the IR kept with them, so its id is not reused): a verification run
#: emulates the same IR thousands of times (the zero-trigger family: one run per landing), and
#: flattening it again each time was half of making the vectors.  Bounded: cleared when full.
_FLAT_CACHE: dict[int, tuple[ControllerIR, "FlatIR"]] = {}
_FLAT_CACHE_MAX = 256


def flatten(ir: ControllerIR) -> FlatIR:
    """The IR's schedule as the generic kernel's integer tables (one row per op; terms, sources,
    alignments and coefficient registers in flat arrays), made once per IR object.  The tables
    are shared between callers: nothing may write into them."""
    hit = _FLAT_CACHE.get(id(ir))
    if hit is not None and hit[0] is ir:
        return hit[1]
    if len(_FLAT_CACHE) >= _FLAT_CACHE_MAX:
        _FLAT_CACHE.clear()
    flat = _flatten(ir)
    _FLAT_CACHE[id(ir)] = (ir, flat)
    return flat


def _flatten(ir: ControllerIR) -> FlatIR:
    rows, coef, src, align, step_start, coef_reg = [], [], [], [], [0], []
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
                row[K_MIN] = d.fit_min
                row[K_MAX] = d.fit_max
                row[K_WHEN] = ir.reg_index(op.when) if op.when else -1
                for t in op.terms:
                    coef.append(t.coef)
                    src.append(ir.reg_index(t.src))
                    align.append(t.align)
                    coef_reg.append(ir.reg_index(t.coef_reg) if t.coef_reg else -1)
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
    flag_idx = [ir.reg_index(n) for n in facts(ir).reset_flags]
    return FlatIR(np.array(rows, dtype=np.int64).reshape(-1, N_COLS), np.array(coef, dtype=np.int64),
                  np.array(src, dtype=np.int64), np.array(align, dtype=np.int64),
                  np.array(step_start, dtype=np.int64), len(ir.registers), ir.reg_index(ir.raw_input),
                  ir.reg_index(ir.output), np.array(state_idx, dtype=np.int64), np.array(flag_idx, dtype=np.int64),
                  np.array(coef_reg, dtype=np.int64))

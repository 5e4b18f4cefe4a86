"""The specialised-emulator back-end: render context and Python spelling of the quantised IR.

Owns everything specific to the generated Python kernel module (``templates/python/kernel.py.j2``):
local variable names of the registers (``r<index>``), temporaries (``t<step>_<index>``), literal
spelling (Python ints are exact, so a literal is ``repr(int)``) and comment escaping.  The flat op
index each node's overflow counter uses (the schedule order of :func:`resetfx.emulation.emulate.flatten`,
so the generic and the specialised kernels report overflow events identically), the registers the
schedule writes and the reset flags come from :func:`resetfx.fixedpoint.facts.facts`.  The *shape* of the code
(one straight-line block per step: temporaries, then the commit) lives in the template; this
module never assembles Python statements, it only spells single tokens.

The generated module defines

* ``sample(regs, ovf)``: one control sample of this IR, numba ``@njit(cache=True)``: loads the
  registers into locals, runs the schedule straight-line (each step evaluates every op into
  temporaries from the values at the step's start, then commits them: the IR's parallel
  assignment), writes the registers back and counts overflow events per op in ``ovf``;
* ``run(...)``: the controller over a sequence of error counts with the registers held in locals
  across samples (what :func:`resetfx.emulation.emulate.run_controller` calls with ``fast=True``);
* ``sim(...)``: one closed-loop simulation with the controller inlined, built from the loop's
  building blocks in :mod:`resetfx.emulation.loop` (encoder latch, faults, DAC, plant, statistics), the same
  calls in the same order as the generic ``resetfx.emulation._sim_one``.
  Jobs without faults or traces run in ``sim_fixed`` of the batched kernel's module instead
  (:func:`resetfx.emulation.batch_kernel.sim_entry`: the same loop with the plant unrolled for its order).

The controller's macros are shared with that module (``templates/python/controller.j2``).

The straight-line controller is one Jinja macro rendered into the three functions.

The arithmetic is *imported*, never re-derived: every node calls ``shift_round`` and ``fit``, the
numba compilations of :func:`resetfx.fixedpoint.arithmetic.shift_round` and :func:`resetfx.fixedpoint.arithmetic.fit`
that the generic interpreter uses (``resetfx.emulation.emulate.shift_round_nb`` / ``fit_nb``).  With the
shift, rounding mode and limits written as literals, LLVM folds their branches away after
inlining.
"""
from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path

from resetfx.core.errors import FormatError
from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import ControllerIR, Node, ResetTest
from resetfx.core.templates import render

#: Template of the generated kernel module.
KERNEL_TEMPLATE = "python/kernel.py.j2"
#: Bumped when the generated module's interface changes (part of the cache key); 2: PlantMatrices carries the
#: whole periods of the plant's input delay (qdelay); 3: overflow events of a step counted after it.
KERNEL_ABI = 3


def comment_text(text) -> str:
    """Text safe on one ``#`` comment line: every non-printable character (newlines, NUL, which
    Python source may not hold, Unicode line separators) becomes a space and white space runs
    collapse.  Ordinary text comes out unchanged."""
    return " ".join("".join(c if c.isprintable() else " " for c in str(text)).split())


def docstring_text(text) -> str:
    """Text safe inside the module's triple-quoted docstring: :func:`comment_text` without quotes
    (``"`` becomes ``'``, so no run of three can end the string) or backslashes (escapes)."""
    return comment_text(text).replace("\\", "/").replace('"', "'")


def int_literal(value: int) -> str:
    """A Python int literal (exact at any size; the IR keeps every value inside int64)."""
    value = int(value)
    if not (-(1 << 63) <= value < (1 << 63)):
        raise FormatError(f"integer literal {value} does not fit int64")
    return repr(value)


#: Modules whose compiled code ends up inside a generated kernel (numba inlines them): their
#: content is part of the generated source, so editing them gives new kernels, never stale ones
#: loaded from numba's cache (which does not track callees).  ``emulation/kernel_args.py`` holds no
#: code the kernel calls, but the layout of the named tuples ``sim`` receives, which is compiled in.
_DEPENDENCIES = ("fixedpoint/arithmetic.py", "emulation/emulate.py", "emulation/loop_blocks.py",
                 "emulation/kernel_args.py", "model/plant.py", "model/reset_law.py")


@lru_cache(maxsize=1)
def dependency_fingerprint() -> str:
    """A hash of the source files whose compiled code a generated kernel inlines (paths below ``resetfx/``)."""
    pkg = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for name in _DEPENDENCIES:
        h.update(name.encode())
        h.update((pkg / name).read_bytes())
    return ", ".join(_DEPENDENCIES) + " @ " + h.hexdigest()[:16]


def kernel_context(ir: ControllerIR) -> dict:
    """Render context of the specialised kernel of ``ir`` (plain data: names and literals)."""
    var = {r.name: f"r{i}" for i, r in enumerate(ir.registers)}
    registers = [{"index": i, "var": var[r.name], "name": comment_text(r.name), "role": comment_text(r.role),
                  "fmt": f"{r.fmt.q()} {r.fmt.labview()}"} for i, r in enumerate(ir.registers)]
    fx = facts(ir)
    steps = []
    for si, step in enumerate(ir.steps):
        ops = []
        for oi, op in enumerate(step.ops):
            op_index = fx.steps[si].first_op + oi
            if isinstance(op, Node):
                d = ir.reg(op.dst)
                if not -62 <= op.shift <= 62:
                    raise FormatError(f"node {op.dst}: shift {op.shift} outside -62..62")
                ops.append({
                    "kind": "node", "index": op_index, "label": comment_text(op.label or op.dst),
                    "dst": var[op.dst], "dst_name": comment_text(op.dst), "tmp": f"t{si}_{ir.reg_index(op.dst)}",
                    "when": var[op.when] if op.when else "", "when_name": comment_text(op.when),
                    # a run-time coefficient is read from its register's local (loaded from the
                    # register file when a call starts), never baked in as a literal
                    "terms": [{"coef": var[t.coef_reg] if t.coef_reg else int_literal(t.coef), "src": var[t.src], "src_name": comment_text(t.src),
                               "align": t.align} for t in op.terms],
                    "shift": op.shift, "rounding": op.rounding.code, "rounding_name": op.rounding.value,
                    "overflow": op.overflow.code, "overflow_name": op.overflow.value,
                    "min": int_literal(d.fit_min), "max": int_literal(d.fit_max),
                })
            elif isinstance(op, ResetTest):
                ops.append({
                    "kind": "reset_test", "index": op_index, "label": comment_text(op.label or f"reset test of {op.trigger}"),
                    "flag": var[op.flag], "flag_name": comment_text(op.flag),
                    "sign": var[op.prev_sign], "sign_name": comment_text(op.prev_sign),
                    "trigger": var[op.trigger], "trigger_name": comment_text(op.trigger),
                    "tmp_flag": f"t{si}_{ir.reg_index(op.flag)}", "tmp_sign": f"t{si}_{ir.reg_index(op.prev_sign)}",
                    "zero_test": bool(op.zero_test), "zeno_guard": bool(op.zeno_guard),
                })
            else:  # pragma: no cover - the IR has two op kinds
                raise FormatError(f"step {si}: unknown op {type(op).__name__}")
        steps.append({"index": si, "label": comment_text(step.label), "ops": ops})
    return {
        "ir_name": docstring_text(ir.name),   # inside the docstring
        "digest": ir.digest(),
        "abi": KERNEL_ABI,
        "n_regs": len(ir.registers),
        "n_ops": fx.n_ops,
        "registers": registers,
        "written": [registers[ir.reg_index(n)] for n in fx.written],
        "flags": [registers[ir.reg_index(n)] for n in fx.reset_flags],
        "states": [registers[ir.reg_index(n)] for n in fx.persisting],
        "deps": dependency_fingerprint(),
        "steps": steps,
        "raw_input": ir.reg_index(ir.raw_input),
        "output": ir.reg_index(ir.output),
    }


def render_kernel(ir: ControllerIR) -> str:
    """Source of the specialised kernel module of ``ir`` (deterministic text)."""
    return render(KERNEL_TEMPLATE, kernel_context(ir))

"""The C spelling of the batched closed-loop kernel: its render context.

Owns what the C template of the batched kernel (``templates/c/batch_kernel.c.j2``) is handed: the
controller's own C context (:func:`resetfx.codegen.c_lang.c_context`: the register fields and their
exact-width types, every op with its precomputed literals and the arithmetic helpers it uses,
spelled by ``templates/c/_arith.j2`` and ``_ops.j2``, the same text as the firmware's), plus the
lane layout the emulator decides (:func:`resetfx.emulation.batch_kernel.batch_layout`: the rows of
the carried registers and the lane counters, the plant's offsets, the chunk buffer), which arrives
here as plain data.  What the kernel does, its compilation and its cache are
:mod:`resetfx.emulation.batch_c`; nothing here assembles C statements.
"""
from __future__ import annotations

from resetfx.codegen.c_lang import c_context, comment_text, provenance
from resetfx.core.errors import FormatError
from resetfx.core.templates import render
from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import ControllerIR

#: Template of the C batched kernel.
BATCH_C_TEMPLATE = "c/batch_kernel.c.j2"
#: Prefix of the kernel's identifiers (the IR's name need not be a C identifier).
PREFIX = "rfx_batch"
#: Layout keys the template reads, and the type each must have (checked: the layout is data).
_LAYOUT_KEYS = {"carried": list, "plant": dict, "row": dict, "cbuf": dict, "lanes": int, "chunk": int,
                "i_rows": int, "f_rows": int, "order": int, "vector_lanes": int, "n_summary": int}


def batch_c_context(ir: ControllerIR, layout: dict, pc_limit: float, abi: int, deps: str,
                    record: bool = False) -> dict:
    """Render context of the C batched kernel of ``ir`` with the lane layout ``layout``.

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    layout : dict
        :func:`resetfx.emulation.batch_kernel.batch_layout` of ``ir`` and the plant order.
    pc_limit : float
        The clamp of the encoder latch before its floor (:mod:`resetfx.emulation.loop_blocks`).
    abi : int
        The kernel's interface version (the loader checks it).
    deps : str
        The fingerprint of the Python loop blocks the C loop spells again (the cache key covers it).
    record : bool
        The function that also writes the traces (``rfx_block_record``) instead of ``rfx_block``.

    Returns
    -------
    dict
        Plain data (strings, ints, lists, dicts).

    Raises
    ------
    FormatError
        The IR has a node the C target cannot spell (:func:`resetfx.codegen.c_lang.c_context`).
    TypeError
        ``layout`` lacks a key or holds a value of the wrong type.
    """
    for k, typ in _LAYOUT_KEYS.items():
        if not isinstance(layout.get(k), typ) or isinstance(layout.get(k), bool):
            raise TypeError(f"batch layout: {k!r} must be {typ.__name__}, got {type(layout.get(k)).__name__}")
    ctx = c_context(ir, PREFIX)
    # every register in a lane is held in int32_t or int64_t, not the firmware's narrowest type:
    # int8_t lanes made gcc's vectoriser pick 32 lanes per vector, and the mask conversions that
    # needed failed.  Each value lies in its format (fit guarantees it), so the value is the same.
    regs = [dict(r, ctype="int64_t" if r["cbits"] == 64 else "int32_t") for r in ctx["registers"]]
    lane_type = {r["field"]: r["ctype"] for r in regs}
    steps = [dict(st, ops=[dict(op, dst_ctype=lane_type[op["dst"]]) if op["kind"] == "node" else
                           dict(op, flag_ctype=lane_type[op["flag"]], sign_ctype=lane_type[op["sign"]])
                           for op in st["ops"]]) for st in ctx["steps"]]
    n_regs = len(regs)
    carried = []
    for c in layout["carried"]:
        i = int(c["index"])
        if not 0 <= i < n_regs:
            raise FormatError(f"batch layout: carried register {i} outside 0..{n_regs - 1}")
        carried.append({"field": regs[i]["field"], "ctype": regs[i]["ctype"], "name": regs[i]["name"],
                        "index": i, "row": int(c["row"])})
    fx = facts(ir)
    if not (pc_limit == pc_limit and 0.0 < pc_limit < 2.0 ** 63):
        raise FormatError(f"encoder clamp {pc_limit!r} outside (0, 2^63)")
    ctx.update(layout)
    ctx.update({
        "registers": regs,
        "steps": steps,
        "abi": int(abi),
        "carried": carried,
        "flags": [regs[ir.reg_index(n)]["field"] for n in fx.reset_flags],
        "plant_range": list(range(int(layout["order"]))),
        # repr of a float is its shortest round-trip spelling: the C constant is the same double
        "pc_limit": repr(float(pc_limit)),
        "provenance": provenance("batch kernel", f'batched closed loop of controller "{comment_text(ir.name)}"'),
        "deps": comment_text(deps),
        "output_index": ir.reg_index(ir.output),
        "record": bool(record),
    })
    return ctx


def render_batch_c(ir: ControllerIR, layout: dict, pc_limit: float, abi: int, deps: str, record: bool = False) -> str:
    """Source of the C batched kernel of ``ir`` (deterministic text); arguments as :func:`batch_c_context`.

    Returns
    -------
    str
    """
    return render(BATCH_C_TEMPLATE, batch_c_context(ir, layout, pc_limit, abi, deps, record))

"""The data layout of the batched closed-loop kernel, shared by its two spellings (numba and C).

Owns where the batched kernel of one (IR, plant order) keeps what: the lane-minor rows of the
carried registers and the lane counters (int64), of the plant state, statistics and DAC codes
(float64), the chunk buffer of transposed signals (:data:`CHUNK`), and the plant as one vector
(:func:`plant_vector`).  :func:`batch_layout` is plain data: the numba template
(``templates/python/batch_kernel.py.j2``, through :func:`resetfx.emulation.batch_kernel.batch_context`)
and the C one (``templates/c/batch_kernel.c.j2``, through :mod:`resetfx.codegen.c_batch`) read
the same offsets, so both kernels run the same loop on the same rows.
"""
from __future__ import annotations

import numpy as np

from resetfx.emulation.batch_queues import BLOCK_LANES
from resetfx.emulation.loop_blocks import N_ACC, N_SUMMARY
from resetfx.emulation.vector_width import vector_lanes
from resetfx.fixedpoint.facts import facts
from resetfx.fixedpoint.ir import ControllerIR

#: Samples per chunk of the lane-minor signal buffers: 3 x 8 bytes x CHUNK x BLOCK_LANES = 24 KiB
#: stay in L1 while a lane's column is written (with 256 samples, 96 KiB, every store of the
#: transposition missed L1: it took more time than the whole controller).
CHUNK = 64


def batch_layout(ir: ControllerIR, order: int) -> dict:
    """Where the batched kernel of ``ir`` for a plant of ``order`` states keeps what (plain data).

    Parameters
    ----------
    ir : ControllerIR
        The controller.
    order : int
        The plant's state dimension.

    Returns
    -------
    dict
        ``carried`` (per carried register: its ``index`` in the register file, ``slot``, ``row``
        and ``i32``, true when every value it can hold lies in int32), ``plant`` (offsets in
        :func:`plant_vector`), ``row`` (the rows of the lane counters, plant state, statistics and
        DAC codes), ``cbuf`` (the chunk buffer), ``lanes``, ``chunk``, ``i_rows``, ``f_rows``,
        ``order``, ``vector_lanes``, ``n_summary``.
    """
    fx = facts(ir)
    out = ir.reg_index(ir.output)
    carried = [i for i, r in enumerate(ir.registers) if r.name in fx.carried]
    if ir.output not in fx.written and out not in carried:
        carried.append(out)                      # an output no op writes keeps its initial value
    n = int(order)
    plant = {"a": [[i * n + j for j in range(n)] for i in range(n)],
             "b": [[n * n + i * n + j for j in range(n)] for i in range(n)],
             "g": [2 * n * n + i for i in range(n)], "h": [2 * n * n + n + i for i in range(n)],
             "c": [2 * n * n + 2 * n + i for i in range(n)], "d": 2 * n * n + 3 * n}
    L = BLOCK_LANES
    nc = len(carried)
    i_rows = nc + 7                      # carried registers, ovf, div, nlen, fb, kss, busy, base
    f_rows = n + N_ACC + 2               # plant state, statistics, u[k-q-1], u[k-q]
    row = {"ovf": nc * L, "div": (nc + 1) * L, "nlen": (nc + 2) * L, "fb": (nc + 3) * L, "kss": (nc + 4) * L,
           "act": (nc + 5) * L, "base": (nc + 6) * L, "x": [i * L for i in range(n)],
           "st": [(n + i) * L for i in range(N_ACC)], "u_old": (n + N_ACC) * L, "u_later": (n + N_ACC + 1) * L}
    # the chunk buffer of float64 rows (one array, so that the lane loop needs few run-time overlap
    # checks): noise and disturbance of CHUNK samples, then the 7 trace rows of block_record
    cl = CHUNK * L
    cbuf = {"noise": 0, "dist": cl, "trace": [(2 + i) * cl for i in range(7)], "size": 9 * cl}
    carried = [{"index": i, "slot": s, "row": s * L, "i32": _fits_int32(ir.registers[i])}
               for s, i in enumerate(carried)]
    return {"carried": carried, "plant": plant, "row": row, "cbuf": cbuf, "lanes": L, "chunk": CHUNK,
            "i_rows": i_rows, "f_rows": f_rows, "order": n, "vector_lanes": vector_lanes(),
            "n_summary": N_SUMMARY}


def _fits_int32(reg) -> bool:
    """True when every value register ``reg`` can hold (its format, its fit limits and its initial
    value) lies in int32: the kernel then loads it sign-extended from 32 bits, which lets LLVM
    multiply it with one 32 x 32 -> 64-bit instruction (vpmuldq) instead of a 64-bit product."""
    return limits_int32(min(reg.fmt.min_int, reg.fit_min, reg.init), max(reg.fmt.max_int, reg.fit_max, reg.init))


def limits_int32(lo: int, hi: int) -> bool:
    """True when ``[lo, hi]`` lies in int32."""
    return -(1 << 31) <= int(lo) and int(hi) < (1 << 31)


def plant_vector(phi1, gam1, phi2, gam2, cvec, dfeed) -> np.ndarray:
    """The split-ZOH plant as the batched kernel reads it: phi1, phi2 (row-major), gam1, gam2, C, D.

    Parameters
    ----------
    phi1, gam1, phi2, gam2, cvec : numpy.ndarray
        The matrices of :class:`resetfx.model.plant.SplitZoh` (``n x n`` and ``n``).
    dfeed : float
        The feedthrough.

    Returns
    -------
    numpy.ndarray
        float64, ``2 n^2 + 3 n + 1`` values.
    """
    return np.ascontiguousarray(np.concatenate([np.ravel(phi1), np.ravel(phi2), np.ravel(gam1), np.ravel(gam2),
                                                np.ravel(cvec), [float(dfeed)]]), dtype=np.float64)

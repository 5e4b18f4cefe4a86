"""The building blocks of one loop period, compiled by numba, and the summary statistics they keep.

Owns *the closed loop in time*.  One loop period (``ticks_per_period`` FPGA clock ticks, 2000 at
40 MHz / 20 kHz) of iteration ``k`` is:

====================  ==========================================================================
tick 0                the encoder count is latched: ``count = Q((y(kT) + n_k) / resolution)``,
                      ``Q`` = floor (an incremental encoder) or round; ``n_k`` measurement noise;
                      plus the persistent offset of encoder glitches (lost/extra edges)
                      (:func:`_glitches_at`, :func:`_latch`)
tick 0                ``e_k = ref_counts[k] - count`` (integers, as the FPGA holds them; int32)
                      (:func:`_loop_error`)
ticks 0 .. L          the controller IR's integer schedule runs
tick L                the new DAC code (16-bit signed, saturating) is written; a stuck DAC keeps
                      putting out the previous code, a saturated actuator full scale
                      (:func:`_dac_output`)
[0, L) and [L, N)     the plant integrates exactly (ZOH, :class:`resetfx.model.plant.SplitZoh`) with
                      the previous code, then with the new one, plus the disturbance ``d_k``
                      (:func:`_plant_step`).  With an input delay (``PlantSpec.input_delay_s``)
                      the input changes at ``L/f_clk + delay = q T + r`` instead: code
                      ``u[k-q-1]`` on [0, r) and ``u[k-q]`` on [r, N), read from a ring of the
                      last ``q + 2`` codes (:func:`_code_history`, :func:`_code_at`,
                      :func:`_push_code`; ``q = 0``, ``r = L``: the previous and the new code)
====================  ==========================================================================

``L`` is ``ir.latency_cycles`` unless :attr:`resetfx.emulation.config.LoopConfig.latency_ticks`
overrides it.  Faults (:class:`resetfx.emulation.faults.Faults`: encoder glitches, stuck DAC,
saturated actuator) act inside these blocks; ``docs/faults.md`` gives what the controller does.

The closed loop is written once from these helpers, in two kernels that are bit-identical: the
generic kernel (:func:`resetfx.emulation.kernel._sim_one`, any controller) and the kernels
specialised per IR (``templates/python/kernel.py.j2``, which inline the controller and call these
same functions for everything else).  Keep their semantics here.  The statistics of a run
(:func:`_stats_sample`, :func:`_stats_finish`) land in a row of :data:`SUMMARY_FIELDS`.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

SUMMARY_FIELDS = (
    "max_abs_e_counts",     # max |e_k| (FPGA error, counts) over t >= t_ss
    "max_abs_dac",          # max |DAC code| over t >= t_ss
    "max_abs_err_m",        # max |r - y| (true position error, metres) over t >= t_ss
    "rms_e_counts",         # rms of e_k over t >= t_ss
    "resets",               # reset events over t >= t_ss (all reset elements)
    "overflow_events",      # fixed point: node outputs changed by fit() (whole run)
    "max_abs_dac_all",      # max |DAC code| over the whole run
    "dac_saturated",        # samples with the DAC at a rail over t >= t_ss
    "diverged",             # 1 if the plant state became non-finite (simulation stopped)
    "max_abs_y_m",          # max |y| over t >= t_ss (metres)
)
#: Column of each summary field in a summary row.
SUMMARY_INDEX = {name: i for i, name in enumerate(SUMMARY_FIELDS)}
N_SUMMARY = len(SUMMARY_FIELDS)


#: Statistics accumulators of a run (float64 array indices).
_A_MAX_E, _A_MAX_DAC, _A_MAX_ERR, _A_SUM_E2, _A_N_SS, _A_N_RES, _A_MAX_DAC_ALL, _A_N_SAT, _A_MAX_Y = range(9)
N_ACC = 9


@njit(cache=True)
def _glitches_at(glitches, gp, k, enc_off):
    """Encoder glitches taking effect at sample k (table sorted by sample): (next row, offset)."""
    while gp < glitches.shape[0] and glitches[gp, 0] <= k:
        enc_off += glitches[gp, 1]
        gp += 1
    return gp, enc_off


@njit(cache=True)
def _latch(x, cvec, dfeed, code_prev, in_per_code, dk, out_to_counts, noise_k, inv_res, enc_round, enc_off):
    """Tick 0: plant output y = C x + D u_prev and the latched encoder count (int32 register, plus the
    persistent offset of lost/extra edges).  Returns (y, count, y is finite)."""
    y = dfeed * (code_prev * in_per_code + dk)
    for i in range(x.shape[0]):
        y += cvec[i] * x[i]
    if not math.isfinite(y):
        return y, np.int64(0), False
    return y, np.int64(_encoder_count(y, out_to_counts, noise_k, inv_res, enc_round, enc_off)), True


#: The latch clamps ``y * out_to_counts + noise`` to +-2**62 before its floor: numba's
#: ``math.floor`` converts to int64, and a float outside the int64 range converts to an undefined
#: value (LLVM poison; x86 gives INT64_MIN), so a huge but finite output latched the negative rail
#: in the vectorised kernel and the positive one in the scalar kernels.  Within +-2**62 the floor is
#: exact; beyond it, the glitch offset and the int32 clamp give the rail the exact arithmetic gives
#: (``reference_loop``: Python integers) for any offset under 2**61.
_PC_LIMIT = 4611686018427387904.0


@njit(cache=True, inline="always")
def _encoder_count(y, out_to_counts, noise_k, inv_res, enc_round, enc_off):
    """The count the encoder latches for a finite output ``y``: an int64 in the int32 range.  Pure
    and branch-light, so the batched kernel (``templates/python/batch_kernel.py.j2``) vectorises it
    across simulations."""
    pc = y * out_to_counts + noise_k * inv_res
    if enc_round == 1:
        pc = pc + 0.5
    pc = _PC_LIMIT if pc > _PC_LIMIT else pc
    pc = pc if pc >= -_PC_LIMIT else -_PC_LIMIT        # (and a NaN, were the noise not finite)
    pf = np.int64(math.floor(pc))
    if enc_off != 0:
        pf = pf + enc_off
    return min(max(pf, np.int64(-2147483648)), np.int64(2147483647))


@njit(cache=True)
def _loop_error(ref_k, cnt, feedback):
    """e_k = ref - count (the reference itself when the loop is open), as the FPGA's int32."""
    e = ref_k - cnt if feedback == 1 else ref_k
    if e > 2147483647:
        e = 2147483647
    elif e < -2147483648:
        e = -2147483648
    return e


@njit(cache=True)
def _dac_output(windows, wp, k, cmd, code_prev, dac_min, dac_max):
    """The code the DAC puts out at tick L: the commanded one unless a DAC fault window (sorted,
    non-overlapping) covers sample k.  Returns (next window, code)."""
    while wp < windows.shape[0] and k >= windows[wp, 1]:
        wp += 1
    if wp < windows.shape[0] and k >= windows[wp, 0]:
        m = windows[wp, 2]
        if m == 0:
            return wp, code_prev          # stuck: holds the previous output
        if m == 1:
            return wp, dac_max
        return wp, dac_min
    return wp, cmd


@njit(cache=True)
def _code_history(q, code0):
    """The ring of the last ``q + 2`` DAC codes the delayed plant input reads, all ``code0`` (the
    DAC's output before the run)."""
    h = np.empty(q + 2)
    for i in range(q + 2):
        h[i] = code0
    return h


# The ring is indexed by ``pos = k mod (q + 2)``, advanced by one compare per sample
# (:func:`_ring_next`): a ``%`` there cost two 64-bit divisions per sample (about a third of the
# specialised kernel's time).  With ``m = q + 2``, ``u[k-q-1]`` sits at ``(pos + 1) mod m`` and
# ``u[k-q]`` at ``(pos + 2) mod m``.
@njit(cache=True)
def _ring_next(pos, m):
    """``(pos + 1) mod m`` for ``0 <= pos < m`` (the ring position of the next sample)."""
    pos += 1
    if pos == m:
        pos = 0
    return pos


@njit(cache=True)
def _code_at(hist, pos):
    """Code ``u[k-q-1]`` (the plant input on [0, r) of period k; before the run: the initial code),
    ``pos = k mod (q + 2)``."""
    i = pos + 1
    if i >= hist.shape[0]:
        i -= hist.shape[0]
    return hist[i]


@njit(cache=True)
def _push_code(hist, pos, code):
    """Store ``u[k] = code`` at ``pos = k mod (q + 2)``; return ``u[k-q]`` (the plant input on
    [r, N) of period k)."""
    hist[pos] = code
    i = pos + 2
    if i >= hist.shape[0]:
        i -= hist.shape[0]
    return hist[i]


# inlined in numba's IR: LLVM kept it a call with some forty arguments inside the sample loop
@njit(cache=True, inline="always")
def _plant_step(x, xm, phi1, gam1, phi2, gam2, u1, u2):
    """Exact split ZOH over one period: u1 on [0, L), u2 on [L, N)."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += phi1[i, j] * x[j]
        xm[i] = acc + gam1[i] * u1
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += phi2[i, j] * xm[j]
        x[i] = acc + gam2[i] * u2


@njit(cache=True, inline="always")
def _stats_init():
    """The statistics accumulators before the first sample (a tuple: the kernels keep it in registers)."""
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _stats_sample(st, k, k_ss, e, code, y, ref_k, out_to_m, res_m, fired, dac_min, dac_max):
    """The accumulators ``st`` (indices ``_A_*``) after sample ``k``: a pure function of values (no
    stores), so the scalar kernels keep them in registers and the batched kernel vectorises it."""
    max_e, max_dac, max_err, sum_e2, n_ss, n_res, max_dac_all, n_sat, max_y = st
    ac = abs(code)
    if ac > max_dac_all:
        max_dac_all = ac
    if k >= k_ss:
        ae = abs(float(e))
        if ae > max_e:
            max_e = ae
        sum_e2 += float(e) * float(e)
        n_ss += 1.0
        if ac > max_dac:
            max_dac = ac
        ym = y * out_to_m
        er = abs(ref_k * res_m - ym)
        if er > max_err:
            max_err = er
        if abs(ym) > max_y:
            max_y = abs(ym)
        n_res += fired
        if code >= dac_max or code <= dac_min:
            n_sat += 1.0
    return (max_e, max_dac, max_err, sum_e2, n_ss, n_res, max_dac_all, n_sat, max_y)


@njit(cache=True)
def _stats_finish(st, n_ovf, diverged, summ):
    """The summary row ``summ`` of a run from its accumulators, its overflow events and whether it diverged."""
    summ[0] = st[_A_MAX_E]
    summ[1] = st[_A_MAX_DAC]
    summ[2] = st[_A_MAX_ERR]
    summ[3] = math.sqrt(st[_A_SUM_E2] / st[_A_N_SS]) if st[_A_N_SS] > 0 else 0.0
    summ[4] = st[_A_N_RES]
    summ[5] = n_ovf
    summ[6] = st[_A_MAX_DAC_ALL]
    summ[7] = st[_A_N_SAT]
    summ[8] = diverged
    summ[9] = st[_A_MAX_Y]


@njit(cache=True)
def _record_sample(k, y, out_to_m, cnt, e, code, cmd, fired, tr_y, tr_cnt, tr_e, tr_dac, tr_cmd, tr_res):
    tr_y[k] = y * out_to_m
    tr_cnt[k] = cnt
    tr_e[k] = e
    tr_dac[k] = code
    tr_cmd[k] = cmd
    tr_res[k] = fired
